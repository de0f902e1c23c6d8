"""The closed loop composed directly, without ROS, and ``run(scenario)``.

Each stage here is what one ROS node wraps (``sensor_node``, ``estimator_node``,
``controller_node``), with the same inputs in the same order, so a lock-step run of the graph and
:func:`run` of the same scenario give the same trace bit for bit (the golden property,
tests/test_graph_inprocess.py).

At control step k (plant step k * m, m = ``control_period_steps``):
    y_k     = x_k + v_k                          (SensorStage, seeded)
    x_hat_k = filter(y_k, u_{k-1})               (PantographEstimator, Eqs. 13-20)
    u_k     = controller(Observation_k)          (the ``controller`` plug-in; default ``hinf``: the stock
                                                  ControlLaw, state feedback, washouts, saturation, Eq. 25)
and u_k is held on the last mass over the next m plant steps. With ``control`` off u = 0: the passive
pantograph, and the sensors and the estimator run only when asked (``run(..., estimator=True)``,
``panto simulate --estimator on``) or recorded (an MCAP file holds the graph's topics): nothing else
uses their output, and they are a third of a passive run's stepping time. The plant sees u = 0 either
way, so the contact force is the same bit for bit; the statistics say the estimator did not run
(``estimator`` False, its counts and RMSE None).
"""
import dataclasses
import sys
import typing

import numpy as np

from panto_controller.actuation import derive_thresholds
from panto_controller.design import build_design_model
from panto_controller.plugin import ControllerContext, ControllerHost, observation
from panto_estimator.estimator import PantographEstimator
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.actuator import ActuatorModel
from panto_sim.metrics import run_figures
from panto_sim.lockstep import last_step
from panto_sim.offline import RunResult, simulate
from panto_sim.plant import PlantDivergedError
from panto_sim.sensors import SensorStage
from panto_sim.workbench.design import (build_plant, catenary_stiffness, check_scenario_limits, scenario_gain,
                                        scenario_line, scenario_stiffness_fit)
from panto_sim.workbench.fault_loop import actuator_with_faults, fault_statistics, scenario_faults, supervised_host
from panto_sim.workbench.scenario import parse_actuator


