"""Fading-memory Kalman filter of the pantograph state (Zhang et al. 2019, Eqs. 13-20).

Notation (paper -> code)
------------------------
=================  ===========================  ==========================================
paper              code                         meaning
=================  ===========================  ==========================================
A_d, B_d, C_d      ``A_d``, ``B_d``, ``C_d``    ZOH discretisation of Eq. (11) at ``dt``
Q_k, R_k           ``Q``, ``R``                 process / measurement noise covariance
x_{k|k}, P_{k|k}   ``x``, ``P``                 posterior estimate and covariance
x_{k+1|k}, ...     ``x_prior``, ``P_prior``     prediction (Eqs. 14, 19)
K_{k+1}            ``gain``                     Kalman gain (Eq. 16)
alpha              ``alpha``                    forgetting factor (Eq. 19), alpha >= 1
=================  ===========================  ==========================================

Typos of the paper, fixed here
------------------------------
* Eq. (13) prints ``y_{k+1} = C_d x_k + v_k``; the measurement at k+1 sees the state at k+1:
  we use ``y_k = C_d x_k + v_k``.
* Eq. (17) prints ``y_{k+1|k}``: that is the measurement ``y_{k+1}`` (a measurement is not
  predicted); ``y_hat_{k+1|k} = C_d x_{k+1|k}``.
* Eq. (18) prints ``K_{k+1|k}^T``: the gain has one index, ``K_{k+1}^T``. We use Eq. (20),
  the Joseph form, in its place (it keeps P symmetric positive semi-definite for any gain).
* Eq. (19) prints ``A_h``: it is the ``A_d`` of Eqs. (13)-(15).
* Eq. (20) prints ``C`` and ``R_{k+1}``: they are ``C_d`` and ``R`` of Eq. (16).

The filter's model of the contact force (not measured)
------------------------------------------------------
The contact force is the pantograph's main input and it is not measured, so the filter has to
model it. :func:`pantograph_filter_model` uses Eq. (11): the catenary is a spring of constant
stiffness ``catenary_stiffness`` (the span mean of the stiffness fit, k_bar) on the collector,
the static uplift F_l and the control force u act on the last mass, and the state is written in
deviation coordinates about the static operating point x_op, where k_bar*x1_op balances F_l.
In these coordinates x_hat_0 = 0 of Sec. IV-A means "start at the operating point", F_l drops
out, and the only input is u. The real stiffness varies along the span (1500-4000 N/m), which
the constant spring misses: a periodic force error of tens of newtons on the collector.

To absorb that error the default model appends one state, the contact-force deviation ``d``
(N, positive pushing the collector down, i.e. the disturbance w of Eq. 11 through B1), as a
random walk with variance ``disturbance_variance_N2`` per step. On the span-periodic surrogate of
the tests (3-mass DSA380 on k(t) = 1500-4000 N/m at 360 km/h, sigma = 0.01 m) this cut the
displacement RMSE from about 7 mm to 1.2-2.6 mm and the velocity RMSE from about 0.15 m/s to
0.05-0.12 m/s, and it makes the estimate insensitive to an error in x_op (a constant offset is
a constant force, which ``d`` absorbs; without ``d`` an x_op error of 5 mm biases every
velocity). ``disturbance_variance_N2=0`` gives exactly the paper's 6-state model of Eq. (13).
The paper's own RMSEs (0.6 mm, 0.019-0.035 m/s) are reached on that surrogate only by a filter
that knows k(t) exactly, which no real filter does.

All noise covariances (``Q``, ``R``, ``P0``) and ``alpha`` are per filter step, as in the paper
(Sec. IV-A gives them without a step size); the tests use a 1 ms control period.

Cost per step (the estimator runs at the 1 kHz control rate)
------------------------------------------------------------
The arrays are tiny (7 x 7), so a step costs what its numpy calls cost (about 1 us each), not
its flops. The step therefore makes each product once (C_d P_{k+1|k} serves S and the gain), takes
I from a cache, solves S K^T = C_d P with LAPACK dgesv directly (the LU routine np.linalg.solve
calls, without its per-call set-up), uses ``np.dot`` (the same BLAS call as ``@``, less dispatch)
and checks y and u once per step. The covariance half (Eqs. 19, 16, 20) does not depend on the
data: from the same P_{k|k} it gives the same P_{k+1|k}, K_{k+1}, P_{k+1|k+1} bit for bit, so
:class:`FadingKalmanModel` keeps the last few results by the bytes of P_{k|k} and reuses them when
P repeats (in floating point the recursion ends in a short cycle, after about 3000-4500 steps on
the DSA380 models: a fixed point, or a cycle of 2 to 34 steps). Every number is the one the
equations give, computed in the order they are written.
"""
import dataclasses
import functools
import math

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from panto_msgs_py.errors import PantoInputError, require_range

