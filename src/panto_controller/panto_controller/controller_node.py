"""The controller node: u_k = sat(K (x_hat_k - x_op)), optionally thresholded (ControllerStage).

The H-infinity gain is synthesised at start-up (``design_controller`` on k_bar, the
``catenary_stiffness`` parameter or the Eq. (9) fit of the line built from the scenario
parameters) or read from ``gain_file``; it is published once on ``controller/gain``
(TRANSIENT_LOCAL). Each ``estimator/state`` stamped t_k is answered by one
``controller/actuator_force`` stamped t_k. ``control: false`` answers 0 N (passive, loop closed).

Stale inputs: the watchdog runs on simulated time, read from ``/clock``. In lock-step the clock
stops while the plant waits, so a wall-clock watchdog would call a merely slow graph stale; on sim
time, "stale" means the plant has passed ``stale_after_periods`` control instants (through its own
timeout fallback) without an estimate. The controller then answers every further control instant
on ``/clock`` with the passive force (0 N, or u_l with thresholding) until estimates come back.
"""
import dataclasses
import math
import sys

import numpy as np
from rclpy.node import Node

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py import cdr, convert, ros_convert, stamps, topics
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import check_dt_ns, ScenarioParameters
from panto_msgs_py.param_schema import param_field


# Defaults come from LoopSettings, so the node and run_closed_loop can never drift apart.
from panto_sim.closed_loop import LoopSettings as _LoopSettings  # noqa: E402
_LOOP = {f.name: f.default for f in dataclasses.fields(_LoopSettings)}


@dataclasses.dataclass(frozen=True)
class ControllerParameters(ScenarioParameters):
    """Parameters of the ``controller`` node."""

    gain_file: str = param_field('', 'YAML gain file (panto_controller.design.write_gain_yaml); empty = synthesise '
                                     'at start-up', read_only=True)
    u_max: float = param_field(_LOOP['u_max_N'], 'actuator force bound u_max (Eq. 8) for synthesis and saturation', 'N', 0.0,
                               1e5, read_only=True, low_open=True)
    dx_max: float = param_field(0.01, 'displacement bound of the synthesis (Eq. 8)', 'm', 0.0, 10.0, read_only=True,
                                low_open=True)
    rho: float = param_field(300.0, 'disturbance energy bound rho of the synthesis', 'N^2 s', 0.0, 1e9,
                             read_only=True, low_open=True)
    washout_cutoff: float = param_field(_LOOP['washout_cutoff_Hz'], 'cutoff of the displacement washout x_op', 'Hz', 0.0, 5.0,
                                        read_only=True)
    force_washout_cutoff: float = param_field(_LOOP['force_washout_cutoff_Hz'], 'cutoff of the force washout '
                                              'u <- u - LP(u), which keeps the mean contact force at F_l; 0 = off',
                                              'Hz', 0.0, 5.0, read_only=True)
    threshold_decision_cutoff: float = param_field(_LOOP['threshold_decision_cutoff_Hz'], 'Eq. (25) decides on u '
                                                   'low-passed at this cutoff (against chatter on estimator noise); '
                                                   '0 = the literal Eq. (25)', 'Hz', 0.0, 100.0, read_only=True)
    threshold_u_s: float = param_field(0.0, 'Eq. (25) switching threshold u_s', 'N', -1e5, 1e5, read_only=True)
    threshold_u_h: float = param_field(20.0, 'Eq. (25) force above u_s', 'N', -1e5, 1e5, read_only=True)
    threshold_u_l: float = param_field(-20.0, 'Eq. (25) force at or below u_s (also the stale fallback)', 'N',
                                       -1e5, 1e5, read_only=True)
    stale_after_periods: int = param_field(5, 'control periods of sim time without an estimate before the passive '
                                              'fallback', '', 2, 1000000, read_only=True)

    def __post_init__(self):
        super().__post_init__()
        if self.threshold and self.threshold_u_h < self.threshold_u_l:
            raise PantoInputError(f'threshold_u_h={self.threshold_u_h!r} N must be >= '
                                  f'threshold_u_l={self.threshold_u_l!r} N')


def loop_gain(p, pantograph):
    """(K, gamma, k_bar) from the gain file or a start-up synthesis; () when control is off."""
    if not p.control:
        return (), float('nan'), (p.catenary_stiffness or 1.0)
    if p.gain_file:
        from panto_controller.design import load_gain_yaml
        gain = load_gain_yaml(p.gain_file)
        if len(gain.K) != 2 * pantograph.mass_count:
            raise PantoInputError(f'gain_file={p.gain_file!r} has {len(gain.K)} gains; pantograph {p.pantograph} '
                                  f'needs {2 * pantograph.mass_count}')
        k_bar = gain.catenary_stiffness_N_per_m
        return tuple(gain.K), gain.gamma, (k_bar if math.isfinite(k_bar) and k_bar > 0 else 1.0)
    from panto_controller.hinf_lmi import design_controller
    k_bar = p.catenary_stiffness_N_per_m()
    design = design_controller(pantograph, k_bar, u_max=p.u_max, dx_max=p.dx_max, rho=p.rho)
    return tuple(float(v) for v in np.ravel(design.K)), float(design.gamma), k_bar


