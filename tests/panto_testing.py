"""Helpers shared by the workspace tests (on sys.path through pytest.ini ``pythonpath``)."""
import os
import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
VENV_BIN = pathlib.Path(sys.executable).parent


def run_tool(*args, timeout=600, env=None, cwd=None):
    """Run a console script of the venv (``panto``, ``panto-plant``, ...) as a user would."""
    full_env = dict(os.environ)
    full_env.setdefault('ROS_LOG_DIR', str(REPO / 'runs' / 'ros_log'))
    if env:
        full_env.update(env)
    command = [str(VENV_BIN / args[0]), *map(str, args[1:])]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=full_env, cwd=cwd or REPO)

