"""ROS-free numerics: trajectories, plant simulation, MIIC, contact mechanics, Prony fits.

Nothing in this package imports rclpy; every function takes and returns arrays in SI units.
"""
