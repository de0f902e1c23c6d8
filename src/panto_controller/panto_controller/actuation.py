"""From the state estimate to the actuator force (Zhang et al. 2019, Eqs. 12, 24-25).

* :class:`StateFeedbackActuation`: u = K (x_hat - x_op), saturated at u_max (Eq. 24 with the
  bound of Eq. 8). The paper does not say about which point the feedback acts. The mean contact
  force equals the uplift plus the mean of u (the pantograph's static spring k3 ~ 0.1 N/m carries
  almost nothing), so Sec. IV-B's "the mean value remains unchanged" needs mean(u) ~ 0. Feeding
  back absolute displacements would add K_x * x_static, tens of newtons. We therefore wash out the
  displacements: x_op is a first-order low-pass of the estimated displacements with cutoff
  ``washout_cutoff_Hz`` (default 0.3 Hz, see DEFAULT_WASHOUT_CUTOFF_HZ). Velocities are fed back
  directly. In steady state x - x_op has zero mean, so mean(u) -> 0.
* :class:`ThresholdActuation`, Eq. (25): u* = u_h if u > u_s else u_l, thresholds from an
  unprocessed run by :func:`derive_thresholds`.

Every object holds parameters only; the state is passed in and returned (Drake style).
"""
import dataclasses
import math

import numpy as np

from panto_msgs_py.errors import PantoInputError, require_range

#: 0.3 Hz: a third of a decade below the span passing v/L = 1.6-2.1 Hz of 280-360 km/h on 48 m
#: spans (there the high-pass x - x_op has a gain of 0.98-0.99 and a phase lead of 8-11 degrees), and
#: fast enough that the start transient is gone by the analysis section, so the section's mean
#: force stays within 1 N of the passive one (0.15 Hz leaves -1.8 N at 280 km/h).
DEFAULT_WASHOUT_CUTOFF_HZ = 0.3


@dataclasses.dataclass(frozen=True)
class WashoutState:
    """x_op: the low-passed displacements [x1, ..., xn] in m."""

    operating_point_m: tuple


