"""Replay: a recorded run's measurements and commands into a fresh estimator node give the recorded estimates."""
import time

import numpy as np
import pytest

from panto_msgs_py import topics as T
from panto_msgs_py.recording import read_run
from panto_msgs_py.ros_node import ros_context, spin_until
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_runs import SCENARIO

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')


def _replay(context, path, **params):
    from rclpy.parameter import Parameter

    from panto_sim.replay_node import ReplayNode
    overrides = [Parameter('input', value=str(path))] + [Parameter(k, value=v) for k, v in params.items()]
    return ReplayNode(context=context, parameter_overrides=overrides)


class Listener:
    """Collects (stamp, position, velocity) of a JointState topic."""

    def __init__(self, node, topic):
        spec = T.TOPICS[topic]
        self.rows = []
        node.create_subscription(msg_class(spec), topic, self._on, qos_profile(spec))

    def _on(self, msg):
        from panto_msgs_py.convert import arrays_from_joint_state
        self.rows.append(arrays_from_joint_state(msg))


def test_replayed_measurements_give_the_recorded_estimates(offline_runs):
    """No plant: sensors/displacement + controller/actuator_force (+ /clock) -> estimator node == recorded."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from panto_estimator.estimator_node import EstimatorNode
    recorded = read_run(offline_runs.active_path)
    steps = recorded[T.ESTIMATOR_STATE]['count']
    with ros_context() as context:
        estimator = EstimatorNode(context=context, parameter_overrides=[
            Parameter('line', value=SCENARIO.line), Parameter('speed', value=SCENARIO.speed_kmh),
            Parameter('spans', value=SCENARIO.spans), Parameter('pantograph', value=SCENARIO.pantograph),
            Parameter('seed', value=SCENARIO.seed),
            Parameter('catenary_stiffness', value=offline_runs.active_statistics['catenary_stiffness_N_per_m'])])
        replay = _replay(context, offline_runs.active_path, topics=[T.DISPLACEMENT, T.ACTUATOR_FORCE],
                         wait_for=T.ESTIMATOR_STATE, settle_s=0.05)
        probe = rclpy.create_node('probe', context=context)
        listener = Listener(probe, T.ESTIMATOR_STATE)
        executor = SingleThreadedExecutor(context=context)
        for node in (estimator, replay, probe):
            executor.add_node(node)
        try:
            from panto_sim.replay_node import run_replay
            started = time.monotonic()
            assert run_replay(executor, replay, timeout_s=40.0)
            wall = time.monotonic() - started
            assert spin_until(executor, lambda: len(listener.rows) >= steps, 5.0)
        finally:
            executor.shutdown()
            for node in (estimator, replay, probe):
                node.destroy_node()
    assert replay.wait_timeouts == 0 and replay.index == steps
    assert estimator.estimates == steps
    stamps = np.array([row[0] for row in listener.rows])
    np.testing.assert_array_equal(stamps, recorded[T.ESTIMATOR_STATE]['t_ns'])
    position = np.array([row[2] for row in listener.rows])
    velocity = np.array([row[3] for row in listener.rows])
    # Same filter, same inputs in the same order: the same floating-point operations.
    np.testing.assert_allclose(position, recorded[T.ESTIMATOR_STATE]['position'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(velocity, recorded[T.ESTIMATOR_STATE]['velocity'], rtol=0, atol=1e-12)
    print(f'replay of {steps} steps through the estimator node: {wall:.2f} s wall, '
          f'max |diff| {np.max(np.abs(position - recorded[T.ESTIMATOR_STATE]["position"])):.3g}')


def test_rate_mode_keeps_the_recorded_timeline_and_clock(offline_runs, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from panto_sim.replay_node import run_replay
    recorded = read_run(offline_runs.passive_path)
    steps = recorded[T.CONTACT_FORCE]['count']
    rate = 2.0
    with ros_context() as context:
        replay = _replay(context, offline_runs.passive_path, topics=[T.CONTACT_FORCE], rate=rate, settle_s=0.05)
        probe = rclpy.create_node('probe', context=context)
        forces, clocks = [], []
        spec = T.TOPICS[T.CONTACT_FORCE]
        probe.create_subscription(msg_class(spec), T.CONTACT_FORCE, lambda m: forces.append(m.wrench.force.z),
                                  qos_profile(spec))
        spec = T.TOPICS[T.CLOCK]
        probe.create_subscription(msg_class(spec), T.CLOCK, lambda m: clocks.append(m.clock.sec * 10 ** 9 +
                                                                                      m.clock.nanosec),
                                  qos_profile(spec))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(replay)
        executor.add_node(probe)
        try:
            started = time.monotonic()
            assert run_replay(executor, replay, timeout_s=10.0)
            wall = time.monotonic() - started
            assert spin_until(executor, lambda: len(forces) >= steps, 5.0), (len(forces), len(clocks), steps)
        finally:
            executor.shutdown()
            replay.destroy_node()
            probe.destroy_node()
    assert replay.summary()['steps'] == steps
    np.testing.assert_array_equal(forces, recorded[T.CONTACT_FORCE]['z'])
    np.testing.assert_array_equal(clocks, recorded[T.CONTACT_FORCE]['t_ns'])
    expected = (recorded[T.CONTACT_FORCE]['t_ns'][-1] / 1e9) / rate
    assert expected * 0.9 < wall < expected + 1.0


def test_bad_input_is_one_line(tmp_path):
    from panto_msgs_py.errors import PantoInputError
    with ros_context() as context:
        with pytest.raises(PantoInputError, match='no such file'):
            _replay(context, tmp_path / 'missing.mcap')
        (tmp_path / 'x.mcap').write_text('text')
        with pytest.raises(PantoInputError, match="'plant/nothing' is not a panto topic"):
            _replay(context, tmp_path / 'x.mcap', topics=['plant/nothing'])
