"""The rclpy side of the topic table: each topic's message class and ``QoSProfile``.

The table itself (names, type names, QoS as data) is pure: panto_msgs_py.topics, panto_msgs_py.qos.
"""
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PointStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

# 'pkg/msg/Type' -> generated class, for every type of the contract (test_topics_qos checks the table)
MESSAGE_CLASSES = {f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}': cls
                   for cls in (AccelStamped, Clock, DiagnosticArray, Float64MultiArray, JointState, PointStamped,
                               WrenchStamped)}


def msg_class(spec):
    """The generated message class of a topic spec (or of a ``pkg/msg/Type`` name)."""
    return MESSAGE_CLASSES[getattr(spec, 'msg_type', spec)]


def qos_profile(spec):
    """The ``rclpy.qos.QoSProfile`` of a ``QosSpec`` (or of a topic spec, through its ``qos``)."""
    spec = getattr(spec, 'qos', spec)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if spec.history == 'keep_last' else HistoryPolicy.KEEP_ALL,
        depth=spec.depth,
        reliability=(ReliabilityPolicy.RELIABLE if spec.reliability == 'reliable'
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))
