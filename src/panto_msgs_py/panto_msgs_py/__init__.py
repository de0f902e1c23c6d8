"""The panto contract: topic names, QoS, message conversion, parameter schemas, pantograph description and MCAP recording.

This package imports nothing from rclpy at top level: its core runs without ROS.
"""
