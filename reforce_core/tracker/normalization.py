"""Policy input standardisation (paper, appendix "Policy Input Standardization").

Joints:  q̄ = (q − μ_q) / σ_q, with μ_q, σ_q the training-split statistics of
         the observed joints (rad). The joint reference q* uses the same μ_q, σ_q
         (it is a joint configuration too, and q̄* − q̄ then stays (q* − q)/σ_q).
Forces:  F̄ = (log(1 + max(F, 0)/s_F) − μ_F) / σ_F, s_F = 1 N, with μ_F, σ_F the
         statistics of the log-transformed measured forces; F* uses the same.
Errors:  each error block has its own statistics, from the Base (unperturbed)
         training samples: q* − q (rad) is standardised directly; the force
         error F* − F (N), long-tailed and signed, first goes through the signed
         log sign(e)·log(1 + |e|/s_F). Own statistics keep the errors at unit
         scale; divided by σ_q they would be about a hundredth of it.

Statistics are computed streaming (Chan's parallel moments, float64) in one
pass over the training split, and travel in the checkpoint (``to_dict``).
Checkpoints made before the removed experimental inputs may hold more
statistics than ``STAT_NAMES``; they are kept and not used.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from reforce_core.data.episode import EpisodeRecord
from reforce_core.tracker.config import INPUT_VARIANTS, NormalizationConfig, check_input_variant

# Which statistic standardises each input block, and whether it is a force (log) block.
BLOCK_STAT = {"q": "q", "q_ref": "q", "q_err": "q_err", "F": "F", "F_ref": "F", "F_err": "F_err"}
STAT_NAMES = ("q", "F", "q_err", "F_err")


def log_force(force: np.ndarray, scale_n: float) -> np.ndarray:
    """log(1 + max(F, 0)/s_F); F in N."""
    return np.log1p(np.maximum(force, 0.0) / scale_n)


def signed_log_force(force_error: np.ndarray, scale_n: float) -> np.ndarray:
    """sign(e)·log(1 + |e|/s_F); e in N."""
    return np.sign(force_error) * np.log1p(np.abs(force_error) / scale_n)


class RunningMoments:
    """Streaming per-column mean and variance (Chan et al.), float64."""

    def __init__(self, width: int):
        self.count = 0
        self.mean = np.zeros(width)
        self.m2 = np.zeros(width)

    def update(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float64).reshape(-1, self.mean.shape[0])
        n = values.shape[0]
        if n == 0:
            return
        batch_mean = values.mean(axis=0)
        batch_m2 = ((values - batch_mean) ** 2).sum(axis=0)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + batch_m2 + delta ** 2 * (self.count * n / total)
        self.count = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.m2 / max(self.count, 1))


@dataclass
class InputNormalizer:
    """Standardises policy inputs; ``stats[name] = (mean, std)`` for ``STAT_NAMES``."""

    stats: dict[str, tuple[np.ndarray, np.ndarray]]
    force_log_scale_n: float = 1.0

    def __post_init__(self):
        missing = [name for name in STAT_NAMES if name not in self.stats]
        if missing:
            raise ValueError(f"normalisation statistics lack {', '.join(missing)}")
        self.stats = {name: (np.asarray(mean, dtype=np.float64), np.asarray(std, dtype=np.float64))
                      for name, (mean, std) in self.stats.items()}
        for name, (mean, std) in self.stats.items():
            if mean.shape != std.shape or not np.all(np.isfinite(mean)) or not np.all(std > 0):
                raise ValueError(f"normalisation statistic '{name}' must have finite means and positive stds")

    # ------------------------------------------------------------ transforms
    def standardize_joints(self, q: np.ndarray) -> np.ndarray:
        mean, std = self.stats["q"]
        return (q - mean) / std

    def unstandardize_joints(self, q_bar: np.ndarray) -> np.ndarray:
        mean, std = self.stats["q"]
        return q_bar * std + mean

    def standardize_forces(self, force: np.ndarray) -> np.ndarray:
        mean, std = self.stats["F"]
        return (log_force(force, self.force_log_scale_n) - mean) / std

    def unstandardize_forces(self, force_bar: np.ndarray) -> np.ndarray:
        """The inverse of ``standardize_forces`` for F ≥ 0 (negative forces map to 0)."""
        mean, std = self.stats["F"]
        return self.force_log_scale_n * np.expm1(force_bar * std + mean)

    def raw_blocks(self, q_obs, force, q_ref, force_ref) -> dict[str, np.ndarray]:
        """The input blocks before standardisation (force blocks log-transformed)."""
        s = self.force_log_scale_n
        return {"q": q_obs, "F": log_force(force, s), "q_ref": q_ref, "F_ref": log_force(force_ref, s),
                "q_err": q_ref - q_obs, "F_err": signed_log_force(force_ref - force, s)}

    def feature_affine(self, variant: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) vectors of the concatenated raw features of ``variant``."""
        blocks = INPUT_VARIANTS[check_input_variant(variant)]
        return (np.concatenate([self.stats[BLOCK_STAT[b]][0] for b in blocks]),
                np.concatenate([self.stats[BLOCK_STAT[b]][1] for b in blocks]))

    def raw_features(self, variant: str, q_obs, force, q_ref, force_ref) -> np.ndarray:
        blocks = INPUT_VARIANTS[check_input_variant(variant)]
        raw = self.raw_blocks(*(np.asarray(v, dtype=np.float64) for v in (q_obs, force, q_ref, force_ref)))
        return np.concatenate([raw[b] for b in blocks], axis=-1)

    def features(self, variant: str, q_obs, force, q_ref, force_ref) -> np.ndarray:
        """Standardised policy input [..., D_in] for joints (rad) and forces (N)."""
        mean, std = self.feature_affine(variant)
        return (self.raw_features(variant, q_obs, force, q_ref, force_ref) - mean) / std

    # --------------------------------------------------------------- storage
    def to_dict(self) -> dict:
        return {"force_log_scale_n": float(self.force_log_scale_n),
                "stats": {name: {"mean": [float(v) for v in mean], "std": [float(v) for v in std]}
                          for name, (mean, std) in self.stats.items()}}

    @classmethod
    def from_dict(cls, data: dict) -> "InputNormalizer":
        try:
            stats = {name: (np.asarray(entry["mean"], dtype=float), np.asarray(entry["std"], dtype=float))
                     for name, entry in data["stats"].items()}
            return cls(stats=stats, force_log_scale_n=float(data["force_log_scale_n"]))
        except (KeyError, TypeError) as err:
            raise ValueError(f"malformed normalisation statistics: missing {err}") from None


