"""Package metadata lives here (not in pyproject) so colcon's setup.py reader can use it."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "nbvs_ros"

# One executable per node: `ros2 run nbvs_ros <name>` on a ROS PC, `.venv/bin/<name>` here.
NODES = {
    name: f"nbvs_ros.nodes.{name}:main"
    for name in (
        "trajectory_server",
        "miic_learner",
        "z_piezo_driver",
        "deflection_sensor",
        "sim_plant",
        "compliance_estimator",
        "recorder",
        "bag_analysis",
    )
}

setup(
    name=PACKAGE,
    version="0.1.0",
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
    ],
    # Runtime deps come from requirements.lock (pip) or package.xml (rosdep); not repeated here.
    install_requires=[],
    zip_safe=True,
    entry_points={
        "console_scripts": ["nbvs = nbvs_ros.cli:main"]
        + [f"{name} = {target}" for name, target in NODES.items()],
    },
)
