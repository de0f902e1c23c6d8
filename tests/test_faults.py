"""Faults: malformed inputs dropped and counted, a dead sensor node, a diverging plant, stop on timeout."""
import json
import math

import numpy as np
import pytest
import rclpy

from graph_testing import SCENARIO, Graph, overrides
from panto_msgs_py import ros_convert, stamps, topics
from panto_msgs_py.ros_topics import msg_class, qos_profile

SHORT = dict(SCENARIO, distance_m=30.0)     # 360 steps


def _publisher(graph, name):
    spec = topics.TOPICS[name]
    return graph.observer.node.create_publisher(msg_class(spec), name, qos_profile(spec))


def test_malformed_inputs_are_dropped_and_counted():
    graph = Graph(SHORT)
    try:
        names = topics.joint_names(3)
        bad_state = _publisher(graph, topics.PANTOGRAPH_STATE)
        bad_y = _publisher(graph, topics.DISPLACEMENT)
        bad_estimate = _publisher(graph, topics.ESTIMATOR_STATE)
        bad_force = _publisher(graph, topics.ACTUATOR_FORCE)
        # let the first steps run, then inject at a stamp far in the future (never a valid answer)
        graph.spin(lambda: graph.plant.outputs.step >= 50, 30.0)
        far = ros_convert.stamp_from_ns(10 ** 12)
        bad_state.publish(ros_convert.joint_state_from_arrays(far, names[:2], [0.0, 0.0]))            # wrong size
        bad_state.publish(ros_convert.joint_state_from_arrays(far, names, [0.0, math.nan, 0.0]))      # non-finite
        bad_y.publish(ros_convert.joint_state_from_arrays(far, ['a', 'b', 'c'], [0.0, 0.0, 0.0]))     # wrong names
        bad_estimate.publish(ros_convert.joint_state_from_arrays(far, names, [0.0] * 3))              # no velocity
        bad_force.publish(ros_convert.wrench_z_msg(far, topics.ACTUATOR_FRAME, math.inf))             # not finite
        assert graph.run(timeout_s=60.0)
        counts = lambda: graph.observer.diagnostics   # noqa: E731
        graph.spin(lambda: counts().get('estimator', {}).get('malformed_commands') == 1, 5.0)
        assert counts()['sensors']['malformed_states'] == 2
        assert counts()['estimator']['malformed_measurements'] == 1
        assert counts()['estimator']['malformed_commands'] == 1
        assert counts()['controller']['malformed_estimates'] == 1
        assert graph.plant.diag.counts['unexpected_commands'] == 1       # stamped in the future: dropped
        assert graph.plant.exit_code == 0 and graph.plant.outputs.step == graph.plant.last_step
        assert graph.plant.diag.counts['actuator_timeouts'] == 0
    finally:
        graph.close()


class _FakeController:
    """Answers every control step of the plant with 0 N, except NaN at ``nan_step``."""

    def __init__(self, graph, nan_step):
        self.pub = _publisher(graph, topics.ACTUATOR_FORCE)
        self.nan_step = nan_step
        spec = topics.TOPICS[topics.PANTOGRAPH_STATE]
        graph.observer.node.create_subscription(msg_class(spec), topics.PANTOGRAPH_STATE, self._on,
                                                qos_profile(spec))

    def _on(self, msg):
        t_ns = stamps.ns_from_stamp(msg.header.stamp)
        force = math.nan if t_ns == self.nan_step * 1_000_000 else 0.0
        self.pub.publish(ros_convert.wrench_z_msg(msg.header.stamp, topics.ACTUATOR_FRAME, force))


def test_plant_refuses_nonfinite_force_and_applies_fallback():
    graph = Graph(dict(SHORT, wait_for_graph=False, distance_m=5.0), nodes=('plant',))
    try:
        _FakeController(graph, nan_step=10)
        assert graph.run(timeout_s=30.0)
        assert graph.plant.diag.counts['nonfinite_commands'] == 1
        assert graph.plant.fallback_steps == [10]
        assert graph.plant.exit_code == 0
    finally:
        graph.close()


