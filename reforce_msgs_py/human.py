"""Message layouts of the human side, with numpy <-> message conversion and validation.

- ``/manus/skeleton``, ``geometry_msgs/PoseArray``: the glove's 25 skeleton nodes
  (``reforce_core.human.glove_skeleton.MANUS_NODE_NAMES``), positions m and unit
  quaternions (x, y, z, w) in the glove frame ``header.frame_id``; stamp = when the
  glove sampled it. Read with ``pose_array_to_skeleton``.
- ``/human/hand_keypoints``, ``geometry_msgs/PoseArray``: the 21 hand keypoints
  (``reforce_core.retarget.keypoints``), positions m in the hand frame, identity
  orientations, ``header.frame_id`` ``KEYPOINTS_FRAME_ID``, stamp = the glove sample's
  own stamp. ``keypoints_to_pose_array`` / ``pose_array_to_keypoints``.
- ``/human/wrist_pose``, ``geometry_msgs/PoseStamped``: the operator's wrist, m and
  unit quaternion. ``wrist_to_pose_stamped`` / ``pose_stamped_to_wrist``.
- ``/human/fsr_counts``, ``std_msgs/Int32MultiArray``: raw ADC counts 0..4095 per
  fingertip in finger order, one dimension labelled ``FSR_COUNTS_DIM_LABEL`` with
  size = stride = number of fingers (an empty layout with one value per finger is
  read in finger order, as for forces). ``fsr_counts_to_msg`` / ``fsr_counts_msg_to_array``.
- fsr_node's ``~/saturated``, ``std_msgs/UInt8MultiArray``: one flag per finger (1 = the
  reading is at or above the calibration's saturation counts), labelled
  ``FSR_SATURATED_DIM_LABEL``. ``saturation_flags_to_msg``.
- ``/human/fingertip_force``: the contract's force message (``reforce_msgs_py.conversions``).

Readers work on rclpy and rosbags messages alike and raise ``MessageRejected``
with a reason; builders make rclpy messages and validate their input the same way.
Results are fresh float64 (counts: int64) arrays; messages are never modified.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, UInt8MultiArray

from reforce_core.hand.spec import HandSpec
from reforce_core.human.fsr_protocol import ADC_MAX_COUNTS
from reforce_core.human.glove_skeleton import MANUS_NODE_NAMES, MANUS_WRIST, N_MANUS_NODES
from reforce_core.retarget.keypoints import KEYPOINT_NAMES, N_KEYPOINTS
from reforce_msgs_py.conversions import _as_time
from reforce_msgs_py.errors import (
    BAD_LAYOUT,
    BAD_QUATERNION,
    NON_FINITE,
    OUT_OF_RANGE,
    WRONG_FRAME,
    WRONG_SIZE,
    MessageRejected,
)
from reforce_msgs_py.validation import stamp_to_ns

POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
INT32_ARRAY_TYPE = "std_msgs/msg/Int32MultiArray"
KEYPOINTS_FRAME_ID = "human_hand"
"""``header.frame_id`` of /human/hand_keypoints: the hand frame of ``reforce_core.retarget.keypoints``."""
GLOVE_FRAME_ID = "manus_glove"
"""Default ``header.frame_id`` of a skeleton this project writes (the glove's own frame)."""
FSR_COUNTS_DIM_LABEL = "fsr_counts"
"""``layout.dim[0].label`` of /human/fsr_counts: raw ADC counts per fingertip."""
FSR_SATURATED_DIM_LABEL = "fsr_saturated"
"""``layout.dim[0].label`` of fsr_node's ~/saturated flags: 1 where a finger's reading is saturated."""
QUATERNION_TOLERANCE = 1e-3
"""A quaternion whose norm is further than this from 1 is refused (not re-normalised)."""


@dataclass(frozen=True)
class StampedKeypoints:
    """``keypoints`` [21,3] m in the hand frame and the glove sample's ``stamp_ns``."""

    keypoints: np.ndarray
    stamp_ns: int


@dataclass(frozen=True)
class GloveSkeletonSample:
    """One glove skeleton: ``positions`` [25,3] m, ``orientations_xyzw`` [25,4], ``stamp_ns``, ``frame_id``."""

    positions: np.ndarray
    orientations_xyzw: np.ndarray
    stamp_ns: int
    frame_id: str

    @property
    def wrist_position(self) -> np.ndarray:
        return self.positions[MANUS_WRIST].copy()

    @property
    def wrist_orientation_xyzw(self) -> np.ndarray:
        return self.orientations_xyzw[MANUS_WRIST].copy()


@dataclass(frozen=True)
class WristPose:
    """``position`` [3] m, ``orientation_xyzw`` [4] unit quaternion, ``stamp_ns``, ``frame_id``."""

    position: np.ndarray
    orientation_xyzw: np.ndarray
    stamp_ns: int
    frame_id: str


# ------------------------------------------------------------------ poses
def _pose_rows(poses) -> tuple[np.ndarray, np.ndarray]:
    positions = np.array([[p.position.x, p.position.y, p.position.z] for p in poses], dtype=np.float64).reshape(-1, 3)
    orientations = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in poses],
                            dtype=np.float64).reshape(-1, 4)
    return positions, orientations


