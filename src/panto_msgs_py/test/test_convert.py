"""Messages <-> numpy both ways, exact integer-nanosecond time, validation of received data."""
import numpy as np
import pytest

from panto_msgs_py import convert as C
from panto_msgs_py import ros_convert, stamps
from panto_msgs_py.topics import joint_names


def test_time_from_step_is_exact_integer_arithmetic():
    dt_ns = 500_000                                   # 0.5 ms
    assert stamps.time_ns_from_step(2_000_000, dt_ns) == 1_000 * stamps.NS_PER_S
    # Summing float dt drifts; k*dt_ns does not.
    assert sum([0.0005] * 2_000_000) != 1000.0
    with pytest.raises(TypeError):
        stamps.time_ns_from_step(1.0, dt_ns)


@pytest.mark.parametrize('t_ns', [0, 1, 999_999_999, 1_000_000_000, 123_456_789_012, -1, -1_700_000_000,
                                  (2 ** 31 - 1) * stamps.NS_PER_S + 999_999_999])
def test_stamp_round_trips_exactly(t_ns):
    stamp = ros_convert.stamp_from_ns(t_ns)
    assert 0 <= stamp.nanosec < stamps.NS_PER_S
    assert stamps.ns_from_stamp(stamp) == t_ns
    if abs(t_ns) < 2 ** 22 * stamps.NS_PER_S:        # where float seconds still resolve 1 ns
        assert stamps.ns_from_stamp(ros_convert.stamp_from_seconds(stamps.seconds_from_stamp(stamp))) == t_ns


def test_seconds_round_trip_for_random_stamps():
    rng = np.random.default_rng(7)
    for t_ns in rng.integers(-2 ** 22 * stamps.NS_PER_S, 2 ** 22 * stamps.NS_PER_S, size=2000):
        t_ns = int(t_ns)
        assert stamps.ns_from_seconds(stamps.seconds_from_ns(t_ns)) == t_ns
    assert ros_convert.stamp_from_seconds(-1.7).sec == -2 and ros_convert.stamp_from_seconds(-1.7).nanosec == 300_000_000
    with pytest.raises(ValueError):
        ros_convert.stamp_from_ns(2 ** 31 * stamps.NS_PER_S)
    with pytest.raises(ValueError):
        stamps.ns_from_seconds(float('nan'))


def test_joint_state_both_ways():
    names = joint_names(3)
    msg = ros_convert.joint_state_from_arrays(ros_convert.stamp_from_ns(1_234_567_890), names, np.array([0.1, 0.2, 0.3]), [1.0, 2.0, 3.0])
    assert list(msg.effort) == []
    t_ns, back_names, position, velocity = C.arrays_from_joint_state(msg)
    assert t_ns == 1_234_567_890 and back_names == names
    np.testing.assert_array_equal(position, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(velocity, [1.0, 2.0, 3.0])
    only_position = ros_convert.joint_state_from_arrays(0.5, ['support_0'], [0.01])
    assert C.arrays_from_joint_state(only_position)[0] == 500_000_000
    assert C.arrays_from_joint_state(only_position)[3].size == 0
    with pytest.raises(ValueError, match='velocity has 2 entries for 3 names'):
        ros_convert.joint_state_from_arrays(0.0, names, [0, 0, 0], [0, 0])


def test_scalar_messages_both_ways():
    stamp = ros_convert.stamp_from_ns(42)
    wrench = ros_convert.wrench_z_msg(stamp, 'collector', 123.5)
    assert wrench.header.frame_id == 'collector' and C.wrench_z(wrench) == (42, 123.5)
    assert C.accel_z(ros_convert.accel_z_msg(stamp, 'collector', -9.5)) == (42, -9.5)
    assert C.point_xyz(ros_convert.point_msg(stamp, 'track', 83.3, z=5.3)) == (42, 83.3, 0.0, 5.3)
    assert C.clock_ns(ros_convert.clock_msg(ros_convert.stamp_from_ns(7_000_000_001))) == 7_000_000_001


def test_gain_both_ways_and_malformed():
    K = np.array([[1.0, -2.0, 3.5, 0.0, 5.0, -6.25]])
    msg = ros_convert.gain_msg(K, 1.75)
    assert msg.layout.dim[0].label == 'K[6],gamma' and msg.layout.dim[0].size == 7
    K_back, gamma = C.gain_from_msg(msg)
    np.testing.assert_array_equal(K_back, K[0])
    assert gamma == 1.75
    msg.data = msg.data[:-1]
    with pytest.raises(C.MalformedMessage, match='gain data has 6 values, layout says 7'):
        C.gain_from_msg(msg)
    bad = ros_convert.gain_msg([1.0, float('nan')], 2.0)
    with pytest.raises(C.MalformedMessage, match=r'gain\[1\]=nan is not finite'):
        C.gain_from_msg(bad)
    with pytest.raises(ValueError):
        ros_convert.gain_msg(np.zeros((2, 2)), 1.0)


def test_diagnostics_both_ways():
    msg = ros_convert.diagnostic_counts_msg(ros_convert.stamp_from_ns(5), 'estimator', {'malformed': 2, 'dropped': 0, 'stale': 1})
    assert msg.status[0].level == msg.status[0].WARN
    assert C.counts_from_diagnostic_array(msg) == {'estimator': {'dropped': 0, 'malformed': 2, 'stale': 1}}
    ok = ros_convert.diagnostic_counts_msg(ros_convert.stamp_from_ns(5), 'plant', {'dropped': 0})
    assert ok.status[0].level == ok.status[0].OK


@pytest.mark.parametrize('values, expected_len, reason', [
    ([1.0, 2.0, 3.0], 3, None),
    ([1.0, 2.0], 3, 'x has 2 entries, expected 3'),
    ([1.0, float('inf'), 3.0], 3, 'x[1]=inf is not finite'),
    ([float('nan')], None, 'x[0]=nan is not finite'),
    (['a', 'b'], 2, 'x is not an array of numbers'),
    ([[1.0], [2.0]], None, 'x has shape (2, 1), expected a flat array'),
])
def test_check_finite_array(values, expected_len, reason):
    assert C.check_finite_array('x', values, expected_len) == reason


def test_check_joint_state():
    names = joint_names(3)
    good = ros_convert.joint_state_from_arrays(0.0, names, [0, 0, 0], [0, 0, 0])
    assert C.check_joint_state(good, 'estimator/state', expected_names=names, require_velocity=True) is None
    no_velocity = ros_convert.joint_state_from_arrays(0.0, names, [0, 0, 0])
    assert (C.check_joint_state(no_velocity, 'estimator/state', expected_names=names, require_velocity=True)
            == 'estimator/state.velocity has 0 entries, expected 3')
    assert C.check_joint_state(no_velocity, 'sensors/displacement', expected_names=names) is None
    wrong = ros_convert.joint_state_from_arrays(0.0, ['a', 'b', 'c'], [0, 0, 0])
    assert 'joint names' in C.check_joint_state(wrong, 'sensors/displacement', expected_names=names)
    assert C.check_finite_scalar('u', float('nan')) == 'u=nan is not finite'
    assert C.check_finite_scalar('u', 1.0) is None
