"""Multi-objective H-infinity state feedback by LMIs (Zhang et al. 2019, Eqs. 8, 11-12, 21-23).

Notation (paper -> code)
------------------------
* ``P``  the LMI variable of Eqs. (21)-(23) (P > 0); V(x) = x^T P^{-1} x is the Lyapunov function.
* ``Y``  = K P, the usual variable change that makes (21) linear; K = Y P^{-1}.
* ``g``  = gamma^2 (the printed nu^2 of Eq. 21); we minimise g.
* ``rho`` (N^2 s) bounds the energy of the disturbance, ||w||_2^2 <= rho.
* The model (A, B1, B2, C1, D11, C3) is :class:`panto_controller.design.DesignModel`.

The three LMIs, as solved (with A_bar = A + B2 K, C_bar = C1 + D12 K, D_bar = D11):

(21) [[A P + P A^T + B2 Y + Y^T B2^T,  B1,  P C1^T + Y^T D12^T],
      [*,                             -I,   D11^T             ],
      [*,                              *,  -g I               ]] < 0
     Congruence with diag(P^{-1}, I, I) and a Schur complement give
     V' - w^T w + z1^T z1 / gamma^2 < 0, hence ||z1||_2 < gamma ||w||_2 (||T_z1w||_inf < gamma) and,
     from zero initial state, V(x(t)) < ||w||_2^2 <= rho: x stays in {x : x^T P^{-1} x <= rho}.
     Zhang et al. 2019 prints A_bar P + P A_bar^T in the (1,1) block and "D_bar = B12"; we expand
     A_bar P = A P + B2 Y, and D_bar = D11 + D12 K = D11 (D12 = B12 = 0 here): the printed D_bar = B12
     is a typo, since with it the feedthrough -1/m1 of z1 = x1'' (Eq. 11) would be lost.
(22) [[I, sqrt(rho) Y], [*, u_max^2 P]] >= 0  <=>  rho K P K^T <= u_max^2, i.e. max |K x| over the
     ellipsoid is <= u_max. Zhang et al. 2019 prints "[[1, sqrt(rho) K P], [*, -u_max^2 P]] < 0"; we use
     the >= 0 form because the printed matrix has +1 on its diagonal and can never be negative
     definite (the signs of its (1,1)/(2,2) blocks are a typo); divided by u_max for conditioning.
(23) [[I, sqrt(rho) C3 P], [*, P]] >= 0  <=>  rho C3 P C3^T <= 1, i.e. |x2 - x1| <= dx_max on the
     ellipsoid. Zhang et al. 2019 prints C2 and "< 0 with -P": C2 = 0 in Eq. (11) would make the
     constraint void, and the displacement output is z3 = C3 x; the sign is the same typo as (22).

Solving. The model has entries of 1e3-1e4 and lightly damped modes near 11-77 rad/s. We solve an
exactly equivalent, scaled problem: positions are multiplied by w0 = sqrt(max |A[v, x]|) (state
scaling S, P = S P_s S, Y = Y_s S) and time is divided by w0 (A, B2 -> /w0, B1, C1 -> /sqrt(w0); P,
Y and g are unchanged by the congruence diag(I/sqrt(w0), I, I)). CLARABEL solves it; SCS is tried
only when CLARABEL fails, and any result is accepted only with status 'optimal' and after the
residual check below. :func:`check_design` is the independent check: poles of A + B2 K, and
||T_z1w||_inf by a frequency sweep, not the solver's word.

Defaults (the paper gives none of them)
---------------------------------------
* ``u_max`` = 100 N: a force an electro-pneumatic or linear actuator on the lower frame gives, and
  under the static uplift (~150 N at 360 km/h), so the pantograph is never pulled down.
* ``dx_max`` = 0.01 m: the amplitude of the uncontrolled x2 - x1 about its static value on the
  span-periodic surrogate (+/-0.0096 m; 0.019 m peak to peak). Eq. (8): "within the range of
  uncontrolled".
* ``rho`` = 300 N^2 s: the energy of a 25 N rms contact-force fluctuation over one 48 m span at
  360 km/h (0.48 s). It matters which constraint is active. The uncontrolled pantograph meets
  (23) up to rho ~ 123 N^2 s (dx_max 0.01 m, k_bar 2750 N/m), so at 300 the displacement LMI
  shapes K. That is what lowers the contact force at the span-passing frequency (term A of Eq. 7,
  k1 (x2 - x1)): the LMI criterion z1 = x1'' alone weighs the 7 and 12 Hz modes and leaves the
  1.8 Hz bounce mode alone (measured: |1 + k_bar G_x1w| at 13.1 rad/s is 2.1 open loop, 1.0 with
  these defaults, 0.7 with the paper's gain, 1.9-2.1 with dx_max = 0.02 m where (23) is inactive).
  300 is ~60 % of the largest feasible rho (~480 at u_max = 100 N); close to that edge CLARABEL
  returns inaccurate points.
"""
import dataclasses
import time
import warnings