class ControllerNode(Node):
    def __init__(self, argv=None, **node_options):
        super().__init__('controller', **node_options)
        self.params = p = declare_node_parameters(self, ControllerParameters, argv)
        default_use_sim_time(self)
        from panto_sim.closed_loop import ControllerStage, LoopSettings
        self.dt_ns = check_dt_ns(p)
        self.control_dt_ns = self.dt_ns * p.control_period_steps
        pantograph = p.load_pantograph()
        self.K, self.gamma, k_bar = loop_gain(p, pantograph)
        thresholds = (p.threshold_u_s, p.threshold_u_h, p.threshold_u_l)
        self.settings = LoopSettings(catenary_stiffness_N_per_m=k_bar, K=self.K, gamma=self.gamma,
                                     control=p.control, threshold=p.threshold, thresholds_N=thresholds,
                                     u_max_N=p.u_max, washout_cutoff_Hz=p.washout_cutoff,
                                     force_washout_cutoff_Hz=p.force_washout_cutoff,
                                     threshold_decision_cutoff_Hz=p.threshold_decision_cutoff,
                                     control_period_steps=p.control_period_steps, seed=p.seed)
        self.stage = ControllerStage(self.settings, p.control_dt_s)
        self.passive_force_N = p.threshold_u_l if (p.control and p.threshold) else 0.0
        self.names = topics.joint_names(pantograph.mass_count)
        self.last_answered_ns = -1
        self.last_estimate_ns = 0
        self.stale = False
        self.commands = 0
        self.diag = Diagnostics(self, ('malformed_estimates', 'late_estimates', 'stale_commands', 'stale_episodes'))
        spec = topics.TOPICS[topics.ACTUATOR_FORCE]
        self._pub = self.create_publisher(msg_class(spec), topics.ACTUATOR_FORCE, qos_profile(spec))
        self._u_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)             # raw CDR in and out
        self._x_codec = cdr.JointStateCodec(self.names, velocity=True)
        # its own /clock subscription (the watchdog) sets the node's clock: rclpy's second one would be waste
        self.sim_clock = StampClock(self)
        spec = topics.TOPICS[topics.CONTROLLER_GAIN]
        self._gain_pub = self.create_publisher(msg_class(spec), topics.CONTROLLER_GAIN, qos_profile(spec))
        if self.K:
            self._gain_pub.publish(ros_convert.gain_msg(self.K, self.gamma))
            self.get_logger().info(f'gain K = {np.round(self.K, 3).tolist()}, gamma = {self.gamma:.4g}')
        spec = topics.TOPICS[topics.CLOCK]
        self.create_subscription(msg_class(spec), topics.CLOCK, self._on_clock, qos_profile(spec), raw=True)
        spec = topics.TOPICS[topics.ESTIMATOR_STATE]
        self.create_subscription(msg_class(spec), topics.ESTIMATOR_STATE, self._on_estimate, qos_profile(spec),
                                 raw=True)

    def _answer(self, t_ns, force):
        self._pub.publish(self._u_codec.encode(t_ns, force))
        self.last_answered_ns = t_ns
        self.commands += 1

    def _on_estimate(self, data):
        decoded = self._x_codec.decode(data)
        if decoded is not None:
            (t_ns, position, velocity), reason = decoded, None
        else:
            try:
                msg = deserialize(data, topics.ESTIMATOR_STATE)
                reason = convert.check_joint_state(msg, topics.ESTIMATOR_STATE, expected_names=self.names,
                                                   require_velocity=True)
                t_ns, position, velocity = stamps.ns_from_stamp(msg.header.stamp), msg.position, msg.velocity
            except Exception as error:        # noqa: BLE001
                reason = f'{topics.ESTIMATOR_STATE}: {error}'
        if reason:
            self.diag.count('malformed_estimates', reason)
            return
        if t_ns <= self.last_answered_ns:
            self.diag.count('late_estimates', f'estimate stamped {t_ns} ns arrived after t = '
                                              f'{self.last_answered_ns} ns was answered: dropped')
            return
        self.last_estimate_ns = t_ns
        if self.stale:
            self.stale = False
            self.diag.message = ''
            self.get_logger().warning(f'estimates are back at t = {t_ns * 1e-9:.6f} s: feedback resumed')
        x_hat = np.empty(2 * len(self.names))
        x_hat[0::2] = position
        x_hat[1::2] = velocity
        self._answer(t_ns, self.stage.command(x_hat))

    def _on_clock(self, data):
        t_ns = cdr.ClockCodec.decode(data)
        if t_ns is None:
            try:
                t_ns = convert.clock_ns(deserialize(data, topics.CLOCK))
            except Exception:                 # noqa: BLE001  not a clock: nothing to watch
                return
        self.sim_clock.advance(t_ns)
        if t_ns % self.control_dt_ns or t_ns <= self.last_answered_ns:
            return
        periods = (t_ns - self.last_estimate_ns) // self.control_dt_ns
        if periods < self.params.stale_after_periods:
            return
        if not self.stale:
            self.stale = True
            self.diag.message = 'stale estimates: passive fallback'
            self.diag.count('stale_episodes')
            self.get_logger().error(
                f'no estimate for {periods} control periods (last at t = {self.last_estimate_ns * 1e-9:.6f} s, now '
                f't = {t_ns * 1e-9:.6f} s): passive fallback u = {self.passive_force_N:g} N')
        self.diag.count('stale_commands')
        self._answer(t_ns, self.passive_force_N)

    def finish(self):
        self.diag.publish()
        say(self, f'{self.commands} commands; {self.diag.summary()}')


def main(args=None):
    sys.exit(run_node(ControllerNode, args, prog='controller'))


if __name__ == '__main__':
    main()
