"""Pins every rclpy-private attribute panto reads (panto_msgs_py.ros_clock): an rclpy upgrade that
renames one fails here, by name, instead of silently degrading a run."""
from rclpy.parameter import Parameter

from panto_msgs_py.ros_clock import PUSH_PERIOD_NS, StampClock, default_use_sim_time, parameter_overrides, time_source


def test_parameter_overrides_are_the_nodes_command_line_values(make_node):
    node = make_node('pinned_overrides', parameter_overrides=[Parameter('speed', value=300.0)])
    assert hasattr(node, '_parameter_overrides')          # the private attribute itself
    overrides = parameter_overrides(node)
    assert set(overrides) == {'speed'} and overrides['speed'].value == 300.0
    assert parameter_overrides(make_node('pinned_no_overrides')) == {}


def test_use_sim_time_defaults_to_true_unless_set(make_node):
    node = make_node('pinned_sim_time')
    default_use_sim_time(node)
    assert node.get_parameter('use_sim_time').value is True
    explicit = make_node('pinned_wall_time', parameter_overrides=[Parameter('use_sim_time', value=False)])
    default_use_sim_time(explicit)
    assert explicit.get_parameter('use_sim_time').value is False


def test_time_source_is_there_and_stamp_clock_detaches_it(make_node):
    node = make_node('pinned_time_source', parameter_overrides=[Parameter('use_sim_time', value=True)])
    source = time_source(node)
    assert source is not None and hasattr(source, 'detach_node')   # node._time_source (private)
    assert '/clock' in [sub.topic_name for sub in node.subscriptions]     # rclpy's TimeSource subscribed
    clock = StampClock(node)
    assert clock.detached
    # detached: the node no longer subscribes to /clock, and the stamps set its ROS time
    assert '/clock' not in [sub.topic_name for sub in node.subscriptions]
    clock.advance(1_234_000_000)
    assert node.get_clock().now().nanoseconds == 1_234_000_000
    clock.advance(1_000)                                          # never backwards
    assert clock.t_ns == 1_234_000_000 and node.get_clock().now().nanoseconds == 1_234_000_000
    # the ROS clock follows to within PUSH_PERIOD_NS (10 ms): set again only once that much has passed
    clock.advance(1_234_000_000 + PUSH_PERIOD_NS - 1)
    assert clock.t_ns == 1_243_999_999 and node.get_clock().now().nanoseconds == 1_234_000_000
    clock.advance(1_234_000_000 + PUSH_PERIOD_NS)
    assert node.get_clock().now().nanoseconds == 1_244_000_000


def test_stamp_clock_leaves_wall_time_alone(make_node):
    node = make_node('pinned_wall_clock')
    clock = StampClock(node)
    assert not clock.detached
    clock.advance(5)
    assert clock.t_ns == 5 and node.get_clock().now().nanoseconds > 10 ** 18    # still wall time
