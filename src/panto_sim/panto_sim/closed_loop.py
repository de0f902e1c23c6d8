"""The closed loop composed directly, without ROS: sensors -> estimator -> controller -> plant.

Each stage here is what one ROS node wraps (``sensor_node``, ``estimator_node``,
``controller_node``), with the same inputs in the same order, so a lock-step run of the graph and
:func:`run_closed_loop` give the same trace (the golden property, tests/test_graph.py).

At control step k (plant step k * m, m = ``control_period_steps``):
    y_k     = C x_k + v_k                        (DisplacementSensors, seeded)
    x_hat_k = filter(y_k, u_{k-1})               (fading Kalman filter, Eqs. 13-20)
    u_k     = sat(K (x_hat_k - x_op_k)), thresholded by Eq. (25) when asked
and u_k is held on the last mass over the next m plant steps. With ``control`` off the sensors and
the estimator still run (so estimator accuracy can be judged) but u = 0: the passive pantograph.

Operating point: the plant's pantograph coordinates are displacements from the static equilibrium
in which the uplift F_l presses the collector on the static catenary at the start position, so the
filter's operating point is 0 there; the controller's washout tracks the slow drift of the mean
height along the line (see panto_controller.actuation) so the mean contact force stays F_l.
"""
import dataclasses
import math

import numpy as np

from panto_msgs_py.errors import PantoInputError, require_range

DEFAULT_SEED = 0


@dataclasses.dataclass(frozen=True)
class LoopSettings:
    """Everything the estimator, controller and sensors need besides the plant itself."""

    catenary_stiffness_N_per_m: float
    K: tuple = ()
    gamma: float = float('nan')
    control: bool = True
    threshold: bool = False
    thresholds_N: tuple = ()                 # (u_s, u_h, u_l) of Eq. (25)
    u_max_N: float = 100.0
    # 0.3 Hz: a third of a decade below the 1.6-2.1 Hz span passing of 280-360 km/h on 48 m spans,
    # fast enough that the start transient is gone by the analysis section, so the section's mean
    # force stays within 1 N of the passive one (0.15 Hz leaves -1.8 N at 280 km/h).
    washout_cutoff_Hz: float = 0.3
    # The displacement washout alone leaves mean(u) at -1.5 to -3.7 N over a 12-span run (the collector's
    # mean height drifts slowly along the line), and the mean contact force is F_l + mean(u). A second,
    # slower washout on the force itself removes what is left: u <- u - LP(u), cutoff below.
    force_washout_cutoff_Hz: float = 0.1
    # Eq. (25) switches on u > u_s. The paper's u is smooth (dominant 2 Hz); ours also carries the
    # estimator's noise, which makes a literal threshold chatter (132 switches and a longest hold of
    # 0.07 s in the 280 km/h section). Deciding on u low-passed at this cutoff (0 = the literal Eq. 25)
    # gives 27 switches and a larger reduction (32 % against 28 %); the levels u_h, u_l are unchanged.
    threshold_decision_cutoff_Hz: float = 4.0
    control_period_steps: int = 1
    seed: int = DEFAULT_SEED
    sensor_noise_std_m: float = 0.01         # sigma of each displacement sensor; R = sigma^2 (Sec. IV-A)
    filter_alpha: float = 1.01
    filter_process_variance: float = 1e-8
    filter_measurement_variance_m2: float = 1e-4
    filter_initial_variance: float = 1e-6
    filter_disturbance_variance_N2: float = 100.0

    def __post_init__(self):
        require_range('catenary_stiffness', self.catenary_stiffness_N_per_m, 0.0, 1e6, low_open=True, unit='N/m')
        require_range('washout_cutoff', self.washout_cutoff_Hz, 0.0, 5.0, unit='Hz')
        require_range('force_washout_cutoff', self.force_washout_cutoff_Hz, 0.0, 5.0, unit='Hz')
        require_range('threshold_decision_cutoff', self.threshold_decision_cutoff_Hz, 0.0, 100.0, unit='Hz')
        require_range('u_max', self.u_max_N, 0.0, 1e5, low_open=True, unit='N')
        require_range('sensor_noise_std', self.sensor_noise_std_m, 0.0, 1.0, unit='m')
        if self.control and len(self.K) == 0:
            raise PantoInputError('control is on but no gain K was given')
        if self.threshold and len(self.thresholds_N) != 3:
            raise PantoInputError('threshold is on but thresholds (u_s, u_h, u_l) were not given')
        if isinstance(self.control_period_steps, bool) or int(self.control_period_steps) != self.control_period_steps \
                or not 1 <= self.control_period_steps <= 1000:
            raise PantoInputError(f'control_period_steps={self.control_period_steps!r} must be a whole number in [1, 1000]')
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or not 0 <= self.seed < 2 ** 63:
            raise PantoInputError(f'seed={self.seed!r} must be a whole number in [0, 2^63)')

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


