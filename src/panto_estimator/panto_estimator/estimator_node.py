"""The estimator node: the fading Kalman filter (PantographEstimator) on measurements and commands.

Step k needs y_k (``sensors/displacement`` stamped t_k) and u_{k-1} (``controller/actuator_force``
stamped t_{k-1} = t_k - control period; u_{-1} = 0 N at t_0), paired by stamp
(:class:`~panto_estimator.input_pairing.InputPairing`): no cross-topic ordering is assumed. If
u_{k-1} never comes (the plant then applied its 0 N fallback), the filter uses 0 N after
``force_timeout_s`` of wall clock, or at once when a newer command shows it is lost (counted as
``missing_commands``). ``estimator/state``: positions and velocities, stamped t_k, and in
``effort`` the estimated contact force on the collector's entry (N, ``PantographEstimator.contact_force_estimate_N``;
the other entries 0), which the controller's plug-ins observe. The prediction
with u_{k-1} runs as soon as u_{k-1} is there (while the plant steps), so y_k's arrival only waits
for Eq. (17): same operations, same numbers. k_bar (``catenary_stiffness``) is an input: design
data of the line (``panto design stiffness --mean-only``), never computed here.
"""
import dataclasses
import math
import sys

import numpy as np
from rclpy.node import Node

from panto_estimator.estimator import EstimatorSettings, PantographEstimator
from panto_estimator.input_pairing import InputPairing
from panto_msgs_py import cdr, convert, stamps, topics
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock, steady_clock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.record_feed import RecordFeedParameters
from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import check_dt_ns, ScenarioParameters
from panto_msgs_py.param_schema import param_field


# ~2 kB and 50 us of start-up per step: at most 16 MB and 0.4 s for a model whose sequence repeats late
PRECOMPUTED_COVARIANCE_STEPS = 8000


@dataclasses.dataclass(frozen=True)
class EstimatorParameters(ScenarioParameters, EstimatorSettings, RecordFeedParameters):
    """Parameters of the ``estimator`` node: the scenario, :class:`EstimatorSettings` and the input timeout."""

    force_timeout_s: float = param_field(1.0, 'wall-clock wait for u_{k-1} before using 0 N', 's', 0.001, 3600.0,
                                         read_only=True)


def required_stiffness(p):
    """k_bar of the node's model; 0 (the default) is refused: it is design data the caller must pass."""
    if not p.catenary_stiffness > 0.0:
        raise PantoInputError('catenary_stiffness is required: k_bar of the line in N/m, > 0 (print it with '
                              '`panto design stiffness --line LINE --mean-only`; run_sil.sh passes it)')
    return float(p.catenary_stiffness)


class EstimatorNode(Node):
    def __init__(self, argv=None, **node_options):
        super().__init__('estimator', **node_options)
        self.params = p = declare_node_parameters(self, EstimatorParameters, argv)
        default_use_sim_time(self)
        self.dt_ns = check_dt_ns(p)
        self.control_dt_ns = self.dt_ns * p.control_period_steps
        pantograph = p.load_pantograph()
        self.catenary_stiffness_N_per_m = required_stiffness(p)
        self.stage = PantographEstimator(p, pantograph, uplift_force_N=pantograph.uplift_force(p.speed),
                                         control_dt_s=p.control_dt_s,
                                         catenary_stiffness_N_per_m=self.catenary_stiffness_N_per_m)
        # the data-independent covariance/gain sequence (Eqs. 16, 19, 20) before the loop, up to its repeat
        # (3495 steps for the DSA380): a control step then costs the state update alone, the same numbers
        self.stage.precompute_covariances(PRECOMPUTED_COVARIANCE_STEPS)
        self.names = topics.joint_names(pantograph.mass_count)
        self.pairing = InputPairing(self.control_dt_ns, p.force_timeout_s)
        self.estimates = 0
        self.diag = Diagnostics(self, ('malformed_measurements', 'malformed_commands', 'out_of_order_measurements',
                                       'missing_commands', 'buffer_overflows', 'gated_samples', 'missing_samples',
                                       'predict_only_steps'))
        self.feed = RecordFeed(self, 'estimator', p.record_feed)
        self._pub = StepPublisher(self, topics.ESTIMATOR_STATE, self.feed)
        # raw CDR in and out (panto_msgs_py.cdr); typed only for what the codecs do not take
        self._y_codec = cdr.JointStateCodec(self.names)
        self._u_codec = cdr.WrenchZCodec(topics.ACTUATOR_FRAME)
        self._x_codec = cdr.JointStateCodec(self.names, velocity=True, effort=True)
        self._effort = np.zeros(len(self.names))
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
                t_ns, y = stamps.ns_from_stamp(msg.header.stamp), np.asarray(msg.position, dtype=float)
                if y.size == len(self.names) and np.isnan(y).any():
                    # a NaN channel is a missing sample (sensor dropout, lost message: panto_msgs_py.link_faults);
                    # the rest of the message must be valid, the filter then predicts that channel (gating.py)
                    msg.position = np.nan_to_num(y, nan=0.0).tolist()
                reason = convert.check_joint_state(msg, topics.DISPLACEMENT, expected_names=self.names)
            except Exception as error:        # noqa: BLE001
                reason = f'{topics.DISPLACEMENT}: {error}'
        if reason:
            self.diag.count('malformed_measurements', reason)
            return
        accepted, dropped = self.pairing.add_measurement(t_ns, y)
        if not accepted:
            self.diag.count('out_of_order_measurements', f'measurement stamped {t_ns} ns is not newer than the last')
            return
        self._count_overflows(dropped)
        self.sim_clock.advance(t_ns)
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
        self._count_overflows(self.pairing.add_command(t_ns, force))
        self._process()
        if self.pairing.is_next_previous_force(t_ns):
            # u_{k-1} of the next measurement: all of the filter step that does not need y_k, now, while
            # the plant steps (the same operations, PantographEstimator.prepare)
            self.stage.prepare(force)

    def _count_overflows(self, dropped):
        for _ in range(dropped):
            self.diag.count('buffer_overflows', 'input buffer full: oldest entry dropped')

    def _process(self):
        for step in self.pairing.ready():
            if step.missing_command:
                self.diag.count('missing_commands', f'no command stamped {step.t_ns - self.control_dt_ns} ns for the '
                                                    f'measurement at {step.t_ns} ns: using 0 N (the plant fallback)')
            estimate = self.stage.step(step.measurement, step.previous_force_N)
            # robust-update counts (gating.py): published with the next periodic /diagnostics, not per sample
            self.diag.counts.update(self.stage.robustness_counts())
            self._effort[0] = self.stage.contact_force_estimate_N
            self._pub.publish(self._x_codec.encode(step.t_ns, estimate[0::2], estimate[1::2], self._effort))
            self.estimates += 1

    def finish(self):
        self.diag.publish()
        self.feed.close()
        say(self, f'{self.estimates} estimates; {self.diag.summary()}')


def main(args=None):
    sys.exit(run_node(EstimatorNode, args, prog='estimator'))


if __name__ == '__main__':
    main()
