"""nbvs_ros: nanoscale broadband viscoelastic spectroscopy on a ROS 2 node graph."""

__version__ = "0.1.0"
