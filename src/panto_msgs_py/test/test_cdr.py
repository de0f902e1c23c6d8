"""The loop's CDR codecs: the same bytes as the MCAP encoders, read back from any rclpy serialisation,
and None (the typed fallback) for everything that is not exactly the loop's layout."""
import math
import struct

import numpy as np
import pytest

from panto_msgs_py import cdr, ros_convert, stamps
from panto_msgs_py.cdr import ClockCodec, JointStateCodec, WrenchZCodec
from panto_msgs_py.topics import ACTUATOR_FRAME, joint_names

NAMES = joint_names(3)
T_NS = 3 * stamps.NS_PER_S + 7


def _typed(msg):
    from rclpy.serialization import serialize_message
    return serialize_message(msg)                     # its padding bytes are not zeroed: the codecs ignore them


@pytest.mark.parametrize('velocity', [True, False])
def test_joint_state_codec_both_ways(velocity):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    codec = JointStateCodec(NAMES, velocity=velocity)
    position = np.array([0.1, -2e-300, 3.0])
    speed = np.array([4.0, 5.0, -6.5])[::-1] if velocity else None          # a strided view is fine
    data = codec.encode(T_NS, position, speed)
    assert data == cdr.encode_joint_state(T_NS, NAMES, position, speed if velocity else ())
    msg = deserialize_message(data, JointState)
    assert msg.name == NAMES and list(msg.position) == list(position) and stamps.ns_from_stamp(msg.header.stamp) == T_NS
    for payload in (data, _typed(ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(T_NS), NAMES, position, speed))):
        t_ns, got_position, got_velocity = codec.decode(payload)
        assert t_ns == T_NS and np.array_equal(got_position, position)
        assert (got_velocity is None) if not velocity else np.array_equal(got_velocity, speed)


@pytest.mark.parametrize('msg', [
    ros_convert.joint_state_from_arrays(0, NAMES[:2], [1.0, 2.0], [1.0, 2.0]),               # wrong size
    ros_convert.joint_state_from_arrays(0, ['a', 'b', 'c'], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]),   # wrong names
    ros_convert.joint_state_from_arrays(0, NAMES, [1.0, math.nan, 3.0], [1.0, 2.0, 3.0]),     # not finite
    ros_convert.joint_state_from_arrays(0, NAMES, [1.0, 2.0, 3.0], [1.0, math.inf, 3.0]),
    ros_convert.joint_state_from_arrays(0, NAMES, [1.0, 2.0, 3.0]),                           # no velocity
    ros_convert.joint_state_from_arrays(0, NAMES, [1.0, 2.0, 3.0], [1.0, 2.0, 3.0], [0.0, 0.0, 0.0]),   # effort
])
def test_joint_state_codec_leaves_anything_else_to_the_typed_path(msg):
    assert JointStateCodec(NAMES, velocity=True).decode(_typed(msg)) is None


def test_joint_state_codec_refuses_big_endian_and_short_payloads():
    codec = JointStateCodec(NAMES)
    data = codec.encode(T_NS, [1.0, 2.0, 3.0])
    assert codec.decode(b'\x00\x00' + data[2:]) is None and codec.decode(data[:-8]) is None
    with pytest.raises(ValueError, match='2 values for 3 names'):
        codec.encode(0, [1.0, 2.0])
    with pytest.raises(ValueError, match='does not fit'):
        codec.encode(2 ** 31 * stamps.NS_PER_S, [1.0, 2.0, 3.0])


def test_wrench_and_clock_codecs():
    codec = WrenchZCodec(ACTUATOR_FRAME)
    data = codec.encode(T_NS, -12.5)
    assert data == cdr.encode_wrench_stamped(T_NS, ACTUATOR_FRAME, (0.0, 0.0, -12.5))
    assert codec.decode(_typed(ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(T_NS), ACTUATOR_FRAME, 3.25))) == (T_NS, 3.25)
    assert codec.decode(_typed(ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(T_NS), 'collector', 3.25))) is None
    t_ns, force = codec.decode(codec.encode(T_NS, math.inf))           # the receivers refuse it themselves
    assert t_ns == T_NS and force == math.inf
    assert ClockCodec().encode(T_NS) == cdr.encode_clock(T_NS)
    assert ClockCodec.decode(_typed(ros_convert.clock_msg(ros_convert.stamp_from_ns(T_NS)))) == T_NS
    assert ClockCodec.decode(b'\x00\x01') is None
    assert struct.unpack_from('<d', data, len(data) - 32)[0] == -12.5     # force.z, then the torque


