"""ROS-free numerics: trajectories, plant simulation, MIIC, contact mechanics, Prony fits,
cantilever calibration (beam constants, thermal tune, InvOLS, approach rules).

Nothing in this package imports rclpy; every function takes and returns arrays in SI units.
"""
