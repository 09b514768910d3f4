"""HandSpec: the one description of the hand that every layer uses.

Loaded from models/ (``xhand_right.hand.json`` for finger groups, the URDF for
joint limits, efforts and velocities). Nothing else hard-codes joint counts,
finger counts or names.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from reforce_core.paths import models_dir

DEFAULT_HAND = "xhand_right"


class HandSpecMismatch(ValueError):
    """Two components were made for different hands."""


class HandSpecError(ValueError):
    """A hand description file is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class HandSpec:
    """Joint names in order, finger groups, limits and frames of one hand.

    Angles in radians, efforts in N·m, velocities in rad/s. Joint order is
    finger order (thumb, index, middle, ring, pinky), then proximal to distal.
    """

    name: str
    joint_names: tuple[str, ...]
    finger_names: tuple[str, ...]
    finger_joint_names: tuple[tuple[str, ...], ...]
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    velocity: np.ndarray
    tip_frames: tuple[str, ...]
    touch_sensors: tuple[str, ...]
    joint_roles: tuple[str, ...]
    base_frame: str = "base_link"
    palm_frame: str = "right_hand_link"
    urdf_path: Path | None = field(default=None, compare=False)
    mjcf_path: Path | None = field(default=None, compare=False)

    def __post_init__(self):
        n = len(self.joint_names)
        if len(set(self.joint_names)) != n:
            raise HandSpecError("joint names are not unique")
        grouped = [j for group in self.finger_joint_names for j in group]
        if tuple(grouped) != self.joint_names:
            raise HandSpecError("finger groups must list every joint once, in joint order")
        for label in ("lower", "upper", "effort", "velocity"):
            arr = getattr(self, label)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise HandSpecError(f"{label} must be {n} finite values")
        if np.any(self.lower > self.upper):
            raise HandSpecError("a lower joint limit exceeds its upper limit")
        if not (len(self.finger_names) == len(self.tip_frames) == len(self.touch_sensors)
                == len(self.finger_joint_names)):
            raise HandSpecError("each finger needs one joint group, one tip frame and one touch sensor")
        if len(self.joint_roles) != n:
            raise HandSpecError("one role per joint is required")

    # ---------------------------------------------------------------- sizes
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_fingers(self) -> int:
        return len(self.finger_names)

    @property
    def finger_joint_indices(self) -> tuple[tuple[int, ...], ...]:
        """Per finger, the positions of its joints in ``joint_names``."""
        index = {name: i for i, name in enumerate(self.joint_names)}
        return tuple(tuple(index[j] for j in group) for group in self.finger_joint_names)

    @property
    def joint_finger(self) -> np.ndarray:
        """For each joint, the index of its finger."""
        out = np.empty(self.n_joints, dtype=np.int64)
        for finger, joints in enumerate(self.finger_joint_indices):
            out[list(joints)] = finger
        return out

    @property
    def flexion_mask(self) -> np.ndarray:
        """True for joints whose role is flexion (closing a finger increases them)."""
        return np.array([role == "flexion" for role in self.joint_roles])

    @cached_property
    def flexion_of_finger(self) -> np.ndarray:
        """[n_joints, n_fingers]: 1 where a joint is one of that finger's flexion joints (computed once)."""
        flexion_of = np.zeros((self.n_joints, self.n_fingers))
        flexion_of[np.flatnonzero(self.flexion_mask), self.joint_finger[self.flexion_mask]] = 1.0
        return flexion_of

    def finger_closure(self, q: np.ndarray) -> np.ndarray:
        """[..., n_fingers] rad: each finger's closure, the sum of its flexion joints' angles in ``q``
        ([..., n_joints] rad); it grows as the finger closes."""
        return np.asarray(q, dtype=np.float64) @ self.flexion_of_finger

    def finger_flexion_joints(self, finger: int) -> list[int]:
        """The positions in ``joint_names`` of finger ``finger``'s flexion joints."""
        return [j for j in self.finger_joint_indices[finger] if self.flexion_mask[j]]

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"unknown joint '{name}' for hand {self.name}; known: {', '.join(self.joint_names)}") from None

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clip joint angles (rad, ``[..., n_joints]``) to the joint limits (NaN stays NaN).

        Two ufuncs rather than ``np.clip``: the same values, at a third of the cost on the
        short vectors of a control step."""
        return np.minimum(np.maximum(q, self.lower), self.upper)

    # --------------------------------------------------------------- identity
    def to_dict(self) -> dict:
        """A JSON-ready description (no file paths), the input of ``hash``."""
        return {
            "name": self.name,
            "joint_names": list(self.joint_names),
            "finger_names": list(self.finger_names),
            "finger_joint_names": [list(g) for g in self.finger_joint_names],
            "lower": [float(v) for v in self.lower],
            "upper": [float(v) for v in self.upper],
            "effort": [float(v) for v in self.effort],
            "velocity": [float(v) for v in self.velocity],
            "tip_frames": list(self.tip_frames),
            "touch_sensors": list(self.touch_sensors),
            "joint_roles": list(self.joint_roles),
            "base_frame": self.base_frame,
            "palm_frame": self.palm_frame,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "HandSpec":
        try:
            return cls(
                name=data["name"],
                joint_names=tuple(data["joint_names"]),
                finger_names=tuple(data["finger_names"]),
                finger_joint_names=tuple(tuple(g) for g in data["finger_joint_names"]),
                lower=np.asarray(data["lower"], dtype=float),
                upper=np.asarray(data["upper"], dtype=float),
                effort=np.asarray(data["effort"], dtype=float),
                velocity=np.asarray(data["velocity"], dtype=float),
                tip_frames=tuple(data["tip_frames"]),
                touch_sensors=tuple(data["touch_sensors"]),
                joint_roles=tuple(data["joint_roles"]),
                base_frame=data.get("base_frame", "base_link"),
                palm_frame=data.get("palm_frame", "right_hand_link"),
            )
        except KeyError as err:
            raise HandSpecError(f"hand description lacks field {err}") from None

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical description: equal hashes mean the same hand."""
        canonical = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()

    def check_same_hand(self, other: "HandSpec | dict", what: str = "checkpoint") -> None:
        """Raise ``HandSpecMismatch`` naming both hands unless ``other`` describes this hand."""
        other_spec = other if isinstance(other, HandSpec) else HandSpec.from_dict(other)
        if other_spec.hash != self.hash:
            raise HandSpecMismatch(
                f"{what} was made for hand '{other_spec.name}' (spec hash {other_spec.hash[:12]}, "
                f"{other_spec.n_joints} joints), but this hand is '{self.name}' (spec hash {self.hash[:12]}, "
                f"{self.n_joints} joints)")


