"""The four nodes in one process on one executor (explicit Context, spin until done or a deadline).

* The golden property: the lock-step graph's trace (contact force, pantograph state, measurements,
  estimates, commands) equals :func:`panto_sim.workbench.run` of the scenario the same node
  parameters describe (``Scenario.from_node_parameters``, the one mapping), bit for bit, single- and
  multi-rate, with thresholding and with a gain file.
* The closed loop reduces sigma(F) against the passive run of the same graph.
"""
import numpy as np
import pytest

from graph_testing import SCENARIO, Graph
from panto_msgs_py import topics
from panto_controller.control_law import ControllerSettings
from panto_controller.design import write_gain_yaml
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.design import scenario_gain


def _run(params, executor='single', node_params=None):
    graph = Graph(params, node_params=node_params, executor=executor)
    try:
        assert graph.run(timeout_s=120.0), f'plant stopped at step {graph.plant.outputs.step}'
        steps = graph.plant.outputs.step
        dt_ns = graph.plant.dt_ns
        # the final answer (to the last step) may still be on its way to the observer
        graph.spin(lambda: steps * dt_ns in graph.observer.data[topics.ACTUATOR_FORCE], 5.0)
        return graph, steps
    finally:
        graph.close()


def _offline(params, node_params):
    merged = dict(params)
    for values in node_params.values():
        merged.update(values)
    return run(Scenario.from_node_parameters(merged))


# Thresholding on, every controller setting off its default (thresholds as parameters), the same
# values in the graph (controller node parameters) and offline (LoopSettings).
THRESHOLDED = {'threshold_u_s': 2.0, 'threshold_u_h': 15.0, 'threshold_u_l': -12.0,
               'force_washout_cutoff': 0.25, 'threshold_decision_cutoff': 6.0}


# A plug-in from a file that uses every channel of the observation (state, measurement, the
# estimated contact force in estimator/state's effort, time and position) and is refused at some
# instants (raises, NaN, a vector): both runs must apply the same passive force at the same instants.
PLUGIN = """
import math
import numpy as np


class Probe:
    uses_measurements = True

    def __init__(self, context):
        self.c = 300.0
        self.k_bar = context.catenary_stiffness_N_per_m

    def reset(self):
        self.calls = 0

    def command(self, observation):
        self.calls += 1
        if self.calls % 97 == 0:
            raise RuntimeError('planted failure')
        if self.calls % 89 == 0:
            return float('nan')
        if self.calls % 83 == 0:
            return np.array([1.0, 2.0])
        deviation = observation.contact_force_N - 120.0
        return (-self.c * observation.state[1] - 0.2 * deviation + 1e3 * (observation.measurement[0] - observation.state[0])
                + math.sin(observation.position_m) + observation.time_s)
"""


@pytest.mark.parametrize('period,threshold,gain_file,plugin', [(1, False, False, False), (4, False, False, False),
                                                             (1, True, False, False), (1, False, True, False),
                                                             (1, False, False, True), (4, False, False, True)],
                         ids=['period1', 'period4', 'thresholded', 'gain_file', 'plugin_file', 'plugin_file_period4'])