def sensor_rng(seed):
    """The sensor noise generator of a run: first child of SeedSequence(seed) (one per consumer)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(1)[0])


class SensorStage:
    """Noisy displacement sensors on every mass (panto_sim.sensors)."""

    def __init__(self, settings, mass_count):
        from panto_sim.sensors import DisplacementSensors
        self.sensors = DisplacementSensors(settings.sensor_noise_std_m, rng=sensor_rng(settings.seed))
        self.mass_count = mass_count

    def measure(self, true_displacements_m):
        return self.sensors.measure(true_displacements_m)

    def prepare(self):
        """Draw the next measurement's noise ahead (the sensors node, between states); same numbers."""
        self.sensors.prepare(self.mass_count)


class EstimatorStage:
    """The fading Kalman filter at the control period, about the plant's static operating point."""

    def __init__(self, settings, pantograph, uplift_force_N, control_dt_s):
        from panto_estimator.fading_kalman import FadingKalmanFilter, pantograph_filter_model
        model = pantograph_filter_model(
            pantograph, control_dt_s, settings.catenary_stiffness_N_per_m, uplift_force_N=uplift_force_N,
            operating_point=np.zeros(pantograph.mass_count), process_variance=settings.filter_process_variance,
            measurement_variance_m2=settings.filter_measurement_variance_m2,
            initial_variance=settings.filter_initial_variance, alpha=settings.filter_alpha,
            disturbance_variance_N2=settings.filter_disturbance_variance_N2)
        self.filter = FadingKalmanFilter(model)

    def step(self, measurement, previous_force_N):
        return self.filter.step(measurement, [previous_force_N])

    def prepare(self, previous_force_N):
        """Predict with u_{k-1} ahead of y_k (the estimator node, while the plant steps); same result."""
        self.filter.predict([previous_force_N])


class ControllerStage:
    """u = sat(K (x_hat - x_op)), optionally thresholded (Eq. 25); u = 0 with control off."""

    def __init__(self, settings, control_dt_s):
        from panto_controller.actuation import StateFeedbackActuation, ThresholdActuation
        self.settings = settings
        self.dt = control_dt_s
        self.feedback = StateFeedbackActuation(K=tuple(settings.K), u_max_N=settings.u_max_N,
                                               washout_cutoff_Hz=settings.washout_cutoff_Hz) if settings.control else None
        self.threshold = ThresholdActuation(*settings.thresholds_N) if settings.control and settings.threshold else None
        self._state = None
        self._force_bias = 0.0
        self._force_blend = 1.0 - math.exp(-2.0 * math.pi * settings.force_washout_cutoff_Hz * control_dt_s)
        cutoff = settings.threshold_decision_cutoff_Hz
        self._decision_blend = 1.0 - math.exp(-2.0 * math.pi * cutoff * control_dt_s) if cutoff > 0 else 1.0
        self._decision = None
        self.last_unprocessed_N = 0.0

    def command(self, estimate):
        if self.feedback is None:
            return 0.0
        if self._state is None:
            self._state = self.feedback.initial_state(estimate)
        force, self._state = self.feedback.step(self._state, estimate, self.dt)
        # Force washout (strictly causal, exact ZOH low-pass of u): zero-mean u keeps the mean force F_l.
        corrected = force - self._force_bias
        self._force_bias += self._force_blend * (force - self._force_bias)
        force = min(max(corrected, -self.settings.u_max_N), self.settings.u_max_N)
        self.last_unprocessed_N = force
        if self.threshold is None:
            return force
        # Eq. (25) on the (optionally low-passed) force: u* = u_h if u > u_s else u_l.
        self._decision = force if self._decision is None else self._decision + self._decision_blend * (force - self._decision)
        return self.threshold.u_h if self._decision > self.threshold.u_s else self.threshold.u_l


