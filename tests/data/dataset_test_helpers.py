"""Shared helpers of the dataset tests: tiny generator configs and hand-made episodes."""
from __future__ import annotations

import numpy as np

from reforce_core.data.episode import PHASES, EpisodeRecord
from reforce_core.data.splits import DEFAULT_FRACTIONS, split_of_family
from reforce_core.hand import load_hand_spec

# Very short episodes (about 0.35 s of simulated time) so that tests run in seconds.
SHORT_CONFIG = dict(
    episodes_per_family=2,
    synthesis_close_s=0.2,
    approach_s=(0.02, 0.03),
    close_s=(0.10, 0.11),
    contact_stagger_s=0.02,
    squeeze_s=(0.05, 0.06),
    hold_s=(0.05, 0.06),
    partial_release_s=(0.02, 0.03),
    release_s=(0.05, 0.06),
    rest_s=(0.02, 0.03),
    split_fractions={"train": 0.5, "val": 0.25, "test": 0.25},
)


def short_config(**overrides):
    from reforce_core.data.generator import GeneratorConfig

    return GeneratorConfig.from_dict({**SHORT_CONFIG, **overrides})


def synthetic_episode(episode_index: int, n_steps: int = 20, episodes_per_family: int = 2, split_seed: int = 0,
                      rng_seed: int | None = None, failed: bool = False,
                      split_fractions: dict | None = None) -> EpisodeRecord:
    """An EpisodeRecord with random float64 arrays of the documented shapes (not physics)."""
    spec = load_hand_spec()
    rng = np.random.default_rng(episode_index if rng_seed is None else rng_seed)
    family = episode_index // episodes_per_family
    return EpisodeRecord(
        episode_index=episode_index,
        family_index=family,
        seed=1234,
        split=split_of_family(family, split_seed, split_fractions or DEFAULT_FRACTIONS),
        control_rate_hz=100.0,
        q_obs=rng.normal(size=(n_steps, spec.n_joints)),
        q_cmd=rng.normal(size=(n_steps, spec.n_joints)),
        force=rng.normal(size=(n_steps, spec.n_fingers)),
        force_true=np.abs(rng.normal(size=(n_steps, spec.n_fingers))).astype(np.float32),
        palm_pose=rng.normal(size=(n_steps, 7)),
        object_pose=rng.normal(size=(n_steps, 7)),
        phase=rng.integers(0, len(PHASES), size=n_steps).astype(np.int8),
        params={"object": {"family": "box", "size": (0.02, 0.03, 0.04)}, "value": float(rng.normal()),
                "nested": [1, 2, {"a": None}]},
        failed=failed,
        failure_reason="diverged at t = 0.1 s" if failed else "",
    )


def fake_generate_episode(config, episode_index: int, base_seed: int) -> EpisodeRecord:
    """A picklable stand-in for the generator: deterministic in (episode_index, base_seed)."""
    record = synthetic_episode(episode_index, n_steps=5 + episode_index % 3,
                               episodes_per_family=config.episodes_per_family, split_seed=config.split_seed,
                               rng_seed=base_seed * 100_003 + episode_index,
                               split_fractions=config.split_fractions)
    record.seed = base_seed
    return record


def slow_first_episode(config, episode_index: int, base_seed: int) -> EpisodeRecord:
    """Like fake_generate_episode, but episode 0 finishes last (completions arrive out of order)."""
    import time

    if episode_index == 0:
        time.sleep(0.5)
    return fake_generate_episode(config, episode_index, base_seed)


def assert_same_episode(a: EpisodeRecord, b: EpisodeRecord) -> None:
    from reforce_core.data.storage import normalise_json

    for name, array in a.arrays().items():
        other = getattr(b, name)
        assert array.dtype == other.dtype, f"episode {a.episode_index} {name}: {array.dtype} vs {other.dtype}"
        assert np.array_equal(array, other), f"episode {a.episode_index}: '{name}' differs"
    for name in ("episode_index", "family_index", "seed", "split", "control_rate_hz", "failed", "failure_reason"):
        assert getattr(a, name) == getattr(b, name), f"episode {a.episode_index}: '{name}' differs"
    assert normalise_json(a.params) == normalise_json(b.params), f"episode {a.episode_index}: params differ"


def assert_same_dataset(dir_a, dir_b) -> None:
    from reforce_core.data.storage import DatasetReader

    a, b = DatasetReader(dir_a), DatasetReader(dir_b)
    assert a.episode_indices() == b.episode_indices()
    for rec_a, rec_b in zip(a.iter_episodes(), b.iter_episodes(), strict=True):
        assert_same_episode(rec_a, rec_b)
