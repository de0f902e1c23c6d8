"""SIGINT / SIGTERM at any phase of a node's life end it quietly: no traceback, <= 1 line, exit 128 + signal.

The node is the real estimator (real rclpy, real DDS) run through ros_node.run_node in a child
process; the child signals itself at an exact phase (before the rcl node exists, after it is
built, while spinning, twice while spinning, in finish()), so no test depends on timing.
"""
import os
import re
import signal
import subprocess
import sys

import pytest

from panto_testing import REPO, VENV_BIN

SIL = REPO / 'config' / 'sil.yaml'
ROS_LOG_LINE = re.compile(r'^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[\d+\.\d+\] \[')

_CHILD = r'''
import os, signal, sys
from panto_msgs_py.ros_node import run_node
from panto_estimator.estimator_node import EstimatorNode
from panto_msgs_py.ros_clock import steady_clock

phase, signum, sil = sys.argv[1], getattr(signal, sys.argv[2]), sys.argv[3]


def kill():
    os.kill(os.getpid(), signum)


class SignalledEstimator(EstimatorNode):
    def __init__(self, argv=None):
        if phase == 'before_node':
            kill()
        super().__init__(argv=argv)
        if phase == 'after_init':
            kill()
        self._sent = 0
        self.done = False
        self.create_timer(0.05, self._spinning, clock=steady_clock())   # sim time stands still: no /clock

    def _spinning(self):
        if self._sent:
            return
        self._sent = 1
        if phase == 'finish':
            self.done = True          # a normal end: the signals come in finish()
        elif phase in ('spinning', 'twice'):
            kill()
            if phase == 'twice':
                kill()

    def finish(self):
        if phase == 'finish':
            kill()
        super().finish()
        if phase == 'finish':
            kill()


sys.exit(run_node(SignalledEstimator, ['estimator', '--ros-args', '--params-file', sil], prog='estimator'))
'''


def _stderr_beyond_ros_log(err):
    return [line for line in err.splitlines() if line.strip() and not ROS_LOG_LINE.match(line)]


def _env():
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '43'))
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    return env


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('phase', ['before_node', 'after_init', 'spinning', 'twice', 'finish'])
def test_signal_at_any_phase_ends_quietly(phase, signum):
    child = subprocess.run([sys.executable, '-c', _CHILD, phase, signum.name, str(SIL)], capture_output=True,
                           text=True, timeout=30, env=_env(), cwd=REPO)
    assert 'Traceback' not in child.stderr, child.stderr
    assert child.returncode == 128 + signum, child.stderr
    extra = _stderr_beyond_ros_log(child.stderr)
    assert len(extra) <= 1, extra
    if phase in ('spinning', 'twice', 'finish'):          # the node's own one-line summary, once
        assert child.stderr.count('0 estimates; buffer_overflows=0') == 1, child.stderr


def test_sigterm_right_after_spawn_of_the_real_entry_point():
    """Before Python runs the node's main(), SIGTERM's default action ends it: no output either way."""
    process = subprocess.Popen([str(VENV_BIN / 'panto-estimator'), '--ros-args', '--params-file', str(SIL)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode in (-signal.SIGTERM, 128 + signal.SIGTERM), err
    assert 'Traceback' not in err and len(_stderr_beyond_ros_log(err)) <= 1, err
