"""What is measured and with what: the rig's parameters (the single source of defaults), indenter
geometry, the Prony creep-compliance model and its rheology outputs, drive-run composition.

ROS-free; see docs/architecture.md for the layer order inside core."""
