"""The built-in controllers (plug-ins of ``panto_controller.plugin``), each with a stated tuning rule.

Every tuning rule below uses only the design data every controller gets (the pantograph, k_bar,
u_max, dx_max, the washout cutoffs of :class:`~panto_controller.control_law.ControllerSettings`);
none was tuned on the simulation it is judged on. The state-feedback ones (``hinf``, ``hinf-paper``,
``lqr``, ``scheduled``) run through :class:`~panto_controller.control_law.ControlLaw`'s washouts,
saturation and Eq. (25); ``pid`` and ``skyhook`` saturate at u_max.
"""
import functools
import math

import numpy as np
import scipy.linalg

from panto_controller.actuation import StateFeedbackActuation
from panto_controller.control_law import ControlLaw, Gain, select_gain
from panto_controller.hinf_lmi import paper_gain
from panto_msgs_py.errors import PantoInputError

#: Gain-scheduling grid of ``scheduled``: H-infinity designs at this many stiffnesses across k(s).
SCHEDULE_POINTS = 5
#: ``scheduled`` falls back to the one k_bar design when k(s) varies by less than this share of k_bar.
SCHEDULE_CONSTANT_TOLERANCE = 0.01
#: ``skyhook``: damping ratio added to the pantograph bouncing on the catenary spring.
SKYHOOK_DAMPING_RATIO = 0.7
#: ``pid``: the derivative acts up to the EN 50318 band edge of the contact force.
PID_DERIVATIVE_BAND_HZ = 20.0


@functools.lru_cache(maxsize=64)
def _hinf_gain(settings, pantograph, k):
    """The H-infinity gain at stiffness ``k`` (cached: every run of a campaign schedules the same grid)."""
    return select_gain(settings, pantograph, catenary_stiffness_N_per_m=k).K


def _clip(force, bound):
    return min(max(force, -bound), bound)


class PassiveController:
    """``passive``: u = 0 (the sensors and the estimator still run)."""

    def __init__(self, context):
        pass

    def reset(self):
        pass

    def command(self, observation):
        return 0.0


class _StateFeedback:
    """u_k = ControlLaw(K)(x_hat_k): washouts, saturation at u_max, Eq. (25) (control_law module notes)."""

    supports_thresholds = True

    def __init__(self, context, gain):
        self.gain = gain
        self.law = ControlLaw(gain, context.settings, context.control_dt_s, thresholds=context.thresholds_N)
        self.passive_force_N = self.law.passive_force_N

    def reset(self):
        self.state = self.law.initial_state()

    def command(self, observation):
        force, self.state = self.law.command(self.state, observation.state)
        return force


class HinfController(_StateFeedback):
    """``hinf``, the default: the paper's multi-objective H-infinity design, u = K (x_hat - x_op).

    K minimises ||T_z1w||_inf under Eqs. (21)-(23) on the design model of Eq. (11) at k_bar with
    the bounds u_max, dx_max, rho (``hinf_lmi``), or is read from ``gain_file`` / ``gain_K``: the
    stock gain of the run (``context.gain``), so the default runs the numbers of the stock law.
    """

    def __init__(self, context):
        if context.gain is None:
            raise PantoInputError('controller=hinf needs the stock gain (context.gain)')
        super().__init__(context, context.gain)


class HinfPaperController(_StateFeedback):
    """``hinf-paper``: u = K_paper (x_hat - x_op), the gain printed in Sec. IV-B (``hinf_lmi.paper_gain``)."""

    def __init__(self, context):
        if context.pantograph.mass_count != 3:
            raise PantoInputError(f'controller=hinf-paper: the printed K is for 3 masses, {context.pantograph.name} '
                                  f'has {context.pantograph.mass_count}')
        super().__init__(context, Gain(K=tuple(float(v) for v in paper_gain()), gamma=float('nan'),
                                       u_max_N=float(context.settings.u_max), source='paper'))


