"""ament_python package for ReForce.

One distribution holds the three layers (reforce_core, reforce_msgs_py,
reforce_ros): colcon builds it on a ROS 2 Jazzy install, pip installs it here.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "reforce_ros"

NODES = [
    "sim_driver_node",
    "tracker_node",
    "admittance_node",
    "reference_player_node",
    "graph_runner",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["reforce_core*", "reforce_msgs_py*", "reforce_ros*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/models", glob("models/*.*")),
        (f"share/{PACKAGE}/bags", glob("bags/**/*", recursive=True)),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ReForce maintainers",
    maintainer_email="maintainers@reforce.dev",
    description="Force-aware retargeting for dexterous hands: ROS 2 nodes and ROS-free core.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["reforce = reforce_core.cli:main"]
        + [f"{node} = reforce_ros.{node}:main" for node in NODES],
    },
)
