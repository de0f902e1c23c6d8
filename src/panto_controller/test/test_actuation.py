"""State feedback with washout and Eq. (25) thresholds against analytic responses."""
import math

import numpy as np
import pytest

from panto_controller.actuation import StateFeedbackActuation, ThresholdActuation, derive_thresholds
from panto_controller.hinf_lmi import paper_gain
from panto_msgs_py.errors import PantoInputError

DT = 1e-3


def test_saturation():
    actuation = StateFeedbackActuation(tuple(paper_gain()), u_max_N=50.0)
    state = actuation.initial_state(np.zeros(3))
    x_hat = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])             # K_x2 * 0.1 = 473 N > 50 N
    u, _ = actuation.step(state, x_hat, DT)
    assert u == 50.0
    u, _ = actuation.step(state, -x_hat, DT)
    assert u == -50.0
    small = np.array([0.0, 0.0, 0.001, 0.0, 0.0, 0.0])
    u, _ = actuation.step(state, small, DT)
    assert u == pytest.approx(4.7303, rel=1e-12)                 # unsaturated: u = K x exactly


def test_washout_decays_constant_offset_analytically():
    K = paper_gain()
    cutoff = 0.15
    actuation = StateFeedbackActuation(tuple(K), u_max_N=1e4, washout_cutoff_Hz=cutoff)
    offset = np.array([0.02, 0.0, 0.03, 0.0, 0.04, 0.0])          # a displacement step, zero velocities
    state = actuation.initial_state(np.zeros(3))
    decay = math.exp(-2.0 * math.pi * cutoff * DT)
    forces = []
    for _ in range(20000):                                       # 20 s = 19 washout time constants
        u, state = actuation.step(state, offset, DT)
        forces.append(u)
    forces = np.array(forces)
    # x_op_k = offset (1 - decay^k), so u_k = K offset decay^k (exact ZOH of the first-order low-pass).
    expected = float(K @ offset) * decay ** np.arange(forces.size)
    assert np.max(np.abs(forces - expected)) <= 1e-9 * abs(float(K @ offset))
    assert abs(forces[-1]) < 1e-6 * abs(forces[0])
    # Mean over the washout: the integral of the exponential, K offset tau / T.
    assert abs(np.mean(forces)) < 0.06 * abs(forces[0])


def test_washout_mean_force_zero_for_oscillation_about_offset():
    actuation = StateFeedbackActuation(tuple(paper_gain()), u_max_N=1e4)
    state = actuation.initial_state(np.zeros(3))
    t = np.arange(0, 30.0, DT)
    forces = []
    omega = 2 * np.pi * 2.0
    for tk in t:
        x = np.array([0.05 + 0.01 * np.sin(omega * tk), 0.01 * omega * np.cos(omega * tk),
                      0.06 + 0.01 * np.sin(omega * tk), 0.01 * omega * np.cos(omega * tk), 0.07, 0.0])
        u, state = actuation.step(state, x, DT)
        forces.append(u)
    forces = np.array(forces)
    late = t >= 20.0                                             # 2 Hz x 10 s: whole periods
    amplitude = np.std(forces[late]) * np.sqrt(2)
    assert abs(np.mean(forces[late])) < 0.01 * amplitude
    # Without washout (cutoff 0, x_op frozen at 0) the static offset shows up in full.
    frozen = StateFeedbackActuation(tuple(paper_gain()), u_max_N=1e4, washout_cutoff_Hz=0.0)
    u, _ = frozen.step(frozen.initial_state(np.zeros(3)), np.array([0.05, 0, 0.06, 0, 0.07, 0]), DT)
    assert u == pytest.approx(float(paper_gain() @ [0.05, 0, 0.06, 0, 0.07, 0]), rel=1e-12)


def test_thresholds_preserve_mean():
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 10.0, DT)
    u = 30.0 * np.sin(2 * np.pi * 2.0 * t) + 5.0 * rng.standard_normal(t.size) + 3.0
    u_s, u_h, u_l = derive_thresholds(u)
    assert u_s == pytest.approx(np.median(u), rel=1e-15) and u_l < u_s < u_h
    processed = ThresholdActuation(u_s, u_h, u_l).apply(u)
    assert set(np.unique(processed)) == {u_h, u_l}
    # Two forms of the same sum: agreement to rounding.
    assert np.mean(processed) == pytest.approx(np.mean(u), abs=1e-12 * np.max(np.abs(u)))
    assert ThresholdActuation(u_s, u_h, u_l).apply(u_s) == u_l           # Eq. (25): u <= u_s gives u_l


@pytest.mark.parametrize('build, match', [
    (lambda: StateFeedbackActuation((1.0, 2.0, 3.0), 10.0), 'actuation.K has 3 entries'),
    (lambda: StateFeedbackActuation((1.0, 2.0), 0.0), r'actuation.u_max=0 N is outside the allowed range \(0, 100000\]'),
    (lambda: StateFeedbackActuation((1.0, 2.0), 10.0, -1.0), 'actuation.washout_cutoff=-1 Hz'),
    (lambda: ThresholdActuation(0.0, -1.0, 1.0), 'threshold.u_h=-1 N must be >= threshold.u_l=1 N'),
    (lambda: derive_thresholds([1.0]), 'u_history needs >= 2'),
])
def test_bad_parameters_one_line(build, match):
    with pytest.raises(PantoInputError, match=match) as error:
        build()
    assert '\n' not in str(error.value)


def test_state_size_checked():
    actuation = StateFeedbackActuation((1.0, 2.0, 3.0, 4.0), 10.0)
    with pytest.raises(PantoInputError, match='x_hat needs 4'):
        actuation.step(actuation.initial_state([0.0, 0.0]), [0.0, 0.0], DT)
    with pytest.raises(PantoInputError, match='operating_point_m needs 2'):
        actuation.initial_state([0.0])
