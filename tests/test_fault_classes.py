"""Each fault class, the robust estimator and the supervisor: seeded, checked by counts and bounds.

Expectations are independent of the code under test: binomial / renewal-process rates, the
closed forms of bias, drift, delay and lag, and the bounds the faults promise.
"""
import math

import numpy as np
import pytest

from panto_controller.supervisor import Supervisor, SupervisorSettings
from panto_estimator.estimator import EstimatorSettings
from panto_estimator.gating import DEFAULT_GATE_THRESHOLD, robust_update
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.fault_spec import fault_rng, parse_faults
from panto_msgs_py.link_faults import LinkChannel
from panto_sim.faults import ActuatorFaults
from panto_sim.sensors import SensorSettings, SensorStage, sensor_rng
from panto_sim.workbench import Scenario, run

N = 20000
DT = 1e-3


def _sensor_runs(sensor_entries, steps=N, seed=3, truth=None):
    """(faulty y, clean y) of SensorStage over ``steps`` control instants, the same seed."""
    spec = parse_faults({'sensors': sensor_entries})
    faulty = SensorStage(SensorSettings(), 3, seed, faults=spec, control_dt_s=DT)
    clean = SensorStage(SensorSettings(), 3, seed)
    truth = np.zeros((steps, 3)) if truth is None else truth
    return np.array([faulty.measure(x) for x in truth]), np.array([clean.measure(x) for x in truth]), faulty


def test_faults_file_errors_are_one_line():
    with pytest.raises(PantoInputError, match=r"sensors\[0\]: unknown key 'rat'"):
        parse_faults({'sensors': [{'kind': 'outliers', 'rat': 0.1, 'magnitude_m': 1.0}]})
    with pytest.raises(PantoInputError, match=r"kind='spike' must be one of dropout"):
        parse_faults({'sensors': [{'kind': 'spike'}]})
    with pytest.raises(PantoInputError, match=r'probability=1.5 is outside the allowed range \[0, 1\]'):
        parse_faults({'sensors': [{'kind': 'dropout', 'probability': 1.5}]})
    with pytest.raises(PantoInputError, match=r'channel=3 must be in \[0, 2\]'):
        parse_faults({'sensors': [{'kind': 'stuck', 'channel': 3}]}, channel_count=3)
    with pytest.raises(PantoInputError, match=r"actuator\[0\]: mode='half' must be one of zero, last"):
        parse_faults({'actuator': [{'kind': 'loss', 'mode': 'half'}]})
    with pytest.raises(PantoInputError, match=r'stop_s=1 s is outside the allowed range \[2, '):
        parse_faults({'links': [{'topic': 'sensors/displacement', 'start_s': 2.0, 'stop_s': 1.0}]})
    with pytest.raises(PantoInputError, match=r"unknown key 'extra'"):
        parse_faults({'extra': []})


def test_fault_generators_are_children_of_the_run_seed_apart_from_the_noise():
    spec = parse_faults({'sensors': [{'kind': 'noise', 'std_m': 0.1}], 'links': [{'topic': 'sensors/displacement'}]})
    draws = {tuple(fault_rng(5, fault).random(3)) for fault in spec.sensors + spec.links}
    draws.add(tuple(sensor_rng(5).random(3)))
    assert len(draws) == 3
    assert fault_rng(5, spec.sensors[0]).random() == fault_rng(5, spec.sensors[0]).random()   # deterministic


def test_a_fault_on_one_channel_leaves_the_noise_of_every_other_channel_unchanged():
    faulty, clean, _ = _sensor_runs([{'kind': 'noise', 'channel': 1, 'std_m': 0.05}], steps=2000)
    np.testing.assert_array_equal(faulty[:, [0, 2]], clean[:, [0, 2]])
    assert np.std(faulty[:, 1] - clean[:, 1]) == pytest.approx(0.05, rel=0.05)         # 2000 samples: 1.6 % s.e.


def test_dropout_rate_and_bursts():
    p, burst = 0.02, 5
    faulty, _, stage = _sensor_runs([{'kind': 'dropout', 'channel': 0, 'probability': p, 'burst_steps': burst}])
    missing = np.isnan(faulty[:, 0])
    expected = p * burst / (p * burst + 1.0 - p)           # renewal: geometric idle run, then `burst` NaN steps
    assert missing.mean() == pytest.approx(expected, rel=0.15)
    edges = np.flatnonzero(np.diff(np.r_[0, missing.astype(int), 0]))
    runs = edges[1::2] - edges[0::2]
    assert np.all(runs % burst == 0)                       # whole bursts only (back-to-back bursts chain)
    assert not np.isnan(faulty[:, 1:]).any() and stage.faults.counts()['dropout_ch0'] == missing.sum()


def test_outliers_rate_and_magnitude():
    rate, magnitude = 0.01, 0.3
    faulty, clean, _ = _sensor_runs([{'kind': 'outliers', 'channel': 2, 'rate': rate, 'magnitude_m': magnitude}])
    jump = faulty[:, 2] - clean[:, 2]
    hits = np.abs(jump) > 1e-12
    assert abs(hits.sum() - rate * N) < 5 * math.sqrt(N * rate * (1 - rate))     # binomial, 5 sigma
    np.testing.assert_allclose(np.abs(jump[hits]), magnitude, rtol=1e-9)
    assert 0.3 < np.mean(jump[hits] > 0) < 0.7                                  # both signs


