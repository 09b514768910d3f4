"""The teleoperation reference: the operator's streams -> (q*, F*) at the control rate, no ROS.

``TeleopReference`` sits behind retarget_node. Inputs arrive at their own rates (glove keypoints
at 60-120 Hz, FSR forces at >= 100 Hz); ``tick(now)`` runs at the control rate (100 Hz) and says
what to publish:

* **Keypoints -> q*.** Each keypoint frame is retargeted when it arrives (``retarget(kp [21, 3])
  -> q [J]`` rad, warm-started by the retargeter), and kept with its arrival time.
* **Resampling onto the control rate** (``resample``):
  ``"latest"`` (default): q* is the newest retargeted frame (zero-order hold; the least latency,
  a step every glove period); ``"interpolate"``: q* is interpolated linearly in joint space
  between the two newest frames at ``now - glove period`` (smooth, one glove period more
  latency; the period is the median spacing of recent arrivals).
* **Forces -> F*.** ``F*_i = clip(gain_i * F_human_i, 0, max_force_n)`` N per finger, from the
  newest force sample (zero-order hold).
* **Stale hold.** When the keypoints or the forces are older than ``staleness_timeout_s`` (or one
  of them never came), the last published (q*, F*) is held; ``TickResult.changed`` is True only on
  the tick where the state flips, so a node says so once; fresh inputs resume at once. Nothing is
  published before both inputs have arrived.
* **Limits.** Every q* goes through ``HandSpec.clip``; a retargeter output that is not finite or
  of the wrong size is refused (``ValueError``) and the frame dropped by the caller.

Times are seconds on the caller's monotonic clock (node time in retarget_node).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from reforce_core.hand.spec import HandSpec

RESAMPLE_MODES = ("latest", "interpolate")


@dataclass(frozen=True)
class TeleopReferenceConfig:
    """``force_gain`` (one value, or one per finger: robot F* per human N), ``max_force_n`` (N cap of F*),
    ``staleness_timeout_s`` (s), ``resample`` ("latest" or "interpolate")."""

    force_gain: tuple[float, ...] | float = 1.0
    max_force_n: float = 10.0
    staleness_timeout_s: float = 0.25
    resample: str = "latest"

    def __post_init__(self):
        gains = np.atleast_1d(np.asarray(self.force_gain, dtype=float))
        if gains.size == 0 or not np.all(np.isfinite(gains)) or np.any(gains < 0):
            raise ValueError(f"force_gain must be one or more finite values >= 0, got {self.force_gain}")
        if not (np.isfinite(self.max_force_n) and self.max_force_n > 0):
            raise ValueError(f"max_force_n must be a positive force (N), got {self.max_force_n}")
        if not (np.isfinite(self.staleness_timeout_s) and self.staleness_timeout_s > 0):
            raise ValueError(f"staleness_timeout_s must be positive (s), got {self.staleness_timeout_s}")
        if self.resample not in RESAMPLE_MODES:
            raise ValueError(f"resample must be one of {', '.join(RESAMPLE_MODES)}, got {self.resample!r}")

    def gains(self, n_fingers: int) -> np.ndarray:
        """Per-finger gains [n_fingers]."""
        gains = np.atleast_1d(np.asarray(self.force_gain, dtype=float))
        if gains.size == 1:
            return np.full(n_fingers, float(gains[0]))
        if gains.size != n_fingers:
            raise ValueError(f"force_gain needs 1 or {n_fingers} values (one per finger), got {gains.size}")
        return gains


@dataclass(frozen=True)
class ReferenceTick:
    """What to publish now: ``q_ref`` [J] rad and ``force_ref`` [F] N (None before both inputs arrived);
    ``holding`` and its ``reason``; ``changed``: the hold state flipped on this tick (say so once)."""

    q_ref: np.ndarray | None
    force_ref: np.ndarray | None
    holding: bool
    reason: str
    changed: bool


class TeleopReference:
    """Glove keypoints and human forces in, the control-rate reference out (see the module docstring)."""

    HISTORY = 8   # retargeted frames kept (for interpolation and the glove period)

    def __init__(self, retarget: Callable[[np.ndarray], np.ndarray], spec: HandSpec,
                 config: TeleopReferenceConfig = TeleopReferenceConfig()):
        self.retarget = retarget
        self.spec = spec
        self.config = config
        self._gains = config.gains(spec.n_fingers)
        self._frames: deque[tuple[float, np.ndarray]] = deque(maxlen=self.HISTORY)
        self._force: np.ndarray | None = None
        self._force_arrival: float | None = None
        self._last_q: np.ndarray | None = None
        self._last_force: np.ndarray | None = None
        self._holding = True

    # ---------------------------------------------------------------- inputs
    def add_keypoints(self, keypoints: np.ndarray, arrival_s: float) -> np.ndarray:
        """Retarget one keypoint frame ([21, 3] m, hand frame) that arrived at ``arrival_s``; return q [J] rad.

        Raises ValueError when the retargeter returns a non-finite or wrongly sized q (the frame is
        not kept)."""
        q = np.asarray(self.retarget(keypoints), dtype=float)
        if q.shape != (self.spec.n_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"retargeter returned {list(q.shape)} values with non-finite entries or a wrong size; "
                             f"expected {self.spec.n_joints} finite joint angles")
        q = self.spec.clip(q)
        if self._frames and arrival_s <= self._frames[-1][0]:
            arrival_s = self._frames[-1][0] + 1e-9   # keep arrival times increasing for interpolation
        self._frames.append((float(arrival_s), q))
        return q

    def add_force(self, force_n: np.ndarray, arrival_s: float) -> None:
        """Store the operator's fingertip forces ([F] N, finger order) that arrived at ``arrival_s``."""
        force = np.asarray(force_n, dtype=float)
        if force.shape != (self.spec.n_fingers,) or not np.all(np.isfinite(force)):
            raise ValueError(f"human force must be {self.spec.n_fingers} finite values (N), got {force.shape}")
        self._force, self._force_arrival = force.copy(), float(arrival_s)

    # ------------------------------------------------------------------ tick
    def glove_period_s(self) -> float | None:
        """Median spacing (s) of the recent keypoint arrivals (None with fewer than two)."""
        if len(self._frames) < 2:
            return None
        times = np.array([t for t, _ in self._frames])
        return float(np.median(np.diff(times)))

    def _stale(self, now_s: float) -> str:
        timeout = self.config.staleness_timeout_s
        missing = [name for name, seen in (("hand keypoints", bool(self._frames)),
                                           ("human fingertip force", self._force is not None)) if not seen]
        if missing:
            return "no " + " or ".join(missing) + " received yet"
        stale = [name for name, t in (("hand keypoints", self._frames[-1][0]),
                                      ("human fingertip force", self._force_arrival)) if now_s - t > timeout]
        return ("stale " + ", ".join(stale) + f" (older than {timeout:.3g} s)") if stale else ""

    def _q_at(self, now_s: float) -> np.ndarray:
        t_new, q_new = self._frames[-1]
        period = self.glove_period_s()
        if self.config.resample == "latest" or period is None:
            return q_new
        query = now_s - period
        times = [t for t, _ in self._frames]
        k = int(np.searchsorted(times, query, side="right"))
        if k <= 0:
            return self._frames[0][1]
        if k >= len(times):
            return q_new
        (t0, q0), (t1, q1) = self._frames[k - 1], self._frames[k]
        w = (query - t0) / (t1 - t0)
        return q0 + w * (q1 - q0)

    def tick(self, now_s: float) -> ReferenceTick:
        """The reference to publish at ``now_s`` (s), or the held one, with the hold state."""
        reason = self._stale(now_s)
        if reason:
            changed = not self._holding
            self._holding = True
            held_q = None if self._last_q is None else self._last_q.copy()
            held_f = None if self._last_force is None else self._last_force.copy()
            return ReferenceTick(held_q, held_f, True, reason, changed)
        q = self.spec.clip(self._q_at(now_s))
        force = np.clip(self._gains * self._force, 0.0, self.config.max_force_n)
        changed = self._holding
        self._holding = False
        self._last_q, self._last_force = q, force
        return ReferenceTick(q.copy(), force.copy(), False, "", changed)

    @property
    def holding(self) -> bool:
        return self._holding

    def reset(self) -> None:
        """Forget every input and the last reference (the next tick waits for fresh inputs)."""
        self._frames.clear()
        self._force = self._force_arrival = None
        self._last_q = self._last_force = None
        self._holding = True