def _check_finite_rows(values: np.ndarray, names, what: str) -> None:
    bad = ~np.all(np.isfinite(values), axis=1)
    if np.any(bad):
        raise MessageRejected(NON_FINITE, f"{what} is not finite for: {', '.join(names[i] for i in np.flatnonzero(bad))}")


def _check_unit(quaternion: np.ndarray, what: str) -> None:
    norm = float(np.linalg.norm(quaternion))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MessageRejected(BAD_QUATERNION, f"{what} orientation has norm {norm:.4g}, expected a unit quaternion")


def pose_array_to_skeleton(msg, n_nodes: int = N_MANUS_NODES) -> GloveSkeletonSample:
    """The glove skeleton of a PoseArray (positions m, orientations xyzw, any frame id).

    Rejects: another number of poses than ``n_nodes`` (``wrong_size``), a NaN/inf
    position or orientation (``non_finite``, naming the nodes), a wrist orientation
    that is not a unit quaternion (``bad_quaternion``). Other nodes' orientations
    are not used and only need to be finite.
    """
    if len(msg.poses) != n_nodes:
        raise MessageRejected(WRONG_SIZE, f"glove skeleton has {len(msg.poses)} poses, expected {n_nodes}")
    positions, orientations = _pose_rows(msg.poses)
    names = MANUS_NODE_NAMES if n_nodes == N_MANUS_NODES else [f"node {i}" for i in range(n_nodes)]
    _check_finite_rows(positions, names, "skeleton position")
    _check_finite_rows(orientations, names, "skeleton orientation")
    _check_unit(orientations[MANUS_WRIST], "skeleton wrist")
    return GloveSkeletonSample(positions, orientations, stamp_to_ns(msg.header.stamp), str(msg.header.frame_id))


def _pose(position, orientation_xyzw=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in orientation_xyzw)
    return pose


def skeleton_to_pose_array(positions, stamp=None, frame_id: str = GLOVE_FRAME_ID, orientations_xyzw=None) -> PoseArray:
    """A /manus/skeleton PoseArray of node positions [25,3] m (orientations [25,4] xyzw, default identity)."""
    array = np.array(positions, dtype=np.float64)
    if array.shape != (N_MANUS_NODES, 3):
        raise MessageRejected(WRONG_SIZE, f"glove skeleton has shape {list(array.shape)}, expected [{N_MANUS_NODES}, 3]")
    _check_finite_rows(array, MANUS_NODE_NAMES, "skeleton position")
    if orientations_xyzw is None:
        orientations = np.tile([0.0, 0.0, 0.0, 1.0], (N_MANUS_NODES, 1))
    else:
        orientations = np.array(orientations_xyzw, dtype=np.float64)
        if orientations.shape != (N_MANUS_NODES, 4):
            raise MessageRejected(WRONG_SIZE, f"skeleton orientations have shape {list(orientations.shape)}, "
                                              f"expected [{N_MANUS_NODES}, 4]")
        _check_finite_rows(orientations, MANUS_NODE_NAMES, "skeleton orientation")
    msg = PoseArray()
    msg.header.stamp = _as_time(stamp)
    msg.header.frame_id = frame_id
    msg.poses = [_pose(p, q) for p, q in zip(array, orientations)]
    return msg