def test_writers_give_the_builders_messages():
    # compared as messages: rclpy leaves the padding bytes of its serialisation uninitialised
    from rclpy.serialization import deserialize_message
    position, velocity = np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])
    writer = ros_convert.JointStateWriter(NAMES, velocity=True)

    def same(a, b):
        return deserialize_message(_typed(a), type(a)) == deserialize_message(_typed(b), type(b))
    for t_ns in (0, T_NS, 5):
        assert same(writer.fill(t_ns, position, velocity),
                    ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(t_ns), NAMES, position, velocity))
    assert same(ros_convert.WrenchZWriter('actuator').fill(T_NS, 2.5), ros_convert.wrench_z_msg(ros_convert.stamp_from_ns(T_NS), 'actuator', 2.5))
    assert same(ros_convert.AccelZWriter('collector').fill(T_NS, -1.5), ros_convert.accel_z_msg(ros_convert.stamp_from_ns(T_NS), 'collector', -1.5))
    assert same(ros_convert.PointWriter('track').fill(T_NS, 1.0, z=5.3), ros_convert.point_msg(ros_convert.stamp_from_ns(T_NS), 'track', 1.0, z=5.3))
    assert not same(writer.fill(1, position, velocity),
                    ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(2), NAMES, position, velocity))   # the stamp counts
    with pytest.raises(ValueError, match='position has 2 entries for 3 names'):
        writer.fill(0, [1.0, 2.0], velocity)


def test_joint_state_codec_with_effort_both_ways():
    """estimator/state carries the contact-force estimate in effort: the same bytes as the MCAP encoder,
    rclpy reads them, and the codec reads rclpy's serialisation back exactly."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    codec = JointStateCodec(NAMES, velocity=True, effort=True)
    position, speed, effort = np.array([0.1, 0.2, 0.3]), np.array([-1.0, 2.5, 1e-17]), np.array([151.25, 0.0, 0.0])
    data = codec.encode(T_NS, position, speed, effort)
    assert data == cdr.encode_joint_state(T_NS, NAMES, position, speed, effort)
    msg = deserialize_message(data, JointState)
    assert list(msg.effort) == list(effort) and list(msg.velocity) == list(speed)
    for payload in (data, _typed(ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(T_NS), NAMES, position,
                                                                     speed, effort))):
        t_ns, got_position, got_velocity, got_effort = codec.decode(payload)
        assert t_ns == T_NS and np.array_equal(got_position, position) and np.array_equal(got_velocity, speed)
        assert got_effort.tobytes() == effort.tobytes()
    # the layout without effort is not this one (the controller then reads it typed)
    assert codec.decode(JointStateCodec(NAMES, velocity=True).encode(T_NS, position, speed)) is None


@pytest.mark.parametrize('counts, message', [({'late_commands': 0, 'actuator_timeouts': 0}, ''),
                                             ({'b': 3, 'a': 0}, ''), ({}, 'recording'), ({'x': 1}, 'custom ü')])
def test_diagnostic_counts_bytes_decode_to_the_status_they_describe(counts, message):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import deserialize_message

    from panto_msgs_py.ros_convert import stamp_from_ns
    t_ns = 12_345_678_901
    decoded = deserialize_message(cdr.encode_diagnostic_counts(t_ns, 'plant/loop_latency', counts, message),
                                  DiagnosticArray)
    warn = any(counts.values())
    expected = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK, name='plant/loop_latency',
        message=message or ('messages dropped' if warn else 'ok'), hardware_id='panto',
        values=[KeyValue(key=key, value=str(value)) for key, value in sorted(counts.items())])])
    expected.header.stamp = stamp_from_ns(t_ns)
    assert decoded == expected