def lqr_weights(model, u_max_N):
    """Bryson's rule on the outputs of Eq. (11): (Q, R).

    Q = C3^T C3 + C1^T C1 / a_max^2, R = 1 / u_max^2, where C3 = [-1, 0, 1, 0, ...] / dx_max already
    scales x2 - x1 by its bound (Eq. 8) and a_max = u_max / m1 is the collector acceleration the
    actuator bound stands for (u_max on the collector mass m1). The acceleration z1 = C1 x + D11 w
    has no u in it (D12 = 0), so there is no cross term.
    """
    a_max = u_max_N / model_mass1(model)
    Q = model.C3.T @ model.C3 + model.C1.T @ model.C1 / a_max ** 2
    R = np.array([[1.0 / u_max_N ** 2]])
    return Q, R


def model_mass1(model):
    """m1 from B1 = [0, -1/m1, 0, ...]^T of the design model."""
    return -1.0 / float(model.B1[1, 0])


def lqr_gain(model, u_max_N):
    """(K, P) of the continuous LQR on (A, B2): A^T P + P A - P B2 R^-1 B2^T P + Q = 0, u = K x, K = -R^-1 B2^T P."""
    Q, R = lqr_weights(model, u_max_N)
    P = scipy.linalg.solve_continuous_are(model.A, model.B2, Q, R)
    K = -np.linalg.solve(R, model.B2.T @ P)
    return K.ravel(), P


class LqrController(_StateFeedback):
    """``lqr``: u = K_lqr (x_hat - x_op) with K_lqr of :func:`lqr_gain` on the same design model as ``hinf``.

    Weights by Bryson's rule from the same u_max and dx_max (:func:`lqr_weights`); rho has no
    role in an LQR (it bounds a disturbance energy the LQR does not see).
    """

    def __init__(self, context):
        K, _ = lqr_gain(context.design_model, float(context.settings.u_max))
        super().__init__(context, Gain(K=tuple(float(v) for v in K), gamma=float('nan'),
                                       u_max_N=float(context.settings.u_max), source='lqr'))


class DiscretePID:
    """Parallel discrete PID on an error e_k, rectangular integral and backward difference:

        u_k = -(Kp e_k + Ki dt sum_{j<=k} e_j + Kd (e_k - e_{k-1}) / dt),   e_{-1} = e_0,

    saturated at u_max; the integral stops while the output is saturated (anti-windup).
    """

    def __init__(self, kp, ki, kd, dt, u_max_N):
        self.kp, self.ki, self.kd, self.dt, self.u_max_N = float(kp), float(ki), float(kd), float(dt), float(u_max_N)
        self.reset()

    def reset(self):
        self.integral = 0.0
        self.previous = None

    def step(self, error):
        previous = error if self.previous is None else self.previous
        integral = self.integral + error * self.dt
        raw = -(self.kp * error + self.ki * integral + self.kd * (error - previous) / self.dt)
        force = _clip(raw, self.u_max_N)
        if force == raw:
            self.integral = integral
        self.previous = error
        return force


class PidController:
    """``pid`` on the estimated contact-force deviation e = F_hat - F_l (F_l the static uplift).

    Tuning rule: Kp = 1 (the actuator force reaches the collector quasi-statically with gain 1, so
    Kp = 1 halves slow force deviations), Ki = Kp 2 pi f_w with f_w = ``washout_cutoff`` (the
    integral corner where the state feedback's washout is: below it the mean force is held at F_l),
    Kd = Kp / (2 pi 20 Hz) (the derivative takes over at the EN 50318 band edge).
    """

    def __init__(self, context):
        settings = context.settings
        self.uplift_force_N = float(context.uplift_force_N)
        self.pid = DiscretePID(1.0, 2.0 * math.pi * settings.washout_cutoff, 1.0 / (2.0 * math.pi * PID_DERIVATIVE_BAND_HZ),
                               context.control_dt_s, settings.u_max)

    def reset(self):
        self.pid.reset()

    def command(self, observation):
        return self.pid.step(observation.contact_force_N - self.uplift_force_N)


def skyhook_damping(pantograph, catenary_stiffness_N_per_m, damping_ratio=SKYHOOK_DAMPING_RATIO):
    """c = 2 zeta sqrt(k_bar M), M the total pantograph mass: the bounce of the whole pantograph on
    the catenary spring k_bar (the 1-2 Hz mode the span passing excites) gets damping ratio zeta."""
    return 2.0 * damping_ratio * math.sqrt(catenary_stiffness_N_per_m * float(np.sum(pantograph.masses_kg)))