class ClosedLoop:
    """Sensors -> estimator -> controller, called once per plant step by :func:`panto_sim.offline.simulate`.

    ``last_estimate`` / ``last_measurement`` / ``last_contact_force_N`` hold x_hat_k, y_k and the
    estimated contact force at a control step and are None between control steps (the runner
    records them where they were made). ``host``: a :class:`~panto_controller.plugin.ControllerHost`,
    or None (passive, u = 0).
    """

    def __init__(self, *, sensors, estimator, host, control_period_steps, dt_s, start_position_m, speed_m_per_s,
                 load_cell=None):
        self.sensors = sensors
        self.load_cell = load_cell                    # (sigma_F in N, its generator) or None: displacements only
        self.estimator = estimator
        self.host = host
        self.period = int(control_period_steps)
        self.dt_ns = int(round(dt_s * 1e9))           # the stamps of the node graph: t_k = k * dt_ns
        self.start_position_m = start_position_m
        self.speed_m_per_s = speed_m_per_s
        self.held_force_N = 0.0
        self.last_estimate = None
        self.last_measurement = None
        self.last_contact_force_N = None

    def command(self, outputs):
        if outputs.step % self.period:
            self.last_estimate = self.last_measurement = self.last_contact_force_N = None
            return self.held_force_N
        measurement = self.sensors.measure(outputs.pantograph_displacement_m)
        if self.load_cell is None:
            estimate = self.estimator.step(measurement, self.held_force_N)
        else:
            sigma, generator = self.load_cell
            loaded = np.append(measurement, outputs.contact_force_N + sigma * generator.standard_normal())
            estimate = self.estimator.step(loaded, self.held_force_N)
        contact_force = self.estimator.contact_force_estimate_N
        if self.host is None:
            force = 0.0
        else:
            force = self.host.command(observation(outputs.step * self.dt_ns, self.start_position_m,
                                                  self.speed_m_per_s, estimate,
                                                  measurement if self.host.uses_measurements else None, contact_force,
                                                  outputs.step // self.period))
        self.last_measurement = measurement
        self.last_estimate = estimate
        self.last_contact_force_N = contact_force
        self.held_force_N = float(force)
        return self.held_force_N


@dataclasses.dataclass(frozen=True)
class Result:
    """One run of a :class:`Scenario`: its figures of merit and time series."""

    scenario: typing.Any
    statistics: dict             # exactly what ``panto simulate --json`` prints for this scenario (less file names)
    series: RunResult            # the time histories
    gain: typing.Any             # panto_controller.control_law.Gain, or None (passive)
    thresholds_N: typing.Optional[tuple]
    catenary_stiffness_N_per_m: float
    plant: typing.Any
    warnings: tuple = ()         # one line each (e.g. a speed above 70 % of the wave speed)


def _warn(line):
    print(f'panto: warning: {line}', file=sys.stderr)


def controller_context(scenario, model, plant, k_bar, gain, thresholds):
    """The :class:`~panto_controller.plugin.ControllerContext` of ``scenario`` (what the controller node builds too)."""
    fit = scenario_stiffness_fit(scenario)
    span = fit.span_m if fit is not None else float('nan')
    return ControllerContext(
        dt_s=scenario.dt_s, control_dt_s=scenario.control_dt_s, pantograph=model,
        design_model=build_design_model(model, k_bar, scenario.controller_settings.dx_max),
        catenary_stiffness_N_per_m=k_bar, stiffness_fit=fit, speed_kmh=scenario.speed_kmh,
        start_position_m=0.5 * span, span_m=span, seed=scenario.seed, settings=scenario.controller_settings,
        uplift_force_N=plant.uplift_force_N, gain=gain, thresholds_N=thresholds)


def build_loop(scenario, plant, k_bar, gain, thresholds, log=_warn):
    """The :class:`ClosedLoop` of ``scenario`` on ``plant`` (the model pantograph may differ from the plant's)."""
    model = load_pantograph(scenario.model_pantograph) if scenario.model_pantograph else plant.pantograph
    control_dt = scenario.control_dt_s
    host, start = None, float('nan')
    if scenario.control:
        context = controller_context(scenario, model, plant, k_bar, gain, thresholds)
        host = supervised_host(scenario, ControllerHost(scenario.controller, context, log=log),
                               gain.u_max_N if gain is not None else scenario.controller_settings.u_max)
        start = context.start_position_m
    load_cell, variance = None, None
    if scenario.load_cell_noise_N is not None:
        # its own noise: the second child of SeedSequence(seed) (the displacement sensors draw from the first)
        load_cell = (scenario.load_cell_noise_N,
                     np.random.default_rng(np.random.SeedSequence(scenario.seed).spawn(2)[1]))
        variance = scenario.load_cell_noise_N ** 2
    return ClosedLoop(
        sensors=SensorStage(scenario.sensor_settings, model.mass_count, scenario.seed, faults=scenario_faults(scenario),
                            control_dt_s=control_dt),
        estimator=PantographEstimator(scenario.estimator_settings, model, uplift_force_N=plant.uplift_force_N,
                                      control_dt_s=control_dt, catenary_stiffness_N_per_m=k_bar,
                                      load_cell_variance_N2=variance),
        load_cell=load_cell,
        host=host, control_period_steps=scenario.control_period_steps, dt_s=scenario.dt_s,
        start_position_m=start,
        speed_m_per_s=scenario.speed_kmh / 3.6)


def build_actuator(scenario, plant):
    kind, delay_steps, time_constant = parse_actuator(scenario.actuator)
    return actuator_with_faults(scenario, plant.dt,
                                ActuatorModel(kind, plant.dt, delay_steps, time_constant) if kind != 'none' else None)


def derive_run_thresholds(scenario, plant, k_bar, gain):
    """(u_s, u_h, u_l) of Eq. (25) from the unprocessed force of the same controlled run without thresholds."""
    unprocessed = scenario.replace(threshold=False, thresholds_N=None)
    series = simulate(plant, control_loop=build_loop(unprocessed, plant, k_bar, gain, None),
                      actuator=build_actuator(unprocessed, plant),
                      steps=last_step(plant.total_steps, plant.speed, plant.dt, scenario.distance_m, scenario.duration_s),
                      analysis_spans=scenario.analysis_spans)
    return derive_thresholds(series.commanded_force_N[1:])


def statistics_of(scenario, series, gain, k_bar, plant):
    """The ``panto simulate --json`` dict of a run (every figure of merit from panto_sim.metrics)."""
    stats = run_figures(series, scenario.analysis_spans)
    stats.update({
        'uplift_force_N': series.uplift_force_N, 'steps': series.steps, 'dofs': series.dofs,
        'wall_s': series.wall_s, 'real_time_factor': series.real_time_factor,
        'line': plant.line.name, 'pantograph': plant.pantograph.name, 'speed_kmh': scenario.speed_kmh,
        'spans': scenario.spans, 'dt_s': scenario.dt_s, 'element_length_m': scenario.element_length_m,
        'analysis_spans': scenario.analysis_spans, 'analysis_section_m': list(series.section_m),
        'control': scenario.control, 'threshold': scenario.threshold, 'seed': scenario.seed,
        'control_period_steps': scenario.control_period_steps, 'actuator': scenario.actuator,
        'catenary_stiffness_N_per_m': k_bar,
    })
    if gain is not None:
        stats.update({'gain_K': list(gain.K), 'gain_gamma': gain.gamma, 'u_max_N': gain.u_max_N})
    return stats


#: Statistics keys counted by the sensors and the estimator: None when they did not run (0 would
#: claim a run with no fault, gate or dropout).
ESTIMATOR_COUNT_KEYS = ('gated_samples', 'missing_samples', 'predict_only_steps', 'dropped_measurements',
                        'sensor_fault_samples')


def estimator_runs(scenario, estimator=None, recorded=False):
    """Whether a run of ``scenario`` steps the sensors and the estimator.

    ``estimator``: True or False when asked, None for the default: when their output is used, by the
    controller (``control`` on) or a recording (``recorded``), neither of which can do without them.
    """
    if estimator is None:
        return bool(scenario.control or recorded)
    if scenario.control and not estimator:
        raise PantoInputError('estimator=off: control=on feeds the controller the estimate (use estimator=on)')
    if recorded and not estimator:
        raise PantoInputError("estimator=off: a recording holds the graph's topics, the estimate among them "
                              '(use estimator=on)')
    return bool(estimator)


def run(scenario, *, progress=False, on_step=None, plant=None, mcap_writer=None, estimator=None):
    """Run ``scenario`` and return its :class:`Result`.

    ``on_step(outputs, commanded, loop)``: called after every plant step (e.g. an MCAP writer's);
    ``loop`` is None when the sensors and the estimator do not run.
    ``plant``: a plant already built for this scenario (saves the FE assembly when re-running).
    ``mcap_writer``: a callable ``(plant, scenario, gain, k_bar, thresholds) -> writer`` whose
    ``on_step`` is called every step and which is closed at the end, also on failure.
    ``estimator``: step the sensors and the estimator (True) or not (False); default (None): with
    control on or a recording (:func:`estimator_runs`).
    """
    estimating = estimator_runs(scenario, estimator, recorded=mcap_writer is not None)
    line = scenario_line(scenario)            # read once: the checks, the plant and k_bar share it
    pantograph = load_pantograph(scenario.pantograph)
    warnings = tuple(check_scenario_limits(scenario, line, pantograph))
    plant = build_plant(scenario, line, pantograph) if plant is None else plant
    k_bar = catenary_stiffness(scenario, line)
    gain = scenario_gain(scenario, k_bar)
    thresholds = None
    if scenario.threshold:
        thresholds = scenario.thresholds_N or derive_run_thresholds(scenario, plant, k_bar, gain)
    loop = build_loop(scenario, plant, k_bar, gain, thresholds)
    writer = mcap_writer(plant, scenario, gain, k_bar, thresholds) if mcap_writer is not None else None
    callbacks = [c for c in (writer.on_step if writer is not None else None, on_step) if c is not None]

    def each_step(outputs, commanded, control_loop):
        for callback in callbacks:
            callback(outputs, commanded, control_loop)
    status = 'interrupted'
    actuator = build_actuator(scenario, plant)
    try:
        series = simulate(plant, control_loop=loop if estimating else None, actuator=actuator,
                          steps=last_step(plant.total_steps, plant.speed, plant.dt, scenario.distance_m, scenario.duration_s),
                          analysis_spans=scenario.analysis_spans, progress=progress,
                          on_step=each_step if callbacks else None)
        status = 'complete'
    except PlantDivergedError as error:
        status = f'diverged: {error}'
        raise
    finally:
        if writer is not None:
            writer.close(status)
    statistics = statistics_of(scenario, series, gain if loop.host is not None and loop.host.is_stock else None,
                               k_bar, plant)
    if loop.host is not None:
        statistics.update({'controller': scenario.controller, 'controller_refusals': loop.host.refusals})
    statistics.update(fault_statistics(scenario, loop, actuator))
    statistics['estimator'] = estimating
    if not estimating:
        statistics.update(dict.fromkeys(ESTIMATOR_COUNT_KEYS))
    return Result(scenario=scenario, statistics=statistics, series=series,
                  gain=gain, thresholds_N=thresholds, catenary_stiffness_N_per_m=k_bar, plant=plant,
                  warnings=warnings)
