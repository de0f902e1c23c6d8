"""Finite-element catenary and lumped-mass pantograph plant, noisy sensors, offline runner, recorder and replay for panto.

This package imports nothing from rclpy at top level: its core runs without ROS.
"""
