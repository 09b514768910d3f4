"""First-order low-pass filter on retargeted joints."""
from __future__ import annotations

import math

import numpy as np


class LowPassFilter:
    """``y_n = y_{n-1} + alpha (x_n - y_{n-1})`` with ``alpha = 1 - exp(-2 pi f_c / f_s)``: the
    discretised first-order lag of cutoff ``cutoff_hz`` sampled at ``rate_hz``. The first sample
    passes through unchanged. A convex combination of in-limit joints stays in the limits."""

    def __init__(self, cutoff_hz: float, rate_hz: float):
        if not (cutoff_hz > 0 and rate_hz > 0 and math.isfinite(cutoff_hz) and math.isfinite(rate_hz)):
            raise ValueError(f"low-pass filter needs a positive cutoff and rate, got {cutoff_hz} Hz, {rate_hz} Hz")
        self.cutoff_hz = cutoff_hz
        self.rate_hz = rate_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / rate_hz)
        self._state: np.ndarray | None = None

    def reset(self) -> None:
        self._state = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._state is None:
            self._state = x.copy()
        else:
            self._state = self._state + self.alpha * (x - self._state)
        return self._state.copy()
