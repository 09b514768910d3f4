"""Trajectory shapes shared by the generator, the evaluation scenarios and the scene file."""
from __future__ import annotations

import numpy as np


def min_jerk(alpha: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 10a³ − 15a⁴ + 6a⁵ of a phase ``alpha`` (clipped to [0, 1]): 0 → 1 with zero
    velocity and acceleration at both ends."""
    a = np.clip(alpha, 0.0, 1.0)
    return a**3 * (10 - 15 * a + 6 * a**2)
