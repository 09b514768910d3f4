"""ament_python package for ReForce.

One distribution holds the three layers (reforce_core, reforce_msgs_py,
reforce_ros): colcon builds it on a ROS 2 Jazzy install, pip installs it here.
"""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "reforce_ros"


def share_tree(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing every file under ``folder`` to share/PACKAGE/<same path>."""
    entries = []
    for directory, _, files in os.walk(folder):
        paths = [os.path.join(directory, f) for f in sorted(files) if not f.startswith(".")]
        if paths:
            entries.append((os.path.join("share", PACKAGE, directory), paths))
    return entries

NODES = [
    "sim_driver_node",
    "tracker_node",
    "admittance_node",
    "reference_player_node",
    "graph_runner",
    "glove_node",
    "fsr_node",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["reforce_core*", "reforce_msgs_py*", "reforce_ros*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/models", glob("models/*.*")),
    ] + share_tree("config") + share_tree("bags"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ReForce maintainers",
    maintainer_email="maintainers@reforce.dev",
    description="Force-aware retargeting for dexterous hands: ROS 2 nodes and ROS-free core.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["reforce = reforce_ros.cli:main"]
        + [f"{node} = reforce_ros.{node}:main" for node in NODES],
    },
)
