"""The estimator stage: the fading Kalman filter of Eqs. (13)-(20) in pantograph coordinates.

:class:`EstimatorSettings` is the one definition of the filter's tuning: its fields are the
``estimator`` node's parameters (same names, defaults, units and bounds, through ``param_field``)
and the offline loop's settings. :class:`PantographEstimator` is what both run at every control
instant: ``step(y_k, u_{k-1}) -> x_hat_k``.

The operating point is 0: the plant's pantograph coordinates are displacements from the static
equilibrium in which the uplift F_l presses the collector on the static catenary at the start.
The catenary enters the filter model as the spring k_bar (``catenary_stiffness_N_per_m``), an
input of the stage: design data of the line (``config/stiffness/*.yaml``), never computed here.
"""
import dataclasses

import numpy as np

from panto_estimator.fading_kalman import (DEFAULT_ALPHA, DEFAULT_DISTURBANCE_VARIANCE_N2, DEFAULT_INITIAL_VARIANCE,
                                           DEFAULT_MEASUREMENT_VARIANCE_M2, DEFAULT_PROCESS_VARIANCE,
                                           FadingKalmanFilter, FilterState, all_finite, filter_prior,
                                           pantograph_filter_model, precompute_covariances)
from panto_estimator.gating import DEFAULT_GATE_THRESHOLD, robust_update
from panto_msgs_py.errors import require_range
from panto_msgs_py.param_check import check_fields
from panto_msgs_py.param_schema import param_field


@dataclasses.dataclass(frozen=True)
class EstimatorSettings:
    """Tuning of the fading Kalman filter (Sec. IV-A); bounds are the filter model's own."""

    filter_alpha: float = param_field(DEFAULT_ALPHA, 'fading factor alpha of Eq. (19); 1 = the plain Kalman filter',
                                      '', 1.0, 2.0, read_only=True)
    filter_process_variance: float = param_field(DEFAULT_PROCESS_VARIANCE, 'process noise variance Q per step', '',
                                                 0.0, 1.0, read_only=True)
    filter_measurement_variance: float = param_field(DEFAULT_MEASUREMENT_VARIANCE_M2,
                                                     'measurement noise variance R (sigma^2 of the sensors)', 'm^2',
                                                     0.0, 1.0, read_only=True, low_open=True)
    filter_initial_variance: float = param_field(DEFAULT_INITIAL_VARIANCE, 'initial covariance P0', '', 0.0, 1.0,
                                                 read_only=True)
    filter_disturbance_variance: float = param_field(DEFAULT_DISTURBANCE_VARIANCE_N2,
                                                     'random-walk variance per step of the contact-force deviation '
                                                     'state; 0 = the paper\'s 2n-state filter', 'N^2', 0.0, 1e8,
                                                     read_only=True)
    filter_gating: bool = param_field(False, 'chi-square innovation gating per measurement channel (gating.py); '
                                             'off = the paper\'s filter', read_only=True)
    filter_gate_threshold: float = param_field(DEFAULT_GATE_THRESHOLD, 'gate on e_i^2/S_ii; default the 99.9 % '
                                               'quantile of chi2(1)', '', 1.0, 1e4, read_only=True)

    def __post_init__(self):
        check_fields(self)


def with_load_cell(model, catenary_stiffness_N_per_m, uplift_force_N, variance_N2):
    """``model`` with one more measurement: a load cell on the contact force, y_F = F_l + k_bar x1 + d + v_F.

    The row of C_d is the contact force of the filter model (:attr:`PantographEstimator.contact_force_estimate_N`):
    k_bar on x1 and 1 on the disturbance state d (when the model has it); its y_op is F_l and its
    noise variance ``variance_N2`` (sigma_F^2 of the cell). The measurement then is
    [x1, ..., xn, F] (m, ..., N).
    """
    variance = require_range('load_cell_variance', variance_N2, 0.0, 1e8, low_open=True, unit='N^2')
    row = np.zeros((1, model.state_size))
    row[0, 0] = float(catenary_stiffness_N_per_m)
    if model.state_size > model.estimate_size:
        row[0, model.estimate_size] = 1.0
    size = model.measurement_size
    R = np.zeros((size + 1, size + 1))
    R[:size, :size] = model.R
    R[size, size] = variance
    return dataclasses.replace(model, C_d=np.vstack([model.C_d, row]), R=R,
                               y_op=np.append(model.y_op, float(uplift_force_N)),
                               description=model.description + f', load cell sigma={variance ** 0.5:g} N')


