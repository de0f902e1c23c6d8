"""Faults of the multi-process graph: the sensors process is SIGKILLed mid-run.

The five nodes run as separate processes, as scripts/run_sil.sh starts them (params file, the
recorder first, ``wait_for_recorder``). When ``/clock`` passes KILL_AT_S the test SIGKILLs the
sensors. Then, on sim time: the plant waits ``actuator_timeout_s`` at each control step without an
answer and applies its 0 N fallback, until the controller's watchdog sees ``stale_after_periods``
control periods without an estimate and answers with the passive force; the plant finishes the
line with exit status 0. The plant's JSON line, the controller's log and summary, and the recording
(messages and /diagnostics counts) must all tell that same story, step for step.
"""
import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

from panto_testing import REPO, VENV_BIN

SIL = REPO / 'config' / 'sil.yaml'
STALE = 4                  # controller stale_after_periods
TIMEOUT_S = 0.5            # plant actuator_timeout_s (far above any stall of a busy 2-core machine)
KILL_AT_S = 0.3            # sim time at which the sensors die
DT_NS = 1_000_000
pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')


def _flags(tmp_path, output, ready):
    path = tmp_path / 'flags.yaml'
    path.write_text(f"""/**:
  ros__parameters: {{speed: 300.0, spans: 4, seed: 3}}
plant:
  ros__parameters: {{distance_m: 100.0, actuator_timeout_s: {TIMEOUT_S}, wait_for_recorder: true}}
controller:
  ros__parameters: {{stale_after_periods: {STALE}}}
recorder:
  ros__parameters: {{output: '{output}', ready_file: '{ready}', idle_timeout_s: 1.0}}
""")
    return path


class _Processes:
    """The graph's processes, each with stdout/stderr in files; stopped (INT, then KILL) at the end."""

    def __init__(self, tmp_path, params):
        self.tmp_path, self.params, self.procs = tmp_path, params, {}
        self.env = dict(os.environ)
        self.env.setdefault('ROS_LOG_DIR', str(tmp_path / 'roslog'))

    def start(self, name):
        out, err = open(self.tmp_path / f'{name}.out', 'w'), open(self.tmp_path / f'{name}.err', 'w')
        self.procs[name] = subprocess.Popen([str(VENV_BIN / f'panto-{name}'), '--ros-args', *self.params],
                                            stdout=out, stderr=err, env=self.env, cwd=REPO)
        out.close()
        err.close()
        return self.procs[name]

    def text(self, name, stream='err'):
        return (self.tmp_path / f'{name}.{stream}').read_text()

    def stop(self, name, sig=signal.SIGINT, timeout=15.0):
        process = self.procs[name]
        if process.poll() is None:
            process.send_signal(sig)
        try:
            return process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            return process.wait(timeout=5.0)

    def stop_all(self):
        for name in list(self.procs):
            self.stop(name)


