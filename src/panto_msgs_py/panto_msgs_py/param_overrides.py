"""The rcl command line read as rcl reads it, and the check that refuses overrides nobody declares.

rclpy ignores a ``-p`` / ``--params-file`` parameter that the node does not declare, so a typo
(``sped: 300.0``) would silently run at the default. :func:`command_line_overrides` lists the
overrides of an argv (``--params-file`` blocks with their node patterns, ``-p``);
:func:`check_command_line_overrides` applies the rule. Pure Python: the node passes its argv and
the names it declared (panto_msgs_py.ros_node.declare_node_parameters).
"""
import re

import yaml

from panto_msgs_py.param_schema import ROS_BUILTIN_PARAMETERS, flatten_mapping, parameter_specs, unknown_key_error
from panto_msgs_py.scenario_params import ScenarioParameters

SCENARIO_PARAMETER_NAMES = frozenset(spec.name for spec in parameter_specs(ScenarioParameters))
"""What a ``/**`` key may name without this node declaring it."""

_ROS_FLAGS_WITH_VALUE = frozenset({'-p', '--param', '-r', '--remap', '--params-file', '--log-level',
                                   '--log-config-file', '--log-file-name', '-e', '--enclave'})


def _is_builtin(name):
    return name in ROS_BUILTIN_PARAMETERS or name.startswith('qos_overrides.')


def _yaml_blocks(data, path=()):
    """``(node pattern, {dotted name: value})`` of each ``ros__parameters`` block of a params file.

    As rcl reads it: the keys above ``ros__parameters`` join into the node name (``robot1: plant_b:``
    is ``/robot1/plant_b``), so ``/**``, ``plant`` and ``/ns/plant`` are all patterns.
    """
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        if key == 'ros__parameters':
            pattern = '/' + '/'.join(str(part).strip('/') for part in path)
            yield pattern, flatten_mapping(value) if isinstance(value, dict) else {}
        elif isinstance(value, dict):
            yield from _yaml_blocks(value, path + (key,))


def command_line_overrides(argv):
    """The parameter overrides in the ``--ros-args`` of ``argv``, in order: ``[(where, pattern, names)]``.

    ``--params-file PATH`` gives one entry per node block of the file (``where`` = ``PATH (block
    /**)``); ``-p name:=v`` has the pattern ``/**`` (rcl applies it to every node) and
    ``-p node:name:=v`` the node's. A file that does not parse is skipped: rcl has already read it.
    """
    found = []
    in_ros = False
    tokens = list(argv or [])
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token == '--ros-args':
            in_ros = True
        elif token == '--':
            in_ros = False
        elif in_ros and token in _ROS_FLAGS_WITH_VALUE and i + 1 < len(tokens):
            value = tokens[i + 1]
            i += 1
            if token == '--params-file':
                try:
                    with open(value, encoding='utf-8') as stream:
                        data = yaml.safe_load(stream)
                except (OSError, yaml.YAMLError):
                    data = None
                for pattern, names in _yaml_blocks(data):
                    found.append((f'{value} (block {pattern})', pattern, sorted(names)))
            elif token in ('-p', '--param') and ':=' in value:
                target, _, _ = value.partition(':=')
                node, _, name = target.rpartition(':')
                pattern = '/' + node.strip('/') if node else '/**'
                found.append((f'-p {value}', pattern, [name]))
        i += 1
    return found


def node_pattern_matches(pattern, fully_qualified_name):
    """Does an rcl node-name pattern (``/**``, ``/*/plant``, ``/ns/plant``) match ``/ns/plant``?"""
    regex = ''
    for token in pattern.strip('/').split('/'):
        if token == '**':
            regex += '(?:/[^/]+)*'
        elif token == '*':
            regex += '/[^/]+'
        else:
            regex += '/' + re.escape(token)
    return re.fullmatch(regex or '/', fully_qualified_name) is not None


def _names_a_node(pattern):
    """A block for one node by name (``plant``, ``/**/plant``), not a wildcard for all (``/**``)."""
    return pattern.rstrip('/').rsplit('/', 1)[-1] not in ('*', '**', '')


def check_command_line_overrides(argv, fully_qualified_name, declared, wildcard_names=None):
    """Refuse an override this node would silently ignore: raise one :class:`PantoInputError` line.

    rclpy ignores a parameter nobody declares, so ``sped: 300.0`` in a user's params file would
    silently run at the default speed. A key in this node's own block (or ``-p node:key:=``) must be
    ``declared`` by this node. A ``/**`` key (or a plain ``-p key:=``) must be declared by this node
    or be a field of :class:`~panto_msgs_py.scenario_params.ScenarioParameters` (``wildcard_names``,
    the default): the wildcard block is the scenario, every node reads what it needs of it, and
    this rule needs nothing but the contract (no node module is imported to learn other schemas).
    """
    declared = set(declared)
    if wildcard_names is None:
        wildcard_names = SCENARIO_PARAMETER_NAMES
    for where, pattern, names in command_line_overrides(argv):
        if not node_pattern_matches(pattern, fully_qualified_name):
            continue                       # another node's block: that node checks it
        for name in names:
            if name in declared or _is_builtin(name):
                continue
            if _names_a_node(pattern):
                raise unknown_key_error('', name, declared - ROS_BUILTIN_PARAMETERS, where)
            if name not in wildcard_names:
                raise unknown_key_error('', name, set(wildcard_names) | declared,
                                        f'{where}, which is no scenario parameter and not declared by this node')
