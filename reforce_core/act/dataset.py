"""ACT training samples: 10 Hz anchors drawn from control-rate demonstrations.

A demonstration holds the retargeted joints q_ref [T, J] (rad) and the force
reference F_ref [T, F] (N) at the control rate. An anchor at step t gives:

- the history Q_t: frames t − (H−1−i)·stride, i = 0 … H−1 (clamped to 0 at
  the start: the first frame repeats);
- the phase phi_t = [tau, sin 2 pi tau, cos 2 pi tau], tau = t / (T − 1);
- the targets q_ref and F_ref at t … t+C−1, where steps past the end repeat
  the last frame and are marked invalid (masked in the loss).

Anchors are every ``round(control_rate / anchor_rate)`` steps from an offset
(drawn afresh each epoch in training, so every frame is used over the epochs
while each epoch samples at the anchor rate).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.act.config import ACTConfig


def phase_features(tau: np.ndarray | float) -> np.ndarray:
    """phi = [tau, sin 2 pi tau, cos 2 pi tau] ([..., 3]) for tau in [0, 1]."""
    tau = np.asarray(tau, dtype=np.float64)
    return np.stack([tau, np.sin(2 * np.pi * tau), np.cos(2 * np.pi * tau)], axis=-1)


@dataclass(frozen=True)
class Demonstration:
    """One demonstration at the control rate: q_ref [T, J] rad, force_ref [T, F] N; timeline_s: the
    task's phase times (s; e.g. squeeze_end, hold_end) when known."""

    q_ref: np.ndarray
    force_ref: np.ndarray
    control_rate_hz: float
    episode_index: int = -1
    timeline_s: dict | None = None

    def __post_init__(self):
        q = np.asarray(self.q_ref, dtype=np.float64)
        f = np.asarray(self.force_ref, dtype=np.float64)
        if q.ndim != 2 or f.ndim != 2 or q.shape[0] != f.shape[0] or q.shape[0] < 2:
            raise ValueError(f"demonstration {self.episode_index}: q_ref [T, J] and force_ref [T, F] need the same "
                             f"T >= 2, got {q.shape} and {f.shape}")
        if not (np.isfinite(q).all() and np.isfinite(f).all()):
            raise ValueError(f"demonstration {self.episode_index} holds non-finite joints or forces")
        object.__setattr__(self, "q_ref", q)
        object.__setattr__(self, "force_ref", f)

    @property
    def n_steps(self) -> int:
        return int(self.q_ref.shape[0])

    @classmethod
    def from_record(cls, record, joints_field: str = "q_cmd", force_field: str = "force") -> "Demonstration":
        """From an ``EpisodeRecord``: the commanded (retargeted) joints and the measured (calibrated) forces."""
        timeline = (record.params.get("plan") or {}).get("timeline_s") if record.params else None
        return cls(getattr(record, joints_field), getattr(record, force_field), float(record.control_rate_hz),
                   int(record.episode_index), dict(timeline) if timeline else None)


def anchor_period_steps(control_rate_hz: float, anchor_rate_hz: float) -> int:
    """Control steps between anchors (at least 1)."""
    return max(1, int(round(control_rate_hz / anchor_rate_hz)))


def history_indices(t: int, config: ACTConfig) -> np.ndarray:
    """[H] frame indices of Q_t, oldest first, clamped at 0."""
    offsets = (np.arange(config.history_frames) - (config.history_frames - 1)) * config.history_stride
    return np.maximum(t + offsets, 0)


@dataclass
class AnchorBatch:
    """Raw (not standardised) samples: history [N, H, J] rad, phase [N, 3], q_target [N, C, J] rad,
    force_target [N, C, F] N, valid [N, C] bool."""

    history: np.ndarray
    phase: np.ndarray
    q_target: np.ndarray
    force_target: np.ndarray
    valid: np.ndarray

    def __len__(self) -> int:
        return int(self.history.shape[0])


def anchors_of(demo: Demonstration, config: ACTConfig, period_steps: int, offset: int = 0) -> AnchorBatch:
    """Every anchor t = offset, offset + period, … of one demonstration."""
    n = demo.n_steps
    times = np.arange(min(offset, n - 1), n, period_steps)
    chunk = np.arange(config.chunk_length)
    hist = np.stack([history_indices(int(t), config) for t in times])
    future = times[:, None] + chunk[None, :]
    valid = future < n
    future = np.minimum(future, n - 1)
    return AnchorBatch(history=demo.q_ref[hist], phase=phase_features(times / (n - 1)),
                       q_target=demo.q_ref[future], force_target=demo.force_ref[future], valid=valid)


def concatenate(batches: list[AnchorBatch]) -> AnchorBatch:
    return AnchorBatch(*(np.concatenate([getattr(b, name) for b in batches])
                         for name in ("history", "phase", "q_target", "force_target", "valid")))


def epoch_anchors(demos: list[Demonstration], config: ACTConfig, period_steps: int,
                  rng: np.random.Generator | None) -> AnchorBatch:
    """One epoch's anchors: each demonstration at the anchor rate from a random offset (offset 0 when
    ``rng`` is None)."""
    return concatenate([anchors_of(d, config, period_steps, 0 if rng is None else int(rng.integers(period_steps)))
                        for d in demos])
