"""Fading-memory Kalman estimator of the pantograph state (Zhang et al. 2019, Eqs. 13-20).

This package imports nothing from rclpy at top level: its core runs without ROS.
"""
