"""The generation runner: real generator, splits without leakage, resume, extension, refusals."""
from __future__ import annotations

import pytest
from dataset_test_helpers import (
    assert_same_dataset,
    assert_same_episode,
    fake_generate_episode,
    short_config,
    slow_first_episode,
)

from reforce_core.data.generator import generate_episode
from reforce_core.data.runner import RunSettings, generate_dataset, plan_tasks
from reforce_core.data.splits import split_of_family
from reforce_core.data.storage import DatasetError, DatasetReader, sidecar_file_name


@pytest.fixture(scope="module")
def config():
    return short_config()


@pytest.fixture(scope="module")
def reference(tmp_path_factory, config):
    """8 real episodes (4 families), 3 per shard, generated in this process."""
    out = tmp_path_factory.mktemp("reference") / "ds"
    report = generate_dataset(out, episodes=8, base_seed=5, config=config, workers=1, shard_size=3, progress=False)
    assert report["episodes_generated"] == 8 and report["shards_written"] == 3
    return out


def test_real_generator_end_to_end(reference, config):
    reader = DatasetReader(reference)
    assert reader.episode_indices() == list(range(8))
    assert reader.meta["generator_config"] == config.to_dict()
    assert reader.meta["base_seed"] == 5 and reader.meta["physics_rate_hz"] == config.physics_rate_hz
    for record in reader.iter_episodes():
        record.validate(reader.hand_spec.n_joints, reader.hand_spec.n_fingers)
        assert record.family_index == record.episode_index // config.episodes_per_family
        assert record.n_steps > 0
    # What is stored is exactly what the generator makes for that (config, index, seed).
    assert_same_episode(generate_episode(config, 4, 5), reader.read_episode(4))


def test_splits_are_disjoint_by_family_and_by_episode(tmp_path, config):
    out = tmp_path / "ds"
    generate_dataset(out, episodes=24, base_seed=0, config=config, workers=1, shard_size=5, progress=False)
    reader = DatasetReader(out)
    split_of = {}
    episodes_by_split = {}
    for split in ("train", "val", "test"):
        episodes_by_split[split] = set(reader.episode_indices(split))
        for record in reader.iter_episodes(split=split):
            assert record.split == split
            assert split_of.setdefault(record.family_index, split) == split, \
                f"family {record.family_index} appears in two splits"
            assert split == split_of_family(record.family_index, config.split_seed, config.split_fractions)
    assert len(set(split_of.values())) == 3, "expected every split to hold some of the 12 families"
    train, val, test = episodes_by_split.values()
    assert not (train & val or train & test or val & test)
    assert train | val | test == set(range(24))


def test_rerun_on_a_complete_dataset_does_nothing(reference, config):
    report = generate_dataset(reference, episodes=8, base_seed=5, config=config, shard_size=3, progress=False)
    assert report["episodes_generated"] == 0 and report["shards_skipped"] == 3


def test_resume_regenerates_only_missing_shards(tmp_path, reference, config):
    out = tmp_path / "ds"
    generate_dataset(out, episodes=8, base_seed=5, config=config, shard_size=3, progress=False)
    (out / "shards" / sidecar_file_name(1)).unlink()            # as if killed while writing shard 1
    (out / "shards" / "shard_000002.h5.tmp").write_bytes(b"x")  # a stale temporary
    report = generate_dataset(out, episodes=8, base_seed=5, config=config, shard_size=3, progress=False)
    assert report["shards_written"] == 1 and report["episodes_generated"] == 3
    assert report["stale_temporaries_removed"] == 1
    assert_same_dataset(out, reference)


def test_extending_continues_the_same_dataset(tmp_path, reference, config):
    out = tmp_path / "ds"
    generate_dataset(out, episodes=4, base_seed=5, config=config, shard_size=3, progress=False)
    assert DatasetReader(out).episode_indices() == [0, 1, 2, 3]
    report = generate_dataset(out, episodes=8, base_seed=5, config=config, shard_size=3, progress=False)
    assert report["shards_skipped"] == 1 and report["shards_written"] == 2   # the partial shard 1 is redone
    assert_same_dataset(out, reference)


def test_other_settings_in_an_existing_folder_are_refused(reference, config):
    before = sorted(p.name for p in (reference / "shards").iterdir())
    with pytest.raises(DatasetError, match=r"generator_config\.hold_s differs"):
        generate_dataset(reference, episodes=8, base_seed=5, config=short_config(hold_s=(0.2, 0.3)), shard_size=3,
                         progress=False)
    with pytest.raises(DatasetError, match="base_seed differs .*existing: 5, requested: 6"):
        generate_dataset(reference, episodes=8, base_seed=6, config=config, shard_size=3, progress=False)
    with pytest.raises(DatasetError, match="shard_size differs"):
        generate_dataset(reference, episodes=8, base_seed=5, config=config, shard_size=4, progress=False)
    with pytest.raises(DatasetError, match="not shrink"):
        generate_dataset(reference, episodes=6, base_seed=5, config=config, shard_size=3, progress=False)
    assert sorted(p.name for p in (reference / "shards").iterdir()) == before
    assert DatasetReader(reference).meta["total_episodes"] == 8


