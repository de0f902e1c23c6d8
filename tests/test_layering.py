"""The one-way import rule of the four packages, by an AST walk over src/ (no allow-list).

1. panto_msgs_py (the contract) imports no other panto package;
2. panto_estimator and panto_controller import only panto_msgs_py (not each other, not panto_sim);
3. panto_sim outside panto_sim/workbench/ imports only panto_msgs_py;
4. only panto_sim/workbench/ imports panto_estimator and panto_controller, and nothing in the four
   packages imports panto_sim.workbench from outside it;
5. rclpy and ROS message packages only in *_node.py and in panto_msgs_py/ros_*.py;
6. no function-level import of a panto_* module anywhere.

Every import counts: module level, inside functions and classes, and ``importlib.import_module`` /
``__import__`` strings. A failure names file:line. Package tests (src/*/test) may import what their
package's users import, so they are held to rules 1-2 only for their own package's dependencies.
"""
import ast
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / 'src'
PACKAGES = ('panto_msgs_py', 'panto_estimator', 'panto_controller', 'panto_sim')
ROS = ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'builtin_interfaces',
       'rcl_interfaces', 'rosidl_runtime_py', 'rosidl_parser', 'rmw', 'rpyutils')
ALLOWED = {'panto_msgs_py': set(), 'panto_estimator': {'panto_msgs_py'}, 'panto_controller': {'panto_msgs_py'},
           'panto_sim': {'panto_msgs_py'}}
WORKBENCH_MAY_IMPORT = {'panto_msgs_py', 'panto_estimator', 'panto_controller'}


def imports(tree):
    """(line, module, nested) of every import in ``tree``, importlib / __import__ strings included."""
    found = []

    def visit(node, nested):
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                found.extend((child.lineno, alias.name, nested) for alias in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                found.append((child.lineno, child.module, nested))
            elif isinstance(child, ast.Call):
                function = child.func
                name = function.attr if isinstance(function, ast.Attribute) else getattr(function, 'id', '')
                if name in ('import_module', '__import__') and child.args and isinstance(child.args[0], ast.Constant) \
                        and isinstance(child.args[0].value, str):
                    found.append((child.lineno, child.args[0].value, True))
            visit(child, inner)

    visit(tree, False)
    return found


def module_files():
    for package in PACKAGES:
        base = SRC / package / package
        for path in sorted(base.rglob('*.py')):
            yield package, base, path


def violations(package, base, path):
    """The rule breaks of one module of ``package`` (its source root ``base``), as 'file:line: ...' lines."""
    relative = path.relative_to(base)
    in_workbench = package == 'panto_sim' and relative.parts[0] == 'workbench'
    ros_allowed = path.name.endswith('_node.py') or (package == 'panto_msgs_py' and path.name.startswith('ros_'))
    where = path.relative_to(base.parent.parent)
    found = []
    for line, module, nested in imports(ast.parse(path.read_text(encoding='utf-8'))):
        top = module.split('.')[0]
        at = f'{where}:{line}: {module}'
        if top in PACKAGES:
            if nested:
                found.append(f'{at}: function-level import of a panto module (rule 6)')
            if module.startswith('panto_sim.workbench') and not in_workbench:
                found.append(f'{at}: only panto_sim/workbench/ imports the workbench (rule 4)')
            if top != package:
                allowed = WORKBENCH_MAY_IMPORT if in_workbench else ALLOWED[package]
                if top not in allowed:
                    found.append(f'{at}: {package}{"/workbench" if in_workbench else ""} may not import {top} '
                                 f'(rules 1-4)')
        elif top in ROS and not ros_allowed:
            found.append(f'{at}: ROS import outside *_node.py and panto_msgs_py/ros_*.py (rule 5)')
    return found


def test_every_import_goes_one_way():
    files = list(module_files())
    assert len(files) > 40            # the walk sees the packages (a wrong root would pass vacuously)
    problems = [problem for package, base, path in files for problem in violations(package, base, path)]
    assert not problems, '\n'.join(problems)


def test_the_walk_sees_what_it_must_refuse(tmp_path):
    """The checker itself: each kind of break, planted in a scratch package tree, is reported."""
    base = tmp_path / 'panto_estimator' / 'panto_estimator'
    base.mkdir(parents=True)
    planted = base / 'bad.py'
    planted.write_text('import numpy\nfrom panto_sim.plant import Plant\n\n\ndef f():\n'
                       '    from panto_msgs_py import errors\n    import importlib\n'
                       '    importlib.import_module("panto_controller.hinf_lmi")\n    import rclpy\n')
    text = '\n'.join(violations('panto_estimator', base, planted))
    assert 'bad.py:2: panto_sim.plant: panto_estimator may not import panto_sim' in text
    assert 'bad.py:6: panto_msgs_py: function-level import of a panto module (rule 6)' in text
    assert 'bad.py:8: panto_controller.hinf_lmi: function-level import' in text
    assert 'bad.py:9: rclpy: ROS import outside' in text
    assert 'numpy' not in text


@pytest.mark.parametrize('package', PACKAGES)
def test_manifests_declare_the_real_dependencies(package):
    """package.xml names every panto package the code imports (and no more)."""
    imported = set()
    for pkg, base, path in module_files():
        if pkg == package:
            imported |= {m.split('.')[0] for _, m, _ in imports(ast.parse(path.read_text(encoding='utf-8')))}
    needed = (imported & set(PACKAGES)) - {package}
    manifest = ElementTree.parse(SRC / package / 'package.xml').getroot()
    declared = {element.text for tag in ('depend', 'exec_depend') for element in manifest.iter(tag)}
    assert needed == declared & set(PACKAGES), f'{package}/package.xml'


def test_cores_import_without_rclpy():
    """Every module but the nodes and ros_*.py imports with rclpy and the message packages made unimportable."""
    names = [f'{package}.' + '.'.join(path.relative_to(base).with_suffix('').parts)
             for package, base, path in module_files()
             if not path.name.endswith('_node.py') and not path.name.startswith('ros_')
             and path.name != '__init__.py' or path.parent == base and path.name == '__init__.py']
    names = [n[:-len('.__init__')] if n.endswith('.__init__') else n for n in names]
    code = ('import sys\n'
            f'for blocked in {list(ROS)!r}:\n    sys.modules[blocked] = None\n'
            f'import importlib\nfor name in {names!r}:\n    importlib.import_module(name)\nprint(len({names!r}))\n')
    completed = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert int(completed.stdout) == len(names) > 30
