"""The control law of the H-infinity controller stage (Zhang et al. 2019, Eqs. 12, 24-25).

    gain = select_gain(settings, pantograph, catenary_stiffness_N_per_m=k_bar)    # synthesised or from a file
    law = ControlLaw(gain, settings, control_dt_s, thresholds=None)
    state = law.initial_state()
    u_k, state = law.command(state, x_hat_k)

At each control instant, with x_hat_k the estimate:

1. u = K (x_hat_k - x_op_k), saturated at u_max (Eq. 24 with the bound of Eq. 8), where x_op is a
   low-pass of the estimated displacements (``washout_cutoff``; see ``actuation``);
2. force washout u <- u - LP(u) (``force_washout_cutoff``), saturated again: the displacement
   washout alone leaves mean(u) at -1.5 to -3.7 N over a 12-span run (the collector's mean height
   drifts slowly along the line), and the mean contact force is F_l + mean(u);
3. with thresholds, Eq. (25) u* = u_h if u > u_s else u_l, decided on u low-passed at
   ``threshold_decision_cutoff`` (0 = the literal Eq. 25: on our estimator's noise it chatters,
   132 switches and a longest hold of 0.07 s in the 280 km/h section; at 4 Hz, 27 switches).

:class:`ControllerSettings` is the one definition of these settings: its fields are the
``controller`` node's parameters and the offline loop's (same names, defaults and bounds).
:func:`select_gain` is the one rule for where K, gamma and the saturation bound come from.
"""
import dataclasses
import math
import typing

import numpy as np

from panto_controller.actuation import DEFAULT_WASHOUT_CUTOFF_HZ, StateFeedbackActuation, ThresholdActuation
from panto_controller.design import DEFAULT_DX_MAX_M, load_gain_yaml
from panto_controller.hinf_lmi import DEFAULT_RHO_N2S, DEFAULT_U_MAX_N, design_controller
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.param_check import check_fields
from panto_msgs_py.param_schema import param_field

#: 0.1 Hz: below the washout of the displacements, so step 1 is not undone, and fast enough that
#: mean(u) over the analysis section of a 12-span run is < 0.5 N.
DEFAULT_FORCE_WASHOUT_CUTOFF_HZ = 0.1
#: 4 Hz: twice the dominant 2 Hz of the paper's control force (Fig. 11), well below the noise.
DEFAULT_THRESHOLD_DECISION_CUTOFF_HZ = 4.0


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """Design weights (Eqs. 8, 22-23) and the law's filters; fields = the controller node's parameters."""

    u_max: float = param_field(DEFAULT_U_MAX_N, 'actuator force bound u_max (Eq. 8): synthesis bound and saturation; '
                                                'with gain_file the file\'s u_max_N is used (the bound its gain was '
                                                'designed for)', 'N', 0.0, 1e5, read_only=True, low_open=True)
    dx_max: float = param_field(DEFAULT_DX_MAX_M, 'bound of |x2 - x1| in the synthesis (Eq. 8)', 'm', 0.0, 1.0,
                                read_only=True, low_open=True)
    rho: float = param_field(DEFAULT_RHO_N2S, 'disturbance energy bound rho of the synthesis (Eqs. 22-23)', 'N^2 s',
                             0.0, 1e9, read_only=True, low_open=True)
    washout_cutoff: float = param_field(DEFAULT_WASHOUT_CUTOFF_HZ, 'cutoff of the displacement washout x_op', 'Hz',
                                        0.0, 5.0, read_only=True)
    force_washout_cutoff: float = param_field(DEFAULT_FORCE_WASHOUT_CUTOFF_HZ, 'cutoff of the force washout '
                                              'u <- u - LP(u), which keeps the mean contact force at F_l; 0 = off',
                                              'Hz', 0.0, 5.0, read_only=True)
    threshold_decision_cutoff: float = param_field(DEFAULT_THRESHOLD_DECISION_CUTOFF_HZ, 'Eq. (25) decides on u '
                                                   'low-passed at this cutoff (against chatter on estimator noise); '
                                                   '0 = the literal Eq. (25)', 'Hz', 0.0, 100.0, read_only=True)

    def __post_init__(self):
        check_fields(self)


