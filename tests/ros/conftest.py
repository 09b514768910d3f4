"""Fixtures of the ROS integration tests (real rclpy, Fast DDS on loopback, node processes)."""
from __future__ import annotations

import os

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def tracker_checkpoint(tmp_path_factory):
    """$REFORCE_TEST_CHECKPOINT, else the shipped ReForce checkpoint, else a tiny one trained here in seconds.

    The tiny one is a valid, self-describing checkpoint: enough for the node tests (bounds,
    hold, shutdown); the force-tracking comparison wants the shipped one.
    """
    from reforce_core.controllers.registry import default_checkpoint_path

    override = os.environ.get("REFORCE_TEST_CHECKPOINT")
    if override:
        return override
    shipped = default_checkpoint_path()
    if shipped.exists():
        return shipped
    import torch

    from reforce_core.data.generator import GeneratorConfig, generate_episode
    from reforce_core.hand import load_hand_spec
    from reforce_core.tracker.config import TrainConfig
    from reforce_core.tracker.samples import InMemoryEpisodeSource
    from reforce_core.tracker.train import train_tracker

    torch.set_num_threads(1)
    spec = load_hand_spec()
    config = GeneratorConfig()
    # One episode from each of families 0-9 (families 7-9 are in the val split).
    records = [generate_episode(config, family * config.episodes_per_family, 0, spec) for family in range(10)]
    records = [r for r in records if not r.failed and r.split != "test"]
    result = train_tracker(InMemoryEpisodeSource(records, spec), tmp_path_factory.mktemp("tracker") / "run",
                           TrainConfig(epochs=1, steps_per_epoch=60, batch_size=256), progress=False)
    return result.final_checkpoint


@pytest.fixture
def log_dir(tmp_path):
    return tmp_path