class _KillSwitch:
    """A node of this process that SIGKILLs the sensors once /clock reaches ``t_kill_ns``.

    Made before the graph's processes start, so its discovery is over before the loop runs (a
    participant joining mid-run costs every process discovery work, a stall the plant may time out on).
    """

    def __init__(self, t_kill_ns):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from panto_msgs_py import topics
        from panto_msgs_py.ros_node import open_context
        from panto_msgs_py.ros_topics import msg_class
        self.t_kill_ns, self.t_ns, self.sensors = t_kill_ns, -1, None
        self.context = open_context()
        self.node = rclpy.create_node('kill_switch', context=self.context)
        spec = topics.TOPICS[topics.CLOCK]          # the newest tick only (as rclpy's TimeSource): no backlog
        self.node.create_subscription(msg_class(spec), topics.CLOCK, self._on_clock,
                                      QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_clock(self, msg):
        from panto_msgs_py.convert import clock_ns
        self.t_ns = clock_ns(msg)
        if self.t_ns >= self.t_kill_ns and self.sensors is not None and self.sensors.poll() is None:
            self.sensors.send_signal(signal.SIGKILL)

    def run(self, sensors, timeout_s):
        """Spin until the sensors process is gone; returns the sim time seen last."""
        from panto_msgs_py.ros_node import close_context
        self.sensors = sensors
        deadline = time.monotonic() + timeout_s
        try:
            while sensors.poll() is None and time.monotonic() < deadline:
                self.executor.spin_once(timeout_sec=0.01)
        finally:
            self.executor.shutdown()
            self.node.destroy_node()
            close_context(self.context)
        return self.t_ns


def test_sigkilled_sensors_process_plant_falls_back_controller_goes_passive(tmp_path):
    from panto_msgs_py import topics as T
    from panto_msgs_py.record_feed import FEED_MAX_RECORDS
    from panto_msgs_py.recording import read_run
    output, ready = tmp_path / 'run.mcap', tmp_path / 'recorder.ready'
    graph = _Processes(tmp_path, ['--params-file', str(SIL), '--params-file', str(_flags(tmp_path, output, ready))])
    kill_switch = _KillSwitch(round(KILL_AT_S * 1e9))
    try:
        recorder = graph.start('recorder')
        deadline = time.monotonic() + 30.0
        while not ready.exists() and recorder.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists(), graph.text('recorder')
        sensors = graph.start('sensors')
        for name in ('estimator', 'controller', 'plant'):
            graph.start(name)
        killed_at_ns = kill_switch.run(sensors, timeout_s=90.0)
        assert sensors.wait(timeout=5.0) == -signal.SIGKILL, graph.text('sensors')
        assert graph.procs['plant'].wait(timeout=90.0) == 0, graph.text('plant')
        assert recorder.wait(timeout=15.0) == 0, graph.text('recorder')      # idle: drained, stopped by itself
        for name in ('estimator', 'controller'):
            graph.stop(name)
    finally:
        graph.stop_all()
        # a SIGKILLed process leaves its Fast DDS shared-memory segments behind (ros2-tooling.md, section 6)
        subprocess.run([str(VENV_BIN / 'fastdds'), 'shm', 'clean'], capture_output=True, timeout=30)

    # the plant: timeouts and fallbacks on the steps after the last measured one, then the end of the line
    summary = json.loads(graph.text('plant', 'out').strip().splitlines()[-1])
    assert summary['exit_code'] == 0 and summary['steps'] == summary['requested_steps'] == 1200
    fallback = summary['fallback_steps']
    assert len(fallback) == STALE - 1 and fallback == list(range(fallback[0], fallback[0] + STALE - 1))
    last_measured = fallback[0] - 1
    # state k may die unmeasured; this process's /clock may lag the loop, so the kill can come later
    assert KILL_AT_S * 1e3 - 1 <= last_measured and killed_at_ns >= KILL_AT_S * 1e9
    assert last_measured + STALE < summary['steps']                  # mid-run: passive answers followed
    assert summary['diagnostics']['actuator_timeouts'] == STALE - 1
    assert summary['diagnostics']['late_commands'] == summary['diagnostics']['unexpected_commands'] == 0
    passive_from = last_measured + STALE          # the watchdog's first passive answer (sim time)
    stale_commands = summary['steps'] - passive_from + 1

    # the controller: the passive fallback within stale_after_periods, said once, counted at exit
    controller = graph.text('controller')
    assert len(re.findall(r'passive fallback u = 0 N', controller)) == 1, controller[-2000:]
    assert (f'no estimate for {STALE} control periods (last at t = {last_measured * 1e-3:.6f} s, now '
            f't = {passive_from * 1e-3:.6f} s)') in controller
    assert f'stale_commands={stale_commands}, stale_episodes=1' in controller
    assert f'{last_measured + 1} estimates' in graph.text('estimator')

    # the recording: every step of the plant, the loop's messages up to the kill, the passive answers after
    run = read_run(output)
    assert run.complete
    steps = np.arange(summary['steps'] + 1) * DT_NS
    for topic in (T.CLOCK, T.PANTOGRAPH_STATE, T.CONTACT_FORCE, T.APPLIED_FORCE):
        np.testing.assert_array_equal(run[topic]['t_ns'], steps)
    np.testing.assert_array_equal(run[T.ESTIMATOR_STATE]['t_ns'], steps[:last_measured + 1])
    # the killed sensors' own messages: a gap-free prefix; with record_feed (config/sil.yaml) the batch
    # not yet sent when SIGKILL came is lost from the recording (at most FEED_MAX_RECORDS messages, in
    # practice FEED_PERIOD_S of them), while the estimator had every one of them (its estimates above)
    measured = run[T.DISPLACEMENT]['t_ns']
    np.testing.assert_array_equal(measured, steps[:len(measured)])
    assert last_measured + 1 - FEED_MAX_RECORDS <= len(measured) <= last_measured + 1
    answered = np.concatenate([steps[:last_measured + 1], steps[passive_from:]])
    np.testing.assert_array_equal(run[T.ACTUATOR_FORCE]['t_ns'], answered)
    assert not np.any(run[T.ACTUATOR_FORCE]['z'][last_measured + 1:])          # passive: 0 N
    # the plant's own fallback: 0 N over the steps k -> k + 1 that had no answer (output of step k + 1)
    np.testing.assert_array_equal(run[T.APPLIED_FORCE]['z'][np.array(fallback) + 1], 0.0)
    # the last real answer, u at t_last, is what the plant applied over [t_last, t_last + dt]
    assert run[T.APPLIED_FORCE]['z'][last_measured + 1] == run[T.ACTUATOR_FORCE]['z'][last_measured] != 0.0
    final = {}
    for counts in run[T.DIAGNOSTICS]['counts']:
        final.update(counts)
    assert final['plant']['actuator_timeouts'] == STALE - 1
    assert final['controller']['stale_episodes'] == 1
    assert final['controller']['stale_commands'] == stale_commands
    assert final['sensors']['malformed_states'] == 0
