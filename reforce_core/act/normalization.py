"""Standardisation of the ACT policy's joints and forces; the statistics travel with the checkpoint.

Joints (rad) are z-scored per joint. Forces (N) are first log-transformed,
y = log(1 + max(F, 0) / s) with s = ``force_log_scale_n``, then z-scored per
finger; the inverse is F = s · (exp(y) − 1) ≥ 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def log_force(force: np.ndarray, scale_n: float) -> np.ndarray:
    """log(1 + max(F, 0)/scale): forces (N) to the log domain."""
    return np.log1p(np.maximum(np.asarray(force, dtype=np.float64), 0.0) / scale_n)


def unlog_force(value: np.ndarray, scale_n: float) -> np.ndarray:
    """The inverse of ``log_force`` (N, never negative)."""
    return scale_n * np.expm1(np.maximum(np.asarray(value, dtype=np.float64), 0.0))


@dataclass(frozen=True)
class ACTNormalizer:
    """Per-joint mean/std (rad) and per-finger mean/std of the log force."""

    joint_mean: np.ndarray
    joint_std: np.ndarray
    log_force_mean: np.ndarray
    log_force_std: np.ndarray
    force_log_scale_n: float

    def __post_init__(self):
        for name in ("joint_mean", "joint_std", "log_force_mean", "log_force_std"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.ndim != 1 or not np.all(np.isfinite(value)):
                raise ValueError(f"ACT normalisation '{name}' must be a finite 1-D array")
            object.__setattr__(self, name, value)
        if np.any(self.joint_std <= 0) or np.any(self.log_force_std <= 0):
            raise ValueError("ACT normalisation standard deviations must be positive")

    def standardize_joints(self, q: np.ndarray) -> np.ndarray:
        return (np.asarray(q, dtype=np.float64) - self.joint_mean) / self.joint_std

    def unstandardize_joints(self, q_bar: np.ndarray) -> np.ndarray:
        return np.asarray(q_bar, dtype=np.float64) * self.joint_std + self.joint_mean

    def standardize_forces(self, force: np.ndarray) -> np.ndarray:
        return (log_force(force, self.force_log_scale_n) - self.log_force_mean) / self.log_force_std

    def unstandardize_forces(self, force_bar: np.ndarray) -> np.ndarray:
        return unlog_force(np.asarray(force_bar, dtype=np.float64) * self.log_force_std + self.log_force_mean,
                           self.force_log_scale_n)

    def to_dict(self) -> dict:
        return {"joint_mean": self.joint_mean.tolist(), "joint_std": self.joint_std.tolist(),
                "log_force_mean": self.log_force_mean.tolist(), "log_force_std": self.log_force_std.tolist(),
                "force_log_scale_n": float(self.force_log_scale_n)}

    @classmethod
    def from_dict(cls, data: dict) -> "ACTNormalizer":
        return cls(np.asarray(data["joint_mean"]), np.asarray(data["joint_std"]),
                   np.asarray(data["log_force_mean"]), np.asarray(data["log_force_std"]),
                   float(data["force_log_scale_n"]))


def fit_normalizer(joints: list[np.ndarray], forces: list[np.ndarray], force_log_scale_n: float,
                   std_floor: float = 1e-3) -> ACTNormalizer:
    """Statistics over every frame of the demonstrations: joints [T, J] rad, forces [T, F] N each."""
    if not joints:
        raise ValueError("need at least one demonstration to fit the ACT normalisation")
    q = np.concatenate([np.asarray(j, dtype=np.float64) for j in joints])
    y = np.concatenate([log_force(f, force_log_scale_n) for f in forces])
    return ACTNormalizer(q.mean(axis=0), np.maximum(q.std(axis=0), std_floor),
                         y.mean(axis=0), np.maximum(y.std(axis=0), std_floor), force_log_scale_n)
