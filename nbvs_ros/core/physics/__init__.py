"""The simulated world: the plant (hysteresis, z dynamics, Lee-Radok contact), the cantilever's
thermal motion, exact synthetic records.

ROS-free; see docs/architecture.md for the layer order inside core."""
