"""Thin rclpy nodes: parameters, publishers and callbacks that call nbvs_ros.core."""
