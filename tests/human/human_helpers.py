"""A plausible right human hand, in the hand frame of reforce_core.retarget.keypoints, for the human-side tests."""
from __future__ import annotations

import numpy as np

from reforce_core.retarget.keypoints import FINGER_KEYPOINTS, FINGER_ORDER, N_KEYPOINTS

# Base of each finger (thumb CMC, other fingers' MCP), m, hand frame: +x radial, +y volar, +z proximal.
_BASES = {"thumb": (0.020, 0.015, -0.030), "index": (0.025, 0.006, -0.090), "middle": (0.004, 0.006, -0.095),
          "ring": (-0.016, 0.006, -0.090), "pinky": (-0.034, 0.006, -0.082)}
_BONES = {"thumb": (0.045, 0.032, 0.028), "index": (0.040, 0.024, 0.020), "middle": (0.045, 0.028, 0.021),
          "ring": (0.042, 0.026, 0.021), "pinky": (0.032, 0.020, 0.019)}


def right_hand_keypoints(curl: float = 0.3, rng: np.random.Generator | None = None, noise_m: float = 0.0) -> np.ndarray:
    """[21,3] m: a right hand, fingers along -z curling towards +y by ``curl`` rad per joint."""
    keypoints = np.zeros((N_KEYPOINTS, 3))
    for finger in FINGER_ORDER:
        indices = FINGER_KEYPOINTS[finger]
        point = np.array(_BASES[finger])
        keypoints[indices[0]] = point
        direction = np.array([0.6, 0.0, -0.8]) if finger == "thumb" else np.array([0.0, 0.0, -1.0])
        angle = 0.0
        for index, length in zip(indices[1:], _BONES[finger]):
            angle += curl
            bent = np.array([direction[0] * np.cos(angle), np.sin(angle), direction[2] * np.cos(angle)])
            point = point + length * bent / np.linalg.norm(bent)
            keypoints[index] = point
    if rng is not None and noise_m:
        keypoints[1:] += rng.normal(0.0, noise_m, size=(N_KEYPOINTS - 1, 3))
    return keypoints


def mirrored(keypoints: np.ndarray) -> np.ndarray:
    """The mirror image through the hand frame's y-z plane: a left hand in a right-handed frame."""
    return keypoints * np.array([-1.0, 1.0, 1.0])


FULL_SCALE = 4096.0


def true_newtons(counts, gain_n: float, exponent: float) -> np.ndarray:
    """The ground-truth divider-power curve the calibration tests recover, N."""
    c = np.asarray(counts, dtype=float)
    return gain_n * (c / (FULL_SCALE - c)) ** exponent


def hysteretic_pairs(rng: np.random.Generator, gain_n: float = 8.0, exponent: float = 1.15, max_load_n: float = 20.0,
                     hysteresis: float = 0.06, noise_counts: float = 4.0, cycles: int = 2):
    """(counts, loads N, loading flags) of load cycles 0 -> max -> 0 on a hysteretic, noisy, quantised FSR.

    While loading the sensor reads as if the load were ``(1 - hysteresis)`` times the true one, while
    unloading ``(1 + hysteresis)`` times: the true curve runs midway between the two branches."""
    up = np.linspace(0.0, max_load_n, 25)
    loads = np.concatenate([np.concatenate([up, up[::-1][1:]]) for _ in range(cycles)])
    loading = np.concatenate([np.concatenate([np.ones(up.size, bool), np.zeros(up.size - 1, bool)])
                              for _ in range(cycles)])
    seen = loads * np.where(loading, 1.0 - hysteresis, 1.0 + hysteresis)
    ratio = (seen / gain_n) ** (1.0 / exponent)
    counts = FULL_SCALE * ratio / (1.0 + ratio) + rng.normal(0.0, noise_counts, loads.size)
    return np.clip(np.round(counts), 0, 4095), loads, loading
