"""Fading Kalman filter (Zhang et al. 2019, Eqs. 13-20) against independent expectations."""

import numpy as np
import pytest
import scipy.linalg
import scipy.stats

from panto_estimator.fading_kalman import (FadingKalmanFilter, FadingKalmanModel, FilterState, discretize, filter_step,
                                           initial_state, pantograph_filter_model, precompute_covariances, predict,
                                           static_operating_point, update)
from panto_estimator.gating import robust_update
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph

DT = 1e-3


@pytest.fixture(scope='module')
def dsa380():
    return load_pantograph('dsa380')


def _textbook_kalman(A, B, C, Q, R, x, P, ys, us):
    """Plain Kalman filter in the textbook (non-Joseph) form, written independently of the module."""
    xs, Ps = [], []
    for y, u in zip(ys, us):
        x = A.dot(x) + B.dot(u)
        P = A.dot(P).dot(A.T) + Q
        gain = P.dot(C.T).dot(np.linalg.inv(C.dot(P).dot(C.T) + R))
        x = x + gain.dot(y - C.dot(x))
        P = (np.eye(len(x)) - gain.dot(C)).dot(P)
        xs.append(x)
        Ps.append(P)
    return np.array(xs), np.array(Ps)


def _normalised_error(value, reference, atol, rtol):
    return np.max(np.abs(value - reference) / (atol + rtol * np.abs(reference)))


def test_discretize_matches_expm_and_integral(dsa380):
    A, _, B = dsa380.state_space(2750.0)
    A_d, B_d = discretize(A, B, DT)
    assert np.allclose(A_d, scipy.linalg.expm(A * DT), rtol=0, atol=1e-14)
    # B_d = int_0^dt e^{As} ds B = A^{-1} (A_d - I) B for invertible A (the DSA380 on a spring is).
    assert np.allclose(B_d, np.linalg.solve(A, (A_d - np.eye(6)) @ B), rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('disturbance_variance', [0.0, 100.0])
def test_alpha_one_equals_textbook_kalman(dsa380, disturbance_variance):
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0, alpha=1.0,
                                    disturbance_variance_N2=disturbance_variance)
    rng = np.random.default_rng(7)
    steps = 300
    ys = model.y_op + 0.01 * rng.standard_normal((steps, 3))
    us = 20.0 * rng.standard_normal((steps, 1))
    kf = FadingKalmanFilter(model)
    xs, Ps = [], []
    for y, u in zip(ys, us):
        kf.step(y, u)
        xs.append(kf.x)
        Ps.append(kf.P)
    ref_x, ref_P = _textbook_kalman(model.A_d, model.B_d, model.C_d, model.Q, model.R, model.x0, model.P0,
                                    ys - model.y_op, us)
    # Two forms of the same algebra: agreement to rounding, 1e-12 relative to the largest entry.
    assert np.max(np.abs(np.array(xs) - ref_x)) <= 1e-12 * max(np.max(np.abs(ref_x)), 1e-3)
    assert np.max(np.abs(np.array(Ps) - ref_P)) <= 1e-12 * np.max(np.abs(ref_P))


def test_class_and_pure_functions_agree(dsa380):
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0)
    rng = np.random.default_rng(3)
    kf = FadingKalmanFilter(model)
    state = initial_state(model)
    for _ in range(50):
        y = model.y_op + 0.01 * rng.standard_normal(3)
        u = [rng.normal()]
        estimate = kf.step(y, u)
        state = filter_step(model, state, y, u)
    assert np.array_equal(kf.x, state.x) and np.array_equal(kf.P, state.P)
    assert np.array_equal(estimate, model.x_op + state.x[:6])
    kf.reset()
    assert np.array_equal(kf.x, model.x0) and np.array_equal(kf.P, model.P0)


def test_covariance_reuse_is_exact(dsa380):
    """The class reuses a covariance step when P_{k|k} repeats bit for bit (the recursion ends in a short
    cycle, module notes); over 5000 steps it must equal the plain functions, which never reuse."""
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0)
    rng = np.random.default_rng(11)
    kf = FadingKalmanFilter(model)
    x, P = model.x0, model.P0
    reused = 0
    previous_P = []
    for k in range(5000):
        y = model.y_op + 0.01 * rng.standard_normal(3)
        u = [float(20.0 * rng.normal())]
        kf.step(y, u)
        x_prior, P_prior = predict(x, P, model.A_d, model.B_d, u, model.Q, model.alpha)
        x, P, _, _, _ = update(x_prior, P_prior, y - model.y_op, model.C_d, model.R)
        assert np.array_equal(kf.state.x, x) and np.array_equal(kf.state.P, P), k
        reused += any(kf.state.P is earlier for earlier in previous_P)
        previous_P = [kf.state.P] + previous_P[:63]
    # this model's P repeats from step 2921 with period 34 (measured): reused on the last ~2000 steps
    assert reused >= 1000
    assert not kf.state.P.flags.writeable          # a shared result cannot be changed in place


