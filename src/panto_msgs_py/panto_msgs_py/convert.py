"""Received ROS messages -> numbers, and the checks a receiver runs before using them (no ROS needed).

Readers are duck-typed: they take rclpy's generated messages and the objects mcap_ros2's decoder
returns alike, and return stamps as integer nanoseconds ``t_ns`` (:mod:`panto_msgs_py.stamps`).
Building typed messages needs the message packages: :mod:`panto_msgs_py.ros_convert`.

Receivers validate before use: :func:`check_finite_array` and :func:`check_joint_state` return a
one-line reason or None, so a node counts and drops a malformed message instead of crashing.
"""
import math

import numpy as np

from panto_msgs_py.stamps import ns_from_stamp

GAIN_LABEL_FORMAT = 'K[{n}],gamma'


class MalformedMessage(ValueError):
    """A received message that does not follow the panto contract (one-line reason)."""


# ------------------------------------------------------------------------------------ readers

def arrays_from_joint_state(msg):
    """``(t_ns, names, position, velocity)``; velocity is an empty array when not sent."""
    return (ns_from_stamp(msg.header.stamp), list(msg.name),
            np.asarray(msg.position, dtype=float), np.asarray(msg.velocity, dtype=float))


def wrench_z(msg):
    """``(t_ns, wrench.force.z)`` of a WrenchStamped."""
    return ns_from_stamp(msg.header.stamp), float(msg.wrench.force.z)


def accel_z(msg):
    """``(t_ns, accel.linear.z)`` of an AccelStamped."""
    return ns_from_stamp(msg.header.stamp), float(msg.accel.linear.z)


def point_xyz(msg):
    """``(t_ns, x, y, z)`` of a PointStamped."""
    point = msg.point
    return ns_from_stamp(msg.header.stamp), float(point.x), float(point.y), float(point.z)


def clock_ns(msg):
    """Integer nanoseconds of a ``rosgraph_msgs/Clock``."""
    return ns_from_stamp(msg.clock)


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
