"""Message layouts and their validation, without importing ROS.

Readers here work on any object with the message's fields, so the same code
checks rclpy messages (live topics) and rosbags' deserialized messages (bags):

- ``sensor_msgs/JointState``: mapped by ``name``, never by position. Every
  hand joint must be present exactly once and no other name may appear
  (an unknown name means another hand, or an arm+hand state on a hand topic).
  ``velocity`` and ``effort`` are empty or as long as ``name``.
- ``std_msgs/Float32MultiArray`` of fingertip normal forces, N: one dimension
  labelled ``FORCE_DIM_LABEL`` with size = stride = number of fingers,
  ``data_offset`` 0, data in ``HandSpec.finger_names`` order. Negative values
  (sensor noise after taring) are allowed; NaN and inf are not.

Validation never modifies the message; results are fresh float64 arrays.
Sizes come from the HandSpec, never from constants.

Interop: a force message with an *empty* layout (no dimensions, data_offset 0)
and exactly as many values as the hand has fingers, as plain scripts send
(``Float32MultiArray(data=[...])``), is read in finger order; a layout that is
present but contradicts the contract is still rejected. Builders always write
the labelled layout.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_msgs_py.errors import (
    BAD_LAYOUT,
    DUPLICATE_JOINT,
    MISMATCHED_LENGTHS,
    MISSING_JOINT,
    NON_FINITE,
    UNKNOWN_JOINT,
    WRONG_SIZE,
    MessageRejected,
)

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
"""ROS type of joint state and joint command topics."""
FORCE_ARRAY_TYPE = "std_msgs/msg/Float32MultiArray"
"""ROS type of fingertip force topics."""
FORCE_DIM_LABEL = "fingertip_normal_force_N"
"""``layout.dim[0].label`` of every fingertip force message: normal force per fingertip, N."""

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class JointArrays:
    """One JointState in HandSpec joint order.

    ``position`` [J] rad; ``velocity`` [J] rad/s or None when the message has
    none; ``effort`` [J] N·m or None; ``stamp_ns`` the header stamp, ns.
    """

    position: np.ndarray
    velocity: np.ndarray | None
    effort: np.ndarray | None
    stamp_ns: int


# ------------------------------------------------------------------ time
def stamp_to_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` (rclpy or rosbags) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """Split non-negative integer nanoseconds into (sec, nanosec) for a Time message."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"a ROS time cannot be negative: {ns} ns")
    return ns // NS_PER_S, ns % NS_PER_S


# ------------------------------------------------------------ joint state
@lru_cache(maxsize=16)
def _joint_index(joint_names: tuple[str, ...]) -> dict[str, int]:
    return {name: i for i, name in enumerate(joint_names)}


def _name_order(names: list[str], spec: HandSpec) -> np.ndarray:
    """Positions in ``names`` of each spec joint, in spec order (``[J]`` int)."""
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise MessageRejected(DUPLICATE_JOINT, f"joints named more than once: {', '.join(duplicates)}")
    spec_index = _joint_index(spec.joint_names)
    unknown = [n for n in names if n not in spec_index]
    if unknown:
        raise MessageRejected(UNKNOWN_JOINT, f"joints not in hand {spec.name}: {', '.join(unknown)}")
    message_index = {n: i for i, n in enumerate(names)}
    missing = [j for j in spec.joint_names if j not in message_index]
    if missing:
        raise MessageRejected(MISSING_JOINT, f"hand {spec.name} joints absent: {', '.join(missing)}")
    return np.array([message_index[j] for j in spec.joint_names], dtype=np.intp)


def _reordered(values, order: np.ndarray, spec: HandSpec, field: str) -> np.ndarray:
    out = np.array(values, dtype=np.float64)[order]
    bad = ~np.isfinite(out)
    if np.any(bad):
        names = [spec.joint_names[i] for i in np.flatnonzero(bad)]
        raise MessageRejected(NON_FINITE, f"{field} is not finite for: {', '.join(names)}")
    return out


def _check_lengths(msg) -> int:
    n = len(msg.name)
    lengths = {"position": len(msg.position), "velocity": len(msg.velocity), "effort": len(msg.effort)}
    if lengths["position"] != n:
        raise MessageRejected(MISMATCHED_LENGTHS, f"{n} names but {lengths['position']} positions")
    for field in ("velocity", "effort"):
        if lengths[field] not in (0, n):
            raise MessageRejected(MISMATCHED_LENGTHS, f"{n} names but {lengths[field]} {field} values (must be 0 or {n})")
    return n


def joint_state_to_array(msg, spec: HandSpec) -> np.ndarray:
    """Joint positions of a JointState in ``spec.joint_names`` order, ``[J]`` rad.

    Any name order is accepted. Rejects (``MessageRejected``): name/position/
    velocity/effort length mismatch, a duplicate, unknown or missing joint
    name, a non-finite position. Velocity and effort values are not inspected.
    """
    _check_lengths(msg)
    order = _name_order(list(msg.name), spec)
    return _reordered(msg.position, order, spec, "position")