def pose_array_to_keypoints(msg, frame_id: str | None = KEYPOINTS_FRAME_ID) -> StampedKeypoints:
    """The 21 hand keypoints (m, hand frame) and stamp of a /human/hand_keypoints PoseArray.

    Rejects: another number of poses than 21 (``wrong_size``), a NaN/inf position
    (``non_finite``, naming the keypoints), a ``header.frame_id`` other than
    ``frame_id`` (``wrong_frame``; an empty frame id is accepted, None accepts any).
    Orientations are not read.
    """
    if len(msg.poses) != N_KEYPOINTS:
        raise MessageRejected(WRONG_SIZE, f"hand keypoints message has {len(msg.poses)} poses, expected {N_KEYPOINTS}")
    if frame_id is not None and msg.header.frame_id not in ("", frame_id):
        raise MessageRejected(WRONG_FRAME, f"hand keypoints are in frame {msg.header.frame_id!r}, expected {frame_id!r}")
    positions, _ = _pose_rows(msg.poses)
    _check_finite_rows(positions, KEYPOINT_NAMES, "hand keypoint")
    return StampedKeypoints(positions, stamp_to_ns(msg.header.stamp))


def keypoints_to_pose_array(keypoints, stamp=None, frame_id: str = KEYPOINTS_FRAME_ID) -> PoseArray:
    """A /human/hand_keypoints PoseArray of keypoints [21,3] m (identity orientations); ``stamp``: the glove sample's."""
    array = np.array(keypoints, dtype=np.float64)
    if array.shape != (N_KEYPOINTS, 3):
        raise MessageRejected(WRONG_SIZE, f"hand keypoints have shape {list(array.shape)}, expected [{N_KEYPOINTS}, 3]")
    _check_finite_rows(array, KEYPOINT_NAMES, "hand keypoint")
    msg = PoseArray()
    msg.header.stamp = _as_time(stamp)
    msg.header.frame_id = frame_id
    msg.poses = [_pose(p) for p in array]
    return msg


def pose_stamped_to_wrist(msg) -> WristPose:
    """The wrist pose of a PoseStamped; rejects NaN/inf (``non_finite``) and a non-unit quaternion (``bad_quaternion``)."""
    positions, orientations = _pose_rows([msg.pose])
    _check_finite_rows(np.hstack([positions, orientations]), ["wrist"], "wrist pose")
    _check_unit(orientations[0], "wrist")
    return WristPose(positions[0], orientations[0], stamp_to_ns(msg.header.stamp), str(msg.header.frame_id))


def wrist_to_pose_stamped(position, orientation_xyzw, stamp=None, frame_id: str = "") -> PoseStamped:
    """A /human/wrist_pose PoseStamped of ``position`` [3] m and a unit ``orientation_xyzw`` [4]."""
    p = np.array(position, dtype=np.float64)
    q = np.array(orientation_xyzw, dtype=np.float64)
    if p.shape != (3,) or q.shape != (4,):
        raise MessageRejected(WRONG_SIZE, f"wrist pose needs position [3] and quaternion [4], got {list(p.shape)} "
                                          f"and {list(q.shape)}")
    _check_finite_rows(np.hstack([p, q])[None], ["wrist"], "wrist pose")
    _check_unit(q, "wrist")
    msg = PoseStamped()
    msg.header.stamp = _as_time(stamp)
    msg.header.frame_id = frame_id
    msg.pose = _pose(p, q)
    return msg


