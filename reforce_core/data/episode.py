"""One recorded episode: what the generator produces and the storage keeps.

Arrays are per control step (``control_rate_hz``), joints in HandSpec order,
fingertips in finger order.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Names of the per-step arrays, their units and trailing shape ("J" joints, "F" fingers).
ARRAY_FIELDS: dict[str, tuple[str, str]] = {
    "q_obs": ("rad", "J"),          # measured joint positions
    "q_cmd": ("rad", "J"),          # commanded joint positions (actuator set-points)
    "force": ("N", "F"),            # fingertip normal force as the sensor reports it (noise, bias, latency)
    "force_true": ("N", "F"),       # fingertip normal force from the contact solver
    "palm_pose": ("m, quat wxyz", "7"),    # palm (hand base) pose in the world
    "object_pose": ("m, quat wxyz", "7"),  # object pose in the world
    "phase": ("enum PHASES", ""),   # episode phase per step
}

PHASES = ("approach", "close", "squeeze", "hold", "lift", "partial_release", "release", "rest")


@dataclass
class EpisodeRecord:
    """A simulated grasp episode.

    ``params`` holds everything needed to re-create it (object family and
    parameters, pose, trajectory parameters, sensor model); ``seed`` is the
    dataset's base seed, and (seed, episode_index) with the generator config
    it was made with reproduce it exactly.
    """

    episode_index: int
    family_index: int
    seed: int
    split: str
    control_rate_hz: float
    q_obs: np.ndarray
    q_cmd: np.ndarray
    force: np.ndarray
    force_true: np.ndarray
    palm_pose: np.ndarray
    object_pose: np.ndarray
    phase: np.ndarray
    params: dict = field(default_factory=dict)
    failed: bool = False
    failure_reason: str = ""

    @property
    def n_steps(self) -> int:
        return int(self.q_obs.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in ARRAY_FIELDS}

    def validate(self, n_joints: int, n_fingers: int) -> None:
        """Raise ValueError unless every array has the documented shape and is finite."""
        sizes = {"J": (n_joints,), "F": (n_fingers,), "7": (7,), "": ()}
        for name, (_, trailing) in ARRAY_FIELDS.items():
            arr = getattr(self, name)
            expected = (self.n_steps,) + sizes[trailing]
            if arr.shape != expected:
                raise ValueError(f"episode {self.episode_index}: '{name}' has shape {arr.shape}, expected {expected}")
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                raise ValueError(f"episode {self.episode_index}: '{name}' holds non-finite values")