#: Sec. IV-A defaults, per filter step.
DEFAULT_PROCESS_VARIANCE = 1e-8
DEFAULT_MEASUREMENT_VARIANCE_M2 = 1e-4
DEFAULT_INITIAL_VARIANCE = 1e-6
DEFAULT_ALPHA = 1.01
#: Random-walk variance of the contact-force deviation state per step (N^2), see the module notes.
DEFAULT_DISTURBANCE_VARIANCE_N2 = 100.0


def discretize(A, B, dt):
    """Zero-order-hold discretisation (A_d, B_d) = (e^{A dt}, int_0^dt e^{A s} ds B) by one matrix exponential."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = A
    augmented[:n, n:] = B
    exponential = scipy.linalg.expm(augmented * dt)  # exp([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]]
    return exponential[:n, :n], exponential[:n, n:]


def predict(x, P, A_d, B_d, u, Q, alpha=1.0):
    """Prediction step; returns (x_prior, P_prior)."""
    x_prior = _prior_state(x, A_d, B_d, np.atleast_1d(u))
    P_prior = _prior_covariance(P, A_d, Q, alpha)
    return x_prior, P_prior


def _prior_state(x, A_d, B_d, u):
    return np.dot(A_d, x) + np.dot(B_d, u)           # x_{k+1|k} = A_d x_{k|k} + B_d u_k          (Eq. 14)


def _prior_covariance(P, A_d, Q, alpha):
    P_prior = np.dot(np.dot(A_d, P), A_d.T)        # A_d P_{k|k} A_d^T
    P_prior *= alpha                                # P_{k+1|k} = alpha A_d P_{k|k} A_d^T + Q_k  (Eq. 19; alpha=1: Eq. 15)
    P_prior += Q
    return P_prior


@functools.lru_cache(maxsize=16)
def cached_identity(size):
    """I of the Joseph form, made once per size (read-only: it is shared)."""
    identity = np.eye(size)
    identity.setflags(write=False)
    return identity


def solve_dgesv(S, rhs):
    """S^{-1} rhs by LU with partial pivoting: LAPACK dgesv, the routine np.linalg.solve calls (same numbers).

    Returned C-ordered, as np.linalg.solve returns it: the products with K = solution^T then take the
    same BLAS paths (a gemv on a transposed layout sums in another order: not the same bits).
    """
    _, _, solution, info = scipy.linalg.lapack.dgesv(S, rhs)
    if info != 0:
        raise np.linalg.LinAlgError('Singular matrix')      # np.linalg.solve's error for the same S
    return np.ascontiguousarray(solution)


def update(x_prior, P_prior, y, C_d, R):
    """Measurement update in Joseph form; returns (x, P, gain, innovation, innovation_covariance)."""
    gain, P, S = update_covariance(P_prior, C_d, R)
    x, innovation = update_state(x_prior, gain, y, C_d)
    return x, P, gain, innovation, S


def update_covariance(P_prior, C_d, R):
    """The part of the update that does not need y: (gain, P_{k+1|k+1}, S)."""
    CP = np.dot(C_d, P_prior)                       # C_d P_{k+1|k}, once: it is in S and in the gain
    S = np.dot(CP, C_d.T)
    S += R                                          # S = C_d P_{k+1|k} C_d^T + R_k                    (Eq. 16)
    gain = solve_dgesv(S, CP).T                     # K_{k+1} = P_{k+1|k} C_d^T S^{-1}  (S, P symmetric) (Eq. 16)
    I_KC = cached_identity(P_prior.shape[0]) - np.dot(gain, C_d)    # I - K_{k+1} C_d
    P = np.dot(np.dot(I_KC, P_prior), I_KC.T)
    P += np.dot(np.dot(gain, R), gain.T)            # P_{k+1|k+1} = (I-KC) P (I-KC)^T + K R K^T      (Eq. 20)
    P = P + P.T
    P *= 0.5                                        # remove rounding asymmetry (P is symmetric in exact arithmetic)
    return gain, P, S


def update_state(x_prior, gain, y, C_d):
    """The part that does: (x_{k+1|k+1}, innovation)."""
    innovation = y - np.dot(C_d, x_prior)           # y_{k+1} - y_hat_{k+1|k}, y_hat = C_d x_{k+1|k}  (Eq. 17)
    x = x_prior + np.dot(gain, innovation)          # x_{k+1|k+1} = x_{k+1|k} + K_{k+1} innovation     (Eq. 17)
    return x, innovation


def _as_matrix(name, value, shape):
    matrix = np.asarray(value, dtype=float)
    if matrix.shape != shape:
        raise PantoInputError(f'{name} has shape {matrix.shape}, expected {shape}')
    if not np.all(np.isfinite(matrix)):
        raise PantoInputError(f'{name} must contain finite numbers only')
    return matrix


def _as_covariance(name, value, size):
    """A covariance from a scalar (times I), a vector (diagonal) or a matrix; checked symmetric PSD."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        matrix = float(array) * np.eye(size)
    elif array.ndim == 1:
        matrix = np.diag(_as_matrix(name, array, (size,)))
    else:
        matrix = _as_matrix(name, array, (size, size))
    if not np.all(np.isfinite(matrix)):
        raise PantoInputError(f'{name} must contain finite numbers only')
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(matrix).max())):
        raise PantoInputError(f'{name} must be symmetric')
    if np.linalg.eigvalsh(matrix).min() < -1e-12 * max(1.0, np.abs(matrix).max()):
        raise PantoInputError(f'{name} must be positive semi-definite (all eigenvalues >= 0)')
    return matrix


