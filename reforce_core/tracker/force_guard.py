"""A runtime force guard on the tracker's command (a safety layer, not in the paper).

While a finger's measured force exceeds its reference by more than ``margin_n``
(F_i > F*_i + margin_n, N), that finger's flexion joints may not close: their
command is held at most ``backoff_rad`` below the previous command (they open
by at least that much per step). The learned policy is left as it is; the guard
only removes closing motion that the reference does not ask for, so it acts on
the runaway contacts (a finger pressing far above its reference) and not on
tracking. The shipped checkpoint carries its setting (``runtime_settings``), so
that the evaluation and ``tracker_node`` run the same controller.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from reforce_core.hand.spec import HandSpec


@dataclass(frozen=True)
class ForceGuardConfig:
    """margin_n (N): how far above its reference a finger's force may go before the guard acts;
    backoff_rad (rad per step): how far the guarded finger's flexion command opens each step."""

    margin_n: float = 0.5
    backoff_rad: float = 0.01

    def __post_init__(self):
        for name in ("margin_n", "backoff_rad"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"force guard {name} must be a finite number >= 0, got {value!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> "ForceGuardConfig | None":
        if data is None:
            return None
        unknown = set(data) - {"margin_n", "backoff_rad"}
        if unknown:
            raise ValueError(f"unknown force guard field(s): {', '.join(sorted(unknown))}")
        return cls(**data)


class ForceGuard:
    """Applies ``ForceGuardConfig`` to batches of commands [B, J] (rad) given forces [B, F] (N)."""

    def __init__(self, config: ForceGuardConfig, spec: HandSpec):
        self.config = config
        # [F, J] mask: the flexion joints of each finger.
        self._flexion_of = np.zeros((spec.n_fingers, spec.n_joints), dtype=bool)
        for finger, joints in enumerate(spec.finger_joint_indices):
            for j in joints:
                self._flexion_of[finger, j] = bool(spec.flexion_mask[j])

    def apply(self, q_cmd: np.ndarray, q_previous: np.ndarray, force: np.ndarray,
              force_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(guarded q_cmd [B, J], guarded fingers [B, F] bool). Rows are episodes; a missing force
        reading (NaN) never triggers the guard."""
        q_cmd = np.array(q_cmd, dtype=np.float64, copy=True)
        force = np.nan_to_num(np.asarray(force, dtype=np.float64), nan=-np.inf)
        over = force > np.asarray(force_ref, dtype=np.float64) + self.config.margin_n
        if over.any():
            joints = over @ self._flexion_of        # [B, J]: a flexion joint of an over-force finger
            ceiling = np.asarray(q_previous, dtype=np.float64) - self.config.backoff_rad
            q_cmd[joints] = np.minimum(q_cmd[joints], ceiling[joints])
        return q_cmd, over
