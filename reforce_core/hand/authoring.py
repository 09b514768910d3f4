"""Write the project's XHand models (URDF, MJCF, hand description) from ``facts``.

Run ``reforce build-models`` after changing ``facts.py``; the files in models/
are committed and a test checks they match what this module writes.

Modelling choices that the facts table does not fix, and why:

* Collision shapes are capsules sized to the links (radius 9.5 mm proximal,
  8.5 mm distal) and a box palm; no meshes.
* The vendor URDF's ``damping 1 friction 1`` is kept in the URDF as given, but
  not used in the MJCF: a Coulomb friction of 1 N·m exceeds the 0.4 N·m effort
  of the distal joints, so a finger with it could never move. The MJCF uses
  small passive damping and friction plus rotor armature instead.
* Position actuators: gain ``kp = effort / ACTUATOR_SATURATION_RAD`` so each
  actuator saturates at its effort limit (``forcerange``) when the position
  error reaches that angle; ``kv`` makes the joint roughly critically damped.
* Each fingertip carries a touch site over the distal pad: MuJoCo's ``touch``
  sensor sums the normal contact forces inside it, i.e. the per-fingertip
  normal force in Newtons that the real tactile arrays report.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

import numpy as np

from reforce_core.hand import facts

HAND_NAME = "xhand_right"
URDF_FILE = f"{HAND_NAME}.urdf"
MJCF_FILE = f"{HAND_NAME}.xml"
SPEC_FILE = f"{HAND_NAME}.hand.json"

PROXIMAL_RADIUS_M = 0.0095
DISTAL_RADIUS_M = 0.0085
TOUCH_MARGIN_M = 0.003
ACTUATOR_SATURATION_RAD = 0.4
ARMATURE_KG_M2 = 0.001
PASSIVE_DAMPING_NMS = 0.01
PASSIVE_FRICTION_NM = 0.002
PALM_HALF_EXTENTS_M = (0.043, 0.012, 0.043)
PALM_CENTER_M = (-0.004, -0.003, -0.045)

# Joint roles: the tracker's reference-stall augmentation leaves non-flexion
# joints (abduction, thumb opposition swing) alone.
JOINT_ROLE = {
    "right_hand_thumb_bend_joint": "opposition",
    "right_hand_index_bend_joint": "abduction",
}


def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw to a rotation matrix: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def matrix_to_quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix to a unit quaternion (w, x, y, z), w >= 0."""
    m = rot
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _segment_end(link: str) -> tuple[np.ndarray, bool]:
    """Where a link's capsule ends (the next joint or the fingertip) and whether it is distal."""
    for joint in facts.JOINTS:
        if joint.parent == link:
            return np.array(joint.xyz, dtype=float), False
    for tip in facts.TIPS:
        if tip.parent == link:
            return np.array(tip.xyz, dtype=float), True
    raise ValueError(f"link {link} has no child joint or tip")


