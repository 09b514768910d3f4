"""The simulation scene: the XHand MJCF from models/, a mocap-driven palm and one free object.

World frame: z up. The hand's base frame is placed so that the finger
flexion axes are vertical, the fingers point along world +x and the palm
faces world +y; objects stand upright in front of the palm.
"""
from __future__ import annotations

from dataclasses import dataclass
from xml.etree import ElementTree as ET

import mujoco
import numpy as np

from reforce_core.hand import HandSpec
from reforce_core.hand.authoring import ARM_FILE, ARM_FLANGE_BODY, matrix_to_quat_wxyz
from reforce_core.paths import models_dir
from reforce_core.sim.objects import (
    TONGS_ARM_THICKNESS_M,
    TONGS_ITEM_ALONG,
    TONGS_ITEM_CLEARANCE_M,
    TONGS_ITEM_MASS_KG,
    TONGS_MAX_CLOSE_RAD,
    TONGS_SPRING_DAMPING,
    TONGS_SPRING_PRELOAD_RAD,
    TONGS_SPRING_STIFFNESS_NM_PER_RAD,
    ObjectParams,
)

# Columns: the hand base frame's x, y, z axes expressed in the world.
BASE_AXES_IN_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
DEFAULT_PALM_POSITION_M = (0.0, 0.0, 0.3)
OBJECT_BODY = "object"
OBJECT_GEOM = "object_geom"
OBJECT_SUPPORT = "object_support"
# Tongs (``obj.articulated``): the hinged outer arm, its hinge, the item and the item's support.
TONGS_ARM_BODY = "tongs_arm"
TONGS_ARM_GEOM = "tongs_arm_geom"
TONGS_HINGE = "tongs_hinge"
TONGS_ITEM_BODY = "tongs_item"
TONGS_ITEM_SUPPORT = OBJECT_SUPPORT + "_item"
ARM_MOUNT_BODY = "xarm_mount"
ARM_HOME_KEY = "home"


@dataclass(frozen=True)
class ScenePlacement:
    """Where the palm is in the world and where the object is relative to the hand base (m)."""

    palm_position_m: tuple[float, float, float]
    object_in_base_m: tuple[float, float, float]

    def palm_quat_wxyz(self) -> np.ndarray:
        return matrix_to_quat_wxyz(BASE_AXES_IN_WORLD)

    def object_world_position(self) -> np.ndarray:
        return np.asarray(self.palm_position_m) + BASE_AXES_IN_WORLD @ np.asarray(self.object_in_base_m)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def contact_attributes(obj: ObjectParams) -> dict[str, str]:
    """MJCF solref/solimp of the object's contacts: a compliant object has a soft, wide impedance."""
    solimp = "0.3 0.95 0.015 0.5 2" if obj.compliant else "0.9 0.95 0.001 0.5 2"
    return {"solref": _fmt([obj.contact_timeconst_s, obj.contact_dampratio]), "solimp": solimp}


