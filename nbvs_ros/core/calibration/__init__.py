"""Lever calibration from records: thermal tune (spring constant) and InvOLS (sensitivity).

ROS-free; see docs/architecture.md for the layer order inside core."""