def _capsule(link: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsule (start, end, radius) in the link frame; a distal capsule ends so its surface reaches the tip."""
    end, distal = _segment_end(link)
    radius = DISTAL_RADIUS_M if distal else PROXIMAL_RADIUS_M
    length = float(np.linalg.norm(end))
    direction = end / length
    start = np.zeros(3)
    if distal:
        end = end - radius * direction
    return start, end, radius


def _capsule_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    """Solid-cylinder approximation (axial, transverse, transverse), kg·m²."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    return axial, transverse, transverse


def tip_for_finger(finger: str) -> facts.TipFact:
    return next(t for t in facts.TIPS if t.finger == finger)


def touch_site_name(finger: str) -> str:
    return f"{finger}_touch"


# --------------------------------------------------------------------- URDF
def build_urdf() -> str:
    robot = ET.Element("robot", name=HAND_NAME)
    ET.SubElement(robot, "link", name=facts.BASE_LINK)
    palm = ET.SubElement(robot, "link", name=facts.PALM_LINK)
    inertial = ET.SubElement(palm, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(facts.PALM_COM), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_fmt([facts.PALM_MASS]))
    hx, hy, hz = PALM_HALF_EXTENTS_M
    m = facts.PALM_MASS
    ET.SubElement(inertial, "inertia", ixx=_fmt([m * (hy**2 + hz**2) / 3]), ixy="0", ixz="0",
                  iyy=_fmt([m * (hx**2 + hz**2) / 3]), iyz="0", izz=_fmt([m * (hx**2 + hy**2) / 3]))
    collision = ET.SubElement(palm, "collision")
    ET.SubElement(collision, "origin", xyz=_fmt(PALM_CENTER_M), rpy="0 0 0")
    ET.SubElement(ET.SubElement(collision, "geometry"), "box", size=_fmt(2 * np.array(PALM_HALF_EXTENTS_M)))
    mount = ET.SubElement(robot, "joint", name="right_hand_mount_joint", type="fixed")
    ET.SubElement(mount, "parent", link=facts.BASE_LINK)
    ET.SubElement(mount, "child", link=facts.PALM_LINK)
    ET.SubElement(mount, "origin", xyz="0 0 0", rpy=_fmt(facts.PALM_MOUNT_RPY))

    for joint in facts.JOINTS:
        link = ET.SubElement(robot, "link", name=joint.child)
        start, end, radius = _capsule(joint.child)
        length = float(np.linalg.norm(end - start))
        mass = facts.LINK_MASS[joint.child]
        axial, trans, _ = _capsule_inertia(mass, length, radius)
        # Cylinder axis along z in URDF: rotate z onto the segment direction.
        direction = (end - start) / length
        rot = _rotation_z_to(direction)
        rpy = _matrix_to_rpy(rot)
        mid = 0.5 * (start + end)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz=_fmt(mid), rpy=_fmt(rpy))
        ET.SubElement(inertial, "mass", value=_fmt([mass]))
        ET.SubElement(inertial, "inertia", ixx=_fmt([trans]), ixy="0", ixz="0", iyy=_fmt([trans]), iyz="0",
                      izz=_fmt([axial]))
        collision = ET.SubElement(link, "collision")
        ET.SubElement(collision, "origin", xyz=_fmt(mid), rpy=_fmt(rpy))
        ET.SubElement(ET.SubElement(collision, "geometry"), "cylinder", radius=_fmt([radius]), length=_fmt([length]))
        urdf_joint = ET.SubElement(robot, "joint", name=joint.name, type="revolute")
        ET.SubElement(urdf_joint, "parent", link=joint.parent)
        ET.SubElement(urdf_joint, "child", link=joint.child)
        ET.SubElement(urdf_joint, "origin", xyz=_fmt(joint.xyz), rpy=_fmt(joint.rpy))
        ET.SubElement(urdf_joint, "axis", xyz=_fmt(joint.axis))
        ET.SubElement(urdf_joint, "limit", lower=_fmt([joint.lower]), upper=_fmt([joint.upper]),
                      effort=_fmt([joint.effort]), velocity=_fmt([joint.velocity]))
        ET.SubElement(urdf_joint, "dynamics", damping=_fmt([facts.URDF_JOINT_DAMPING]),
                      friction=_fmt([facts.URDF_JOINT_FRICTION]))

    for tip in facts.TIPS:
        ET.SubElement(robot, "link", name=tip.name)
        fixed = ET.SubElement(robot, "joint", name=f"{tip.name}_joint", type="fixed")
        ET.SubElement(fixed, "parent", link=tip.parent)
        ET.SubElement(fixed, "child", link=tip.name)
        ET.SubElement(fixed, "origin", xyz=_fmt(tip.xyz), rpy="0 0 0")
    return _pretty(robot, "Generated by reforce_core.hand.authoring from shared/hardware-facts.md; do not edit.")


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, direction)
    c = float(np.dot(z, direction))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))


def _matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(rot[2, 1], rot[2, 2])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    else:
        roll = math.atan2(-rot[1, 2], rot[1, 1])
        yaw = 0.0
    return np.array([roll, pitch, yaw])


def _pretty(root: ET.Element, comment: str) -> str:
    text = minidom.parseString(ET.tostring(root)).toprettyxml(indent="  ")
    lines = text.splitlines()
    lines.insert(1, f"<!-- {comment} -->")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------- MJCF