def joint_state_to_arrays(msg, spec: HandSpec) -> JointArrays:
    """Position (rad), velocity (rad/s) and effort (N·m) of a JointState in spec order.

    As ``joint_state_to_array``, and also rejects non-finite velocity or
    effort values when those arrays are present.
    """
    _check_lengths(msg)
    order = _name_order(list(msg.name), spec)
    optional = {}
    for field in ("velocity", "effort"):
        values = getattr(msg, field)
        optional[field] = _reordered(values, order, spec, field) if len(values) else None
    return JointArrays(
        position=_reordered(msg.position, order, spec, "position"),
        velocity=optional["velocity"],
        effort=optional["effort"],
        stamp_ns=stamp_to_ns(msg.header.stamp),
    )


def check_joint_vector(values, spec: HandSpec, what: str = "position") -> np.ndarray:
    """``values`` as a fresh finite float64 ``[J]`` array, else ``MessageRejected``."""
    arr = np.array(values, dtype=np.float64)
    if arr.shape != (spec.n_joints,):
        raise MessageRejected(WRONG_SIZE, f"{what} has shape {arr.shape}, hand {spec.name} needs ({spec.n_joints},)")
    bad = ~np.isfinite(arr)
    if np.any(bad):
        names = [spec.joint_names[i] for i in np.flatnonzero(bad)]
        raise MessageRejected(NON_FINITE, f"{what} is not finite for: {', '.join(names)}")
    return arr


# ------------------------------------------------------------------ force
def force_layout(spec: HandSpec) -> tuple[str, int, int]:
    """(label, size, stride) of the one layout dimension of a force message."""
    return FORCE_DIM_LABEL, spec.n_fingers, spec.n_fingers


def check_force_vector(values, spec: HandSpec) -> np.ndarray:
    """Fingertip forces as a fresh ``[F]`` float64 array, N, finite in float32, else ``MessageRejected``."""
    arr = np.array(values, dtype=np.float64)
    if arr.shape != (spec.n_fingers,):
        raise MessageRejected(WRONG_SIZE, f"force has shape {arr.shape}, hand {spec.name} needs ({spec.n_fingers},)")
    with np.errstate(over="ignore"):
        bad = ~np.isfinite(arr.astype(np.float32))
    if np.any(bad):
        names = [spec.finger_names[i] for i in np.flatnonzero(bad)]
        raise MessageRejected(NON_FINITE, f"force is not finite (as float32) for: {', '.join(names)}")
    return arr


def force_msg_to_array(msg, spec: HandSpec) -> np.ndarray:
    """Fingertip normal forces of a Float32MultiArray in finger order, ``[F]`` float64, N.

    An empty layout (no dimensions, data_offset 0) means "finger order" and
    needs exactly ``spec.n_fingers`` values. Rejects (``MessageRejected``): a
    layout other than that or one dimension labelled ``FORCE_DIM_LABEL`` with
    stride = size and data_offset 0 (``bad_layout``); a dimension size or data
    length other than ``spec.n_fingers`` (``wrong_size``); a NaN or inf
    (``non_finite``).
    """
    dims = list(msg.layout.dim)
    if not dims:
        if msg.layout.data_offset != 0:
            raise MessageRejected(BAD_LAYOUT, f"force layout has no dimensions but data_offset {msg.layout.data_offset}"
                                              ", expected 0")
        if len(msg.data) != spec.n_fingers:
            raise MessageRejected(WRONG_SIZE, f"force data with an empty layout has {len(msg.data)} values, hand "
                                              f"{spec.name} has {spec.n_fingers} fingers (send one per finger, "
                                              f"{', '.join(spec.finger_names)})")
        return _finite_forces(msg.data, spec)
    if len(dims) != 1:
        raise MessageRejected(BAD_LAYOUT, f"force layout has {len(dims)} dimensions, expected 1 labelled {FORCE_DIM_LABEL!r}")
    dim = dims[0]
    if dim.label != FORCE_DIM_LABEL:
        raise MessageRejected(BAD_LAYOUT, f"force layout label is {dim.label!r}, expected {FORCE_DIM_LABEL!r}")
    if dim.stride != dim.size:
        raise MessageRejected(BAD_LAYOUT, f"force layout stride {dim.stride} differs from size {dim.size}")
    if msg.layout.data_offset != 0:
        raise MessageRejected(BAD_LAYOUT, f"force layout data_offset is {msg.layout.data_offset}, expected 0")
    if dim.size != spec.n_fingers:
        raise MessageRejected(WRONG_SIZE, f"force layout size is {dim.size}, hand {spec.name} has {spec.n_fingers} fingers")
    if len(msg.data) != spec.n_fingers:
        raise MessageRejected(WRONG_SIZE, f"force data has {len(msg.data)} values, hand {spec.name} has {spec.n_fingers} fingers")
    return _finite_forces(msg.data, spec)


def _finite_forces(data, spec: HandSpec) -> np.ndarray:
    out = np.array(data, dtype=np.float64)
    bad = ~np.isfinite(out)
    if np.any(bad):
        names = [spec.finger_names[i] for i in np.flatnonzero(bad)]
        raise MessageRejected(NON_FINITE, f"force is not finite for: {', '.join(names)}")
    return out
