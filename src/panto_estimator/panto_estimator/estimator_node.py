"""The estimator node: the fading Kalman filter (EstimatorStage) on measurements and commands.

Step k needs y_k (``sensors/displacement`` stamped t_k) and u_{k-1} (``controller/actuator_force``
stamped t_{k-1} = t_k - control period; u_{-1} = 0 N at t_0). Both topics are buffered by stamp
and step k runs only when both are there, in stamp order: no cross-topic ordering is assumed.
If u_{k-1} never comes (the plant then applied its 0 N fallback), the filter uses 0 N after
``force_timeout_s`` of wall clock, or at once when a command newer than t_{k-1} shows it is lost
(counted as ``missing_commands``). ``estimator/state``: positions and velocities, stamped t_k.
The prediction with u_{k-1} and the covariance update run as soon as u_{k-1} is there (while the
plant steps), so y_k's arrival only waits for Eq. (17): same operations, same numbers
(FadingKalmanFilter.predict).
"""
import dataclasses
import math
import sys
import time

import numpy as np
from rclpy.node import Node

from panto_msgs_py import cdr, convert, stamps, topics
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock, steady_clock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import check_dt_ns, ScenarioParameters
from panto_msgs_py.param_schema import param_field

BUFFER_LIMIT = 1000


# Defaults come from LoopSettings, so the node and run_closed_loop can never drift apart.
from panto_sim.closed_loop import LoopSettings as _LoopSettings  # noqa: E402
_LOOP = {f.name: f.default for f in dataclasses.fields(_LoopSettings)}


@dataclasses.dataclass(frozen=True)
class EstimatorParameters(ScenarioParameters):
    """Parameters of the ``estimator`` node (the filter settings of LoopSettings)."""

    filter_alpha: float = param_field(_LOOP['filter_alpha'], 'fading factor alpha of the filter (>= 1)', '', 1.0, 10.0,
                                      read_only=True)
    filter_process_variance: float = param_field(_LOOP['filter_process_variance'], 'process noise variance Q', '', 0.0, 1.0, read_only=True)
    filter_measurement_variance: float = param_field(_LOOP['filter_measurement_variance_m2'], 'measurement noise variance R', 'm^2', 0.0, 1.0,
                                                     read_only=True, low_open=True)
    filter_initial_variance: float = param_field(_LOOP['filter_initial_variance'], 'initial covariance P0', '', 0.0, 1.0, read_only=True)
    filter_disturbance_variance: float = param_field(_LOOP['filter_disturbance_variance_N2'], 'variance of the contact-force disturbance state',
                                                     'N^2', 0.0, 1e8, read_only=True)
    force_timeout_s: float = param_field(1.0, 'wall-clock wait for u_{k-1} before using 0 N', 's', 0.001, 3600.0,
                                         read_only=True)