@dataclasses.dataclass(frozen=True, eq=False)
class FadingKalmanModel:
    """Immutable configuration of the filter: a discrete linear model about an operating point.

    x_{k+1} = A_d x_k + B_d u_k + w_k,  y_k = C_d x_k + y_op + v_k,  x_abs = x_op + x (first
    ``estimate_size`` entries). ``x`` are deviation coordinates; ``y_op`` and ``x_op`` map them
    to the absolute measurements and estimates.
    """

    A_d: np.ndarray
    B_d: np.ndarray
    C_d: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    alpha: float = DEFAULT_ALPHA
    y_op: np.ndarray = None
    x_op: np.ndarray = None
    estimate_size: int = None
    dt: float = None
    description: str = ''

    def __post_init__(self):
        A_d = np.asarray(self.A_d, dtype=float)
        if A_d.ndim != 2 or A_d.shape[0] != A_d.shape[1] or A_d.shape[0] == 0:
            raise PantoInputError(f'filter.A_d has shape {A_d.shape}, expected a non-empty square matrix')
        n = A_d.shape[0]
        C_d = np.asarray(self.C_d, dtype=float)
        if C_d.ndim != 2 or C_d.shape[1] != n:
            raise PantoInputError(f'filter.C_d has shape {C_d.shape}, expected (measurements, {n})')
        p = C_d.shape[0]
        B_d = np.asarray(self.B_d, dtype=float)
        B_d = B_d.reshape(n, -1) if B_d.size else np.zeros((n, 0))
        fields = {
            'A_d': _as_matrix('filter.A_d', A_d, (n, n)),
            'B_d': _as_matrix('filter.B_d', B_d, B_d.shape),
            'C_d': _as_matrix('filter.C_d', C_d, (p, n)),
            'Q': _as_covariance('filter.Q', self.Q, n),
            'R': _as_covariance('filter.R', self.R, p),
            'x0': _as_matrix('filter.x0', np.zeros(n) if self.x0 is None else self.x0, (n,)),
            'P0': _as_covariance('filter.P0', self.P0, n),
            'alpha': require_range('filter.alpha', self.alpha, 1.0, 2.0),
        }
        if np.linalg.eigvalsh(fields['R']).min() <= 0.0:
            raise PantoInputError('filter.R must be positive definite (every measurement channel needs noise > 0)')
        size = n if self.estimate_size is None else int(self.estimate_size)
        if not 1 <= size <= n:
            raise PantoInputError(f'filter.estimate_size={self.estimate_size} is outside the allowed range [1, {n}]')
        fields['estimate_size'] = size
        fields['y_op'] = _as_matrix('filter.y_op', np.zeros(p) if self.y_op is None else self.y_op, (p,))
        fields['x_op'] = _as_matrix('filter.x_op', np.zeros(size) if self.x_op is None else self.x_op, (size,))
        if self.dt is not None:
            fields['dt'] = require_range('filter.dt', self.dt, 0.0, low_open=True, unit='s')
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, name, value)
        # derived once (the step runs at the control rate): the expected shapes of u and y, and the
        # covariance results by the bytes of P_{k|k} (module notes; a pure function of P, so sharing is safe)
        object.__setattr__(self, '_input_shape', (B_d.shape[1],))
        object.__setattr__(self, '_measurement_shape', (p,))
        object.__setattr__(self, '_covariance_memo', {})
        object.__setattr__(self, '_covariance_schedule', {})    # filled by precompute_covariances, never evicted

    @property
    def state_size(self):
        return self.A_d.shape[0]

    @property
    def measurement_size(self):
        return self.C_d.shape[0]