def compute_normalizer(episodes: Iterable[EpisodeRecord], targets_of, config: NormalizationConfig,
                       n_joints: int, n_fingers: int) -> tuple[InputNormalizer, int]:
    """Stream the training split once; returns the normaliser and the number of frames used.

    ``targets_of(record)`` returns the record's ``EpisodeTargets`` (or None).
    Failed records are skipped.
    """
    moments = {"q": RunningMoments(n_joints), "F": RunningMoments(n_fingers),
               "q_err": RunningMoments(n_joints), "F_err": RunningMoments(n_fingers)}
    s = config.force_log_scale_n
    for record in episodes:
        if getattr(record, "failed", False):
            continue
        targets = targets_of(record)
        if targets is None:
            continue
        moments["q"].update(record.q_obs)
        moments["F"].update(log_force(np.asarray(record.force, dtype=np.float64), s))
        moments["q_err"].update(targets.q_star - targets.q_obs)
        moments["F_err"].update(signed_log_force(targets.force_star - targets.force, s))
    if moments["q"].count == 0:
        raise ValueError("no usable training episodes to compute normalisation statistics from")
    stats = {}
    for name, m in moments.items():
        std = m.std
        stats[name] = (m.mean, np.where(std < config.min_std, 1.0, std))
    return InputNormalizer(stats=stats, force_log_scale_n=s), moments["q"].count