def test_dead_sensors_controller_goes_passive_plant_times_out_and_goes_on():
    stale = 3
    params = dict(SHORT)
    graph = Graph(params, node_params={'plant': {'actuator_timeout_s': 0.2},
                                       'controller': {'stale_after_periods': stale}})
    try:
        assert graph.spin(lambda: graph.plant.outputs.step >= 100, 30.0)
        sensors = graph.nodes.pop('sensors')          # the sensor node dies mid-run
        graph.executor.remove_node(sensors)
        sensors.destroy_node()
        killed_after = graph.observer.data[topics.DISPLACEMENT]
        assert graph.run(timeout_s=60.0)
        plant, controller = graph.plant, graph.nodes['controller']
        last_measured = max(killed_after) // plant.dt_ns
        # the plant waited and fell back until the controller's sim-time watchdog took over
        assert plant.diag.counts['actuator_timeouts'] == stale - 1
        assert plant.fallback_steps == list(range(last_measured + 1, last_measured + stale))
        assert controller.diag.counts['stale_episodes'] == 1
        assert controller.diag.counts['stale_commands'] == plant.last_step - (last_measured + stale) + 1
        assert controller.watchdog.stale
        commands = graph.observer.data[topics.ACTUATOR_FORCE]
        assert all(commands[k * plant.dt_ns] == 0.0 for k in range(last_measured + stale, plant.last_step))
        assert plant.exit_code == 0 and plant.outputs.step == plant.last_step
        assert plant.summary()['fallback_steps'] == plant.fallback_steps
    finally:
        graph.close()


def test_stop_on_timeout_stops_with_one_line(capsys):
    graph = Graph(dict(SHORT, wait_for_graph=False), nodes=('plant',),
                  node_params={'plant': {'actuator_timeout_s': 0.1, 'stop_on_timeout': True}})
    try:
        assert graph.run(timeout_s=10.0)
        assert graph.plant.exit_code == 1
        assert capsys.readouterr().err.strip().splitlines()[-1] == (
            'plant: error: no actuator force for step 0 (t = 0.000000 s) within actuator_timeout_s=0.1 s: '
            'stopping (stop_on_timeout)')
    finally:
        graph.close()


def test_diverging_plant_stops_with_one_line_after_publishing(capsys, monkeypatch):
    from panto_sim.plant import Plant, PlantDivergedError
    original = Plant.step

    def step(self, state, force):
        if state.step == 20:
            raise PlantDivergedError('the plant diverged at step 21 (t = 0.0210 s): contact/dropper active set did '
                                     'not settle in 50 iterations')
        return original(self, state, force)
    monkeypatch.setattr(Plant, 'step', step)
    graph = Graph(dict(SHORT, wait_for_graph=False), nodes=('plant',))
    try:
        _FakeController(graph, nan_step=-1)
        assert graph.run(timeout_s=30.0)
        graph.spin(lambda: 20 * 1_000_000 in graph.observer.data[topics.CONTACT_FORCE], 5.0)
        assert graph.plant.exit_code == 1 and graph.plant.outputs.step == 20
        assert sorted(graph.observer.data[topics.CONTACT_FORCE]) == [k * 1_000_000 for k in range(21)]
        assert capsys.readouterr().err.strip().splitlines()[-1] == (
            'plant: error: the plant diverged at step 21 (t = 0.0210 s): contact/dropper active set did not '
            'settle in 50 iterations')
    finally:
        graph.close()


# -- deadlines: a loop that never answers, a graph that never forms: one line, exit 1 (run_node in-process)
from panto_msgs_py.ros_node import run_node          # noqa: E402
from panto_sim.plant_node import PlantNode           # noqa: E402

_SMALL = ['-p', 'spans:=3', '-p', 'distance_m:=10.0', '-p', 'startup_settle_s:=0.0']


def _plant(capfd, *overrides):
    status = run_node(PlantNode, ['panto-plant', '--ros-args', *_SMALL, *overrides], prog='plant')
    captured = capfd.readouterr()
    return status, [line for line in captured.err.splitlines() if line.startswith('plant: ')], captured.out


def test_plant_without_a_controller_gives_up_with_one_line(capfd):
    # wait_for_graph false and nobody answers: 0 N fallbacks, then give_up_after_s (was: hours, a warning per step)
    status, errors, out = _plant(capfd, '-p', 'wait_for_graph:=false', '-p', 'actuator_timeout_s:=0.2',
                                 '-p', 'give_up_after_s:=1.0')
    assert status == 1
    assert errors == ['plant: error: no controller/actuator_force for 1 s (none yet; give_up_after_s): '
                      'is the controller running?']
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['exit_code'] == 1 and summary['diagnostics']['actuator_timeouts'] == len(summary['fallback_steps'])
    assert 3 <= len(summary['fallback_steps']) <= 5          # 1 s / 0.2 s, less the ticks' granularity


def test_plant_whose_graph_never_forms_stops_with_one_line(capfd):
    status, errors, _ = _plant(capfd, '-p', 'graph_timeout_s:=0.5')
    assert status == 1
    assert errors == ['plant: error: the graph is incomplete after graph_timeout_s=0.5 s: no subscriber on '
                      'plant/pantograph_state (0/1)']
