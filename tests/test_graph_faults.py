"""The golden property with faults on: the lock-step graph == the offline loop, bit for bit.

Every fault class at once (sensor, actuator and both links), with gating and the supervisor on:
the sensors node applies the sensor faults and the displacement link, the controller node the
force link, the plant node the actuator faults, each from its own generator; the estimator node
takes a NaN channel as missing. The offline run of the same parameters
(``Scenario.from_node_parameters``) must give the same trace and the same counts.
"""
import numpy as np

from graph_testing import SCENARIO, Graph
from panto_msgs_py import topics
from panto_sim.workbench import Scenario, run

FAULTS = """
sensors:
  - {kind: dropout, channel: 0, probability: 0.05, burst_steps: 3}
  - {kind: outliers, channel: 1, rate: 0.05, magnitude_m: 0.05}
  - {kind: bias, channel: 2, step_m: 0.003, drift_m_per_s: 0.01, start_s: 0.1}
  - {kind: noise, channel: 0, std_m: 0.01}
  - {kind: stuck, channel: 1, start_s: 0.30, stop_s: 0.35}
  - {kind: delay, channel: 2, steps: 2, start_s: 0.2}
actuator:
  - {kind: dead_time, steps: 3}
  - {kind: rate_limit, rate_N_per_s: 20000.0}
  - {kind: saturation, limit_N: 40.0}
  - {kind: loss, mode: last, start_s: 0.42}
links:
  - {topic: sensors/displacement, drop_rate: 0.05, delay_steps: 1, start_s: 0.05}
  - {topic: controller/actuator_force, drop_rate: 0.1, delay_steps: 1}
"""


def test_lockstep_graph_equals_offline_loop_with_every_fault(tmp_path):
    path = tmp_path / 'faults.yaml'
    path.write_text(FAULTS)
    params = dict(SCENARIO, distance_m=40.0)
    node_params = {'plant': {'faults_file': str(path)}, 'sensors': {'faults_file': str(path)},
                   'estimator': {'filter_gating': True},
                   # a tight displacement bound, so the supervisor switches back and forth in 0.48 s
                   'controller': {'faults_file': str(path), 'supervisor': True, 'supervisor_saturation_s': 0.02,
                                  'supervisor_displacement_bound': 0.015, 'supervisor_recover_s': 0.02}}
    graph = Graph(params, node_params=node_params)
    try:
        assert graph.run(timeout_s=120.0), f'plant stopped at step {graph.plant.outputs.step}'
        steps = graph.plant.outputs.step
        dt_ns = graph.plant.dt_ns
        graph.spin(lambda: steps * dt_ns in graph.observer.data[topics.ACTUATOR_FORCE], 5.0)
        estimator_counts = dict(graph.nodes['estimator'].diag.counts)
        supervisor = graph.nodes['controller'].host.supervisor
    finally:
        graph.close()
    merged = dict(params)
    for values in node_params.values():
        merged.update(values)
    result = run(Scenario.from_node_parameters(merged))
    offline, stats = result.series, result.statistics
    observed = graph.observer
    n = steps + 1
    np.testing.assert_array_equal(observed.series(topics.CONTACT_FORCE, dt_ns, n), offline.contact_force_N)
    measured = np.array([observed.data[topics.DISPLACEMENT][k * dt_ns] for k in range(n)])
    np.testing.assert_array_equal(measured, offline.measured_displacement_m)      # NaN where NaN
    estimates = np.array([observed.data[topics.ESTIMATOR_STATE][k * dt_ns] for k in range(n)])
    np.testing.assert_array_equal(estimates[:, :3], offline.estimated_state[:, 0::2])
    commands = np.array([observed.data[topics.ACTUATOR_FORCE][k * dt_ns] for k in range(n)])
    np.testing.assert_array_equal(commands, offline.commanded_force_N)
    np.testing.assert_array_equal(observed.series(topics.APPLIED_FORCE, dt_ns, n), offline.applied_force_N)
    # the faults did act, and both sides counted the same
    assert np.isnan(measured).any() and stats['missing_samples'] == estimator_counts['missing_samples'] > 0
    assert stats['gated_samples'] == estimator_counts['gated_samples'] > 0
    assert stats['supervisor_transitions'] == len(supervisor.transitions) >= 2
    assert [mode for _, mode, _ in supervisor.transitions][:2] == ['passive', 'active']
    assert stats['dropped_commands'] > 0 and stats['actuator_fault_steps'] > 0
    assert np.abs(offline.applied_force_N).max() <= 40.0                         # the saturation fault
    assert offline.applied_force_N[-1] == offline.applied_force_N[round(0.42 / 1e-3) + 1]   # lost at the last value