def test_precomputed_covariances_give_the_same_numbers(dsa380):
    """The covariance sequence computed before the run (until P repeats) is used by every plain step,
    and a robust update in between (which leaves the sequence) changes nothing but what it must."""
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0)
    kept = precompute_covariances(model, 10000)
    assert 2000 <= kept < 10000                   # this model's P repeats after ~2950 steps (measured)
    assert precompute_covariances(model, 10000) == kept          # nothing new the second time
    rng = np.random.default_rng(13)
    kf = FadingKalmanFilter(model)
    x, P = model.x0, model.P0
    from_schedule = 0
    for k in range(4000):
        y = model.y_op + 0.01 * rng.standard_normal(3)
        u = [float(20.0 * rng.normal())]
        from_schedule += P.tobytes() in model._covariance_schedule
        x_prior, P_prior = predict(x, P, model.A_d, model.B_d, u, model.Q, model.alpha)
        if k == 1000:                             # one robust update: channel 1 missing
            y[1] = np.nan
            robust = robust_update(x_prior, P_prior, y, model.C_d, model.R, model.y_op)
            x, P = robust.x, robust.P
            kf.replace_state(FilterState(x=x.copy(), P=P.copy(), step_count=k + 1))
            continue
        x, P, _, _, _ = update(x_prior, P_prior, y - model.y_op, model.C_d, model.R)
        kf.step(y, u)
        assert np.array_equal(kf.state.x, x) and np.array_equal(kf.state.P, P), k
    assert from_schedule >= 1000                  # the first 1000 steps at least came from the schedule


def test_predict_ahead_gives_the_same_numbers(dsa380):
    """predict(u) before y arrives (the estimator node) then step(y, u): bit for bit the plain step;
    a prediction with another u, or made before the last update, is not used."""
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0)
    rng = np.random.default_rng(5)
    plain, ahead = FadingKalmanFilter(model), FadingKalmanFilter(model)
    for k in range(300):
        y = model.y_op + 0.01 * rng.standard_normal(3)
        u = [float(rng.normal())]
        if k % 4 == 1:
            ahead.predict([u[0] + 1.0])          # a wrong guess: recomputed
        elif k % 4 == 2:
            ahead.predict(u)
        elif k % 4 == 3:
            ahead.predict([0.0 if u[0] else 1.0])
            ahead.predict(u)                     # the latest one counts
        assert np.array_equal(plain.step(y, u), ahead.step(y, u)), k
        assert np.array_equal(plain.P, ahead.P)
    ahead.predict([0.0])
    ahead.reset()
    assert ahead._prior is None


def _steady_prior_covariance(model, steps=4000):
    x, P = model.x0, model.P0
    for _ in range(steps):
        x, P_prior = predict(x, P, model.A_d, model.B_d, [0.0], model.Q, model.alpha)
        x, P, _, _, _ = update(x, P_prior, np.zeros(model.measurement_size), model.C_d, model.R)
    return P_prior, P


@pytest.mark.parametrize('alpha', [1.0, 1.01])
def test_steady_state_matches_dare(dsa380, alpha):
    # 6-state paper model. With alpha the prior recursion is P- = (sqrt(alpha) A_d) P (sqrt(alpha) A_d)^T + Q,
    # the Riccati recursion of sqrt(alpha) A_d, so its fixed point is that DARE's solution.
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0, alpha=alpha, disturbance_variance_N2=0.0)
    P_prior, _ = _steady_prior_covariance(model)
    reference = scipy.linalg.solve_discrete_are(np.sqrt(alpha) * model.A_d.T, model.C_d.T, model.Q, model.R)
    # 4000 steps converge to ~1e-12 (measured); scipy's DARE itself is accurate to ~1e-11 here.
    assert np.max(np.abs(P_prior - reference)) <= 1e-9 * np.max(np.abs(reference))


def test_fading_factor_inflates_covariance(dsa380):
    # alpha > 1 discounts old data: the steady covariance is larger in the Loewner order (P_f - P_1 >= 0).
    for q_d in (0.0, 100.0):
        plain = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0, alpha=1.0, disturbance_variance_N2=q_d)
        fading = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0, alpha=1.01, disturbance_variance_N2=q_d)
        _, P_plain = _steady_prior_covariance(plain, 3000)
        _, P_fading = _steady_prior_covariance(fading, 3000)
        assert np.linalg.eigvalsh(P_fading - P_plain).min() >= 0.0
        assert np.all(np.diag(P_fading) > np.diag(P_plain))
        # Measured: the position variances grow by a factor 1.2-2.6 (both models).
        assert np.trace(P_fading[:6:2, :6:2]) > 1.1 * np.trace(P_plain[:6:2, :6:2])