def test_bias_step_and_drift_in_their_window():
    faulty, clean, _ = _sensor_runs([{'kind': 'bias', 'channel': 0, 'step_m': 0.01, 'drift_m_per_s': 0.002,
                                      'start_s': 2.0, 'stop_s': 5.0}], steps=8000)
    t = np.arange(8000) * DT
    expected = np.where((t >= 2.0) & (t < 5.0), 0.01 + 0.002 * (t - 2.0), 0.0)
    np.testing.assert_allclose(faulty[:, 0] - clean[:, 0], expected, atol=1e-12)


def test_stuck_holds_the_value_at_its_start():
    truth = np.outer(np.sin(np.arange(3000) * 0.01), np.ones(3))
    faulty, clean, _ = _sensor_runs([{'kind': 'stuck', 'channel': 1, 'start_s': 1.0, 'stop_s': 2.0}], steps=3000,
                                    truth=truth)
    assert np.all(faulty[1000:2000, 1] == clean[1000, 1])
    np.testing.assert_array_equal(faulty[:1000, 1], clean[:1000, 1])
    np.testing.assert_array_equal(faulty[2000:, 1], clean[2000:, 1])


def test_measurement_delay_in_steps():
    truth = np.outer(np.arange(500.0), np.ones(3)) * 1e-3
    faulty, clean, _ = _sensor_runs([{'kind': 'delay', 'channel': 0, 'steps': 7}], steps=500, truth=truth)
    assert np.isnan(faulty[:7, 0]).all()                    # nothing measured 7 steps before t = 0
    np.testing.assert_array_equal(faulty[7:, 0], clean[:-7, 0])


def _actuator(entries, commands, dt=DT):
    faults = ActuatorFaults(parse_faults({'actuator': entries}), 0, dt)
    return np.array([faults.apply(u) for u in commands])


def test_actuator_saturation_and_rate_limit():
    commands = 150.0 * np.sin(np.arange(2000) * 2 * np.pi * 20 * DT)
    applied = _actuator([{'kind': 'saturation', 'limit_N': 40.0}], commands)
    assert np.abs(applied).max() == 40.0 and np.array_equal(applied, np.clip(commands, -40.0, 40.0))
    applied = _actuator([{'kind': 'rate_limit', 'rate_N_per_s': 5000.0}], commands)
    assert np.abs(np.diff(applied)).max() <= 5000.0 * DT + 1e-9
    assert np.abs(applied).max() < np.abs(commands).max()     # 20 Hz at 150 N needs 18.8 kN/s: limited


def test_actuator_lag_is_the_first_order_step_response():
    applied = _actuator([{'kind': 'lag', 'time_constant_s': 0.02}], np.full(200, 10.0))
    t = np.arange(1, 201) * DT
    np.testing.assert_allclose(applied, 10.0 * (1.0 - np.exp(-t / 0.02)), rtol=1e-9)


def test_actuator_dead_time_and_loss():
    commands = np.arange(1.0, 101.0)
    applied = _actuator([{'kind': 'dead_time', 'steps': 4}], commands)
    np.testing.assert_array_equal(applied, np.r_[np.zeros(4), commands[:-4]])
    lost = _actuator([{'kind': 'loss', 'mode': 'last', 'start_s': 0.05}], commands)
    np.testing.assert_array_equal(lost[:50], commands[:50])
    assert np.all(lost[50:] == commands[49])
    zero = _actuator([{'kind': 'loss', 'mode': 'zero', 'start_s': 0.05}], commands)
    assert np.all(zero[50:] == 0.0)


def test_link_drop_rate_and_delay():
    spec = parse_faults({'links': [{'topic': 'sensors/displacement', 'drop_rate': 0.1, 'delay_steps': 2},
                                   {'topic': 'controller/actuator_force', 'drop_rate': 0.2}]})
    y_link = LinkChannel(spec.links[0], 1, DT)
    sent = [np.full(3, float(k)) for k in range(N)]
    got = np.array([y_link.transmit(y) for y in sent])
    lost = np.isnan(got[:, 0])
    assert abs(y_link.dropped - 0.1 * N) < 5 * math.sqrt(N * 0.09)
    assert lost[:2].all() and y_link.dropped <= lost.sum() <= y_link.dropped + 2     # drops, and 2 not yet arrived
    delivered = ~lost
    np.testing.assert_array_equal(got[delivered, 0], np.flatnonzero(delivered) - 2.0)        # 2 periods old
    u_link = LinkChannel(spec.links[1], 1, DT)
    forces = np.arange(1.0, N + 1.0)
    out = np.array([u_link.transmit(u) for u in forces])
    held = out != forces
    assert abs(held.sum() - 0.2 * N) < 5 * math.sqrt(N * 0.16)
    for k in np.flatnonzero(held)[:50]:                     # a dropped command: the last delivered force stays
        assert out[k] == (out[k - 1] if k else 0.0)


