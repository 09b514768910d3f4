"""The reference maths shared by training and evaluation: the post-hoc future-window mean and the
stream some steps back.

A demonstration's reference at control step t is the mean of its next K_t = min(H, T−1−t) frames
(H, the horizon, is 16 in the paper); training builds its targets from it and the evaluation gives
it to every controller. Arrays are [T, D] in the stream's own units.
"""
from __future__ import annotations

import numpy as np


def future_window_mean(values: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values[t+1 : t+1+K_t]`` for t = 0 … T−2, K_t = min(horizon, T−1−t).

    ``values`` is [T, D]; returns ([T−1, D], K [T−1]).
    """
    n_frames = values.shape[0]
    t = np.arange(n_frames - 1)
    window = np.minimum(horizon, n_frames - 1 - t)
    cumulative = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0, dtype=np.float64)])
    total = cumulative[t + 1 + window] - cumulative[t + 1]
    return total / window[:, None], window


def past_values(values: np.ndarray, frames: int) -> np.ndarray:
    """[T, D] → [T, D]: row t is values[max(t − frames, 0)] (the stream ``frames`` steps back; its first
    value before that), as the runtime's reference history gives it."""
    index = np.maximum(np.arange(values.shape[0]) - frames, 0)
    return values[index]


def future_mean_reference(values: np.ndarray, horizon: int) -> np.ndarray:
    """[T, D] → [T, D]: mean of frames t+1 … t+K_t (as in training); the last frame keeps its own value."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape[0] < 2:
        return values.copy()
    mean, _ = future_window_mean(values, horizon)
    return np.concatenate([mean, values[-1:]], axis=0)