def test_joseph_update_symmetric_psd_when_ill_conditioned():
    # A nearly exact sensor (R = 1e-14) on an ill-conditioned prior: the Joseph form keeps P symmetric PSD.
    rng = np.random.default_rng(5)
    n = 6
    basis = np.linalg.qr(rng.standard_normal((n, n)))[0]
    P_prior = basis @ np.diag(np.logspace(-12, 2, n)) @ basis.T
    C = np.zeros((3, n))
    C[[0, 1, 2], [0, 2, 4]] = 1.0
    for _ in range(20):
        _, P, gain, _, S = update(np.zeros(n), P_prior, np.zeros(3), C, 1e-14 * np.eye(3))
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() >= -1e-12 * np.abs(P).max()
        # Joseph identity for the optimal gain: (I-KC)P(I-KC)^T + KRK^T = P - K S K^T.
        assert np.allclose(P, P_prior - gain @ S @ gain.T, rtol=0, atol=1e-8 * np.abs(P_prior).max())
        P_prior = P + 1e-10 * np.eye(n)


def test_nees_within_chi_square_bounds(dsa380):
    # Exact linear model with known noise, alpha = 1: the normalised estimation error squared e^T P^-1 e of
    # M independent runs sums to chi^2(n M). Larger Q than Sec. IV-A so that the state wanders visibly.
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=0.0, alpha=1.0, disturbance_variance_N2=0.0,
                                    process_variance=1e-7, initial_variance=1e-6)
    n, runs, steps = 6, 60, 120
    rng = np.random.default_rng(11)
    chol_Q, chol_R, chol_P0 = (np.linalg.cholesky(M) for M in (model.Q, model.R, model.P0))
    nees = np.zeros((runs, steps))
    for run in range(runs):
        x = chol_P0 @ rng.standard_normal(n)
        state = initial_state(model)
        for k in range(steps):
            u = np.array([10.0 * np.sin(0.05 * k)])
            x = model.A_d @ x + model.B_d @ u + chol_Q @ rng.standard_normal(n)
            y = model.C_d @ x + chol_R @ rng.standard_normal(3)
            state = filter_step(model, state, y, u)
            error = x - state.x
            nees[run, k] = error @ np.linalg.solve(state.P, error)
    low, high = scipy.stats.chi2.ppf([0.0005, 0.9995], n * runs)
    for k in (9, 59, steps - 1):           # three instants, each a 99.9 % two-sided test
        assert low <= nees[:, k].sum() <= high, (k, nees[:, k].sum(), low, high)


def test_any_number_of_masses_and_operating_point():
    two_mass = load_pantograph('en50318_2002')
    model = pantograph_filter_model(two_mass, DT, 3000.0, uplift_force_N=120.0)
    assert model.state_size == 5 and model.measurement_size == 2 and model.estimate_size == 4
    x_op = static_operating_point(two_mass, 3000.0, 120.0)
    # At rest the spring carries the uplift less what the frame's roof spring k2 takes.
    assert np.isclose(3000.0 * x_op[0], 120.0 - two_mass.stiffnesses_N_per_m[-1] * x_op[1], rtol=1e-12)
    kf = FadingKalmanFilter(model)
    assert np.allclose(kf.step(x_op, [0.0]), model.x_op, atol=1e-12)   # at the operating point, nothing moves


def test_deterministic(dsa380):
    model = pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0)
    outputs = []
    for _ in range(2):
        kf = FadingKalmanFilter(model)
        rng = np.random.default_rng(2)
        outputs.append([kf.step(model.y_op + 0.01 * rng.standard_normal(3), [1.0]) for _ in range(20)])
    assert np.array_equal(outputs[0], outputs[1])


@pytest.mark.parametrize('kwargs, name', [
    ({'alpha': 0.9}, 'filter.alpha'),
    ({'dt': 0.0}, 'filter.dt'),
    ({'disturbance_variance_N2': -1.0}, 'filter.disturbance_variance_N2'),
    ({'measurement_variance_m2': 0.0}, 'filter.R'),
    ({'process_variance': [1.0, 2.0]}, 'filter.process_variance'),
    ({'operating_point': [0.0, 0.1]}, 'filter.operating_point'),
])
def test_bad_parameters_one_line_error(dsa380, kwargs, name):
    arguments = {'dt': DT}
    arguments.update(kwargs)
    dt = arguments.pop('dt')
    with pytest.raises(PantoInputError) as error:
        pantograph_filter_model(dsa380, dt, 2750.0, uplift_force_N=127.0, **arguments)
    assert name in str(error.value) and '\n' not in str(error.value)


def test_step_rejects_wrong_sizes(dsa380):
    kf = FadingKalmanFilter(pantograph_filter_model(dsa380, DT, 2750.0, uplift_force_N=127.0))
    with pytest.raises(PantoInputError, match='y has 2 entries'):
        kf.step([0.0, 0.0], [0.0])
    with pytest.raises(PantoInputError, match='u_prev'):
        kf.step([0.0, 0.0, 0.0], [0.0, 1.0])
    with pytest.raises(PantoInputError, match='filter.A_d'):
        FadingKalmanModel(A_d=np.zeros((2, 3)), B_d=np.zeros((2, 1)), C_d=np.zeros((1, 2)), Q=0.0, R=1.0, x0=None, P0=0.0)