@dataclasses.dataclass(frozen=True, eq=False)
class FilterState:
    """Explicit filter state: posterior x_{k|k}, P_{k|k} (deviation coordinates) and the step count."""

    x: np.ndarray
    P: np.ndarray
    step_count: int = 0


def initial_state(model):
    """The state x_{0|0} = x0, P_{0|0} = P0 of ``model``."""
    return FilterState(x=model.x0.copy(), P=model.P0.copy(), step_count=0)


def all_finite(array):
    """Are all entries of the float array ``array`` finite? (math.isfinite on its few floats: a fifth of
    the cost of np.isfinite(...).all() on a vector of 3-7 entries, the same answer.)"""
    return all(map(math.isfinite, (array if array.ndim == 1 else array.reshape(-1)).tolist()))


def _vector(values):
    vector = np.asarray(values, dtype=float)
    return vector if vector.ndim == 1 else vector.reshape(-1)


def _checked_input(model, u_prev):
    u = _vector(u_prev)
    if u.shape != model._input_shape:
        raise PantoInputError(f'filter.step: u_prev has {u.size} entries, the model has {model.B_d.shape[1]} inputs')
    if not all_finite(u):
        raise PantoInputError('filter.step: y and u_prev must be finite numbers')
    return u


def _checked_measurement(model, y):
    y = _vector(y)
    if y.shape != model._measurement_shape:
        raise PantoInputError(f'filter.step: y has {y.size} entries, the model measures {model.measurement_size}')
    if not all_finite(y):
        raise PantoInputError('filter.step: y and u_prev must be finite numbers')
    return y


#: Covariance results a model keeps (module notes): the recursion ends in a cycle of 1-34 steps on the
#: DSA380 models tried (k_bar 2750-4274 N/m, with and without d; measured), kept whole up to 64 (~80 kB).
COVARIANCE_MEMO_SIZE = 64