def _arm_mount_pose(arm_root: ET.Element, hand_position: np.ndarray, hand_axes: np.ndarray) -> tuple:
    """World pose of the arm's mount so that, at the home keyframe, the flange (where the hand base
    sits) is at (hand_position, hand_axes)."""
    model = mujoco.MjModel.from_xml_string(ET.tostring(arm_root, encoding="unicode"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(ARM_HOME_KEY).id)
    mujoco.mj_kinematics(model, data)
    flange_rot = data.body(ARM_FLANGE_BODY).xmat.reshape(3, 3)
    flange_pos = data.body(ARM_FLANGE_BODY).xpos
    mount_rot = hand_axes @ flange_rot.T
    mount_pos = hand_position - mount_rot @ flange_pos
    return mount_pos, matrix_to_quat_wxyz(mount_rot)


def _insert_arm(root: ET.Element, hand_base: ET.Element, placement: "ScenePlacement") -> None:
    """Mount the hand base on the xArm7 flange; place the arm so the home pose puts the palm where
    ``placement`` says."""
    arm_root = ET.parse(models_dir() / ARM_FILE).getroot()
    mount_pos, mount_quat = _arm_mount_pose(arm_root, np.asarray(placement.palm_position_m, dtype=float),
                                            BASE_AXES_IN_WORLD)
    root.find("default").extend(list(arm_root.find("default")))
    worldbody = root.find("worldbody")
    mount = ET.SubElement(worldbody, "body", name=ARM_MOUNT_BODY, pos=_fmt(mount_pos), quat=_fmt(mount_quat))
    arm_base = arm_root.find("worldbody").find("body")
    mount.append(arm_base)
    flange = arm_base.find(f".//body[@name='{ARM_FLANGE_BODY}']")
    worldbody.remove(hand_base)
    for attr in ("mocap", "pos", "quat"):
        hand_base.attrib.pop(attr, None)
    flange.append(hand_base)
    actuator = root.find("actuator")
    actuator.extend(list(arm_root.find("actuator")))


def _add_tongs(worldbody: ET.Element, body: ET.Element, obj: ObjectParams) -> None:
    """The tongs in ``body`` (world-aligned; the palm is on its −y side): the palm-side arm fixed in
    the body, the outer arm on a vertical spring hinge at the arms' back end, and the item, a
    free sphere between the arms near their tips, held by its own support until the hold."""
    half_depth, half_length, half_height = obj.size
    thickness = TONGS_ARM_THICKNESS_M
    arm_mass = 0.4 * obj.mass_kg
    common = dict(friction=_fmt([obj.friction, 0.005, 0.0001]), condim="4", contype="1", conaffinity="1",
                  **contact_attributes(obj))
    ET.SubElement(body, "geom", name=OBJECT_GEOM, type="box", pos=_fmt([0.0, -half_depth + thickness / 2, 0.0]),
                  size=_fmt([half_length, thickness / 2, half_height]), mass=_fmt([obj.mass_kg - arm_mass]),
                  rgba="0.55 0.55 0.6 1", **common)
    ET.SubElement(body, "geom", name="tongs_bridge", type="box", pos=_fmt([half_length, 0.0, 0.0]),
                  size=_fmt([thickness / 2, half_depth, half_height * 0.5]), mass="0.001", contype="0",
                  conaffinity="0", rgba="0.4 0.4 0.45 1")
    # The hinge is at the +x end, where the fingers wrap around; the tips and the item at −x, under the
    # thumb. Positive hinge angles close the arm toward the palm-side arm (rad).
    arm = ET.SubElement(body, "body", name=TONGS_ARM_BODY, pos=_fmt([half_length, half_depth - thickness / 2, 0.0]))
    ET.SubElement(arm, "joint", name=TONGS_HINGE, type="hinge", axis="0 0 1", limited="true",
                  range=_fmt([0.0, TONGS_MAX_CLOSE_RAD]), stiffness=_fmt([TONGS_SPRING_STIFFNESS_NM_PER_RAD]),
                  springref=_fmt([-TONGS_SPRING_PRELOAD_RAD]), damping=_fmt([TONGS_SPRING_DAMPING]),
                  solreflimit="0.004 1", solimplimit="0.95 0.99 0.001")
    ET.SubElement(arm, "geom", name=TONGS_ARM_GEOM, type="box", pos=_fmt([-half_length, 0.0, 0.0]),
                  size=_fmt([half_length, thickness / 2, half_height]), mass=_fmt([arm_mass]),
                  rgba="0.55 0.55 0.6 1", **common)
    item_position = np.array(body.get("pos").split(), dtype=float) + np.array([-TONGS_ITEM_ALONG * half_length,
                                                                               0.0, 0.0])
    item = ET.SubElement(worldbody, "body", name=TONGS_ITEM_BODY, pos=_fmt(item_position))
    ET.SubElement(item, "freejoint", name="tongs_item_free")
    item_radius = (2 * half_depth - 2 * thickness - TONGS_ITEM_CLEARANCE_M) / 2
    ET.SubElement(item, "geom", name="tongs_item_geom", type="sphere", size=_fmt([item_radius]),
                  mass=_fmt([TONGS_ITEM_MASS_KG]), friction=_fmt([1.0, 0.005, 0.0001]), condim="4",
                  contype="1", conaffinity="1", rgba="0.9 0.3 0.2 1", solref="0.004 1",
                  solimp="0.9 0.95 0.001 0.5 2")


def build_scene_xml(spec: HandSpec, obj: ObjectParams, placement: ScenePlacement, physics_dt_s: float,
                    with_arm: bool = False) -> str:
    """MJCF text of the hand (from ``spec.mjcf_path``) with ``obj`` in front of it.

    The palm is a mocap body by default; ``with_arm`` mounts it on the xArm7 flange instead
    (models/xarm7.xml), the arm placed so that its home configuration puts the palm at
    ``placement.palm_position_m``."""
    root = ET.parse(spec.mjcf_path).getroot()
    option = root.find("option")
    if option is None:
        option = ET.SubElement(root, "option")
    option.set("timestep", f"{physics_dt_s:.9g}")
    worldbody = root.find("worldbody")
    base = worldbody.find(f"body[@name='{spec.base_frame}']")
    if base is None:
        raise ValueError(f"{spec.mjcf_path} has no body '{spec.base_frame}'")
    base.set("mocap", "true")
    base.set("pos", _fmt(placement.palm_position_m))
    base.set("quat", _fmt(placement.palm_quat_wxyz()))
    ET.SubElement(worldbody, "light", name="top", pos="0 0 1.5", dir="0 0 -1", directional="true")
    body = ET.SubElement(worldbody, "body", name=OBJECT_BODY, pos=_fmt(placement.object_world_position()))
    ET.SubElement(body, "freejoint", name="object_free")
    if obj.articulated:
        _add_tongs(worldbody, body, obj)
    else:
        ET.SubElement(body, "geom", name=OBJECT_GEOM, type=obj.geom_type, size=_fmt(obj.size),
                      mass=_fmt([obj.mass_kg]), friction=_fmt([obj.friction, 0.005, 0.0001]), condim="4",
                      contype="1", conaffinity="1", rgba="0.9 0.8 0.6 1" if obj.compliant else "0.4 0.6 0.9 1",
                      **contact_attributes(obj))
    ET.SubElement(body, "site", name="object_center", size="0.003")
    # The support (a table, a holder) until the object is lifted: a soft weld to the world
    # that yields a little when pushed and is switched off by HandSim.set_object_supported(False).
    equality = root.find("equality")
    if equality is None:
        equality = ET.SubElement(root, "equality")
    ET.SubElement(equality, "weld", name=OBJECT_SUPPORT, body1=OBJECT_BODY, solref="0.004 1",
                  solimp="0.95 0.99 0.001", active="true")
    if obj.articulated:
        ET.SubElement(equality, "weld", name=TONGS_ITEM_SUPPORT, body1=TONGS_ITEM_BODY, solref="0.004 1",
                      solimp="0.95 0.99 0.001", active="true")
    if with_arm:
        _insert_arm(root, base, placement)
    return ET.tostring(root, encoding="unicode")
