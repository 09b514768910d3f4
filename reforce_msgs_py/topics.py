"""Default topic names of the ReForce node graph.

These are defaults: every node takes ROS remappings, and the bag helpers take
a ``Topics`` instance. Message types are part of the contract and are named in
each docstring; layouts and units are in ``reforce_msgs_py.validation``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, fields

HUMAN_HAND_KEYPOINTS = "/human/hand_keypoints"
"""Glove hand pose, input of retarget_node (message layout fixed with the glove/retarget nodes)."""
HUMAN_FINGERTIP_FORCE = "/human/fingertip_force"
"""Operator's fingertip normal forces from the glove FSRs, N, std_msgs/Float32MultiArray in finger order."""
REFERENCE_JOINT_STATES = "/reforce/reference/joint_states"
"""Reference joint angles q*, rad, sensor_msgs/JointState mapped by name."""
REFERENCE_FINGERTIP_FORCE = "/reforce/reference/fingertip_force"
"""Reference fingertip normal forces F*, N, std_msgs/Float32MultiArray in finger order."""
XHAND_JOINT_STATES = "/xhand/joint_states"
"""Measured hand joint angles q, rad (velocity rad/s, effort N·m when present), sensor_msgs/JointState."""
XHAND_FINGERTIP_FORCE = "/xhand/fingertip_force"
"""Measured robot fingertip normal forces F, N, std_msgs/Float32MultiArray in finger order."""
XHAND_JOINT_COMMAND = "/xhand/joint_command"
"""Commanded absolute joint angles q_cmd, rad, sensor_msgs/JointState mapped by name."""
XARM_WRIST_TARGET = "/xarm/wrist_target"
"""Target wrist pose for the xArm7, m and unit quaternion, geometry_msgs/PoseStamped."""
CLOCK = "/clock"
"""Simulation time, rosgraph_msgs/Clock (nodes use it with use_sim_time:=true)."""

_NAME = re.compile(r"^(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


@dataclass(frozen=True)
class Topics:
    """The topic names one graph uses; the defaults are the module constants."""

    human_hand_keypoints: str = HUMAN_HAND_KEYPOINTS
    human_fingertip_force: str = HUMAN_FINGERTIP_FORCE
    reference_joint_states: str = REFERENCE_JOINT_STATES
    reference_fingertip_force: str = REFERENCE_FINGERTIP_FORCE
    xhand_joint_states: str = XHAND_JOINT_STATES
    xhand_fingertip_force: str = XHAND_FINGERTIP_FORCE
    xhand_joint_command: str = XHAND_JOINT_COMMAND
    xarm_wrist_target: str = XARM_WRIST_TARGET
    clock: str = CLOCK

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, str) or not _NAME.match(value):
                raise ValueError(f"topic {f.name}={value!r} is not a valid ROS 2 topic name")


DEFAULT_TOPICS = Topics()
"""The default names, as one ``Topics``."""
