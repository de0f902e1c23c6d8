"""Fixtures for the contract package: a fresh rclpy Context per test (ros2-tooling.md, section 6)."""
import os

import pytest


@pytest.fixture
def ros_context():
    rclpy = pytest.importorskip('rclpy')
    os.environ.setdefault('ROS_LOG_DIR', '/tmp/roslog')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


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