class ControlLoop:
    """The three stages in series, called once per plant step by :func:`panto_sim.offline.simulate`."""

    def __init__(self, settings, pantograph, uplift_force_N, plant_dt_s):
        self.settings = settings
        self.period = int(settings.control_period_steps)
        control_dt = plant_dt_s * self.period
        self.sensors = SensorStage(settings, pantograph.mass_count)
        self.estimator = EstimatorStage(settings, pantograph, uplift_force_N, control_dt)
        self.controller = ControllerStage(settings, control_dt)
        self.held_force_N = 0.0
        self.last_estimate = None
        self.last_measurement = None
        self.last_unprocessed_N = 0.0

    def command(self, outputs):
        if outputs.step % self.period:
            return self.held_force_N
        measurement = self.sensors.measure(outputs.pantograph_displacement_m)
        estimate = self.estimator.step(measurement, self.held_force_N)
        force = self.controller.command(estimate)
        self.last_measurement = measurement
        self.last_estimate = estimate
        self.last_unprocessed_N = self.controller.last_unprocessed_N
        self.held_force_N = float(force)
        return self.held_force_N


class ActuatorStage:
    """Optional actuator dynamics between the commanded and the applied force, one call per plant step.

    ``kind``: ``none`` (applied = commanded), ``delay`` (pure delay of ``delay_steps`` plant steps)
    or ``lag`` (first-order lag, time constant ``time_constant_s``). The plant node applies it on the
    plant side; :func:`panto_sim.offline.simulate` takes it as ``actuator=`` (``apply(command)``).
    """

    KINDS = ('none', 'delay', 'lag')

    def __init__(self, kind='none', dt_s=1e-3, delay_steps=0, time_constant_s=0.01):
        from panto_controller.actuation import DelayActuator, FirstOrderLag
        if kind not in self.KINDS:
            raise PantoInputError(f'actuator_model={kind!r} is not allowed: choose one of {", ".join(self.KINDS)}')
        self.kind = kind
        self.dt = dt_s
        self.model = {'none': None, 'delay': lambda: DelayActuator(int(delay_steps)),
                      'lag': lambda: FirstOrderLag(float(time_constant_s))}[kind]
        self.model = self.model() if self.model is not None else None
        self._state = self.model.initial_state(0.0) if self.model is not None else None

    def apply(self, command_N):
        if self.model is None:
            return float(command_N)
        if self.kind == 'delay':
            applied, self._state = self.model.step(self._state, command_N)
        else:
            applied, self._state = self.model.step(self._state, command_N, self.dt)
        return float(applied)


def catenary_stiffness_profile(plant, points=97):
    """Static point-load stiffness along the central span of the plant's own FE line (slack handled)."""
    span = plant.line.span_m
    start = span * (plant.scenario.spans // 2)
    positions = start + np.linspace(0.0, span, points)
    return positions - start, plant.catenary.point_load_stiffness(positions)


def fit_catenary_stiffness(plant, points=97, terms=8):
    """The 8-Gaussian fit of Eq. (9) to the plant's stiffness profile (panto_controller.stiffness_fit)."""
    from panto_controller.stiffness_fit import fit_gaussian_stiffness
    positions, stiffness = catenary_stiffness_profile(plant, points)
    return fit_gaussian_stiffness(positions, stiffness, plant.line.span_m, terms=terms)


def default_catenary_stiffness(plant):
    """k_bar for the control-oriented model: the span mean of the Eq. (9) fit (see panto_controller.design)."""
    return float(fit_catenary_stiffness(plant).mean_stiffness)


def run_closed_loop(plant, settings, model_pantograph=None, **simulate_options):
    """Run the plant closed by the composed loop; returns the RunResult (with estimates).

    ``model_pantograph``: the pantograph the estimator believes in (default: the plant's own);
    the perturbation experiments run a perturbed plant under the nominal estimator and gain.
    """
    from panto_sim.offline import simulate
    loop = ControlLoop(settings, model_pantograph or plant.pantograph, plant.uplift_force_N, plant.dt)
    result = simulate(plant, control_loop=loop, **simulate_options)
    result.loop = loop
    return result


def rms(values):
    values = np.asarray(values, dtype=float)
    return float(math.sqrt(np.mean(values * values)))
