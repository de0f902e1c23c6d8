"""Robust measurement update: per-channel chi-square innovation gating and missing channels.

The filter of Eqs. (13)-(20) trusts every y_k. A sensor that drops out (NaN channel, or a lost
``sensors/displacement`` message) or returns an outlier would corrupt x_hat. Here, after the
prediction (Eqs. 14/19):

* a channel whose sample is NaN is *missing*: it is left out of the update;
* with gating on, a channel i whose normalised innovation e_i^2 / S_ii exceeds the threshold is
  *gated* (rejected): under the filter's own model e_i ~ N(0, S_ii), so e_i^2/S_ii ~ chi2(1), and
  the default threshold 10.83 is its 99.9 % quantile (one false rejection per 1000 healthy samples);
* the update (Eqs. 16/17/20, Joseph form) runs on the accepted channels only; with none accepted
  the step is predict-only (x_{k|k} = x_{k|k-1}, P_{k|k} = P_{k|k-1}).

The per-channel test uses the diagonal of S (scalar tests, as the channels are separate sensors
with diagonal R); the normalised innovation squared of the accepted channels (NIS) is kept for a
supervisor.
"""
import dataclasses

import numpy as np

from panto_estimator.fading_kalman import cached_identity, solve_dgesv

#: 99.9 % quantile of chi2(1): scipy.stats.chi2.ppf(0.999, 1) = 10.8276
DEFAULT_GATE_THRESHOLD = 10.83


@dataclasses.dataclass(frozen=True)
class RobustUpdate:
    """One robust update: the posterior and what happened to each channel."""

    x: np.ndarray
    P: np.ndarray
    gated: int                   # channels rejected by the gate at this step
    missing: int                 # channels without a sample at this step
    nis: float                   # normalised innovation squared of the accepted channels (0 if none)


def robust_update(x_prior, P_prior, y, C_d, R, y_op, gate_threshold=None):
    """The posterior from the prior and y (NaN = missing); ``gate_threshold`` None = no gating."""
    y = np.asarray(y, dtype=float)
    present = np.isfinite(y)
    missing = int(np.count_nonzero(~present))
    innovation = np.where(present, y, 0.0) - y_op - np.dot(C_d, x_prior)
    accepted = present
    gated = 0
    if gate_threshold is not None:
        S_diag = np.einsum('ij,jk,ik->i', C_d, P_prior, C_d) + np.diag(R)      # the gate's S_ii only
        normalised = innovation ** 2 / S_diag
        reject = present & (normalised > gate_threshold)
        gated = int(np.count_nonzero(reject))
        accepted = present & ~reject
    if gated + missing == y.size:
        return RobustUpdate(x=x_prior.copy(), P=P_prior.copy(), gated=gated, missing=missing, nis=0.0)
    if gated + missing == 0:                                  # every channel: the same arrays, no selection
        C, R_a, e = C_d, R, innovation
    else:
        C = C_d[accepted]
        R_a = R[np.ix_(accepted, accepted)]
        e = innovation[accepted]
    # the products, the solve (LAPACK dgesv) and I as in fading_kalman.update_covariance: the same numbers
    CP = np.dot(C, P_prior)
    S = np.dot(CP, C.T)
    S += R_a                                                  # Eq. (16) on the accepted channels
    gain = solve_dgesv(S, CP).T                               # K = P C^T S^-1                       (Eq. 16)
    I_KC = cached_identity(P_prior.shape[0]) - np.dot(gain, C)
    P = np.dot(np.dot(I_KC, P_prior), I_KC.T)
    P += np.dot(np.dot(gain, R_a), gain.T)                    # Joseph form                          (Eq. 20)
    P = P + P.T
    P *= 0.5
    x = x_prior + np.dot(gain, e)                             #                                      (Eq. 17)
    return RobustUpdate(x=x, P=P, gated=gated, missing=missing, nis=float(np.dot(e, solve_dgesv(S, e))))
