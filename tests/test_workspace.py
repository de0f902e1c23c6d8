"""The workspace builds with colcon and installs executables where ``ros2 run`` looks."""
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

from panto_testing import REPO

PACKAGES = ('panto_msgs_py', 'panto_estimator', 'panto_controller', 'panto_sim')
EXECUTABLES = {'panto_sim': ('plant', 'sensors', 'recorder', 'replay', 'panto'),
               'panto_estimator': ('estimator',), 'panto_controller': ('controller',)}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_manifest_is_ament_python_format_3(package):
    root = ElementTree.parse(REPO / 'src' / package / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package
    assert root.find('export').findtext('build_type') == 'ament_python'
    assert (REPO / 'src' / package / 'resource' / package).is_file()
    setup_cfg = (REPO / 'src' / package / 'setup.cfg').read_text()
    assert f'install_scripts=$base/lib/{package}' in setup_cfg
    # colcon test silently runs nothing without pytest in the test extra (shared/notes/ros2-tooling.md).
    assert "extras_require={'test': ['pytest']}" in (REPO / 'src' / package / 'setup.py').read_text()


@pytest.mark.slow
def test_colcon_build_installs_executables_under_lib(tmp_path):
    colcon = shutil.which('colcon', path=os.path.dirname(sys.executable))
    assert colcon, 'colcon is installed in the venv by scripts/setup.sh'
    workspace = tmp_path / 'ws'
    shutil.copytree(REPO / 'src', workspace / 'src', ignore=shutil.ignore_patterns('*.egg-info', '__pycache__'))
    shutil.copytree(REPO / 'config', workspace / 'config')
    completed = subprocess.run([colcon, 'build', '--base-paths', 'src'], cwd=workspace, capture_output=True,
                               text=True, timeout=300, env={**os.environ, 'COLCON_LOG_PATH': str(tmp_path / 'log')})
    assert completed.returncode == 0, completed.stdout + completed.stderr
    for package, names in EXECUTABLES.items():
        for name in names:
            executable = workspace / 'install' / package / 'lib' / package / name
            assert executable.is_file() and os.access(executable, os.X_OK), executable
    assert (workspace / 'install' / 'panto_sim' / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'panto_sim').is_file()
    # config/ ships with panto_msgs_py, where panto_msgs_py.config.config_dir() finds it on an install.
    share = workspace / 'install' / 'panto_msgs_py' / 'share' / 'panto_msgs_py' / 'config'
    assert (share / 'lines' / 'beijing_tianjin.yaml').is_file()
    assert (share / 'pantographs' / 'dsa380.yaml').is_file()
