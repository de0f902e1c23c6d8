"""The controller node: the control law (ControlLaw) on every estimate, with a stale watchdog.

The H-infinity gain is synthesised at start-up on k_bar (the ``catenary_stiffness`` parameter,
design data of the line) or read from ``gain_file`` (``select_gain``: the one rule, shared with
the offline loop); it is published once on ``controller/gain`` (TRANSIENT_LOCAL). Each
``estimator/state`` stamped t_k is answered by one ``controller/actuator_force`` stamped t_k.
``control: false`` answers 0 N (passive, loop closed).

The law is the ``controller`` plug-in (``panto_controller.plugin``; default ``hinf``, the stock
law on that gain), built from the same :class:`~panto_controller.plugin.ControllerContext` as
offline and hosted by the same :class:`~panto_controller.plugin.ControllerHost`: a refused command
(raised, not a finite scalar) is answered with the passive force, counted as
``controller_refusals`` and logged once. The observation's contact force is the ``effort`` entry
of the collector in ``estimator/state``; a plug-in with ``uses_measurements`` gets y_k from
``sensors/displacement`` (the estimate waits for the measurement of the same stamp).

Stale inputs (:class:`~panto_controller.watchdog.StaleWatchdog`, on simulated time read from
``/clock``): after ``stale_after_periods`` control instants without an estimate the controller
answers every further control instant with the passive force (0 N, or u_l with thresholding)
until estimates come back.

``mode: paced`` (run_sil.sh passes --mode): a late estimate (its instant already answered
passively) still proves the input alive (StaleWatchdog.late_estimates_count_as_fresh), so the
fallback happens only on a genuinely stale input; every answer uses the newest estimate, and its
age (sim time on /clock minus the estimate's stamp, in control periods) is recorded: the
``aged_estimates`` count (answered one period or more after their instant) and the histogram in
the exit summary. In lock-step the age is always 0 and the policy is the one above, unchanged.
"""
import dataclasses
import sys

import numpy as np
from rclpy.node import Node

from panto_controller.control_law import ControllerSettings, select_gain
from panto_controller.design import build_design_model
from panto_controller.plugin import DEFAULT_CONTROLLER, ControllerContext, ControllerHost, observation
from panto_controller.stiffness_fit import load_stiffness_yaml
from panto_controller.supervisor import SupervisorSettings, supervised
from panto_controller.watchdog import StaleWatchdog
from panto_msgs_py.config import config_dir
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py import cdr, convert, ros_convert, stamps, topics
from panto_msgs_py.fault_spec import FaultsParameters, load_faults
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.record_feed import RecordFeedParameters
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import check_dt_ns, ScenarioParameters
from panto_msgs_py.param_schema import param_field


@dataclasses.dataclass(frozen=True)
class ControllerParameters(ScenarioParameters, ControllerSettings, SupervisorSettings, FaultsParameters,
                           RecordFeedParameters):
    """Parameters of the ``controller`` node: the scenario, :class:`ControllerSettings` and the node's own."""

    controller: str = param_field(DEFAULT_CONTROLLER, 'controller plug-in: a built-in (hinf, hinf-paper, lqr, pid, '
                                  'skyhook, scheduled, passive), module:Class, path/to/file.py:Class or a '
                                  'panto.controllers entry point', read_only=True)
    gain_file: str = param_field('', 'YAML gain file (panto design controller); empty = synthesise at start-up',
                                 read_only=True)
    threshold_u_s: float = param_field(0.0, 'Eq. (25) switching threshold u_s', 'N', -1e5, 1e5, read_only=True)
    threshold_u_h: float = param_field(20.0, 'Eq. (25) force above u_s', 'N', -1e5, 1e5, read_only=True)
    threshold_u_l: float = param_field(-20.0, 'Eq. (25) force at or below u_s (also the stale fallback)', 'N',
                                       -1e5, 1e5, read_only=True)
    stale_after_periods: int = param_field(5, 'control periods of sim time without an estimate before the passive '
                                              'fallback', '', 2, 1000000, read_only=True)
    mode: str = param_field('lockstep', "the plant's mode: paced counts a late estimate as a live input "
                                        '(see the module docstring)', choices=('lockstep', 'paced'), read_only=True)

    def __post_init__(self):
        super().__post_init__()
        if self.threshold and self.threshold_u_h < self.threshold_u_l:
            raise PantoInputError(f'threshold_u_h={self.threshold_u_h!r} N must be >= '
                                  f'threshold_u_l={self.threshold_u_l!r} N')


