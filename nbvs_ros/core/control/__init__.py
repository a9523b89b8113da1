"""Procedures and their rules: desired trajectories, tracking errors, drive limits, MIIC (Eq. 1),
the static hold, the approach step rule, the learning sequence.

ROS-free; see docs/architecture.md for the layer order inside core."""
