"""Package metadata lives here (not in pyproject) so colcon's setup.py reader can use it."""

import importlib.util
import re
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "nbvs_ros"
HERE = Path(__file__).resolve().parent

# The one version string lives in package.xml (ROS needs it there; colcon reads it too).
VERSION = re.search(r"<version>([^<]+)</version>", (HERE / "package.xml").read_text()).group(1)

# One executable per node of the registry in nbvs_ros/graph.py (loaded by path: stdlib only,
# no import of the package at build time): `ros2 run nbvs_ros <name>`, `.venv/bin/<name>`.
_spec = importlib.util.spec_from_file_location("_nbvs_graph", HERE / PACKAGE / "graph.py")
_graph = sys.modules[_spec.name] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_graph)
NODES = {node.name: node.entry_point for node in _graph.NODES}

setup(
    name=PACKAGE,
    version=VERSION,
    description="Broadband nanomechanical spectroscopy (MIIC + Prony) on a ROS 2 node graph",
    license="Apache-2.0",
    maintainer="nbvs_ros maintainers",
    maintainer_email="maintainers@nbvs-ros.org",
    python_requires=">=3.11",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/rigs", glob("config/rigs/*")),
        (f"share/{PACKAGE}/config/samples", glob("config/samples/*")),
    ],
    # Runtime deps come from requirements.lock (pip) or package.xml (rosdep); not repeated here.
    install_requires=[],
    # The NI-DAQmx rig path (backends/nidaqmx, daq_rig, nbvs sim-daq); core and sim never import it.
    # `nbvs batch` (Dask re-analysis of many bags, Parquet table); nothing else imports them.
    extras_require={
        "daq": ["nidaqmx[grpc]==1.7.0"],
        "batch": ["dask==2026.8.0", "distributed==2026.8.0", "pyarrow==26.0.1"],
    },
    zip_safe=True,
    entry_points={
        "console_scripts": ["nbvs = nbvs_ros.cli:main"]
        + [f"{name} = {target}" for name, target in NODES.items()],
    },
)
