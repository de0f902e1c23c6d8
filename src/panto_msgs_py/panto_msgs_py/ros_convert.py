"""Typed ROS messages of the panto contract from numbers (the message packages are imported here).

Builders take ``stamp`` as either a ``builtin_interfaces/Time`` (use ``stamp_from_ns(t_ns)`` in
nodes) or a number of seconds; the readers are in :mod:`panto_msgs_py.convert`.

A *writer* (:class:`JointStateWriter`, :class:`WrenchZWriter`, ...) holds one message per
publisher and only updates its stamp and values (rclpy serialises inside ``publish()``, so the
object is free again when it returns): the same bytes as the builders, without building a header,
a stamp and arrays per message (the plant's optional outputs). The loop's own messages skip
message objects altogether: :mod:`panto_msgs_py.cdr`.
"""
import array

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PointStamped, WrenchStamped
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension

from panto_msgs_py import topics
from panto_msgs_py.cdr import encode_diagnostic_counts
from panto_msgs_py.convert import GAIN_LABEL_FORMAT
from panto_msgs_py.ros_topics import msg_class
from panto_msgs_py.stamps import ns_from_seconds, ns_from_stamp, sec_nanosec_from_ns


def stamp_from_ns(t_ns):
    """``builtin_interfaces/Time`` for integer nanoseconds; sec = floor(t / 1 s), 0 <= nanosec < 1e9."""
    sec, nanosec = sec_nanosec_from_ns(t_ns)
    return Time(sec=sec, nanosec=nanosec)


def stamp_from_seconds(t_s):
    """``builtin_interfaces/Time`` at the nanosecond nearest to ``t_s`` seconds."""
    return stamp_from_ns(ns_from_seconds(t_s))


def _as_stamp(stamp):
    if hasattr(stamp, 'sec') and hasattr(stamp, 'nanosec'):
        return stamp
    return stamp_from_seconds(stamp)


def header(stamp, frame_id=''):
    """``std_msgs/Header`` with ``stamp`` (a Time or seconds) and ``frame_id``."""
    return Header(stamp=_as_stamp(stamp), frame_id=frame_id)


def _float_array(values):
    # array('d') is what the generated setters accept without a per-element type check.
    data = np.asarray(values, dtype=float).reshape(-1)
    return array.array('d', data.tobytes())


# ------------------------------------------------------------------------------------ messages

def joint_state_from_arrays(stamp, names, position, velocity=None, effort=None):
    """``sensor_msgs/JointState``; ``velocity``/``effort`` None leave those fields empty."""
    names = [str(n) for n in names]
    msg = JointState(header=header(stamp))
    msg.name = names
    msg.position = _float_array(position)
    if len(msg.position) != len(names):
        raise ValueError(f'position has {len(msg.position)} entries for {len(names)} names')
    for field_name, values in (('velocity', velocity), ('effort', effort)):
        if values is not None:
            setattr(msg, field_name, _float_array(values))
            if len(getattr(msg, field_name)) != len(names):
                raise ValueError(f'{field_name} has {len(getattr(msg, field_name))} entries for {len(names)} names')
    return msg


def wrench_z_msg(stamp, frame_id, value):
    """``geometry_msgs/WrenchStamped`` carrying ``value`` in wrench.force.z [N]."""
    msg = WrenchStamped(header=header(stamp, frame_id))
    msg.wrench.force.z = float(value)
    return msg


def accel_z_msg(stamp, frame_id, value):
    """``geometry_msgs/AccelStamped`` carrying ``value`` in accel.linear.z [m/s^2]."""
    msg = AccelStamped(header=header(stamp, frame_id))
    msg.accel.linear.z = float(value)
    return msg


def point_msg(stamp, frame_id, x, y=0.0, z=0.0):
    """``geometry_msgs/PointStamped``; the contact point uses x = along-track position, z = wire height."""
    msg = PointStamped(header=header(stamp, frame_id))
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


def clock_msg(stamp):
    """``rosgraph_msgs/Clock`` at ``stamp`` (a Time or seconds)."""
    return Clock(clock=_as_stamp(stamp))


