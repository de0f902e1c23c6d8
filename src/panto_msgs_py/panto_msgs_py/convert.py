"""ROS messages <-> numpy, and sim time as integer nanoseconds.

Time: the simulation counts steps k and holds t_k = k * dt_ns as an **integer** number of
nanoseconds (:func:`time_ns_from_step`), so a long run never drifts the way summing float dt does.
:func:`stamp_from_ns` / :func:`ns_from_stamp` convert exactly; the float-second forms
(:func:`stamp_from_seconds`, :func:`seconds_from_stamp`) round to the nearest nanosecond and so
round-trip exactly while a float second still resolves a nanosecond (|t| < 2**22 s, 48 days).

Builders take ``stamp`` as either a ``builtin_interfaces/Time`` (use ``stamp_from_ns(t_ns)`` in
nodes) or a number of seconds. Readers return the stamp as integer nanoseconds ``t_ns``. Readers
are duck-typed, so they also accept the objects mcap_ros2's decoder returns.

Receivers validate before use: :func:`check_finite_array` and :func:`check_joint_state` return a
one-line reason or None, so a node counts and drops a malformed message instead of crashing.

A *writer* (:class:`JointStateWriter`, :class:`WrenchZWriter`, ...) holds one message per
publisher and only updates its stamp and values (rclpy serialises inside ``publish()``, so the
object is free again when it returns): the same bytes as the builders, without building a header,
a stamp and arrays per message (the plant's optional outputs). The loop's own messages skip
message objects altogether: :mod:`panto_msgs_py.wire`.
"""
import array
import math
import operator

import numpy as np

NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1

GAIN_LABEL_FORMAT = 'K[{n}],gamma'


class MalformedMessage(ValueError):
    """A received message that does not follow the panto contract (one-line reason)."""


# ---------------------------------------------------------------------------------------- time

def time_ns_from_step(k, dt_ns):
    """t_k = k * dt_ns in integer nanoseconds (both arguments must be integers)."""
    return operator.index(k) * operator.index(dt_ns)


def ns_from_seconds(t_s):
    """Nearest integer nanosecond to ``t_s`` seconds, without the error of ``t_s * 1e9``."""
    t_s = float(t_s)
    if not math.isfinite(t_s):
        raise ValueError(f'time {t_s!r} s is not finite')
    whole = math.floor(t_s)
    # t_s - whole is exact in binary floating point; only the fraction is scaled and rounded.
    return int(whole) * NS_PER_S + round((t_s - whole) * NS_PER_S)


def seconds_from_ns(t_ns):
    """``t_ns`` as float seconds, correctly rounded (int / float true division)."""
    return operator.index(t_ns) / NS_PER_S


def stamp_from_ns(t_ns):
    """``builtin_interfaces/Time`` for integer nanoseconds; sec = floor(t / 1 s), 0 <= nanosec < 1e9."""
    from builtin_interfaces.msg import Time
    sec, nanosec = divmod(operator.index(t_ns), NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f'time {t_ns} ns does not fit builtin_interfaces/Time (int32 seconds)')
    return Time(sec=sec, nanosec=nanosec)


def ns_from_stamp(stamp):
    """Integer nanoseconds of a ``builtin_interfaces/Time`` (or any object with sec/nanosec)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_from_seconds(t_s):
    """``builtin_interfaces/Time`` at the nanosecond nearest to ``t_s`` seconds."""
    return stamp_from_ns(ns_from_seconds(t_s))


def seconds_from_stamp(stamp):
    """A stamp as float seconds (correctly rounded from its integer nanoseconds)."""
    return ns_from_stamp(stamp) / NS_PER_S


def _as_stamp(stamp):
    if hasattr(stamp, 'sec') and hasattr(stamp, 'nanosec'):
        return stamp
    return stamp_from_seconds(stamp)


def header(stamp, frame_id=''):
    """``std_msgs/Header`` with ``stamp`` (a Time or seconds) and ``frame_id``."""
    from std_msgs.msg import Header
    return Header(stamp=_as_stamp(stamp), frame_id=frame_id)


def _float_array(values):
    # array('d') is what the generated setters accept without a per-element type check.
    data = np.asarray(values, dtype=float).reshape(-1)
    return array.array('d', data.tobytes())


# ------------------------------------------------------------------------------------ messages

def joint_state_from_arrays(stamp, names, position, velocity=None, effort=None):
    """``sensor_msgs/JointState``; ``velocity``/``effort`` None leave those fields empty."""
    from sensor_msgs.msg import JointState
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


def arrays_from_joint_state(msg):
    """``(t_ns, names, position, velocity)``; velocity is an empty array when not sent."""
    return (ns_from_stamp(msg.header.stamp), list(msg.name),
            np.asarray(msg.position, dtype=float), np.asarray(msg.velocity, dtype=float))


def wrench_z_msg(stamp, frame_id, value):
    """``geometry_msgs/WrenchStamped`` carrying ``value`` in wrench.force.z [N]."""
    from geometry_msgs.msg import WrenchStamped
    msg = WrenchStamped(header=header(stamp, frame_id))
    msg.wrench.force.z = float(value)
    return msg


def wrench_z(msg):
    """``(t_ns, wrench.force.z)`` of a WrenchStamped."""
    return ns_from_stamp(msg.header.stamp), float(msg.wrench.force.z)


def accel_z_msg(stamp, frame_id, value):
    """``geometry_msgs/AccelStamped`` carrying ``value`` in accel.linear.z [m/s^2]."""
    from geometry_msgs.msg import AccelStamped
    msg = AccelStamped(header=header(stamp, frame_id))
    msg.accel.linear.z = float(value)
    return msg


def accel_z(msg):
    """``(t_ns, accel.linear.z)`` of an AccelStamped."""
    return ns_from_stamp(msg.header.stamp), float(msg.accel.linear.z)


def point_msg(stamp, frame_id, x, y=0.0, z=0.0):
    """``geometry_msgs/PointStamped``; the contact point uses x = along-track position, z = wire height."""
    from geometry_msgs.msg import PointStamped
    msg = PointStamped(header=header(stamp, frame_id))
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


def point_xyz(msg):
    """``(t_ns, x, y, z)`` of a PointStamped."""
    point = msg.point
    return ns_from_stamp(msg.header.stamp), float(point.x), float(point.y), float(point.z)


def clock_msg(stamp):
    """``rosgraph_msgs/Clock`` at ``stamp`` (a Time or seconds)."""
    from rosgraph_msgs.msg import Clock
    return Clock(clock=_as_stamp(stamp))


def clock_ns(msg):
    """Integer nanoseconds of a ``rosgraph_msgs/Clock``."""
    return ns_from_stamp(msg.clock)


def gain_msg(K, gamma):
    """``std_msgs/Float64MultiArray``: the n gain entries then gamma, one dimension labelled ``K[n],gamma``.

    ``K`` is the state-feedback row u = K x (shape (n,) or (1, n)); gamma the H-infinity level.
    """
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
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


def gain_from_msg(msg):
    """``(K, gamma)`` from :func:`gain_msg`'s layout; raises :class:`MalformedMessage` otherwise."""
    dims = list(msg.layout.dim)
    data = np.asarray(msg.data, dtype=float)
    if len(dims) != 1:
        raise MalformedMessage(f'gain layout has {len(dims)} dimensions, expected 1 labelled "K[n],gamma"')
    n = int(dims[0].size) - 1
    if dims[0].label != GAIN_LABEL_FORMAT.format(n=n) or n < 1:
        raise MalformedMessage(f'gain layout label {dims[0].label!r} with size {dims[0].size} is not "K[n],gamma"')
    if msg.layout.data_offset != 0 or data.size != n + 1:
        raise MalformedMessage(f'gain data has {data.size} values, layout says {n + 1}')
    reason = check_finite_array('gain', data, n + 1)
    if reason:
        raise MalformedMessage(reason)
    return data[:n].copy(), float(data[n])