import numpy as np
import scipy.linalg

from panto_controller.design import (DEFAULT_DX_MAX_M, build_design_model, load_gain_yaml,  # noqa: F401 (re-export)
                                     write_gain_yaml)
from panto_msgs_py.errors import PantoInputError, require_range

DEFAULT_U_MAX_N = 100.0
DEFAULT_RHO_N2S = 300.0
#: Strictness margin of the "< 0" and "> 0" LMIs in the scaled problem.
LMI_MARGIN = 1e-8


class SynthesisError(PantoInputError):
    """The LMIs have no (accurate) solution for the requested bounds; the message says which."""


def paper_gain():
    """The gain of Zhang et al. 2019, Sec. IV-B: K = 1e3 [-3.3868, 0.0736, 4.7303, 0.0016, -3.2227, -0.1139]."""
    return 1e3 * np.array([-3.3868, 0.0736, 4.7303, 0.0016, -3.2227, -0.1139])


@dataclasses.dataclass(frozen=True, eq=False)
class HinfDesign:
    """A solved multi-objective design (arrays read-only). u = K x, u > 0 upward on the last mass."""

    K: np.ndarray
    gamma: float
    P: np.ndarray
    Y: np.ndarray
    poles: np.ndarray
    solver: str
    status: str
    solve_time_s: float
    iterations: int
    u_max_N: float
    dx_max_m: float
    rho_N2s: float
    model: object
    force_bound_N: float
    displacement_bound_m: float

    def __post_init__(self):
        for field in ('K', 'P', 'Y', 'poles'):
            value = np.array(getattr(self, field))
            value.setflags(write=False)
            object.__setattr__(self, field, value)


@dataclasses.dataclass(frozen=True, eq=False)
class GainEvaluation:
    """Closed-loop facts of u = K x on a design model."""

    poles: np.ndarray
    hurwitz: bool
    spectral_abscissa: float
    hinf_norm: float
    peak_frequency_rad_s: float


def closed_loop(model, K):
    """(A + B2 K, B1, C1 + D12 K, D11) for u = K x."""
    K = np.asarray(K, dtype=float).reshape(1, -1)
    if K.shape[1] != model.state_size:
        raise PantoInputError(f'K has {K.shape[1]} entries, the model has {model.state_size} states')
    return model.A + model.B2 @ K, model.B1, model.C1 + model.D12 @ K, model.D11


def frequency_response(A, B, C, D, omegas):
    """G(j w) = C (j w I - A)^{-1} B + D for every w (rad/s); shape (len(w), outputs, inputs)."""
    omegas = np.asarray(omegas, dtype=float)
    n = A.shape[0]
    M = 1j * omegas[:, None, None] * np.eye(n) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omegas.size,) + B.shape))
    return C @ X + D