def build_mjcf() -> str:
    mujoco = ET.Element("mujoco", model=HAND_NAME)
    ET.SubElement(mujoco, "compiler", angle="radian", autolimits="true")
    ET.SubElement(mujoco, "option", timestep="0.002", integrator="implicitfast", cone="elliptic",
                  impratio="10")
    default = ET.SubElement(mujoco, "default")
    hand = ET.SubElement(default, "default", attrib={"class": "xhand"})
    ET.SubElement(hand, "joint", type="hinge", damping=_fmt([PASSIVE_DAMPING_NMS]),
                  frictionloss=_fmt([PASSIVE_FRICTION_NM]), armature=_fmt([ARMATURE_KG_M2]))
    ET.SubElement(hand, "geom", type="capsule", contype="1", conaffinity="0", condim="3",
                  friction="1.0 0.005 0.0001", rgba="0.25 0.25 0.3 1")
    ET.SubElement(hand, "site", type="sphere", size="0.002", rgba="0 1 0 1", group="4")
    touch = ET.SubElement(hand, "default", attrib={"class": "touch"})
    ET.SubElement(touch, "site", type="capsule", rgba="1 0.2 0.2 0.25", group="4")

    worldbody = ET.SubElement(mujoco, "worldbody")
    base = ET.SubElement(worldbody, "body", name=facts.BASE_LINK, childclass="xhand")
    palm_quat = matrix_to_quat_wxyz(rpy_to_matrix(facts.PALM_MOUNT_RPY))
    palm = ET.SubElement(base, "body", name=facts.PALM_LINK, quat=_fmt(palm_quat))
    hx, hy, hz = PALM_HALF_EXTENTS_M
    m = facts.PALM_MASS
    ET.SubElement(palm, "inertial", pos=_fmt(facts.PALM_COM), mass=_fmt([m]),
                  diaginertia=_fmt([m * (hy**2 + hz**2) / 3, m * (hx**2 + hz**2) / 3, m * (hx**2 + hy**2) / 3]))
    ET.SubElement(palm, "geom", name="palm", type="box", pos=_fmt(PALM_CENTER_M), size=_fmt(PALM_HALF_EXTENTS_M),
                  mass="0")
    ET.SubElement(palm, "site", name="palm_center", pos=_fmt((0.0, PALM_HALF_EXTENTS_M[1] + PALM_CENTER_M[1], -0.06)))

    bodies = {facts.PALM_LINK: palm}
    sensors, actuators = [], []
    for joint in facts.JOINTS:
        parent = bodies[joint.parent]
        quat = matrix_to_quat_wxyz(rpy_to_matrix(joint.rpy))
        attrs = {"name": joint.child, "pos": _fmt(joint.xyz)}
        if not np.allclose(quat, [1, 0, 0, 0]):
            attrs["quat"] = _fmt(quat)
        body = ET.SubElement(parent, "body", attrib=attrs)
        bodies[joint.child] = body
        ET.SubElement(body, "joint", name=joint.name, axis=_fmt(joint.axis), range=_fmt([joint.lower, joint.upper]))
        start, end, radius = _capsule(joint.child)
        ET.SubElement(body, "geom", name=f"{joint.child}_collision", fromto=_fmt(np.concatenate([start, end])),
                      size=_fmt([radius]), mass=_fmt([facts.LINK_MASS[joint.child]]))
        kp = joint.effort / ACTUATOR_SATURATION_RAD
        kv = max(2.0 * math.sqrt(kp * ARMATURE_KG_M2) - PASSIVE_DAMPING_NMS, 0.0)
        actuators.append(dict(name=joint.name, joint=joint.name, kp=_fmt([kp]), kv=_fmt([kv]),
                              ctrlrange=_fmt([joint.lower, joint.upper]), forcerange=_fmt([-joint.effort, joint.effort])))

    for tip in facts.TIPS:
        body = bodies[tip.parent]
        ET.SubElement(body, "site", name=tip.name, pos=_fmt(tip.xyz))
        _, end, radius = _capsule(tip.parent)
        pad_start = 0.35 * end
        ET.SubElement(body, "site", name=touch_site_name(tip.finger), attrib={"class": "touch"},
                      fromto=_fmt(np.concatenate([pad_start, end])), size=_fmt([radius + TOUCH_MARGIN_M]))
        sensors.append(dict(name=touch_site_name(tip.finger), site=touch_site_name(tip.finger)))

    actuator_el = ET.SubElement(mujoco, "actuator")
    for a in actuators:
        ET.SubElement(actuator_el, "position", attrib={"class": "xhand", **a})
    sensor_el = ET.SubElement(mujoco, "sensor")
    for s in sensors:
        ET.SubElement(sensor_el, "touch", attrib=s)
    return _pretty(mujoco, "Generated by reforce_core.hand.authoring from shared/hardware-facts.md; do not edit.")