def _filter_setup():
    """A 1-state random walk measured twice (x_prior 0, P 1e-4, R 1e-4 per channel)."""
    return np.zeros(1), np.array([[1e-4]]), np.ones((2, 1)), 1e-4 * np.eye(2), np.zeros(2)


def test_gating_rejects_an_outlier_and_keeps_a_plausible_sample():
    x, P, C, R, y_op = _filter_setup()
    S = 2e-4                                                # C P C^T + R per channel
    near = math.sqrt(0.5 * DEFAULT_GATE_THRESHOLD * S)      # e^2/S = 5.4: accepted
    far = math.sqrt(2.0 * DEFAULT_GATE_THRESHOLD * S)       # e^2/S = 21.7: gated
    update = robust_update(x, P, np.array([near, far]), C, R, y_op, DEFAULT_GATE_THRESHOLD)
    assert (update.gated, update.missing) == (1, 0)
    assert update.x[0] == pytest.approx(near * 1e-4 / 2e-4)  # the scalar update on channel 0 alone
    assert robust_update(x, P, np.array([near, far]), C, R, y_op, None).gated == 0


def test_missing_channels_are_left_out_and_all_missing_is_predict_only():
    x, P, C, R, y_op = _filter_setup()
    update = robust_update(x, P, np.array([np.nan, 0.01]), C, R, y_op)
    assert update.missing == 1 and update.x[0] == pytest.approx(0.005)
    update = robust_update(x, P, np.array([np.nan, np.nan]), C, R, y_op)
    assert update.missing == 2 and update.x[0] == 0.0 and update.P[0, 0] == 1e-4


def test_gate_false_alarms_on_healthy_data_stay_near_the_chi2_tail():
    rng = np.random.default_rng(11)
    x, P, C, R, y_op = _filter_setup()
    gated = sum(robust_update(x, P, rng.normal(0.0, math.sqrt(2e-4), 2), C, R, y_op, DEFAULT_GATE_THRESHOLD).gated
                for _ in range(5000))
    assert gated < 10 * 5000 * 2 * 1e-3 / 5 + 5             # chi2(1) tail 0.1 %: ~10 of 10000 channel samples


def test_supervisor_goes_passive_on_an_implausible_estimate_and_returns_with_hysteresis():
    settings = SupervisorSettings(supervisor=True, supervisor_recover_s=0.01)
    supervisor = Supervisor(settings, DT)
    healthy, wild = np.zeros(6), np.r_[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    modes = [supervisor.step(healthy, 0.0, 100.0) for _ in range(5)]
    modes += [supervisor.step(wild, 0.0, 100.0) for _ in range(3)]
    modes += [supervisor.step(healthy, 0.0, 100.0) for _ in range(15)]
    assert modes[:5] == [False] * 5 and modes[5:8] == [True] * 3
    assert modes[8:17] == [True] * 9 and modes[17:] == [False] * 6   # active again at the 10th clear period
    assert [mode for _, mode, _ in supervisor.transitions] == ['passive', 'active']
    assert supervisor.passive_steps == 3 + 9


def test_supervisor_goes_passive_after_saturating_too_long():
    supervisor = Supervisor(SupervisorSettings(supervisor=True, supervisor_saturation_s=0.05), DT)
    modes = [supervisor.step(np.zeros(6), 100.0, 100.0) for _ in range(60)]
    assert modes.index(True) == 49 and len(supervisor.transitions) == 1      # the 50th saturated period


def test_gating_and_supervisor_without_faults_move_the_nominal_sigma_by_less_than_one_percent():
    """The robust parts switched on in a fault-free run: the README numbers stay within 1 % (measured:
    at most 0.63 % over 280/320/360 km/h x seeds 0-2) and the gate rejects few healthy samples."""
    nominal = run(Scenario(speed_kmh=280.0, control=True, seed=2))
    robust = run(Scenario(speed_kmh=280.0, control=True, seed=2,
                          estimator_settings=EstimatorSettings(filter_gating=True),
                          supervisor_settings=SupervisorSettings(supervisor=True)))
    assert abs(robust.statistics['std_N'] / nominal.statistics['std_N'] - 1.0) < 0.01
    samples = 3 * (nominal.statistics['steps'] + 1)
    assert 0 < robust.statistics['gated_samples'] < 0.005 * samples         # chi2(1) tail 0.1 %, model mismatch
    assert robust.statistics['passive_time_percent'] == 0.0 and robust.statistics['supervisor_transitions'] == 0
    assert nominal.statistics['gated_samples'] == 0 and nominal.statistics['missing_samples'] == 0


def test_a_bad_faults_file_is_one_line_exit_2(tool, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('actuator:\n  - {kind: saturation, limit_N: -3.0}\n')
    completed = tool('panto', 'simulate', '--faults', str(bad), '--no-plot', cwd=tmp_path)
    assert completed.returncode == 2
    assert completed.stderr.strip().splitlines() == [
        f'panto simulate: error: {bad}: actuator[0]: limit_N=-3 N is outside the allowed range [0, 100000] N']