def gain_msg(K, gamma):
    """``std_msgs/Float64MultiArray``: the n gain entries then gamma, one dimension labelled ``K[n],gamma``.

    ``K`` is the state-feedback row u = K x (shape (n,) or (1, n)); gamma the H-infinity level.
    """
    K = np.asarray(K, dtype=float)
    if K.ndim == 2 and K.shape[0] == 1:
        K = K[0]
    if K.ndim != 1 or K.size == 0:
        raise ValueError(f'K must be a non-empty row (shape (n,) or (1, n)), got shape {np.shape(K)}')
    n = K.size
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=GAIN_LABEL_FORMAT.format(n=n), size=n + 1, stride=n + 1)]
    msg.layout.data_offset = 0
    msg.data = _float_array(np.append(K, float(gamma)))
    return msg


def diagnostic_counts_msg(stamp, node_name, counts, message=''):
    """The ``diagnostic_msgs/DiagnosticArray`` of :func:`panto_msgs_py.cdr.encode_diagnostic_counts` (the one
    definition of the status: level, default message, hardware id) as a typed message."""
    return deserialize_message(encode_diagnostic_counts(ns_from_stamp(stamp), node_name, counts, message),
                               DiagnosticArray)


# ------------------------------------------------------------------------- reusable writers

def _set_stamp(stamp, t_ns):
    stamp.sec, stamp.nanosec = sec_nanosec_from_ns(t_ns)


class JointStateWriter:
    """One ``sensor_msgs/JointState`` reused for every message of a publisher (same bytes as
    :func:`joint_state_from_arrays`); ``velocity=True`` fills velocities too."""

    def __init__(self, names, velocity=False):
        self.msg = JointState(header=header(stamp_from_ns(0)))
        self.msg.name = [str(n) for n in names]
        self.count = len(self.msg.name)
        self.velocity = velocity

    def fill(self, t_ns, position, velocity=None):
        """The message stamped ``t_ns`` with these values (raises ValueError on a wrong length)."""
        msg = self.msg
        _set_stamp(msg.header.stamp, t_ns)
        msg.position = _float_array(position)
        if len(msg.position) != self.count:
            raise ValueError(f'position has {len(msg.position)} entries for {self.count} names')
        if self.velocity:
            msg.velocity = _float_array(velocity)
            if len(msg.velocity) != self.count:
                raise ValueError(f'velocity has {len(msg.velocity)} entries for {self.count} names')
        return msg


class WrenchZWriter:
    """One ``geometry_msgs/WrenchStamped`` (force.z) reused, as :func:`wrench_z_msg` builds it."""

    def __init__(self, frame_id):
        self.msg = wrench_z_msg(stamp_from_ns(0), frame_id, 0.0)

    def fill(self, t_ns, value):
        _set_stamp(self.msg.header.stamp, t_ns)
        self.msg.wrench.force.z = float(value)
        return self.msg


class AccelZWriter:
    """One ``geometry_msgs/AccelStamped`` (linear.z) reused, as :func:`accel_z_msg` builds it."""

    def __init__(self, frame_id):
        self.msg = accel_z_msg(stamp_from_ns(0), frame_id, 0.0)

    def fill(self, t_ns, value):
        _set_stamp(self.msg.header.stamp, t_ns)
        self.msg.accel.linear.z = float(value)
        return self.msg


class PointWriter:
    """One ``geometry_msgs/PointStamped`` reused, as :func:`point_msg` builds it."""

    def __init__(self, frame_id):
        self.msg = point_msg(stamp_from_ns(0), frame_id, 0.0)

    def fill(self, t_ns, x, y=0.0, z=0.0):
        _set_stamp(self.msg.header.stamp, t_ns)
        point = self.msg.point
        point.x, point.y, point.z = float(x), float(y), float(z)
        return self.msg


def deserialize(data, topic):
    """The typed message of a raw sample on a contract topic (the slow path after a codec said no)."""
    return deserialize_message(data, msg_class(topics.TOPICS[topic]))
