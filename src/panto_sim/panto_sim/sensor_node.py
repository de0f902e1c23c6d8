"""The sensors node: noisy displacements of every mass at each control instant (SensorStage).

On each ``plant/pantograph_state`` stamped at a control instant t_k (k % control_period_steps == 0)
it draws y_k = x_k + v_k from the run's seeded generator (``sensor_rng(seed)``, the same stream as
the offline loop's :class:`panto_sim.sensors.SensorStage`) and publishes ``sensors/displacement`` stamped t_k.
States at other steps are ignored; malformed, non-finite, wrong-size or repeated (stamp not newer)
states are dropped and counted, so the generator never draws out of turn.
"""
import dataclasses
import sys

import numpy as np
from rclpy.node import Node

from panto_msgs_py import cdr, convert, stamps, topics
from panto_msgs_py.fault_spec import FaultsParameters, load_faults
from panto_msgs_py.ros_clock import default_use_sim_time, StampClock
from panto_msgs_py.ros_convert import deserialize
from panto_msgs_py.ros_diagnostics import Diagnostics
from panto_msgs_py.record_feed import RecordFeedParameters
from panto_msgs_py.ros_node import declare_node_parameters, run_node, say
from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import check_dt_ns, ScenarioParameters
from panto_sim.sensors import SensorSettings, SensorStage


@dataclasses.dataclass(frozen=True)
class SensorParameters(ScenarioParameters, SensorSettings, FaultsParameters, RecordFeedParameters):
    """Parameters of the ``sensors`` node: the scenario and :class:`~panto_sim.sensors.SensorSettings`."""


class SensorNode(Node):
    def __init__(self, argv=None, **node_options):
        super().__init__('sensors', **node_options)
        self.params = p = declare_node_parameters(self, SensorParameters, argv)
        default_use_sim_time(self)
        self.dt_ns = check_dt_ns(p)
        self.control_dt_ns = self.dt_ns * p.control_period_steps
        pantograph = p.load_pantograph()
        self.stage = SensorStage(p, pantograph.mass_count, p.seed, control_dt_s=p.control_dt_s,
                                 faults=load_faults(p.faults_file, pantograph.mass_count) if p.faults_file else None)
        self.stage.prepare()
        self.names = topics.joint_names(pantograph.mass_count)
        self.last_ns = None
        self.measured = 0
        self.diag = Diagnostics(self, ('malformed_states', 'out_of_order_states'))
        self.feed = RecordFeed(self, 'sensors', p.record_feed)
        self._pub = StepPublisher(self, topics.DISPLACEMENT, self.feed)
        self._state_codec = cdr.JointStateCodec(self.names, velocity=True)   # raw CDR in and out
        self._y_codec = cdr.JointStateCodec(self.names)
        self.sim_clock = StampClock(self)     # sim time from the states' stamps, not from /clock
        spec = topics.TOPICS[topics.PANTOGRAPH_STATE]
        self.create_subscription(msg_class(spec), topics.PANTOGRAPH_STATE, self._on_state, qos_profile(spec),
                                 raw=True)

    def _on_state(self, data):
        decoded = self._state_codec.decode(data)
        if decoded is not None:
            t_ns, position, reason = decoded[0], decoded[1], None
        else:                                 # not the loop's layout: typed, with the reason if it is bad
            try:
                msg = deserialize(data, topics.PANTOGRAPH_STATE)
                reason = convert.check_joint_state(msg, topics.PANTOGRAPH_STATE, expected_names=self.names)
                t_ns, position = stamps.ns_from_stamp(msg.header.stamp), np.asarray(msg.position, dtype=float)
            except Exception as error:        # noqa: BLE001
                reason = f'{topics.PANTOGRAPH_STATE}: {error}'
        if reason:
            self.diag.count('malformed_states', reason)
            return
        self.sim_clock.advance(t_ns)
        if t_ns % self.control_dt_ns:
            return                            # not a control instant
        if self.last_ns is not None and t_ns <= self.last_ns:
            self.diag.count('out_of_order_states', f'state stamped {t_ns} ns is not newer than {self.last_ns} ns')
            return
        self.last_ns = t_ns
        y = self.stage.measure(position)
        self._pub.publish(self._y_codec.encode(t_ns, y))
        self.measured += 1
        self.stage.prepare()                  # the next noise now, not when the next state is waiting

    def finish(self):
        self.diag.publish()
        self.feed.close()
        say(self, f'{self.measured} measurements; {self.diag.summary()}')


def main(args=None):
    sys.exit(run_node(SensorNode, args, prog='sensors'))


if __name__ == '__main__':
    main()