def hinf_norm(A, B, C, D, *, omega_min=1e-3, omega_max=1e5, points=3000, refine_rounds=4):
    """||G||_inf by a dense sweep, independent of any solver; returns (norm, peak frequency rad/s).

    The grid is logspace(omega_min, omega_max, points) plus |Im| of every pole (the resonances of a
    lightly damped system), then ``refine_rounds`` rounds of a 201-point grid between the
    neighbours of the current peak. Infinite when A is not Hurwitz.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0.0:
        return float('inf'), float('nan')
    resonances = np.abs(poles.imag[np.abs(poles.imag) > 0.0])
    grid = np.unique(np.concatenate([[0.0], np.logspace(np.log10(omega_min), np.log10(omega_max), points), resonances]))

    def gains(omegas):
        return np.linalg.svd(frequency_response(A, B, C, D, omegas), compute_uv=False)[:, 0]

    values = gains(grid)
    for _ in range(refine_rounds):
        i = int(np.argmax(values))
        low, high = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        fine = np.linspace(low, high, 201)
        fine_values = gains(fine)
        grid = np.concatenate([grid, fine])
        values = np.concatenate([values, fine_values])
    i = int(np.argmax(values))
    high_frequency = float(np.linalg.svd(D, compute_uv=False)[0])  # the limit w -> inf
    if high_frequency > values[i]:
        return high_frequency, float('inf')
    return float(values[i]), float(grid[i])


def evaluate_gain(model, K):
    """Poles, Hurwitz flag and ||T_z1w||_inf (frequency sweep) of u = K x on ``model``."""
    A_cl, B_cl, C_cl, D_cl = closed_loop(model, K)
    poles = np.linalg.eigvals(A_cl)
    abscissa = float(np.max(poles.real))
    norm, peak = hinf_norm(A_cl, B_cl, C_cl, D_cl)
    return GainEvaluation(poles=poles[np.argsort(-np.abs(poles.imag))], hurwitz=abscissa < 0.0,
                          spectral_abscissa=abscissa, hinf_norm=norm, peak_frequency_rad_s=peak)


def open_loop_rho_limit(model):
    """Largest rho for which K = 0 meets the displacement LMI (23): 1 / (C3 W_c C3^T), W_c the Gramian of (A, B1)."""
    if np.max(np.linalg.eigvals(model.A).real) >= 0.0:
        return 0.0
    gramian = scipy.linalg.solve_continuous_lyapunov(model.A, -model.B1 @ model.B1.T)
    return float(1.0 / (model.C3 @ gramian @ model.C3.T)[0, 0])


def _scaling(model):
    """State scaling S (positions x w0) and time scale w0 of the equivalent problem (see module notes)."""
    velocity_rows = np.arange(1, model.state_size, 2)
    position_columns = np.arange(0, model.state_size, 2)
    w0 = float(np.sqrt(np.max(np.abs(model.A[np.ix_(velocity_rows, position_columns)]))))
    w0 = w0 if w0 > 0.0 else 1.0
    s = np.ones(model.state_size)
    s[position_columns] = 1.0 / w0
    return np.diag(s), w0


def _solve_scaled(model, u_max, rho, solver):
    import cvxpy as cp  # imported here: loading cvxpy takes ~1 s and only synthesis needs it

    S, w0 = _scaling(model)
    S_inv = np.diag(1.0 / np.diag(S))
    n = model.state_size
    A_s = S_inv @ model.A @ S / w0
    B1_s = S_inv @ model.B1 / np.sqrt(w0)
    B2_s = S_inv @ model.B2 / w0
    C1_s = model.C1 @ S / np.sqrt(w0)
    D12 = model.D12
    C3_s = model.C3 @ S
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((1, n))
    g = cp.Variable()
    one = np.eye(1)
    block_11 = A_s @ P + P @ A_s.T + B2_s @ Y + Y.T @ B2_s.T
    lmi_21 = cp.bmat([[block_11, B1_s, P @ C1_s.T + Y.T @ D12.T],
                      [B1_s.T, -one, model.D11.T],
                      [C1_s @ P + D12 @ Y, model.D11, -g * one]])
    lmi_22 = cp.bmat([[one, (np.sqrt(rho) / u_max) * Y], [(np.sqrt(rho) / u_max) * Y.T, P]])
    lmi_23 = cp.bmat([[one, np.sqrt(rho) * C3_s @ P], [np.sqrt(rho) * P @ C3_s.T, P]])
    # cvxpy compares "X >> eps" elementwise with a matrix of eps (STYLE.md trap): write eps*I.
    constraints = [P >> LMI_MARGIN * np.eye(n), lmi_21 << -LMI_MARGIN * np.eye(n + 2), lmi_22 >> 0, lmi_23 >> 0]
    problem = cp.Problem(cp.Minimize(g), constraints)
    started = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)  # "may be inaccurate": we check the status ourselves
            problem.solve(solver=solver)
    except cp.error.SolverError as error:
        return None, f'{solver}: {str(error).splitlines()[0]}'
    elapsed = time.perf_counter() - started
    if problem.status != cp.OPTIMAL or P.value is None:
        return None, f'{solver}: status {problem.status}'
    P_s, Y_s, g_value = np.array(P.value), np.array(Y.value), float(g.value)
    # Residual check in the scaled problem: the solver's point must satisfy the LMIs it claims to.
    residual_tol = 1e-6

    def lmi21_at(Pv, Yv, gv):
        b11 = A_s @ Pv + Pv @ A_s.T + B2_s @ Yv + Yv.T @ B2_s.T
        return np.block([[b11, B1_s, Pv @ C1_s.T + Yv.T @ D12.T], [B1_s.T, -one, model.D11.T],
                         [C1_s @ Pv + D12 @ Yv, model.D11, -gv * one]])
    checks = {
        'P > 0': -np.linalg.eigvalsh(0.5 * (P_s + P_s.T)).min(),
        '(21) < 0': np.linalg.eigvalsh(lmi21_at(P_s, Y_s, g_value)).max(),
        '(22) >= 0': -np.linalg.eigvalsh(np.block([[one, np.sqrt(rho) / u_max * Y_s],
                                                   [np.sqrt(rho) / u_max * Y_s.T, P_s]])).min(),
        '(23) >= 0': -np.linalg.eigvalsh(np.block([[one, np.sqrt(rho) * C3_s @ P_s],
                                                   [np.sqrt(rho) * P_s @ C3_s.T, P_s]])).min(),
    }
    violated = [name for name, value in checks.items() if value > residual_tol]
    if violated or g_value <= 0.0:
        return None, f'{solver}: inaccurate solution ({", ".join(violated) or "gamma^2 <= 0"} violated)'
    stats = problem.solver_stats
    K = Y_s @ np.linalg.inv(P_s) @ S_inv        # K = Y P^{-1} with P = S P_s S, Y = Y_s S
    return {'K': K.ravel(), 'P': S @ P_s @ S, 'Y': Y_s @ S, 'gamma': float(np.sqrt(g_value)), 'solver': solver,
            'status': problem.status, 'solve_time_s': elapsed,
            'iterations': int(stats.num_iters) if stats is not None and stats.num_iters is not None else -1}, ''


def synthesize(model, *, u_max_N=DEFAULT_U_MAX_N, rho_N2s=DEFAULT_RHO_N2S, solver='CLARABEL', fallback_solver='SCS'):
    """Minimise gamma subject to Eqs. (21)-(23) on ``model``; returns an :class:`HinfDesign`.

    Raises :class:`SynthesisError` (one line) when no solver returns an optimal, accurate point.
    """
    u_max = require_range('controller.u_max', u_max_N, 0.0, 1e5, low_open=True, unit='N')
    rho = require_range('controller.rho', rho_N2s, 0.0, 1e12, low_open=True, unit='N^2 s')
    reasons = []
    result = None
    for name in [solver] + ([fallback_solver] if fallback_solver and fallback_solver != solver else []):
        result, reason = _solve_scaled(model, u_max, rho, name)
        if result is not None:
            break
        reasons.append(reason)
    if result is None:
        limit = open_loop_rho_limit(model)
        raise SynthesisError(
            f'H-infinity synthesis found no solution for u_max={u_max:g} N, rho={rho:g} N^2 s, '
            f'dx_max={model.dx_max_m:g} m ({"; ".join(reasons)}); the uncontrolled pantograph meets dx_max '
            f'up to rho={limit:.4g} N^2 s: lower rho or raise u_max or dx_max')
    K = result['K']
    P = result['P']
    poles = np.linalg.eigvals(model.A + model.B2 @ K.reshape(1, -1))
    return HinfDesign(
        K=K, gamma=result['gamma'], P=P, Y=result['Y'], poles=poles[np.argsort(-np.abs(poles.imag))],
        solver=result['solver'], status=result['status'], solve_time_s=result['solve_time_s'],
        iterations=result['iterations'], u_max_N=u_max, dx_max_m=model.dx_max_m, rho_N2s=rho, model=model,
        force_bound_N=float(np.sqrt(rho * K @ P @ K)),
        displacement_bound_m=float(model.dx_max_m * np.sqrt(rho * (model.C3 @ P @ model.C3.T)[0, 0])))


def design_controller(pantograph, catenary_stiffness, u_max=DEFAULT_U_MAX_N, dx_max=DEFAULT_DX_MAX_M,
                      rho=DEFAULT_RHO_N2S, *, solver='CLARABEL', fallback_solver='SCS'):
    """Build Eq. (11) for ``pantograph`` on ``catenary_stiffness`` (N/m or a StiffnessFit) and synthesise K."""
    model = build_design_model(pantograph, catenary_stiffness, dx_max)
    return synthesize(model, u_max_N=u_max, rho_N2s=rho, solver=solver, fallback_solver=fallback_solver)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignCheck:
    """The independent check of a design (see :func:`check_design`)."""

    hurwitz: bool
    spectral_abscissa: float
    hinf_norm: float
    peak_frequency_rad_s: float
    gamma: float
    norm_within_gamma: bool
    force_bound_N: float
    displacement_bound_m: float
    worst_case_force_N: float
    worst_case_displacement_m: float

    @property
    def ok(self):
        return self.hurwitz and self.norm_within_gamma


def worst_case_response(model, K, rho_N2s, output, *, horizon_s=5.0, dt=1e-3):
    """Peak |output| under the disturbance of energy rho that maximises it at t = horizon_s.

    ``output`` is a row vector c (u = K x: c = K; x2 - x1: c = dx_max C3). For the discretised
    closed loop (ZOH at ``dt``) the maximiser of c x_N under sum w_k^2 dt = rho is w_k proportional
    to the time-reversed impulse response g_{N-1-k} = c A_d^{N-1-k} B_d (Cauchy-Schwarz), which makes
    c x_N = sqrt(rho/dt) ||g||. Returns (times, w, y) of that run, y = c x.
    """
    A_cl, B_cl, _, _ = closed_loop(model, K)
    c = np.asarray(output, dtype=float).reshape(1, -1)
    n = A_cl.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = A_cl
    augmented[:n, n:] = B_cl
    exponential = scipy.linalg.expm(augmented * dt)
    A_d, B_d = exponential[:n, :n], exponential[:n, n:]
    steps = int(round(horizon_s / dt))
    impulse = np.empty(steps)
    vector = B_d[:, 0]
    for k in range(steps):
        impulse[k] = (c @ vector)[0]
        vector = A_d @ vector
    w = np.sqrt(rho_N2s / dt) * impulse[::-1] / np.linalg.norm(impulse)
    x = np.zeros(n)
    y = np.empty(steps + 1)
    y[0] = 0.0
    for k in range(steps):
        x = A_d @ x + B_d[:, 0] * w[k]
        y[k + 1] = (c @ x)[0]
    return np.arange(steps + 1) * dt, w, y


def check_design(design, *, tol=1e-3, horizon_s=5.0, dt=1e-3):
    """Check a design without the solver: Hurwitz, ||T_z1w||_inf <= gamma (1 + tol) by sweep, worst cases."""
    model = design.model
    evaluation = evaluate_gain(model, design.K)
    _, _, force = worst_case_response(model, design.K, design.rho_N2s, design.K, horizon_s=horizon_s, dt=dt)
    _, _, dx = worst_case_response(model, design.K, design.rho_N2s, model.dx_max_m * model.C3,
                                   horizon_s=horizon_s, dt=dt)
    return DesignCheck(
        hurwitz=evaluation.hurwitz, spectral_abscissa=evaluation.spectral_abscissa,
        hinf_norm=evaluation.hinf_norm, peak_frequency_rad_s=evaluation.peak_frequency_rad_s,
        gamma=design.gamma, norm_within_gamma=evaluation.hinf_norm <= design.gamma * (1.0 + tol),
        force_bound_N=design.force_bound_N, displacement_bound_m=design.displacement_bound_m,
        worst_case_force_N=float(np.max(np.abs(force))), worst_case_displacement_m=float(np.max(np.abs(dx))))