# ---------------------------------------------------------------- hand spec
def build_hand_description() -> str:
    fingers = []
    for finger in facts.FINGER_ORDER:
        joints = [j.name for j in facts.JOINTS if j.finger == finger]
        fingers.append({
            "name": finger,
            "joints": joints,
            "tip_frame": tip_for_finger(finger).name,
            "touch_sensor": touch_site_name(finger),
        })
    description = {
        "name": HAND_NAME,
        "urdf": URDF_FILE,
        "mjcf": MJCF_FILE,
        "base_frame": facts.BASE_LINK,
        "palm_frame": facts.PALM_LINK,
        "fingers": fingers,
        "joint_roles": {j.name: JOINT_ROLE.get(j.name, "flexion") for j in facts.JOINTS},
        "note": "Joint limits, efforts and velocities are read from the URDF; this file adds finger groups.",
    }
    return json.dumps(description, indent=2) + "\n"


def model_files() -> dict[str, str]:
    return {URDF_FILE: build_urdf(), MJCF_FILE: build_mjcf(), SPEC_FILE: build_hand_description(),
            ARM_FILE: build_arm_mjcf()}


def write_models(out_dir: Path) -> list[Path]:
    """Write the three model files into ``out_dir``; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in model_files().items():
        path = out_dir / name
        path.write_text(text)
        written.append(path)
    return written


# --------------------------------------------------------------------- xArm7
ARM_FILE = "xarm7.xml"
ARM_LINK_RADIUS_M = 0.045
ARM_KP_NM_PER_RAD = 3000.0
ARM_KV_NMS_PER_RAD = 300.0
ARM_FLANGE_BODY = "link7"


def build_arm_mjcf() -> str:
    """The xArm7 chain (every joint about its local z), position-controlled and gravity-compensated
    like the vendor controller; the hand mounts on ``link7``."""
    mujoco = ET.Element("mujoco", model="xarm7")
    ET.SubElement(mujoco, "compiler", angle="radian", autolimits="true")
    ET.SubElement(mujoco, "option", timestep="0.002", integrator="implicitfast")
    default = ET.SubElement(mujoco, "default")
    arm = ET.SubElement(default, "default", attrib={"class": "xarm7"})
    ET.SubElement(arm, "joint", type="hinge", axis="0 0 1", damping="5", armature="0.1")
    ET.SubElement(arm, "geom", type="capsule", contype="0", conaffinity="0", rgba="0.85 0.85 0.85 1")
    worldbody = ET.SubElement(mujoco, "worldbody")
    parent = ET.SubElement(worldbody, "body", name=facts.XARM_BASE_BODY, pos=_fmt(facts.XARM_BASE_POS),
                           childclass="xarm7", gravcomp="1")
    ET.SubElement(parent, "geom", type="cylinder", size="0.06 0.06", pos="0 0 0.06", mass=_fmt([facts.XARM_BASE_MASS]))
    actuators = []
    for joint in facts.XARM_JOINTS:
        quat = np.asarray(joint.quat_wxyz, dtype=float)
        quat /= np.linalg.norm(quat)
        body = ET.SubElement(parent, "body", name=joint.body, pos=_fmt(joint.pos), quat=_fmt(quat), gravcomp="1")
        ET.SubElement(body, "joint", name=joint.name, range=_fmt([joint.lower, joint.upper]))
        ET.SubElement(body, "geom", type="sphere", size=_fmt([ARM_LINK_RADIUS_M]), mass=_fmt([joint.mass]))
        # A visual capsule toward the parent's origin (the link's extent).
        offset = -np.asarray(joint.pos, dtype=float)
        if np.linalg.norm(offset) > 1e-6:
            rot = _quat_to_matrix(quat)
            ET.SubElement(body, "geom", fromto=_fmt(np.concatenate([np.zeros(3), rot.T @ offset])),
                          size=_fmt([0.8 * ARM_LINK_RADIUS_M]), mass="0")
        actuators.append(dict(name=joint.name, joint=joint.name, kp=_fmt([ARM_KP_NM_PER_RAD]),
                              kv=_fmt([ARM_KV_NMS_PER_RAD]), ctrlrange=_fmt([joint.lower, joint.upper])))
        parent = body
    ET.SubElement(parent, "site", name="flange", size="0.005")
    actuator_el = ET.SubElement(mujoco, "actuator")
    for a in actuators:
        ET.SubElement(actuator_el, "position", attrib={"class": "xarm7", **a})
    keyframe = ET.SubElement(mujoco, "keyframe")
    ET.SubElement(keyframe, "key", name="home", qpos=_fmt(facts.XARM_HOME), ctrl=_fmt(facts.XARM_HOME))
    return _pretty(mujoco, "Generated by reforce_core.hand.authoring from shared/hardware-facts.md; do not edit.")


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