def _covariance_step(model, P):
    """(P_{k+1|k}, K_{k+1}, P_{k+1|k+1}) from P_{k|k} (Eqs. 19, 16, 20), reused when P repeats bit for bit."""
    key = P.tobytes()
    result = model._covariance_schedule.get(key)
    if result is not None:
        return result
    memo = model._covariance_memo
    result = memo.get(key)
    if result is None:
        result = _covariance_results(model, P)
        if len(memo) >= COVARIANCE_MEMO_SIZE:
            del memo[next(iter(memo))]            # the oldest
        memo[key] = result
    return result


def _covariance_results(model, P):
    P_prior = _prior_covariance(P, model.A_d, model.Q, model.alpha)
    gain, P_post, _ = update_covariance(P_prior, model.C_d, model.R)
    for array in (P_prior, gain, P_post):
        array.setflags(write=False)               # shared by every step that reuses them
    return P_prior, gain, P_post


def precompute_covariances(model, max_steps):
    """Run the covariance recursion from P0 now, up to ``max_steps`` steps or until P repeats; returns the steps kept.

    The gain sequence of a time-invariant Kalman filter does not depend on the measurements
    (Eqs. 19, 16, 20 use A_d, C_d, Q, R, alpha and P only), so it can be computed before the run,
    off the control loop: every step of a filter of ``model`` that starts from P0 and takes the
    plain update then finds its P_{k+1|k}, K_{k+1}, P_{k+1|k+1} here, the same numbers (the same
    function made them). A robust update (gating.py) leaves the schedule; the steps after it are
    computed as usual. About 2 kB per step kept (the default DSA380 model repeats after 3495 steps:
    7 MB, 0.1-0.25 s on this 2-core machine; measured).
    """
    steps = int(require_range('precompute_covariances.max_steps', max_steps, 0, 1e6))
    schedule = model._covariance_schedule
    P = model.P0
    for _ in range(steps):
        key = P.tobytes()
        if key in schedule:
            break                                  # P repeats: the rest of the recursion is a cycle already kept
        result = schedule[key] = _covariance_results(model, P)
        P = result[2]
    return len(schedule)


def _predict(model, state, u):
    P_prior, gain, P = _covariance_step(model, state.P)
    return _prior_state(state.x, model.A_d, model.B_d, u), P_prior, gain, P


def filter_predict(model, state, u_prev):
    """Everything of :func:`filter_step` that does not need y_k: ``(x_{k|k-1}, P_{k|k-1}, gain, P_{k|k})``
    from x_{k-1|k-1}, P_{k-1|k-1} and u_{k-1} (prediction, Eqs. 14/19, and the covariance update, 16/20).
    The covariances are read-only (a model shares them between the steps that reach the same P)."""
    return _predict(model, state, _checked_input(model, u_prev))


def filter_prior(model, state, u_prev):
    """The prediction alone, ``(x_{k|k-1}, P_{k|k-1})`` (Eqs. 14, 19), for an update of another kind (gating.py)."""
    u = _checked_input(model, u_prev)
    return (_prior_state(state.x, model.A_d, model.B_d, u),
            _prior_covariance(state.P, model.A_d, model.Q, model.alpha))


def _update(model, state, prior, y):
    x_prior, _, gain, P = prior
    x, _ = update_state(x_prior, gain, y - model.y_op, model.C_d)
    return FilterState(x=x, P=P, step_count=state.step_count + 1)


def filter_update(model, state, prior, y):
    """The rest: the new state from ``prior`` (:func:`filter_predict` of ``state``) and y_k (Eq. 17)."""
    return _update(model, state, prior, _checked_measurement(model, y))


def filter_step(model, state, y, u_prev):
    """One filter step as a pure function: predict with u_{k-1}, update with y_k; returns the new state."""
    y = _checked_measurement(model, y)
    return _update(model, state, filter_predict(model, state, u_prev), y)


def absolute_estimate(model, state):
    """The absolute estimate x_op + x[:estimate_size] (for the pantograph: [x1, x1', ..., xn, xn'])."""
    return model.x_op + state.x[:model.estimate_size]


