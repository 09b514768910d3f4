"""Fingertip force sensor model: noise, bias and latency on the solver's normal force."""
from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class ForceSensorConfig:
    """Sensor imperfections, all in Newtons except ``latency_steps`` (control steps).

    ``noise_std_n``: white Gaussian noise per reading; ``bias_std_n``: a
    per-episode constant offset per fingertip drawn from N(0, bias_std_n);
    ``latency_steps``: the reading lags the contact by this many control steps.
    """

    noise_std_n: float = 0.02
    bias_std_n: float = 0.01
    latency_steps: int = 0

    def __post_init__(self):
        if self.noise_std_n < 0 or self.bias_std_n < 0:
            raise ValueError("force sensor noise_std_n and bias_std_n must be non-negative")
        if self.latency_steps < 0 or int(self.latency_steps) != self.latency_steps:
            raise ValueError("force sensor latency_steps must be a non-negative integer")

    def to_dict(self) -> dict:
        return asdict(self)


class ForceSensor:
    """Turns true fingertip forces (N) into what the tactile sensors report."""

    def __init__(self, config: ForceSensorConfig, n_fingers: int, rng: np.random.Generator):
        self.config = config
        self.n_fingers = n_fingers
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        self.bias = self.rng.normal(0.0, self.config.bias_std_n, self.n_fingers) if self.config.bias_std_n > 0 \
            else np.zeros(self.n_fingers)
        self._pipeline: deque[np.ndarray] = deque(maxlen=self.config.latency_steps + 1)

    def measure(self, true_force: np.ndarray) -> np.ndarray:
        """Feed this control step's true force; return the reading the sensor reports now."""
        if self.config.latency_steps:
            self._pipeline.append(np.array(true_force, dtype=float))
            reading = self._pipeline[0] + self.bias
        else:
            reading = np.asarray(true_force, dtype=float) + self.bias
        if self.config.noise_std_n > 0:
            reading += self.rng.normal(0.0, self.config.noise_std_n, self.n_fingers)
        return reading
