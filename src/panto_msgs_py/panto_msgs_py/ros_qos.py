"""The rclpy ``QoSProfile`` of a :class:`panto_msgs_py.qos.QosSpec` (the data lives in qos.py)."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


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
