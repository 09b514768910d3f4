"""XHand (right) and xArm7 kinematic facts, transcribed once from the vendors' descriptions (docs/hardware.md).

This table is the only place the vendor's numbers are typed in. The model
author (``reforce_core.hand.authoring``) writes models/xhand_right.urdf and
models/xhand_right.xml from it; everything at run time reads those files
through ``HandSpec``, never this module.
Units: metres, radians, kg, N·m, rad/s.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class JointFact:
    finger: str
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class TipFact:
    finger: str
    name: str
    parent: str
    xyz: tuple[float, float, float]


PREFIX = "right_hand_"
BASE_LINK = "base_link"
PALM_LINK = "right_hand_link"
PALM_MOUNT_RPY = (0.0, 3.1415926, -1.57079)
PALM_MASS = 0.530
PALM_COM = (-0.00714, 0.00342, -0.05848)

FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinky")

JOINTS: tuple[JointFact, ...] = (
    JointFact("thumb", "right_hand_thumb_bend_joint", PALM_LINK, "right_hand_thumb_bend_link",
              (0.0228, 0.0095, -0.0305), (0, 0, 0), (0, 0, 1), 0.0, 1.83, 1.1, 8.63),
    JointFact("thumb", "right_hand_thumb_rota_joint1", "right_hand_thumb_bend_link", "right_hand_thumb_rota_link1",
              (0.028599, 0.0083177, 0.00178), (0.2618, 0, 0.0407), (0, 1, 0), -1.05, 1.57, 1.1, 8.63),
    JointFact("thumb", "right_hand_thumb_rota_joint2", "right_hand_thumb_rota_link1", "right_hand_thumb_rota_link2",
              (0.0553, 0, 0), (0, 0, 0), (0, 1, 0), -0.175, 1.83, 0.4, 14.38),
    JointFact("index", "right_hand_index_bend_joint", PALM_LINK, "right_hand_index_bend_link",
              (0.0265, 0.0065, -0.0899), (0, 0, 0), (0, 1, 0), -0.175, 0.175, 0.4, 14.38),
    JointFact("index", "right_hand_index_joint1", "right_hand_index_bend_link", "right_hand_index_rota_link1",
              (0, 0, -0.0178), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 1.1, 8.63),
    JointFact("index", "right_hand_index_joint2", "right_hand_index_rota_link1", "right_hand_index_rota_link2",
              (0, 0, -0.0558), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 0.4, 14.38),
    JointFact("middle", "right_hand_mid_joint1", PALM_LINK, "right_hand_mid_link1",
              (0.004, 0.0065, -0.1082), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 1.1, 8.63),
    JointFact("middle", "right_hand_mid_joint2", "right_hand_mid_link1", "right_hand_mid_link2",
              (0, 0, -0.0558), (0, 0, 0), (1, 0, 0), 0.0, 1.94, 0.4, 14.38),
    JointFact("ring", "right_hand_ring_joint1", PALM_LINK, "right_hand_ring_link1",
              (-0.016, 0.0065, -0.1052), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 1.1, 8.63),
    JointFact("ring", "right_hand_ring_joint2", "right_hand_ring_link1", "right_hand_ring_link2",
              (0, 0, -0.0558), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 0.4, 14.38),
    JointFact("pinky", "right_hand_pinky_joint1", PALM_LINK, "right_hand_pinky_link1",
              (-0.036, 0.0065, -0.1022), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 1.1, 8.63),
    JointFact("pinky", "right_hand_pinky_joint2", "right_hand_pinky_link1", "right_hand_pinky_link2",
              (0, 0, -0.0558), (0, 0, 0), (1, 0, 0), 0.0, 1.92, 0.4, 14.38),
)

TIPS: tuple[TipFact, ...] = (
    TipFact("thumb", "right_hand_thumb_tip", "right_hand_thumb_rota_link2", (0.0504, 0, 0)),
    TipFact("index", "right_hand_index_tip", "right_hand_index_rota_link2", (0, 0, -0.0425)),
    TipFact("middle", "right_hand_mid_tip", "right_hand_mid_link2", (0, 0, -0.042107)),
    TipFact("ring", "right_hand_ring_tip", "right_hand_ring_link2", (0, 0, -0.0425)),
    TipFact("pinky", "right_hand_pinky_tip", "right_hand_pinky_link2", (0, 0, -0.0425)),
)

LINK_MASS = {
    "right_hand_thumb_bend_link": 0.00986,
    "right_hand_thumb_rota_link1": 0.1533,
    "right_hand_thumb_rota_link2": 0.0374,
    "right_hand_index_bend_link": 0.0678,
    "right_hand_index_rota_link1": 0.0630,
    "right_hand_mid_link1": 0.0630,
    "right_hand_ring_link1": 0.0630,
    "right_hand_pinky_link1": 0.0630,
    "right_hand_index_rota_link2": 0.0180,
    "right_hand_mid_link2": 0.0180,
    "right_hand_ring_link2": 0.0180,
    "right_hand_pinky_link2": 0.0180,
}

# The vendor URDF declares damping 1 and friction 1 on every joint.
URDF_JOINT_DAMPING = 1.0
URDF_JOINT_FRICTION = 1.0


# ---------------------------------------------------------------- xArm7
@dataclass(frozen=True)
class ArmJointFact:
    name: str
    body: str
    pos: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]  # as given; normalised by the author
    lower: float
    upper: float
    mass: float


XARM_BASE_BODY = "link_base"
XARM_BASE_POS = (0.0, 0.0, 0.12)
XARM_BASE_MASS = 0.886
XARM_JOINTS: tuple[ArmJointFact, ...] = (
    ArmJointFact("joint1", "link1", (0, 0, 0.267), (1, 0, 0, 0), -6.28319, 6.28319, 2.382),
    ArmJointFact("joint2", "link2", (0, 0, 0), (1, -1, 0, 0), -2.059, 2.0944, 1.869),
    ArmJointFact("joint3", "link3", (0, -0.293, 0), (1, 1, 0, 0), -6.28319, 6.28319, 1.638),
    ArmJointFact("joint4", "link4", (0.0525, 0, 0), (1, 1, 0, 0), -0.19198, 3.927, 1.727),
    ArmJointFact("joint5", "link5", (0.0775, -0.3425, 0), (1, 1, 0, 0), -6.28319, 6.28319, 1.320),
    ArmJointFact("joint6", "link6", (0, 0, 0), (1, 1, 0, 0), -1.69297, 3.14159, 1.325),
    ArmJointFact("joint7", "link7", (0.076, 0.097, 0), (1, -1, 0, 0), -6.28319, 6.28319, 0.170),
)
XARM_HOME = (0.0, -0.247, 0.0, 0.909, 0.0, 1.15644, 0.0)
