"""Evaluation fixtures: a few short simulated episodes written as a dataset, and a tiny checkpoint."""
import pytest

from reforce_core.data.splits import split_of_family

# Short phases so an episode is ~1.3 s (130 control steps) of simulation.
SHORT = dict(episodes_per_family=1, approach_s=(0.05, 0.1), close_s=(0.25, 0.35), squeeze_s=(0.1, 0.15),
             hold_s=(0.3, 0.4), partial_release_s=(0.1, 0.15), release_s=(0.1, 0.15), rest_s=(0.05, 0.1),
             synthesis_close_s=0.6)
WANT = {"train": 3, "val": 2, "test": 4}


def pick_families(want=WANT, split_seed=0):
    chosen, counts, family = [], {k: 0 for k in want}, 0
    while any(counts[k] < want[k] for k in want):
        split = split_of_family(family, split_seed)
        if counts[split] < want[split]:
            chosen.append(family)
            counts[split] += 1
        family += 1
    return chosen


@pytest.fixture(scope="session")
def short_config():
    from reforce_core.data.generator import GeneratorConfig

    return GeneratorConfig(**SHORT)


@pytest.fixture(scope="session")
def eval_records(short_config, hand_spec):
    from reforce_core.data.generator import generate_episode

    return [generate_episode(short_config, i, 3, hand_spec) for i in pick_families()]


@pytest.fixture(scope="session")
def eval_dataset(eval_records, short_config, hand_spec, tmp_path_factory):
    from reforce_core.data.storage import write_dataset

    path = tmp_path_factory.mktemp("eval_data") / "data"
    write_dataset(path, eval_records, hand_spec=hand_spec, shard_size=8, base_seed=3,
                  generator_config=short_config.to_dict(), physics_rate_hz=short_config.physics_rate_hz)
    return path


@pytest.fixture(scope="session")
def tiny_checkpoint(eval_dataset, tmp_path_factory):
    import torch

    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.config import TrainConfig
    from reforce_core.tracker.train import train_tracker

    torch.set_num_threads(1)
    config = TrainConfig(epochs=1, steps_per_epoch=3, batch_size=64, shuffle_buffer_samples=400,
                         val_max_samples=200, val_batch_size=200, seed=0)
    result = train_tracker(DatasetReader(eval_dataset), tmp_path_factory.mktemp("ckpt"), config, progress=False)
    return result.final_checkpoint