# ------------------------------------------------------------------ FSR counts
def fsr_counts_layout(spec: HandSpec) -> tuple[str, int, int]:
    """(label, size, stride) of the one layout dimension of an FSR counts message."""
    return FSR_COUNTS_DIM_LABEL, spec.n_fingers, spec.n_fingers


def _check_counts(values, spec: HandSpec) -> np.ndarray:
    raw = np.asarray(values)
    if raw.dtype.kind == "f":
        if not np.all(np.isfinite(raw)):
            raise MessageRejected(NON_FINITE, "FSR counts are not finite")
        if np.any(raw != np.round(raw)):
            raise MessageRejected(OUT_OF_RANGE, "FSR counts must be whole ADC counts")
    counts = np.array(raw, dtype=np.int64)
    if counts.shape != (spec.n_fingers,):
        raise MessageRejected(WRONG_SIZE, f"FSR counts have shape {list(counts.shape)}, hand {spec.name} needs "
                                          f"({spec.n_fingers},)")
    bad = (counts < 0) | (counts > ADC_MAX_COUNTS)
    if np.any(bad):
        names = [spec.finger_names[i] for i in np.flatnonzero(bad)]
        raise MessageRejected(OUT_OF_RANGE, f"FSR counts outside 0..{ADC_MAX_COUNTS} for: {', '.join(names)}")
    return counts


def fsr_counts_msg_to_array(msg, spec: HandSpec) -> np.ndarray:
    """Raw FSR counts [F] int64 of an Int32MultiArray, finger order.

    An empty layout is read in finger order (as for forces). Rejects: a layout
    other than that or one dimension labelled ``FSR_COUNTS_DIM_LABEL`` with size =
    stride and data_offset 0 (``bad_layout``); a size or
    length other than ``spec.n_fingers`` (``wrong_size``); counts outside 0..4095
    (``out_of_range``).
    """
    dims = list(msg.layout.dim)
    if msg.layout.data_offset != 0:
        raise MessageRejected(BAD_LAYOUT, f"FSR counts layout data_offset is {msg.layout.data_offset}, expected 0")
    if dims:
        if len(dims) != 1 or dims[0].label != FSR_COUNTS_DIM_LABEL or dims[0].stride != dims[0].size:
            found = [(d.label, d.size, d.stride) for d in dims]
            raise MessageRejected(BAD_LAYOUT, f"FSR counts layout is {found}, expected one dimension "
                                              f"{FSR_COUNTS_DIM_LABEL!r} with stride = size")
        if dims[0].size != spec.n_fingers:
            raise MessageRejected(WRONG_SIZE, f"FSR counts layout size is {dims[0].size}, hand {spec.name} has "
                                              f"{spec.n_fingers} fingers")
    return _check_counts(list(msg.data), spec)


def fsr_counts_to_msg(counts, spec: HandSpec) -> Int32MultiArray:
    """An Int32MultiArray of raw FSR counts [F] (finger order, 0..4095) with the labelled layout."""
    values = _check_counts(counts, spec)
    label, size, stride = fsr_counts_layout(spec)
    msg = Int32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)]
    msg.layout.data_offset = 0
    msg.data = [int(v) for v in values]
    return msg


def saturation_flags_to_msg(flags, spec: HandSpec) -> UInt8MultiArray:
    """A UInt8MultiArray of per-finger saturation flags [F] bool (1 = saturated), labelled ``FSR_SATURATED_DIM_LABEL``."""
    values = np.asarray(flags, dtype=bool)
    if values.shape != (spec.n_fingers,):
        raise MessageRejected(WRONG_SIZE, f"saturation flags have shape {list(values.shape)}, hand {spec.name} needs "
                                          f"({spec.n_fingers},)")
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=FSR_SATURATED_DIM_LABEL, size=spec.n_fingers, stride=spec.n_fingers)]
    msg.layout.data_offset = 0
    msg.data = [int(v) for v in values]
    return msg
