"""Ray backend: a local Ray instance gives exactly the episodes the process pool gives."""
from __future__ import annotations

import ray
from dataset_test_helpers import assert_same_dataset, short_config

from reforce_core.data.runner import generate_dataset
from reforce_core.data.storage import DatasetReader


def test_ray_backend_matches_process_pool(tmp_path):
    config = short_config()
    pool_dir, ray_dir = tmp_path / "pool", tmp_path / "ray"
    generate_dataset(pool_dir, episodes=6, base_seed=3, config=config, workers=2, shard_size=4, progress=False)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        report = generate_dataset(ray_dir, episodes=6, base_seed=3, config=config, workers=2, backend="ray",
                                  shard_size=4, progress=False)
        assert ray.is_initialized(), "the runner must leave a Ray instance it did not start running"
    finally:
        ray.shutdown()
    assert report["episodes_generated"] == 6 and report["shards_written"] == 2
    assert DatasetReader(ray_dir).episode_indices() == list(range(6))
    assert_same_dataset(ray_dir, pool_dir)
