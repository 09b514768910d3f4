"""Default topic names of the ReForce node graph.

These are defaults: every node takes ROS remappings, and the bag helpers take
a ``Topics`` instance. Message types are part of the contract and are named in
each docstring; layouts and units are in ``reforce_msgs_py.validation``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, fields

GLOVE_SKELETON = "/manus/skeleton"
"""Raw glove hand skeleton, geometry_msgs/PoseArray of the Manus publisher's 25 nodes, input of glove_node."""
HUMAN_HAND_KEYPOINTS = "/human/hand_keypoints"
"""Human hand keypoints, geometry_msgs/PoseArray of 21 positions (m, MediaPipe order, hand frame of
reforce_core.retarget.keypoints), stamped when the glove sampled them; output of glove_node."""
HUMAN_WRIST_POSE = "/human/wrist_pose"
"""Operator wrist pose for the arm, m and unit quaternion, geometry_msgs/PoseStamped; output of glove_node."""
HUMAN_FSR_COUNTS = "/human/fsr_counts"
"""Raw FSR readings, ADC counts per fingertip in finger order, std_msgs/Int32MultiArray; output of fsr_node."""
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

    glove_skeleton: str = GLOVE_SKELETON
    human_hand_keypoints: str = HUMAN_HAND_KEYPOINTS
    human_wrist_pose: str = HUMAN_WRIST_POSE
    human_fsr_counts: str = HUMAN_FSR_COUNTS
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