@dataclasses.dataclass(frozen=True)
class StateFeedbackActuation:
    """u = sat_{u_max}(K (x_hat - x_op)) on the last mass; x_op washes out the displacements.

    Parameters
    ----------
    K : sequence of float
        2n gains for [x1, x1', ..., xn, xn'] (N/m, N s/m); u > 0 upward.
    u_max_N : float
        Saturation bound in N, > 0.
    washout_cutoff_Hz : float
        Cutoff of the displacement low-pass in Hz, in [0, 5]; 0 freezes x_op at its initial value.

    """

    K: tuple
    u_max_N: float
    washout_cutoff_Hz: float = DEFAULT_WASHOUT_CUTOFF_HZ

    def __post_init__(self):
        gains = np.atleast_1d(np.asarray(self.K, dtype=object)).ravel()
        if gains.size == 0 or gains.size % 2:
            raise PantoInputError(f'actuation.K has {gains.size} entries; it needs 2n (x1, x1_dot, ..., xn, xn_dot)')
        object.__setattr__(self, 'K', tuple(require_range(f'actuation.K[{i}]', g) for i, g in enumerate(gains)))
        object.__setattr__(self, 'u_max_N', require_range('actuation.u_max', self.u_max_N, 0.0, 1e5, low_open=True, unit='N'))
        object.__setattr__(self, 'washout_cutoff_Hz',
                           require_range('actuation.washout_cutoff', self.washout_cutoff_Hz, 0.0, 5.0, unit='Hz'))
        # derived once (the per-step path runs at 1 kHz): the gains as an array, the last (dt, blend)
        object.__setattr__(self, '_gains', np.array(self.K, dtype=float))
        object.__setattr__(self, '_blend_for', {})

    @property
    def mass_count(self):
        return len(self.K) // 2

    def initial_state(self, operating_point_m):
        """Start x_op at the given displacements (e.g. the first estimate), so u starts without a kick."""
        point = np.asarray(operating_point_m, dtype=float).ravel()
        if point.size == 2 * self.mass_count:
            point = point[0::2]
        if point.size != self.mass_count or not np.all(np.isfinite(point)):
            raise PantoInputError(
                f'actuation: operating_point_m needs {self.mass_count} finite displacements (or a full state), got {point.size}')
        return WashoutState(operating_point_m=tuple(float(v) for v in point))

    def unsaturated_force(self, state, x_hat):
        """K (x_hat - x_op) in N before saturation."""
        return self._force(state.operating_point_m, self._check_state(x_hat))

    def _force(self, operating_point, values):
        # x_hat - x_op on the displacements, entry by entry in Python floats (the same IEEE differences
        # as numpy's), then one BLAS dot product with K (the sum in the order np.dot has always used)
        deviation = list(values)
        for i, point in enumerate(operating_point):
            deviation[2 * i] -= point
        return float(np.dot(self._gains, deviation))

    def _blend(self, dt):
        # x_op_{k+1} = x_op_k + (1 - e^{-2 pi f_c dt}) (x_hat_k - x_op_k): exact ZOH of tau x_op' = x - x_op.
        blend = self._blend_for.get(dt)
        if blend is None:
            step = require_range('actuation.dt', dt, 0.0, 1.0, low_open=True, unit='s')
            blend = self._blend_for[dt] = 1.0 - math.exp(-2.0 * math.pi * self.washout_cutoff_Hz * step)
        return blend

    def step(self, state, x_hat, dt):
        """Return (u, new_state): u from x_op_k (strictly causal low-pass), then x_op_{k+1}."""
        blend = self._blend_for.get(dt)
        if blend is None:
            blend = self._blend(dt)
        values = self._check_state(x_hat)
        previous = state.operating_point_m
        raw = self._force(previous, values)
        u = min(max(raw, -self.u_max_N), self.u_max_N)                    # |u| <= u_max (Eq. 8, z2)
        # x_op_{k+1} = x_op_k + blend (x_k - x_op_k) per displacement (Python floats: a handful of scalars)
        updated = tuple(point + blend * (x - point) for point, x in zip(previous, values[0::2]))
        return u, WashoutState(operating_point_m=updated)

    def _check_state(self, x_hat):
        """x_hat as a list of floats: it comes from the estimator, in the graph from a message (checked here)."""
        array = np.asarray(x_hat, dtype=float)
        values = (array if array.ndim == 1 else array.ravel()).tolist()
        if len(values) != len(self.K) or not all(map(math.isfinite, values)):
            raise PantoInputError(f'actuation: x_hat needs {len(self.K)} finite entries, got {len(values)}')
        return values


def derive_thresholds(u_history):
    """(u_s, u_h, u_l) of Eq. (25) from an unprocessed force history (N).

    Rule: u_s = median(u); u_h = mean of u over the samples above u_s; u_l = mean over the samples
    at or below it. Applied to the same history, u* then has exactly the mean of u (the two means
    are weighted by the counts of their samples), so the mean contact force is preserved; the paper
    says only that the constants "can be obtained from the control force before pre-processing".
    With a washed-out u (mean ~ 0) u_l is negative, not "positive" as the paper states.
    """
    u = np.asarray(u_history, dtype=float).ravel()
    if u.size < 2 or not np.all(np.isfinite(u)):
        raise PantoInputError(f'derive_thresholds: u_history needs >= 2 finite samples, got {u.size}')
    u_s = float(np.median(u))
    above = u[u > u_s]
    below = u[u <= u_s]
    u_h = float(np.mean(above)) if above.size else u_s
    u_l = float(np.mean(below))
    return u_s, u_h, u_l


@dataclasses.dataclass(frozen=True)
class ThresholdActuation:
    """Eq. (25): u* = u_h if u > u_s, else u_l (N)."""

    u_s: float
    u_h: float
    u_l: float

    def __post_init__(self):
        for name in ('u_s', 'u_h', 'u_l'):
            object.__setattr__(self, name, require_range(f'threshold.{name}', getattr(self, name), unit='N'))
        if self.u_h < self.u_l:
            raise PantoInputError(f'threshold.u_h={self.u_h:g} N must be >= threshold.u_l={self.u_l:g} N')

    @classmethod
    def from_history(cls, u_history):
        return cls(*derive_thresholds(u_history))

    def apply(self, u):
        """u* for a force or an array of forces (stateless)."""
        if isinstance(u, float):                  # one force per control instant: no array round trip
            return self.u_h if u > self.u_s else self.u_l
        values = np.where(np.asarray(u, dtype=float) > self.u_s, self.u_h, self.u_l)
        return float(values) if np.ndim(u) == 0 else values