class ControllerNode(Node):
    def __init__(self, argv=None, **node_options):
        super().__init__('controller', **node_options)
        self.params = p = declare_node_parameters(self, ControllerParameters, argv)
        default_use_sim_time(self)
        self.dt_ns = check_dt_ns(p)
        self.control_dt_ns = self.dt_ns * p.control_period_steps
        pantograph = p.load_pantograph()
        self.gain = self.host = None
        if p.control:
            if not p.gain_file and not p.catenary_stiffness > 0.0:
                raise PantoInputError('catenary_stiffness is required to synthesise the gain: k_bar of the line in '
                                      'N/m, > 0 (`panto design stiffness --line LINE --mean-only`), or give gain_file')
            self.gain = select_gain(p, pantograph, catenary_stiffness_N_per_m=p.catenary_stiffness,
                                    gain_file=p.gain_file)
            thresholds = (p.threshold_u_s, p.threshold_u_h, p.threshold_u_l) if p.threshold else None
            fit = stored_line_fit(p.line)
            span = fit.span_m if fit is not None else float('nan')
            context = ControllerContext(
                dt_s=p.dt, control_dt_s=p.control_dt_s, pantograph=pantograph,
                # with gain_file, k_bar may be absent (0): no design model then (a plug-in that needs one refuses)
                design_model=build_design_model(pantograph, p.catenary_stiffness, p.dx_max)
                if p.catenary_stiffness > 0.0 else None,
                catenary_stiffness_N_per_m=float(p.catenary_stiffness) if p.catenary_stiffness > 0.0 else float('nan'),
                stiffness_fit=fit, speed_kmh=p.speed,
                start_position_m=0.5 * span, span_m=span, seed=p.seed, settings=ControllerSettings(
                    **{name: getattr(p, name) for name in ControllerSettings.__dataclass_fields__}),
                uplift_force_N=pantograph.uplift_force(p.speed), gain=self.gain, thresholds_N=thresholds)
            # the supervisor and the force link fault around the controller (the controller sends that link)
            self.host = supervised(ControllerHost(p.controller, context, log=self.get_logger().error), p,
                                   p.control_dt_s, self.gain.u_max_N if self.gain is not None else p.u_max,
                                   faults=load_faults(p.faults_file) if p.faults_file else None, seed=p.seed)
            self.start_position_m, self.speed_m_per_s = context.start_position_m, p.speed / 3.6
        self.passive_force_N = self.host.passive_force_N if self.host is not None else 0.0
        self.names = topics.joint_names(pantograph.mass_count)
        self.watchdog = StaleWatchdog(self.control_dt_ns, p.stale_after_periods,
                                      late_estimates_count_as_fresh=p.mode == 'paced')
        self.clock_ns = 0                     # the newest /clock: "now" for an estimate's age
        self.estimate_age_periods = {}        # age in control periods -> answers with it
        self.commands = 0
        self.diag = Diagnostics(self, ('malformed_estimates', 'late_estimates', 'stale_commands', 'stale_episodes',
                                       'aged_estimates', 'controller_refusals'))
        self._measurements = {}         # t_ns -> y_k, for a plug-in with uses_measurements
        self._waiting = None            # (t_ns, x_hat, contact force) waiting for y_k
        self.feed = RecordFeed(self, 'controller', p.record_feed)
        self._pub = StepPublisher(self, topics.ACTUATOR_FORCE, self.feed)
        self._u_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)             # raw CDR in and out
        self._x_codec = cdr.JointStateCodec(self.names, velocity=True, effort=True)
        self._y_codec = cdr.JointStateCodec(self.names)
        # its own /clock subscription (the watchdog) sets the node's clock: rclpy's second one would be waste
        self.sim_clock = StampClock(self)
        spec = topics.TOPICS[topics.CONTROLLER_GAIN]
        self._gain_pub = self.create_publisher(msg_class(spec), topics.CONTROLLER_GAIN, qos_profile(spec))
        if self.host is not None and self.host.is_stock:
            self._gain_pub.publish(ros_convert.gain_msg(self.gain.K, self.gain.gamma))
            self.get_logger().info(f'gain K = {np.round(self.gain.K, 3).tolist()}, gamma = {self.gain.gamma:.4g} '
                                   f'({self.gain.source}), |u| <= {self.gain.u_max_N:g} N')
        spec = topics.TOPICS[topics.CLOCK]
        self.create_subscription(msg_class(spec), topics.CLOCK, self._on_clock, qos_profile(spec), raw=True)
        spec = topics.TOPICS[topics.ESTIMATOR_STATE]
        self.create_subscription(msg_class(spec), topics.ESTIMATOR_STATE, self._on_estimate, qos_profile(spec),
                                 raw=True)
        if self.host is not None and self.host.uses_measurements:
            spec = topics.TOPICS[topics.DISPLACEMENT]
            self.create_subscription(msg_class(spec), topics.DISPLACEMENT, self._on_measurement, qos_profile(spec),
                                     raw=True)

    def _answer(self, t_ns, force):
        self._pub.publish(self._u_codec.encode(t_ns, force))
        self.watchdog.answered(t_ns)
        self.commands += 1

    def _on_estimate(self, data):
        decoded = self._x_codec.decode(data)
        if decoded is not None:
            (t_ns, position, velocity, effort), reason = decoded, None
        else:
            try:
                msg = deserialize(data, topics.ESTIMATOR_STATE)
                reason = convert.check_joint_state(msg, topics.ESTIMATOR_STATE, expected_names=self.names,
                                                   require_velocity=True)
                t_ns, position, velocity = stamps.ns_from_stamp(msg.header.stamp), msg.position, msg.velocity
                effort = msg.effort if len(msg.effort) else (float('nan'),)     # no force estimate sent
            except Exception as error:        # noqa: BLE001
                reason = f'{topics.ESTIMATOR_STATE}: {error}'
        if reason:
            self.diag.count('malformed_estimates', reason)
            return
        verdict = self.watchdog.accept_estimate(t_ns)
        if verdict == 'late':
            self._count_per_instant('late_estimates', f'estimate stamped {t_ns} ns arrived after t = '
                                              f'{self.watchdog.last_answered_ns} ns was answered: dropped')
            return
        if verdict == 'resumed':
            self.diag.message = ''
            self.get_logger().warning(f'estimates are back at t = {t_ns * 1e-9:.6f} s: feedback resumed')
        age = max(0, self.clock_ns - t_ns) // self.control_dt_ns
        self.estimate_age_periods[age] = self.estimate_age_periods.get(age, 0) + 1
        if age:
            self._count_per_instant('aged_estimates', f'estimate stamped {t_ns} ns answered {age} control '
                                                      'period(s) after its instant (paced: the newest estimate there is)')
        if self.host is None:
            self._answer(t_ns, 0.0)
            return
        x_hat = np.empty(2 * len(self.names))
        x_hat[0::2] = position
        x_hat[1::2] = velocity
        self._waiting = (t_ns, x_hat, float(effort[0]))
        self._command_when_ready()

    def _on_measurement(self, data):
        decoded = self._y_codec.decode(data)
        if decoded is None:
            return                            # the estimator counts malformed measurements
        t_ns, y = decoded[0], decoded[1]
        if len(self._measurements) >= 64:     # bounded: a lost estimate must not keep measurements for ever
            self._measurements.pop(min(self._measurements))
        self._measurements[t_ns] = y
        self._command_when_ready()

    def _command_when_ready(self):
        if self._waiting is None:
            return
        t_ns, x_hat, contact_force = self._waiting
        measurement = None
        if self.host.uses_measurements:
            if t_ns not in self._measurements:
                return                        # y_k is on its way (no cross-topic ordering)
            measurement = self._measurements.pop(t_ns)
            for old in [t for t in self._measurements if t < t_ns]:
                del self._measurements[old]
        self._waiting = None
        refusals = self.host.refusals
        force = self.host.command(observation(t_ns, self.start_position_m, self.speed_m_per_s, x_hat, measurement,
                                              contact_force, t_ns // self.control_dt_ns))
        if self.host.refusals != refusals:
            self.diag.count('controller_refusals')
        self._log_transitions()
        self._answer(t_ns, force)

    def _count_per_instant(self, key, reason=None):
        """A count that can happen at every control instant. Paced: without a /diagnostics publish each
        (~170 us; the 1 s report carries it), logged the first and every 1000th time, so a loop that
        has fallen behind is not slowed down further by its own counting. Lock-step: Diagnostics.count."""
        if self.params.mode != 'paced':
            self.diag.count(key, reason)
            return
        counts = self.diag.counts
        counts[key] = n = counts.get(key, 0) + 1
        if reason and (n == 1 or n % 1000 == 0):
            self.get_logger().warning(f'{key} #{n}: {reason}')

    def _log_transitions(self):
        supervisor = getattr(self.host, 'supervisor', None)     # SupervisedHost (panto_controller.supervisor)
        if supervisor is None:
            return
        self.diag.counts['supervisor_passive_steps'] = supervisor.passive_steps
        for time_s, mode, reason in supervisor.transitions[self.diag.counts.get('supervisor_transitions', 0):]:
            self.get_logger().warning(f'supervisor: {mode} at t = {time_s:.6f} s ({reason})')
        self.diag.counts['supervisor_transitions'] = len(supervisor.transitions)
        self.diag.message = 'supervisor: passive' if supervisor.passive else ''

    def _on_clock(self, data):
        t_ns = cdr.ClockCodec.decode(data)
        if t_ns is None:
            try:
                t_ns = convert.clock_ns(deserialize(data, topics.CLOCK))
            except Exception:                 # noqa: BLE001  not a clock: nothing to watch
                return
        self.sim_clock.advance(t_ns)
        self.clock_ns = max(self.clock_ns, t_ns)
        verdict = self.watchdog.on_clock(t_ns)
        if verdict is None:
            return
        periods, started = verdict
        if started:
            self.diag.message = 'stale estimates: passive fallback'
            self.diag.count('stale_episodes')
            self.get_logger().error(
                f'no estimate for {periods} control periods (last at t = {self.watchdog.last_estimate_ns * 1e-9:.6f} '
                f's, now t = {t_ns * 1e-9:.6f} s): passive fallback u = {self.passive_force_N:g} N')
        self._count_per_instant('stale_commands')
        self._answer(t_ns, self.passive_force_N)

    def finish(self):
        self.diag.publish()
        self.feed.close()
        ages = ', '.join(f'{age}: {n}' for age, n in sorted(self.estimate_age_periods.items()))
        say(self, f'{self.commands} commands; {self.diag.summary()}; estimate age in control periods: {{{ages}}}')


def stored_line_fit(line):
    """The stored Eq. (9) fit config/stiffness/<line>.yaml (what the offline run uses for the same line), or None."""
    path = config_dir() / 'stiffness' / f'{line}.yaml'
    return load_stiffness_yaml(path).fit if '/' not in str(line) and path.is_file() else None


def main(args=None):
    sys.exit(run_node(ControllerNode, args, prog='controller'))


if __name__ == '__main__':
    main()