class FadingKalmanFilter:
    """The fading Kalman filter as a small class around :func:`filter_step`.

    ``step(y_k, u_prev)`` takes the measurement y_k (absolute, as the sensors give it) and the
    force u_{k-1} applied over the last period, and returns x_hat_{k|k} in absolute coordinates.
    The first call treats y as the measurement one period after x_{0|0}.
    """

    def __init__(self, model):
        if not isinstance(model, FadingKalmanModel):
            raise PantoInputError(f'FadingKalmanFilter needs a FadingKalmanModel, got {type(model).__name__}')
        self.model = model
        self._state = initial_state(model)
        self._prior = None

    def reset(self):
        """Return to x_{0|0} = x0, P_{0|0} = P0."""
        self._state = initial_state(self.model)
        self._prior = None

    def step(self, y_k, u_prev):
        """Predict with u_{k-1}, update with y_k; return the absolute estimate x_hat_{k|k}.

        When :meth:`predict` already ran on this state with the same u_{k-1} (bit for bit), its
        prediction is used: the same operations on the same numbers, done earlier.
        """
        model, state = self.model, self._state
        y = _checked_measurement(model, y_k)
        prior = self._prior
        if prior is not None and prior[0] is state and prior[1] == _vector(u_prev).tobytes():
            prior = prior[2]                      # u_prev was checked by predict()
        else:
            prior = _predict(model, state, _checked_input(model, u_prev))
        self._state = _update(model, state, prior, y)
        self._prior = None
        return model.x_op + self._state.x[:model.estimate_size]      # absolute_estimate

    def replace_state(self, state):
        """Continue from ``state`` (a :class:`FilterState` made by a robust update, panto_estimator.gating)."""
        self._state = state
        self._prior = None

    def predict(self, u_prev):
        """Do now all of the step that does not need y_k (a node does it while it waits for y_k).

        ``step(y_k, u_prev)`` with the same ``u_prev`` is then two products and two sums (Eq. 17).
        """
        u = _checked_input(self.model, u_prev)
        self._prior = (self._state, u.tobytes(), _predict(self.model, self._state, u))

    @property
    def state(self):
        """The explicit :class:`FilterState` (immutable)."""
        return self._state

    @property
    def x(self):
        """Posterior x_{k|k} in deviation coordinates (a copy)."""
        return self._state.x.copy()

    @property
    def P(self):
        """Posterior covariance P_{k|k} (a copy)."""
        return self._state.P.copy()

    @property
    def estimate(self):
        """Absolute estimate x_op + x_{k|k}[:estimate_size]."""
        return absolute_estimate(self.model, self._state)

    @property
    def disturbance_estimate_N(self):
        """Contact-force deviation estimate d (N) of the augmented model, or None for the 6-state model."""
        if self.model.state_size == self.model.estimate_size:
            return None
        return float(self._state.x[self.model.estimate_size])


def static_operating_point(pantograph, catenary_stiffness_N_per_m, uplift_force_N, wire_height_m=0.0):
    """Static displacements [x1, ..., xn] of the masses pressed by F_l against a spring k_bar.

    Solves (K_p + k_bar e1 e1^T) x = k_bar h e1 + F_l e_n (Eq. 2 at rest, catenary spring of Eq. 10
    about the wire's rest height h), in the plant's coordinates where x = 0 leaves every pantograph
    spring unloaded. Give the plant's own values through ``operating_point`` when its origin differs.
    """
    k_bar = require_range('catenary_stiffness', catenary_stiffness_N_per_m, 0.0, low_open=True, unit='N/m')
    force = require_range('uplift_force', uplift_force_N, 0.0, unit='N')
    n = pantograph.mass_count
    stiffness = pantograph.stiffness_matrix().copy()
    stiffness[0, 0] += k_bar
    load = np.zeros(n)
    load[0] += k_bar * float(wire_height_m)
    load[-1] += force
    return np.linalg.solve(stiffness, load)


