"""Multi-objective H-infinity state-feedback controller by LMIs with thresholded actuation (Zhang et al. 2019, Eqs. 8-12, 21-25).

This package imports nothing from rclpy at top level: its core runs without ROS.
"""
