"""Tracker test fixtures: a tiny synthetic dataset and one short training run shared by the module."""
import pytest
import torch
from tracker_synthetic import synthetic_records, tiny_config

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_source(hand_spec):
    from reforce_core.tracker.samples import InMemoryEpisodeSource

    return InMemoryEpisodeSource(synthetic_records(hand_spec, 24, n_steps=30), hand_spec)


@pytest.fixture(scope="session")
def tiny_run(tiny_source, tmp_path_factory):
    from reforce_core.tracker.train import train_tracker

    return train_tracker(tiny_source, tmp_path_factory.mktemp("tiny_run"), tiny_config(), progress=False)
