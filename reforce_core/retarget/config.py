"""RetargetConfig: one validated description of a retargeter, loaded per hand from YAML."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from reforce_core.hand import HandSpec, load_hand_spec
from reforce_core.paths import ShippedFileNotFound, shipped_dir
from reforce_core.retarget.keypoints import FINGER_ORDER
from reforce_core.retarget.retargeter import Retargeter

OBJECTIVES = ("vector", "finger", "dexpilot")
SHIPPED_CONFIG_FOLDER = "retarget"
"""Folder of the shipped per-hand configs inside config/ (``config/retarget/<hand>.yaml``)."""


class RetargetConfigError(ValueError):
    """A retargeting configuration value is missing, of the wrong kind or out of range."""


def _identity() -> tuple[tuple[float, ...], ...]:
    return ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class RetargetConfig:
    """How human hand keypoints become joint references for one hand.

    Units: lengths m, angles rad, rates Hz. Per-finger tuples are in finger order
    (thumb, index, middle, ring, pinky) and must have one value per finger of the hand.
    """

    hand: str = "xhand_right"
    """HandSpec name (models/<hand>.hand.json); ``build`` refuses a spec of another hand."""
    objective: str = "vector"
    """"vector" (wrist-to-fingertip vectors), "finger" (each finger's base-to-middle and base-to-tip vectors;
    the shipped config's) or "dexpilot" (wrist-to-fingertip plus fingertip-to-fingertip pinch vectors)."""
    finger_scaling: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    """Robot/human length ratio per finger: the human vector is multiplied by it. A flat-hand
    calibration (``Retargeter.calibrate_hand_scale``) replaces it per operator."""
    finger_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    """Relative weight of each finger's vectors (>= 0)."""
    operator_to_hand_rotation: tuple[tuple[float, ...], ...] = field(default_factory=_identity)
    """3x3 rotation R (row-major) with p_hand = R @ p_operator: maps the operator's (glove's,
    tracker's) keypoint axes onto the hand frame of keypoints.py (+x radial, +y volar, +z proximal).
    Identity when the keypoints already arrive in the hand frame (the glove node's output)."""
    max_iterations: int = 50
    """Most solver trial steps per frame (>= 1)."""
    tolerance_rad: float = 1e-5
    """Stop when an accepted step moves no joint more than this (rad)."""
    cost_tolerance: float = 1e-2
    """Stop when an accepted step lowers the objective by less than this fraction of it."""
    damping: float = 1e-6
    """Levenberg-Marquardt damping floor (m^2), added to the normal equations' diagonal."""
    regularization: float = 1e-6
    """Weight (m^2/rad^2) of |q - q_previous_frame|^2: pulls toward the last solution, keeps redundant joints still."""
    restart_error_m: float = 0.005
    """When a frame ends with a wrist-to-tip vector error above this (m), it is solved again from the
    cold-start pose (mid-range), then from 15 % and 85 % of the range, while the error stays above it,
    keeping the lowest-cost answer (escapes local minima on joint bounds and the thumb's other branch)."""
    filter_cutoff_hz: float | None = None
    """First-order low-pass cutoff on the output joints (Hz); None: no filter."""
    filter_rate_hz: float = 100.0
    """Rate the retargeter is called at (Hz), for the filter."""
    pinch_distance_m: float = 0.03
    """dexpilot: a human thumb-finger distance below this starts a pinch."""
    release_distance_m: float = 0.05
    """dexpilot: a pinch ends when the distance exceeds this (hysteresis, >= pinch_distance_m)."""
    pinch_target_m: float = 1e-4
    """dexpilot: robot thumb-finger distance asked for while pinching."""
    finger_pair_target_m: float = 0.03
    """dexpilot: distance kept between two fingers that both pinch the thumb."""
    pinch_weight: float = 200.0
    """dexpilot: weight of a pinching thumb-finger vector (others 1)."""
    finger_pair_weight: float = 400.0
    """dexpilot: weight of a finger-finger vector when both pinch the thumb."""
    wrist_weight: float = 10.0
    """dexpilot: weight of the wrist-to-fingertip vectors."""

    def __post_init__(self):
        def fail(name: str, why: str):
            raise RetargetConfigError(f"retarget config '{name}' {why}")

        if not isinstance(self.hand, str) or not self.hand:
            fail("hand", f"must be a hand name, got {self.hand!r}")
        if self.objective not in OBJECTIVES:
            fail("objective", f"must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        for name in ("finger_scaling", "finger_weights"):
            values = getattr(self, name)
            try:
                values = tuple(float(v) for v in values)
            except (TypeError, ValueError):
                fail(name, f"must be a list of numbers, got {values!r}")
            if not values or not all(math.isfinite(v) for v in values):
                fail(name, f"must be finite numbers, got {list(values)}")
            if name == "finger_scaling" and any(v <= 0 for v in values):
                fail(name, f"must be positive, got {list(values)}")
            if name == "finger_weights" and (any(v < 0 for v in values) or not any(v > 0 for v in values)):
                fail(name, f"must be >= 0 with one positive, got {list(values)}")
            object.__setattr__(self, name, values)
        try:
            rotation = np.array(self.operator_to_hand_rotation, dtype=float)
        except (TypeError, ValueError):
            fail("operator_to_hand_rotation", "must be a 3x3 matrix of numbers")
        if rotation.shape != (3, 3) or not np.all(np.isfinite(rotation)):
            fail("operator_to_hand_rotation", f"must be a finite 3x3 matrix, got shape {list(rotation.shape)}")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            fail("operator_to_hand_rotation", "must be a rotation (orthonormal, determinant +1)")
        object.__setattr__(self, "operator_to_hand_rotation", tuple(tuple(float(v) for v in row) for row in rotation))
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            fail("max_iterations", f"must be an integer >= 1, got {self.max_iterations!r}")
        for name, allow_zero in (("tolerance_rad", False), ("cost_tolerance", True), ("damping", False),
                                 ("regularization", True), ("restart_error_m", False),
                                 ("filter_rate_hz", False), ("pinch_distance_m", False),
                                 ("release_distance_m", False), ("pinch_target_m", True),
                                 ("finger_pair_target_m", True), ("pinch_weight", True),
                                 ("finger_pair_weight", True), ("wrist_weight", True)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0 or (value == 0 and not allow_zero):
                fail(name, f"must be a finite number {'>= 0' if allow_zero else '> 0'}, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.filter_cutoff_hz is not None:
            value = self.filter_cutoff_hz
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                fail("filter_cutoff_hz", f"must be a positive number of Hz or null, got {value!r}")
            object.__setattr__(self, "filter_cutoff_hz", float(value))
        if self.release_distance_m < self.pinch_distance_m:
            fail("release_distance_m", f"({self.release_distance_m}) must be >= pinch_distance_m "
                                       f"({self.pinch_distance_m})")

    # ------------------------------------------------------------------ build
    def build(self, spec: HandSpec | None = None) -> Retargeter:
        """The retargeter this config describes, for ``spec`` (default: the shipped HandSpec ``hand``)."""
        spec = load_hand_spec(self.hand) if spec is None else spec
        if spec.name != self.hand:
            raise RetargetConfigError(f"retarget config is for hand '{self.hand}', got a HandSpec of '{spec.name}'")
        for name in ("finger_scaling", "finger_weights"):
            if len(getattr(self, name)) != spec.n_fingers:
                raise RetargetConfigError(f"retarget config '{name}' has {len(getattr(self, name))} values; hand "
                                          f"{spec.name} has {spec.n_fingers} fingers ({', '.join(spec.finger_names)})")
        if tuple(spec.finger_names) != FINGER_ORDER:
            raise RetargetConfigError(f"hand {spec.name} fingers {spec.finger_names} do not match the keypoint "
                                      f"layout {FINGER_ORDER}")
        return Retargeter(self, spec)

    # ------------------------------------------------------------------- yaml
    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        for name in ("finger_scaling", "finger_weights"):
            out[name] = list(out[name])
        out["operator_to_hand_rotation"] = [list(row) for row in self.operator_to_hand_rotation]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "RetargetConfig":
        if not isinstance(data, dict):
            raise RetargetConfigError(f"retarget config must be a mapping, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise RetargetConfigError(f"retarget config has unknown fields: {', '.join(unknown)}; "
                                      f"known: {', '.join(sorted(known))}")
        return cls(**data)

    @classmethod
    def shipped(cls, hand: str = "xhand_right") -> "RetargetConfig":
        """The shipped config of ``hand``: config/retarget/<hand>.yaml."""
        return cls.from_yaml(shipped_dir("config") / SHIPPED_CONFIG_FOLDER / f"{hand}.yaml")

    def to_yaml(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    @classmethod
    def from_yaml(cls, path: str | Path) -> "RetargetConfig":
        """Load and validate ``path``; a relative path that does not exist is also looked up in the
        shipped config folder (so ``retarget/xhand_right.yaml`` works from any directory)."""
        path = Path(path)
        if not path.exists() and not path.is_absolute():
            try:
                shipped = shipped_dir("config") / path
            except ShippedFileNotFound:
                shipped = path
            path = shipped if shipped.exists() else path
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise RetargetConfigError(f"cannot read retarget config {path}: {err}") from None
        try:
            return cls.from_dict(data if data is not None else {})
        except RetargetConfigError as err:
            raise RetargetConfigError(f"{path}: {err}") from None