class EstimatorNode(Node):
    def __init__(self, argv=None, **node_options):
        super().__init__('estimator', **node_options)
        self.params = p = declare_node_parameters(self, EstimatorParameters, argv)
        default_use_sim_time(self)
        from panto_sim.closed_loop import EstimatorStage, LoopSettings
        self.dt_ns = check_dt_ns(p)
        self.control_dt_ns = self.dt_ns * p.control_period_steps
        pantograph = p.load_pantograph()
        self.catenary_stiffness_N_per_m = p.catenary_stiffness_N_per_m()
        settings = LoopSettings(
            catenary_stiffness_N_per_m=self.catenary_stiffness_N_per_m, control=False, seed=p.seed,
            control_period_steps=p.control_period_steps, filter_alpha=p.filter_alpha,
            filter_process_variance=p.filter_process_variance,
            filter_measurement_variance_m2=p.filter_measurement_variance,
            filter_initial_variance=p.filter_initial_variance,
            filter_disturbance_variance_N2=p.filter_disturbance_variance)
        self.stage = EstimatorStage(settings, pantograph, pantograph.uplift_force(p.speed), p.control_dt_s)
        self.names = topics.joint_names(pantograph.mass_count)
        self.measurements = {}               # t_ns -> y_k
        self.commands = {}                   # t_ns -> u_k
        self.last_ns = None
        self.waiting_since = None
        self.estimates = 0
        self.diag = Diagnostics(self, ('malformed_measurements', 'malformed_commands', 'out_of_order_measurements',
                                       'missing_commands', 'buffer_overflows'))
        spec = topics.TOPICS[topics.ESTIMATOR_STATE]
        self._pub = self.create_publisher(msg_class(spec), topics.ESTIMATOR_STATE, qos_profile(spec))
        # raw CDR in and out (panto_msgs_py.cdr); typed only for what the codecs do not take
        self._y_codec = cdr.JointStateCodec(self.names)
        self._u_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)
        self._x_codec = cdr.JointStateCodec(self.names, velocity=True)
        self.sim_clock = StampClock(self)     # sim time from the inputs' stamps, not from /clock
        spec = topics.TOPICS[topics.DISPLACEMENT]
        self.create_subscription(msg_class(spec), topics.DISPLACEMENT, self._on_measurement, qos_profile(spec),
                                 raw=True)
        spec = topics.TOPICS[topics.ACTUATOR_FORCE]
        self.create_subscription(msg_class(spec), topics.ACTUATOR_FORCE, self._on_command, qos_profile(spec),
                                 raw=True)
        self._timer = self.create_timer(0.02, self._process, clock=steady_clock())

    def _on_measurement(self, data):
        decoded = self._y_codec.decode(data)
        if decoded is not None:
            t_ns, y, reason = decoded[0], decoded[1], None
        else:
            try:
                msg = deserialize(data, topics.DISPLACEMENT)
                reason = convert.check_joint_state(msg, topics.DISPLACEMENT, expected_names=self.names)
                t_ns, y = stamps.ns_from_stamp(msg.header.stamp), np.asarray(msg.position, dtype=float)
            except Exception as error:        # noqa: BLE001
                reason = f'{topics.DISPLACEMENT}: {error}'
        if reason:
            self.diag.count('malformed_measurements', reason)
            return
        if (self.last_ns is not None and t_ns <= self.last_ns) or t_ns in self.measurements:
            self.diag.count('out_of_order_measurements', f'measurement stamped {t_ns} ns is not newer than the last')
            return
        self.sim_clock.advance(t_ns)
        self.measurements[t_ns] = y
        self._trim(self.measurements)
        self._process()

    def _on_command(self, data):
        try:
            decoded = self._u_codec.decode(data)
            t_ns, force = decoded if decoded is not None else convert.wrench_z(deserialize(data, topics.ACTUATOR_FORCE))
            reason = None if math.isfinite(force) else convert.check_finite_scalar(
                f'{topics.ACTUATOR_FORCE}.wrench.force.z', force)
        except Exception as error:            # noqa: BLE001
            reason = f'{topics.ACTUATOR_FORCE}: {error}'
        if reason:
            self.diag.count('malformed_commands', reason)
            return
        self.sim_clock.advance(t_ns)
        self.commands[t_ns] = force
        self._trim(self.commands)
        self._process()
        if t_ns == self.last_ns:
            # u_{k-1} of the next measurement: all of the filter step that does not need y_k, now, while
            # the plant steps (the same operations, EstimatorStage.prepare)
            self.stage.prepare(force)

    def _trim(self, buffer):
        while len(buffer) > BUFFER_LIMIT:
            del buffer[min(buffer)]
            self.diag.count('buffer_overflows', 'input buffer full: oldest entry dropped')

    def _process(self):
        while self.measurements:
            t_ns = min(self.measurements)
            previous = t_ns - self.control_dt_ns
            if previous < 0:
                u_prev = 0.0                  # u_{-1}: nothing applied before t_0
            elif previous in self.commands:
                u_prev = self.commands[previous]
            else:
                newer = any(t >= t_ns for t in self.commands)
                now = time.monotonic()
                if self.waiting_since is None:
                    self.waiting_since = now
                if not newer and now - self.waiting_since < self.params.force_timeout_s:
                    return                    # wait for u_{k-1}
                self.diag.count('missing_commands', f'no command stamped {previous} ns for the measurement at '
                                                    f'{t_ns} ns: using 0 N (the plant fallback)')
                u_prev = 0.0
            self.waiting_since = None
            y = self.measurements.pop(t_ns)
            for t in [t for t in self.commands if t < previous]:
                del self.commands[t]
            estimate = self.stage.step(y, u_prev)
            self.last_ns = t_ns
            self._pub.publish(self._x_codec.encode(t_ns, estimate[0::2], estimate[1::2]))
            self.estimates += 1

    def finish(self):
        self.diag.publish()
        say(self, f'{self.estimates} estimates; {self.diag.summary()}')


def main(args=None):
    sys.exit(run_node(EstimatorNode, args, prog='estimator'))


if __name__ == '__main__':
    main()
