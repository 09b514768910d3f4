"""Contact onset: fingertip force vs time around each finger's first contact, averaged over episodes.

The issue this answers: where does over-force come from? A controller that presses too hard at
first contact shows a spike right after t = 0 that the reference does not have. Each window is
aligned on the *reference's* first contact of one finger (the demonstration's instantaneous force,
F_ref, first above CONTACT_THRESHOLD_N), so every controller is compared with the contact the
demonstration made, at the same moment. A finger whose reference never touches, or whose window
runs past the episode's start or end, contributes no window.
"""
from __future__ import annotations

import numpy as np

from reforce_core.evaluation.metrics import CONTACT_THRESHOLD_N

DEFAULT_ONSET_FRAMES = (20, 60)   # control steps before and after first contact


def first_contact_steps(force_ref: np.ndarray, threshold_n: float = CONTACT_THRESHOLD_N) -> list[int | None]:
    """Per finger, the first step at which force_ref [T, F] (N) exceeds ``threshold_n``; None if never."""
    above = np.asarray(force_ref) > threshold_n
    return [int(np.argmax(above[:, f])) if above[:, f].any() else None for f in range(above.shape[1])]


def onset_windows(force: np.ndarray, force_ref: np.ndarray, frames_before: int, frames_after: int,
                  threshold_n: float = CONTACT_THRESHOLD_N) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Windows of ``force`` [T, F] (N) around the reference's first contact of each finger.

    Returns ([K, frames_before + 1 + frames_after] N, the (finger, contact step) of each window);
    step 0 of the reference's contact sits at column ``frames_before``. ``force`` may be shorter than
    ``force_ref`` (a rollout that ended early): windows that do not fit in both are left out."""
    force, force_ref = np.asarray(force, dtype=float), np.asarray(force_ref, dtype=float)
    if frames_before < 0 or frames_after < 0:
        raise ValueError(f"onset window frames must be non-negative, got {frames_before}, {frames_after}")
    width = frames_before + 1 + frames_after
    length = min(len(force), len(force_ref))
    rows, where = [], []
    for finger, start in enumerate(first_contact_steps(force_ref, threshold_n)):
        if start is None or start - frames_before < 0 or start + frames_after >= length:
            continue
        rows.append(force[start - frames_before:start + frames_after + 1, finger])
        where.append((finger, start))
    return (np.array(rows, dtype=float) if rows else np.zeros((0, width))), where


class OnsetAccumulator:
    """Sums of onset windows per source (a controller, "reference", "force_star"), to average later.

    ``add(name, windows)`` adds [K, W] windows; ``to_dict()`` is JSON-ready and ``merge`` adds another
    accumulator's dict, so chunks computed by separate workers combine into one average."""

    def __init__(self, frames_before: int, frames_after: int):
        self.frames_before, self.frames_after = int(frames_before), int(frames_after)
        self.sums: dict[str, np.ndarray] = {}
        self.peak_sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    @property
    def width(self) -> int:
        return self.frames_before + 1 + self.frames_after

    def add(self, name: str, windows: np.ndarray) -> None:
        windows = np.asarray(windows, dtype=float).reshape(-1, self.width)
        self.sums[name] = self.sums.get(name, np.zeros(self.width)) + windows.sum(axis=0)
        peaks = float(windows.max(axis=1).sum()) if len(windows) else 0.0
        self.peak_sums[name] = self.peak_sums.get(name, 0.0) + peaks
        self.counts[name] = self.counts.get(name, 0) + len(windows)

    def to_dict(self) -> dict:
        return {"frames_before": self.frames_before, "frames_after": self.frames_after,
                "sums": {k: v.tolist() for k, v in self.sums.items()}, "peak_sums": dict(self.peak_sums),
                "counts": dict(self.counts)}

    def merge(self, data: dict) -> None:
        for name, total in data["sums"].items():
            self.sums[name] = self.sums.get(name, np.zeros(self.width)) + np.asarray(total, dtype=float)
            self.peak_sums[name] = self.peak_sums.get(name, 0.0) + float(data["peak_sums"][name])
            self.counts[name] = self.counts.get(name, 0) + int(data["counts"][name])

    def summary(self, control_rate_hz: float) -> dict:
        """Mean window per source (N), its time axis (s, 0 = the reference's first contact), the mean
        of each window's peak (N) and the number of windows averaged."""
        time_s = (np.arange(self.width) - self.frames_before) / float(control_rate_hz)
        return {"frames_before": self.frames_before, "frames_after": self.frames_after,
                "time_s": time_s.tolist(),
                "mean_force_n": {k: (self.sums[k] / self.counts[k]).tolist() for k in self.sums if self.counts[k]},
                "mean_peak_n": {k: self.peak_sums[k] / self.counts[k] for k in self.sums if self.counts[k]},
                "windows": dict(self.counts)}
