"""nbvs_ros: nanoscale broadband viscoelastic spectroscopy on a ROS 2 node graph."""

from importlib.metadata import PackageNotFoundError, version

try:  # the one version string is package.xml's; setup.py copies it into the metadata
    __version__ = version("nbvs_ros")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
