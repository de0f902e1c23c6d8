"""The four nodes in one process on one executor (explicit Context, spin until done or a deadline).

* The golden property: the lock-step graph's trace (contact force, pantograph state, measurements,
  estimates, commands) equals :func:`panto_sim.closed_loop.run_closed_loop` with the same settings
  and seed, bit for bit, single- and multi-rate.
* The closed loop reduces sigma(F) against the passive run of the same graph.
"""
import numpy as np
import pytest

from graph_testing import SCENARIO, Graph
from panto_msgs_py import topics
from panto_msgs_py.scenario_params import ScenarioParameters
from panto_sim.closed_loop import LoopSettings, default_catenary_stiffness, run_closed_loop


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


def _offline(params, K, gamma, k_bar, steps, controller_params=None):
    scenario = ScenarioParameters(**{k: v for k, v in params.items() if k in ScenarioParameters.__dataclass_fields__})
    plant = scenario.build_plant()
    # k_bar from the estimator node: the Eq. (9) least-squares fit is not bit-reproducible from one
    # call to the next (last-ulp differences), so the comparison takes the value the node used.
    assert k_bar == pytest.approx(default_catenary_stiffness(plant), rel=1e-9)
    c = controller_params or {}
    loop = {}
    if scenario.threshold:
        loop['thresholds_N'] = (c['threshold_u_s'], c['threshold_u_h'], c['threshold_u_l'])
    for name, field in (('force_washout_cutoff', 'force_washout_cutoff_Hz'),
                        ('threshold_decision_cutoff', 'threshold_decision_cutoff_Hz')):
        if name in c:
            loop[field] = c[name]
    settings = LoopSettings(catenary_stiffness_N_per_m=k_bar, K=K, gamma=gamma,
                            control=scenario.control, seed=scenario.seed, threshold=scenario.threshold,
                            control_period_steps=scenario.control_period_steps, **loop)
    return run_closed_loop(plant, settings, steps=steps)


# Thresholding on, every controller setting off its default (thresholds as parameters), the same
# values in the graph (controller node parameters) and offline (LoopSettings).
THRESHOLDED = {'threshold_u_s': 2.0, 'threshold_u_h': 15.0, 'threshold_u_l': -12.0,
               'force_washout_cutoff': 0.25, 'threshold_decision_cutoff': 6.0}


@pytest.mark.parametrize('period,threshold', [(1, False), (4, False), (1, True)],
                         ids=['period1', 'period4', 'thresholded'])
def test_lockstep_graph_equals_offline_loop(period, threshold):
    params = dict(SCENARIO, distance_m=40.0, control_period_steps=period, threshold=threshold)
    controller_params = THRESHOLDED if threshold else {}
    graph, steps = _run(params, node_params={'controller': controller_params})
    controller = graph.nodes['controller']
    assert graph.plant.exit_code == 0 and steps == graph.plant.last_step
    if threshold:
        assert controller.settings.force_washout_cutoff_Hz == 0.25
        assert controller.settings.threshold_decision_cutoff_Hz == 6.0
    offline = _offline(params, controller.K, controller.gamma, graph.nodes['estimator'].catenary_stiffness_N_per_m, steps,
                       controller_params)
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


def test_closed_loop_reduces_contact_force_deviation():
    active, _ = _run(dict(SCENARIO, control=True), executor='events')
    passive, _ = _run(dict(SCENARIO, control=False), executor='events')
    sigma_active = active.plant.summary()['statistics']['std_N']
    sigma_passive = passive.plant.summary()['statistics']['std_N']
    print(f'sigma(F): passive {sigma_passive:.3f} N, active {sigma_active:.3f} N, '
          f'reduction {100 * (1 - sigma_active / sigma_passive):.1f} %')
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
