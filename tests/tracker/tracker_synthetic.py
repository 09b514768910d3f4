"""Synthetic grasp episodes for tracker tests: no simulator, a few kB each.

Each finger closes along its flexion joints; a finger with a contact stops
(q_obs) at the contact angle while the command (q_cmd) keeps going, and its
force grows with the penetration q_cmd − contact (N per rad). So the force
depends on q_cmd − q_obs, which is what the tracker has to learn.
"""
from __future__ import annotations

import numpy as np

from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.splits import split_of_family
from reforce_core.hand.spec import HandSpec

STIFFNESS_N_PER_RAD = 8.0


def synthetic_episode(hand: HandSpec, episode_index: int, n_steps: int = 40, seed: int | None = None,
                      split: str | None = None, family_index: int | None = None, split_seed: int = 0,
                      failed: bool = False) -> EpisodeRecord:
    rng = np.random.default_rng(episode_index if seed is None else seed)
    family = episode_index if family_index is None else family_index
    split = split or split_of_family(family, split_seed)
    span = hand.upper - hand.lower
    start = hand.lower + 0.1 * span
    goal = hand.lower + rng.uniform(0.3, 0.8, size=hand.n_joints) * span
    phase = np.clip(np.linspace(-0.2, 1.2, n_steps), 0, 1)[:, None]
    q_cmd = start + phase * (goal - start)
    contact = rng.random(hand.n_fingers) < 0.6
    contact_angle = start + rng.uniform(0.4, 0.9, size=hand.n_joints) * (goal - start)
    stopped = contact[hand.joint_finger] & hand.flexion_mask
    q_obs = np.where(stopped, np.minimum(q_cmd, contact_angle), q_cmd)
    q_obs = q_obs + rng.normal(0, 0.002, size=q_obs.shape)
    penetration = np.maximum(q_cmd - q_obs, 0.0) * stopped
    force_true = np.stack([penetration[:, list(j)].sum(axis=1) for j in hand.finger_joint_indices], axis=1)
    force_true *= STIFFNESS_N_PER_RAD
    force = np.maximum(force_true + rng.normal(0, 0.02, size=force_true.shape), 0.0)
    pose = np.tile(np.array([0, 0, 0.1, 1, 0, 0, 0], dtype=float), (n_steps, 1))
    return EpisodeRecord(episode_index=episode_index, family_index=family, seed=int(rng.integers(2**31)),
                         split=split, control_rate_hz=50.0, q_obs=q_obs, q_cmd=q_cmd, force=force,
                         force_true=force_true, palm_pose=pose, object_pose=pose.copy(),
                         phase=np.zeros(n_steps, dtype=np.int64), failed=failed)


def synthetic_records(hand: HandSpec, n_episodes: int, n_steps: int = 40, split_seed: int = 0) -> list[EpisodeRecord]:
    """Episodes 0 … n−1, splits by family (one family per episode), at least one val episode."""
    records = [synthetic_episode(hand, i, n_steps=n_steps, split_seed=split_seed) for i in range(n_episodes)]
    assert any(r.split == "val" for r in records), "choose more episodes: no val family"
    return records


def tiny_config(**overrides):
    from reforce_core.tracker.config import TrainConfig

    values = dict(epochs=2, steps_per_epoch=5, batch_size=64, shuffle_buffer_samples=400, val_max_samples=500,
                  val_batch_size=256, seed=0)
    values.update(overrides)
    return TrainConfig(**values)