class PantographEstimator:
    """x_hat_k from y_k and u_{k-1} at the control period, about the plant's static operating point."""

    def __init__(self, settings, pantograph, *, uplift_force_N, control_dt_s, catenary_stiffness_N_per_m,
                 load_cell_variance_N2=None):
        model = pantograph_filter_model(
            pantograph, control_dt_s, catenary_stiffness_N_per_m, uplift_force_N=uplift_force_N,
            operating_point=np.zeros(pantograph.mass_count), process_variance=settings.filter_process_variance,
            measurement_variance_m2=settings.filter_measurement_variance,
            initial_variance=settings.filter_initial_variance, alpha=settings.filter_alpha,
            disturbance_variance_N2=settings.filter_disturbance_variance)
        if load_cell_variance_N2 is not None:
            model = with_load_cell(model, catenary_stiffness_N_per_m, uplift_force_N, load_cell_variance_N2)
        self.filter = FadingKalmanFilter(model)
        self.gate_threshold = settings.filter_gate_threshold if settings.filter_gating else None
        self.gated_samples = 0           # channel samples rejected by the gate
        self.missing_samples = 0         # channel samples that were NaN (dropout, lost message)
        self.predict_only_steps = 0      # steps without any accepted channel
        self.last_nis = 0.0
        self.uplift_force_N = float(uplift_force_N)
        self.catenary_stiffness_N_per_m = float(catenary_stiffness_N_per_m)
        # where d sits in x (None: the paper's 2n-state model), for the contact force read at every step
        self._disturbance_index = model.estimate_size if model.state_size > model.estimate_size else None

    def step(self, measurement, previous_force_N):
        """x_hat_k = [x1, x1', ..., xn, xn'] from y_k and the force u_{k-1} applied over the last period.

        A NaN channel is missing (left out of the update, gating.py); with gating on, an implausible
        channel is rejected. Without either, the paper's filter step, unchanged.
        """
        y = np.asarray(measurement, dtype=float)
        if self.gate_threshold is None and all_finite(y):
            return self.filter.step(y, (previous_force_N,))
        model, state = self.filter.model, self.filter.state
        x_prior, P_prior = filter_prior(model, state, (previous_force_N,))
        update = robust_update(x_prior, P_prior, y, model.C_d, model.R, model.y_op, self.gate_threshold)
        self.gated_samples += update.gated
        self.missing_samples += update.missing
        self.predict_only_steps += update.gated + update.missing == y.size
        self.last_nis = update.nis
        self.filter.replace_state(FilterState(x=update.x, P=update.P, step_count=state.step_count + 1))
        return self.filter.estimate

    def robustness_counts(self):
        """Counts for the node summary, /diagnostics and the report (statistics keys)."""
        return {'gated_samples': self.gated_samples, 'missing_samples': self.missing_samples,
                'predict_only_steps': self.predict_only_steps}

    @property
    def contact_force_estimate_N(self):
        """F_hat_k = F_l + k_bar x1 + d of the filter model (N, positive pressing on the wire).

        Eq. (11)'s catenary spring k_bar on the collector carries F_l at the operating point, so in
        deviation coordinates the spring force is F_l + k_bar x1; the disturbance state d (module
        notes of ``fading_kalman``) is the rest of the contact force (0 in the paper's 2n-state model).
        """
        x = self.filter.state.x
        index = self._disturbance_index
        return self.uplift_force_N + self.catenary_stiffness_N_per_m * float(x[0]) + (
            float(x[index]) if index is not None else 0.0)

    def precompute_covariances(self, max_steps):
        """Compute the filter's covariance and gain sequence now, before the loop (fading_kalman module).

        For a real-time loop: the steps then cost the state update alone (Eqs. 14, 17), the same numbers.
        Up to ``max_steps`` steps or until the sequence repeats (3495 steps, 7 MB and 0.1-0.25 s for
        the default DSA380 model; measured). Returns the steps kept.
        """
        return precompute_covariances(self.filter.model, max_steps)

    def prepare(self, previous_force_N):
        """Predict with u_{k-1} before y_k arrives (the node does it while the plant steps); same numbers."""
        self.filter.predict((previous_force_N,))