def diagnostic_counts_msg(stamp, node_name, counts, message=''):
    """``diagnostic_msgs/DiagnosticArray`` with one status for ``node_name`` listing integer ``counts``.

    The level is OK when every count is zero, WARN otherwise; ``hardware_id`` is ``panto``.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    counts = {str(key): int(value) for key, value in counts.items()}
    level = DiagnosticStatus.OK if not any(counts.values()) else DiagnosticStatus.WARN
    status = DiagnosticStatus(level=level, name=node_name, hardware_id='panto',
                              message=message or ('ok' if level == DiagnosticStatus.OK else 'messages dropped'),
                              values=[KeyValue(key=key, value=str(value)) for key, value in sorted(counts.items())])
    return DiagnosticArray(header=header(stamp), status=[status])


def counts_from_diagnostic_array(msg):
    """``{status name: {key: int}}`` from :func:`diagnostic_counts_msg` messages."""
    result = {}
    for status in msg.status:
        values = {}
        for pair in status.values:
            try:
                values[pair.key] = int(pair.value)
            except ValueError:
                raise MalformedMessage(f'diagnostic {status.name}: {pair.key}={pair.value!r} is not an integer') from None
        result[status.name] = values
    return result


# ------------------------------------------------------------------------- reusable writers

def _set_stamp(stamp, t_ns):
    sec, nanosec = divmod(operator.index(t_ns), NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f'time {t_ns} ns does not fit builtin_interfaces/Time (int32 seconds)')
    stamp.sec = sec
    stamp.nanosec = nanosec


class JointStateWriter:
    """One ``sensor_msgs/JointState`` reused for every message of a publisher (same bytes as
    :func:`joint_state_from_arrays`); ``velocity=True`` fills velocities too."""

    def __init__(self, names, velocity=False):
        from sensor_msgs.msg import JointState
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


# ---------------------------------------------------------------------------------- validation

def check_finite_array(name, arr, expected_len=None):
    """Return why ``arr`` is unusable (wrong length, not numbers, not finite), or None when it is fine."""
    try:
        data = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        return f'{name} is not an array of numbers'
    if data.ndim != 1:
        return f'{name} has shape {data.shape}, expected a flat array'
    if expected_len is not None and data.size != expected_len:
        return f'{name} has {data.size} entries, expected {expected_len}'
    if not np.all(np.isfinite(data)):
        bad = int(np.flatnonzero(~np.isfinite(data))[0])
        return f'{name}[{bad}]={float(data[bad])!r} is not finite'
    return None


def check_joint_state(msg, topic, expected_names=None, expected_len=None, require_velocity=False):
    """Return why a received JointState is unusable, or None; checks names, lengths and finiteness."""
    names = list(msg.name)
    if expected_names is not None and names != list(expected_names):
        return f'{topic}: joint names {names} differ from {list(expected_names)}'
    count = len(expected_names) if expected_names is not None else expected_len
    if count is None:
        count = len(names)
    reason = check_finite_array(f'{topic}.position', msg.position, count)
    if reason:
        return reason
    if require_velocity or len(msg.velocity):
        reason = check_finite_array(f'{topic}.velocity', msg.velocity, count)
        if reason:
            return reason
    return None


def check_finite_scalar(name, value):
    """Return why ``value`` is not a finite number, or None."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return f'{name}={value!r} is not a number'
    return None if math.isfinite(number) else f'{name}={number!r} is not finite'
