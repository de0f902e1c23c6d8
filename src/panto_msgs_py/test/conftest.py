"""Fixtures for the contract package: a fresh rclpy Context per test (ros2-tooling.md, section 6)."""
import os

import pytest

from panto_msgs_py.ros_node import ros_context as open_ros_context


@pytest.fixture
def ros_context():
    os.environ.setdefault('ROS_LOG_DIR', '/tmp/roslog')
    with open_ros_context() as context:
        yield context


@pytest.fixture
def make_node(ros_context):
    """``make_node(name, **kwargs)``: nodes in the test's Context, destroyed at teardown."""
    import rclpy
    nodes = []

    def make(name, **kwargs):
        node = rclpy.create_node(name, context=ros_context, **kwargs)
        nodes.append(node)
        return node
    yield make
    for node in nodes:
        node.destroy_node()
