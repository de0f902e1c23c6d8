"""Launch-free rclpy helpers for the recording and replay tests (ros2-tooling.md, section 6).

The Context and ``spin_until`` are the contract's: panto_msgs_py.ros_node.ros_context / spin_until.
"""
import numpy as np

from panto_msgs_py import ros_convert
from panto_msgs_py import topics as T
from panto_msgs_py.ros_topics import msg_class, qos_profile

LOOP_TOPICS = (T.CLOCK, T.PANTOGRAPH_STATE, T.CONTACT_FORCE, T.COLLECTOR_ACCELERATION, T.CONTACT_POINT,
               T.SUPPORT_UPLIFT, T.APPLIED_FORCE, T.DISPLACEMENT, T.ESTIMATOR_STATE, T.ACTUATOR_FORCE)
DT_NS = 1_000_000


class StepPublisher:
    """Publishes step k of every loop topic (stamped k * 1 ms) and the gain once, like the graph would."""

    def __init__(self, node):
        self.node = node
        self.pubs = {name: node.create_publisher(msg_class(T.TOPICS[name]), name, qos_profile(T.TOPICS[name]))
                     for name in LOOP_TOPICS + (T.CONTROLLER_GAIN,)}
        self.names = T.joint_names(3)
        self.supports = T.support_names(5)

    def matched(self):
        return all(pub.get_subscription_count() > 0 for pub in self.pubs.values())

    def publish_gain(self, K=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0), gamma=1.5):
        self.pubs[T.CONTROLLER_GAIN].publish(ros_convert.gain_msg(K, gamma))

    def value(self, k):
        return 100.0 + np.sin(0.01 * k)

    def publish_step(self, k):
        t = ros_convert.stamp_from_ns(k * DT_NS)
        v = self.value(k)
        p = self.pubs
        p[T.CLOCK].publish(ros_convert.clock_msg(t))
        p[T.PANTOGRAPH_STATE].publish(ros_convert.joint_state_from_arrays(t, self.names, [v, 2 * v, 3 * v], [1, 2, 3]))
        p[T.CONTACT_FORCE].publish(ros_convert.wrench_z_msg(t, 'collector', v))
        p[T.COLLECTOR_ACCELERATION].publish(ros_convert.accel_z_msg(t, 'collector', -v))
        p[T.CONTACT_POINT].publish(ros_convert.point_msg(t, 'track', 0.1 * k, 0.0, 5.3))
        p[T.SUPPORT_UPLIFT].publish(ros_convert.joint_state_from_arrays(t, self.supports, np.full(5, 1e-3 * v)))
        p[T.APPLIED_FORCE].publish(ros_convert.wrench_z_msg(t, 'actuator', 0.5 * v))
        p[T.DISPLACEMENT].publish(ros_convert.joint_state_from_arrays(t, self.names, [v, v, v]))
        p[T.ESTIMATOR_STATE].publish(ros_convert.joint_state_from_arrays(t, self.names, [v, v, v], [0, 0, 0]))
        p[T.ACTUATOR_FORCE].publish(ros_convert.wrench_z_msg(t, 'actuator', 0.5 * v))