@dataclasses.dataclass(frozen=True)
class Gain:
    """A state-feedback gain u = K (x_hat - x_op) with the bound it is applied under."""

    K: tuple
    gamma: float
    u_max_N: float
    source: str                      # 'synthesis' or the gain file's path
    design: typing.Any = None        # the HinfDesign when synthesised here


def select_gain(settings, pantograph, *, catenary_stiffness_N_per_m, gain_file=''):
    """The gain of the stock controller: read from ``gain_file``, else synthesised on k_bar.

    With a file, its K, gamma and u_max_N are used: the LMIs guarantee the bounds of Eq. (8) only
    for the u_max the gain was designed with. The file's gain count must fit the pantograph.
    """
    if gain_file:
        stored = load_gain_yaml(gain_file)
        if len(stored.K) != 2 * pantograph.mass_count:
            raise PantoInputError(f'gain_file={str(gain_file)!r} has {len(stored.K)} gains; pantograph '
                                  f'{pantograph.name} needs {2 * pantograph.mass_count}')
        return Gain(K=tuple(stored.K), gamma=float(stored.gamma), u_max_N=float(stored.u_max_N),
                    source=str(gain_file))
    k_bar = require_range('catenary_stiffness', catenary_stiffness_N_per_m, 0.0, 1e6, low_open=True, unit='N/m')
    design = design_controller(pantograph, k_bar, u_max=settings.u_max, dx_max=settings.dx_max, rho=settings.rho)
    return Gain(K=tuple(float(v) for v in np.ravel(design.K)), gamma=float(design.gamma),
                u_max_N=float(settings.u_max), source='synthesis', design=design)


class ControlLawState(typing.NamedTuple):
    """What the law carries from one control instant to the next."""

    washout: typing.Any              # actuation.WashoutState, None before the first estimate
    force_bias_N: float              # LP(u) of the force washout
    decision_N: typing.Any           # Eq. (25) decision signal, None before the first command


class ControlLaw:
    """u_k = threshold(sat(sat(K (x_hat_k - x_op_k)) - LP(u))) at the control period; see the module notes."""

    def __init__(self, gain, settings, control_dt_s, thresholds=None):
        self.dt = require_range('control_dt', control_dt_s, 0.0, 1.0, low_open=True, unit='s')
        self.u_max_N = float(gain.u_max_N)
        self.feedback = StateFeedbackActuation(K=tuple(gain.K), u_max_N=self.u_max_N,
                                               washout_cutoff_Hz=settings.washout_cutoff)
        self.threshold = ThresholdActuation(*thresholds) if thresholds is not None else None
        self._force_blend = 1.0 - math.exp(-2.0 * math.pi * settings.force_washout_cutoff * self.dt)
        cutoff = settings.threshold_decision_cutoff
        self._decision_blend = 1.0 - math.exp(-2.0 * math.pi * cutoff * self.dt) if cutoff > 0 else 1.0

    @property
    def passive_force_N(self):
        """The force of the passive pantograph under this law: 0 N, or u_l with Eq. (25) (it can only apply u_h or u_l)."""
        return self.threshold.u_l if self.threshold is not None else 0.0

    def initial_state(self):
        return ControlLawState(washout=None, force_bias_N=0.0, decision_N=None)

    def command(self, state, estimate):
        """Return (u_k in N, the next state) for the estimate x_hat_k = [x1, x1', ..., xn, xn']."""
        washout = state.washout if state.washout is not None else self.feedback.initial_state(estimate)
        force, washout = self.feedback.step(washout, estimate, self.dt)
        return self._process(washout, state, force)

    def process(self, state, force):
        """Steps 2-3 on a saturated feedback force: the force washout, saturation and Eq. (25)."""
        return self._process(state.washout, state, force)

    def _process(self, washout, state, force):
        # Force washout (strictly causal, exact ZOH low-pass of u): zero-mean u keeps the mean force F_l.
        bias = state.force_bias_N
        corrected = force - bias
        force_bias = bias + self._force_blend * (force - bias)
        force = min(max(corrected, -self.u_max_N), self.u_max_N)
        if self.threshold is None:
            return force, ControlLawState(washout, force_bias, None)
        decision = force if state.decision_N is None else state.decision_N + self._decision_blend * (
            force - state.decision_N)
        return self.threshold.apply(decision), ControlLawState(washout, force_bias, decision)