def _read_urdf_limits(urdf_path: Path) -> dict[str, dict[str, float]]:
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as err:
        raise HandSpecError(f"cannot read URDF {urdf_path}: {err}") from None
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("type") in ("revolute", "prismatic") and limit is not None:
            limits[joint.get("name")] = {k: float(limit.get(k)) for k in ("lower", "upper", "effort", "velocity")}
    return limits


def load_hand_spec(name: str = DEFAULT_HAND, directory: Path | None = None) -> HandSpec:
    """Load the HandSpec ``name`` from ``directory`` (default: the shipped models/)."""
    directory = Path(directory) if directory is not None else models_dir()
    description_path = directory / f"{name}.hand.json"
    try:
        description = json.loads(description_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise HandSpecError(f"cannot read hand description {description_path}: {err}") from None
    urdf_path = directory / description["urdf"]
    limits = _read_urdf_limits(urdf_path)
    joint_names = tuple(j for finger in description["fingers"] for j in finger["joints"])
    missing = [j for j in joint_names if j not in limits]
    if missing:
        raise HandSpecError(f"{urdf_path} has no limits for joints: {', '.join(missing)}")
    column = lambda key: np.array([limits[j][key] for j in joint_names])  # noqa: E731
    return HandSpec(
        name=description["name"],
        joint_names=joint_names,
        finger_names=tuple(f["name"] for f in description["fingers"]),
        finger_joint_names=tuple(tuple(f["joints"]) for f in description["fingers"]),
        lower=column("lower"),
        upper=column("upper"),
        effort=column("effort"),
        velocity=column("velocity"),
        tip_frames=tuple(f["tip_frame"] for f in description["fingers"]),
        touch_sensors=tuple(f["touch_sensor"] for f in description["fingers"]),
        joint_roles=tuple(description["joint_roles"][j] for j in joint_names),
        base_frame=description["base_frame"],
        palm_frame=description["palm_frame"],
        urdf_path=urdf_path,
        mjcf_path=directory / description["mjcf"],
    )