class SkyhookController:
    """``skyhook``: u = -c x1_hat' (collector velocity damping), saturated at u_max; c of :func:`skyhook_damping`."""

    def __init__(self, context):
        if not math.isfinite(context.catenary_stiffness_N_per_m):
            raise PantoInputError('controller=skyhook needs k_bar (catenary_stiffness) for its damping rule')
        self.c = skyhook_damping(context.pantograph, context.catenary_stiffness_N_per_m)
        self.u_max_N = float(context.settings.u_max)

    def reset(self):
        pass

    def command(self, observation):
        return _clip(-self.c * float(observation.state[1]), self.u_max_N)


class ScheduledHinfController:
    """``scheduled``: H-infinity gain scheduled on the stiffness ahead, k(s) of Eq. (9) at s = start + v t.

    The catenary stiffness along the line is known in advance (the stiffness fit); the paper's
    design uses its span mean k_bar only. Here K(s) interpolates linearly, in k, between the
    H-infinity designs (same u_max, dx_max, rho) at SCHEDULE_POINTS stiffnesses spanning
    [min k, max k] of the fit, and u = sat(K(s) (x_hat - x_op)) runs through the same displacement
    washout, force washout and saturation as ``hinf``. Frozen-parameter scheduling: no guarantee
    for the time-varying loop. When the fit is unknown or k(s) varies by less than 1 % of k_bar,
    it is ``hinf`` exactly.
    """

    supports_thresholds = True

    def __init__(self, context):
        fit = context.stiffness_fit
        self.fixed = None
        if fit is None or not math.isfinite(context.start_position_m):
            self.fixed = HinfController(context)
        else:
            grid_s = np.linspace(0.0, fit.span_m, 481)
            k_s = fit.evaluate(grid_s)
            low, high = float(np.min(k_s)), float(np.max(k_s))
            if high - low < SCHEDULE_CONSTANT_TOLERANCE * context.catenary_stiffness_N_per_m:
                self.fixed = HinfController(context)
        if self.fixed is not None:
            self.passive_force_N = self.fixed.passive_force_N
            return
        self.fit = fit
        self.stiffnesses = np.linspace(low, high, SCHEDULE_POINTS)
        settings = context.settings
        self.gains = np.array([_hinf_gain(settings, context.pantograph, float(k)) for k in self.stiffnesses])
        self.feedback = StateFeedbackActuation(K=tuple(self.gains[0]), u_max_N=settings.u_max,
                                               washout_cutoff_Hz=settings.washout_cutoff)
        # the force washout and Eq. (25) of ControlLaw, on the scheduled force
        self.law = ControlLaw(Gain(K=tuple(self.gains[0]), gamma=float('nan'), u_max_N=settings.u_max,
                                   source='scheduled'), settings, context.control_dt_s, thresholds=context.thresholds_N)
        self.passive_force_N = self.law.passive_force_N
        self.dt = context.control_dt_s

    def gain_at(self, position_m):
        """K(s) at ``position_m`` along the line."""
        k = min(max(self.fit.evaluate(position_m), self.stiffnesses[0]), self.stiffnesses[-1])
        return np.array([np.interp(k, self.stiffnesses, self.gains[:, j]) for j in range(self.gains.shape[1])])

    def reset(self):
        if self.fixed is not None:
            self.fixed.reset()
            return
        self.washout = None
        self.law_state = self.law.initial_state()

    def command(self, observation):
        if self.fixed is not None:
            return self.fixed.command(observation)
        x_hat = np.asarray(observation.state, dtype=float)
        washout = self.washout if self.washout is not None else self.feedback.initial_state(x_hat)
        deviation = x_hat.copy()
        deviation[0::2] -= np.asarray(washout.operating_point_m)
        raw = float(np.dot(self.gain_at(observation.position_m), deviation))
        _, self.washout = self.feedback.step(washout, x_hat, self.dt)      # x_op_{k+1}, as ControlLaw does
        force, self.law_state = self.law.process(self.law_state, _clip(raw, self.feedback.u_max_N))
        return force


BUILTINS = {'passive': PassiveController, 'hinf': HinfController, 'hinf-paper': HinfPaperController,
            'lqr': LqrController, 'pid': PidController, 'skyhook': SkyhookController,
            'scheduled': ScheduledHinfController}