def test_run_settings_are_validated_before_any_work(tmp_path, config):
    for kwargs, message in ((dict(episodes=0), "'episodes' must be"), (dict(workers=0), "'workers' must be"),
                            (dict(shard_size=-1), "'shard_size' must be"), (dict(backend="slurm"), "unknown backend"),
                            (dict(base_seed=-3), "'base_seed' must be"), (dict(ray_address="x:1"), "ray_address")):
        args = {"out_dir": tmp_path / "ds", "episodes": 4, **kwargs}
        with pytest.raises(ValueError, match=message):
            generate_dataset(config=config, progress=False, **args)
    assert not (tmp_path / "ds").exists()
    assert RunSettings(tmp_path, 10, shard_size=4, workers=2).max_pending(task_size=2) == 4 + 5 * 2


def test_tasks_never_span_two_families_or_two_shards():
    assert plan_tasks([0, 1, 2, 3, 4, 5, 6, 9, 10, 11], shard_size=5, episodes_per_family=2) == \
        [[0, 1], [2, 3], [4], [5], [6], [9], [10, 11]]
    assert plan_tasks([], 4, 4) == []


def test_process_pool_matches_in_process_run(tmp_path, reference, config):
    out = tmp_path / "pool"
    report = generate_dataset(out, episodes=8, base_seed=5, config=config, workers=2, shard_size=3, progress=False)
    assert report["shards_written"] == 3
    assert_same_dataset(out, reference)


def test_out_of_order_completions_are_grouped_into_shards(tmp_path, config):
    out = tmp_path / "ds"
    generate_dataset(out, episodes=10, base_seed=1, config=config, workers=2, shard_size=2, progress=False,
                     episode_fn=slow_first_episode)
    reader = DatasetReader(out)
    assert reader.episode_indices() == list(range(10))
    for record in reader.iter_episodes():
        assert_same_episode(fake_generate_episode(config, record.episode_index, 1), record)


def test_generator_errors_name_the_episode(tmp_path, config):
    with pytest.raises(RuntimeError, match="asked for 3"):
        generate_dataset(tmp_path / "ds", episodes=4, base_seed=1, config=config, shard_size=2, progress=False,
                         episode_fn=_wrong_index)
    # Shard 0 (episodes 0 and 1) was complete before the failure and stays usable.
    assert DatasetReader(tmp_path / "ds").episode_indices() == [0, 1]


def test_worker_exceptions_name_the_episode(tmp_path, config):
    with pytest.raises(RuntimeError, match=r"generating episode 5 \(base seed 1\) failed: .*ZeroDivisionError"):
        generate_dataset(tmp_path / "ds", episodes=8, base_seed=1, config=config, workers=2, shard_size=4,
                         progress=False, episode_fn=_fails_on_5)
    assert DatasetReader(tmp_path / "ds").episode_indices() in ([], [0, 1, 2, 3])


def _fails_on_5(config, episode_index, base_seed):
    if episode_index == 5:
        return 1 / 0
    return fake_generate_episode(config, episode_index, base_seed)


def _wrong_index(config, episode_index, base_seed):
    record = fake_generate_episode(config, episode_index, base_seed)
    if episode_index == 3:
        record.episode_index = 2
    return record


class _LastInFirstOutExecutor:
    """Completes the newest task first: the worst order for the parent's buffer."""

    def __init__(self, config, base_seed, counters):
        self.config, self.base_seed, self.counters = config, base_seed, counters
        self.tasks = []

    def submit(self, task):
        self.tasks.append(task)
        self.counters["submitted"] += len(task)
        self.counters["max_pending"] = max(self.counters["max_pending"],
                                           self.counters["submitted"] - self.counters["written"])

    def next_done(self):
        task = self.tasks.pop()
        return [fake_generate_episode(self.config, i, self.base_seed) for i in task]

    def close(self):
        pass


def test_parent_memory_is_bounded_whatever_the_completion_order(tmp_path, config, monkeypatch):
    from reforce_core.data import runner
    from reforce_core.data.storage import DatasetWriter

    counters = {"submitted": 0, "written": 0, "max_pending": 0}
    original_write = DatasetWriter.write_shard

    def counting_write(self, shard_index, records):
        records = list(records)
        counters["written"] += len(records)
        return original_write(self, shard_index, records)

    monkeypatch.setattr(DatasetWriter, "write_shard", counting_write)
    monkeypatch.setattr(runner, "_make_executor",
                        lambda settings, episode_fn, cfg: _LastInFirstOutExecutor(cfg, settings.base_seed, counters))
    episodes, shard_size, workers = 60, 6, 2
    generate_dataset(tmp_path / "ds", episodes=episodes, base_seed=2, config=config, workers=workers,
                     shard_size=shard_size, progress=False)
    assert DatasetReader(tmp_path / "ds").episode_indices() == list(range(episodes))
    bound = RunSettings(tmp_path, episodes, shard_size=shard_size, workers=workers).max_pending(
        task_size=config.episodes_per_family)
    assert 0 < counters["max_pending"] <= bound < episodes