def pantograph_filter_model(pantograph, dt, catenary_stiffness_N_per_m, *, uplift_force_N, operating_point=None,
                            process_variance=DEFAULT_PROCESS_VARIANCE,
                            measurement_variance_m2=DEFAULT_MEASUREMENT_VARIANCE_M2,
                            initial_variance=DEFAULT_INITIAL_VARIANCE, alpha=DEFAULT_ALPHA,
                            disturbance_variance_N2=DEFAULT_DISTURBANCE_VARIANCE_N2,
                            initial_disturbance_variance_N2=None):
    """Build the :class:`FadingKalmanModel` of a pantograph (any number of masses).

    Parameters
    ----------
    pantograph : PantographParameters
        ``load_pantograph('dsa380')``; state [x1, x1', ..., xn, xn'].
    dt : float
        Control period in s (the ZOH step of A_d, B_d).
    catenary_stiffness_N_per_m : float
        k_bar of the spring model (the span mean of the stiffness fit).
    uplift_force_N : float
        Static uplift F_l(v) on the last mass, fixes the operating point.
    operating_point : sequence of float, optional
        Mass displacements at the operating point in the plant's coordinates; default
        :func:`static_operating_point` (wire rest height 0).
    process_variance, measurement_variance_m2, initial_variance : float or sequence
        Q, R, P0 of Sec. IV-A (scalar times I, a diagonal, or a matrix).
    alpha : float
        Forgetting factor of Eq. (19), in [1, 2].
    disturbance_variance_N2 : float
        Random-walk variance per step of the contact-force deviation state; 0 gives the paper's
        2n-state model without that state.
    initial_disturbance_variance_N2 : float, optional
        Prior variance of that state (default: 100 disturbance steps).

    """
    step = require_range('filter.dt', dt, 0.0, 1.0, low_open=True, unit='s')
    n = pantograph.mass_count
    size = 2 * n
    A, B_w, B_u = pantograph.state_space(catenary_stiffness_N_per_m)
    q_d = require_range('filter.disturbance_variance_N2', disturbance_variance_N2, 0.0, unit='N^2')
    augmented = q_d > 0.0
    total = size + 1 if augmented else size
    A_model = np.zeros((total, total))
    A_model[:size, :size] = A
    B_model = np.zeros((total, 1))
    B_model[:size] = B_u
    if augmented:
        A_model[:size, size] = B_w[:, 0]  # d enters as the disturbance w of Eq. 11 (B1 = -1/m1 on x1')
    A_d, B_d = discretize(A_model, B_model, step)
    C_d = np.zeros((n, total))
    C_d[np.arange(n), np.arange(0, size, 2)] = 1.0  # y = the mass displacements (Sec. III-B)
    if operating_point is None:
        positions = static_operating_point(pantograph, catenary_stiffness_N_per_m, uplift_force_N)
    else:
        positions = _as_matrix('filter.operating_point', operating_point, (n,))
    x_op = np.zeros(size)
    x_op[0::2] = positions
    Q = np.zeros((total, total))
    Q[:size, :size] = _as_covariance('filter.process_variance', process_variance, size)
    P0 = np.zeros((total, total))
    P0[:size, :size] = _as_covariance('filter.initial_variance', initial_variance, size)
    if augmented:
        Q[size, size] = q_d
        p_d = 100.0 * q_d if initial_disturbance_variance_N2 is None else require_range(
            'filter.initial_disturbance_variance_N2', initial_disturbance_variance_N2, 0.0, unit='N^2')
        P0[size, size] = p_d
    R = _as_covariance('filter.measurement_variance_m2', measurement_variance_m2, n)
    return FadingKalmanModel(
        A_d=A_d, B_d=B_d, C_d=C_d, Q=Q, R=R, x0=np.zeros(total), P0=P0, alpha=alpha,
        y_op=positions, x_op=x_op, estimate_size=size, dt=step,
        description=(f'{pantograph.name}: Eq. 11 with k_bar={float(catenary_stiffness_N_per_m):g} N/m, '
                     f'F_l={float(uplift_force_N):g} N, dt={step:g} s'
                     + (f', contact-force deviation state q_d={q_d:g} N^2' if augmented else '')))
