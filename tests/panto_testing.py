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



def free_domain(exclude=()):
    """A ROS domain on which nobody publishes the loop topics (panto_msgs_py.ros_graph_probe decides).

    Tests that need a fixed --domain-id take one from here: agents and CI runs on this machine share
    the domains, and a taken one is refused by run_sil.sh (as it must be).
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for offset in range(30):
        domain = 60 + (os.getpid() + 3 * offset) % 40
        if domain in exclude:
            continue
        probe = subprocess.run([sys.executable, '-m', 'panto_msgs_py.ros_graph_probe', '--topics',
                                'plant/pantograph_state,controller/actuator_force', '--wait', '1.0'],
                               env={**env, 'ROS_DOMAIN_ID': str(domain)}, capture_output=True, text=True)
        if probe.returncode == 0:
            return domain
    raise RuntimeError('no free ROS domain among 30 probed')