def test_lockstep_graph_equals_offline_loop(period, threshold, gain_file, plugin, tmp_path):
    params = dict(SCENARIO, distance_m=40.0, control_period_steps=period, threshold=threshold)
    controller_params = dict(THRESHOLDED) if threshold else {}
    if plugin:
        (tmp_path / 'probe.py').write_text(PLUGIN)
        controller_params['controller'] = f'{tmp_path / "probe.py"}:Probe'

    if gain_file:
        # a gain designed for u_max = 60 N: the file's bound, not the u_max parameter, saturates the force
        path = tmp_path / 'gain.yaml'
        design = scenario_gain(Scenario(control=True, controller_settings=ControllerSettings(u_max=60.0)),
                               SCENARIO['catenary_stiffness']).design
        write_gain_yaml(path, design)
        controller_params.update(gain_file=str(path), u_max=100.0)
    node_params = {'controller': controller_params}
    graph, steps = _run(params, node_params=node_params)
    controller = graph.nodes['controller']
    assert graph.plant.exit_code == 0 and steps == graph.plant.last_step
    offline_result = _offline(params, node_params)
    offline = offline_result.series
    assert controller.gain.K == offline_result.gain.K and controller.gain.u_max_N == offline_result.gain.u_max_N
    if gain_file:
        assert controller.gain.u_max_N == 60.0
    if threshold:
        assert offline_result.scenario.controller_settings.force_washout_cutoff == 0.25
        assert offline_result.scenario.controller_settings.threshold_decision_cutoff == 6.0
    observed = graph.observer
    dt_ns = graph.plant.dt_ns
    n = steps + 1
    np.testing.assert_array_equal(observed.series(topics.CONTACT_FORCE, dt_ns, n), offline.contact_force_N)
    state = observed.series(topics.PANTOGRAPH_STATE, dt_ns, n)
    np.testing.assert_array_equal(state[:, :3], offline.pantograph_displacement_m)
    np.testing.assert_array_equal(state[:, 3:], offline.pantograph_velocity_m_per_s)
    control_steps = np.arange(0, n, period)
    estimates = np.array([observed.data[topics.ESTIMATOR_STATE][k * dt_ns] for k in control_steps])
    np.testing.assert_array_equal(estimates[:, :3], offline.estimated_state[control_steps][:, 0::2])
    np.testing.assert_array_equal(estimates[:, 3:], offline.estimated_state[control_steps][:, 1::2])
    measured = np.array([observed.data[topics.DISPLACEMENT][k * dt_ns] for k in control_steps])
    np.testing.assert_array_equal(measured, offline.measured_displacement_m[control_steps])
    commands = np.array([observed.data[topics.ACTUATOR_FORCE][k * dt_ns] for k in control_steps])
    np.testing.assert_array_equal(commands, offline.commanded_force_N[control_steps])
    applied = observed.series(topics.APPLIED_FORCE, dt_ns, n)
    np.testing.assert_array_equal(applied, offline.applied_force_N)
    assert len(observed.data[topics.DISPLACEMENT]) == len(control_steps)   # sensors draw at control instants only
    assert np.any(commands != 0.0)
    if threshold:        # Eq. (25): only the two levels, and both of them
        assert set(np.unique(commands)) == {THRESHOLDED['threshold_u_h'], THRESHOLDED['threshold_u_l']}
    assert all(v == 0 for v in graph.plant.diag.counts.values())
    if plugin:     # refused instants: counted alike in both, and the run went on
        refusals = offline_result.statistics['controller_refusals']
        assert refusals == len(control_steps) // 97 + len(control_steps) // 89 + len(control_steps) // 83 > 0
        assert controller.diag.counts['controller_refusals'] == controller.host.refusals == refusals


def test_closed_loop_reduces_contact_force_deviation():
    active, _ = _run(dict(SCENARIO, control=True), executor='events')
    passive, _ = _run(dict(SCENARIO, control=False), executor='events')
    sigma_active = active.plant.summary()['statistics']['std_N']
    sigma_passive = passive.plant.summary()['statistics']['std_N']
    assert sigma_active < 0.8 * sigma_passive
    assert not any(passive.observer.data[topics.ACTUATOR_FORCE].values())   # passive: 0 N every step


def test_only_the_watchdog_takes_clock_and_every_node_keeps_sim_time():
    """No loop node subscribes to /clock for its own clock (StampClock: the stamps it handles set it);
    the controller's watchdog is the one /clock subscription. Each node's clock still reads sim time."""
    graph = Graph(dict(SCENARIO, distance_m=5.0))
    try:
        assert graph.run(timeout_s=60.0)
        end_ns = graph.plant.last_step * graph.plant.dt_ns
        clocks = lambda: {name: node.get_clock().now().nanoseconds for name, node in graph.nodes.items()}  # noqa: E731
        assert graph.spin(lambda: set(clocks().values()) == {end_ns}, 5.0), clocks()
        assert [info.node_name for info in graph.plant.get_subscriptions_info_by_topic(topics.CLOCK)] == ['controller']
        assert all(node.get_clock().ros_time_is_active for node in graph.nodes.values())
    finally:
        graph.close()
