"""HDF5 shard storage: exact round trip, streaming, splits, and clear errors on bad folders."""
from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from dataset_test_helpers import assert_same_episode, synthetic_episode

from reforce_core.data.episode import ARRAY_FIELDS
from reforce_core.data.storage import (
    FORMAT_VERSION,
    DatasetError,
    DatasetReader,
    DatasetWriter,
    build_meta,
    shard_file_name,
    sidecar_file_name,
    write_dataset,
)
from reforce_core.hand import load_hand_spec

N_EPISODES = 13
SHARD_SIZE = 4


@pytest.fixture
def records():
    return [synthetic_episode(i, n_steps=10 + i) for i in range(N_EPISODES)]


@pytest.fixture
def dataset(tmp_path, records):
    return write_dataset(tmp_path / "ds", reversed(records), meta_extra={"note": "test"}, shard_size=SHARD_SIZE)


def _one_line(err: pytest.ExceptionInfo) -> str:
    message = str(err.value)
    assert "\n" not in message
    return message


def test_round_trip_is_exact(dataset, records):
    assert dataset.episode_indices() == list(range(N_EPISODES))
    streamed = list(dataset.iter_episodes())
    assert [r.episode_index for r in streamed] == list(range(N_EPISODES))
    for original, read in zip(records, streamed):
        assert_same_episode(original, read)
        assert read.params["object"]["size"] == [0.02, 0.03, 0.04]   # tuples read back as lists
    for i in (0, 5, N_EPISODES - 1):
        assert_same_episode(records[i], dataset.read_episode(i))


def test_layout_and_metadata(dataset, records):
    spec = load_hand_spec()
    meta = dataset.meta
    assert meta["format"] == "reforce-dataset" and meta["format_version"] == FORMAT_VERSION
    assert meta["hand_spec_hash"] == spec.hash and dataset.hand_spec.hash == spec.hash
    assert meta["joint_names"] == list(spec.joint_names) and meta["finger_names"] == list(spec.finger_names)
    assert set(meta["arrays"]) == set(ARRAY_FIELDS)
    assert meta["arrays"]["force"]["unit"] == "N" and meta["arrays"]["q_obs"]["unit"] == "rad"
    assert meta["note"] == "test" and meta["total_episodes"] == N_EPISODES
    shards = sorted(p.name for p in (dataset.path / "shards").iterdir())
    n_shards = -(-N_EPISODES // SHARD_SIZE)
    assert shards == sorted([shard_file_name(k) for k in range(n_shards)] +
                            [sidecar_file_name(k) for k in range(n_shards)])
    # Readable with plain h5py, as documented.
    with h5py.File(dataset.path / "shards" / shard_file_name(1), "r") as f:
        assert sorted(f) == [f"episode_{i:07d}" for i in range(4, 8)]
        group = f["episode_0000005"]
        assert np.array_equal(group["force_true"][()], records[5].force_true)
        assert group["force_true"].attrs["unit"] == "N"
        assert group["force_true"].compression == "gzip"
        assert json.loads(group.attrs["params"])["value"] == records[5].params["value"]
        assert group.attrs["split"] == records[5].split
    summary = dataset.summary()
    assert summary["episodes"] == N_EPISODES and summary["complete"]
    assert summary["frames"] == sum(r.n_steps for r in records)
    assert sum(s["episodes"] for s in summary["splits"].values()) == N_EPISODES


def test_split_streams_only_that_split(dataset, records):
    seen = []
    for split in ("train", "val", "test"):
        streamed = list(dataset.iter_episodes(split=split))
        assert all(r.split == split for r in streamed)
        assert [r.episode_index for r in streamed] == dataset.episode_indices(split)
        assert dataset.episode_indices(split) == [r.episode_index for r in records if r.split == split]
        seen += [r.episode_index for r in streamed]
    assert sorted(seen) == list(range(N_EPISODES))
    with pytest.raises(ValueError, match="unknown split 'training'"):
        dataset.episode_indices("training")


def test_shuffled_stream_is_deterministic(dataset):
    first = [r.episode_index for r in dataset.iter_episodes(shuffle_seed=7)]
    again = [r.episode_index for r in dataset.iter_episodes(shuffle_seed=7)]
    other = [r.episode_index for r in dataset.iter_episodes(shuffle_seed=8)]
    assert first == again
    assert sorted(first) == list(range(N_EPISODES))
    assert first != list(range(N_EPISODES)) or other != list(range(N_EPISODES))
    assert first != other


def test_truncated_shard_gives_dataset_error(dataset):
    shard = dataset.path / "shards" / shard_file_name(1)
    data = shard.read_bytes()
    shard.write_bytes(data[: len(data) // 2])
    reader = DatasetReader(dataset.path)
    with pytest.raises(DatasetError) as err:
        list(reader.iter_episodes())
    assert shard.name in _one_line(err) and "truncated" in str(err.value)
    # Reading an episode in an intact shard still works.
    assert reader.read_episode(0).episode_index == 0


def test_truncated_shard_with_forged_index_still_gives_dataset_error(dataset):
    """Even when the size check is defeated, h5py's failure surfaces as a DatasetError naming the file."""
    shard = dataset.path / "shards" / shard_file_name(0)
    sidecar = dataset.path / "shards" / sidecar_file_name(0)
    data = shard.read_bytes()
    shard.write_bytes(data[: len(data) // 3])
    index = json.loads(sidecar.read_text())
    index["h5_size_bytes"] = shard.stat().st_size
    sidecar.write_text(json.dumps(index))
    with pytest.raises(DatasetError) as err:
        DatasetReader(dataset.path).read_episode(1)
    assert shard.name in _one_line(err)


def test_missing_array_gives_dataset_error(dataset):
    shard = dataset.path / "shards" / shard_file_name(0)
    with h5py.File(shard, "a") as f:
        del f["episode_0000002"]["force"]
    sidecar = dataset.path / "shards" / sidecar_file_name(0)
    index = json.loads(sidecar.read_text())
    index["h5_size_bytes"] = shard.stat().st_size
    sidecar.write_text(json.dumps(index))
    with pytest.raises(DatasetError) as err:
        DatasetReader(dataset.path).read_episode(2)
    assert "lacks array 'force'" in _one_line(err) and shard.name in str(err.value)


def test_foreign_and_missing_folders_give_dataset_error(tmp_path):
    with pytest.raises(DatasetError, match="does not exist") as err:
        DatasetReader(tmp_path / "nowhere")
    _one_line(err)
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "cat.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(DatasetError, match="not a ReForce dataset: it has no meta.json") as err:
        DatasetReader(foreign)
    assert str(foreign) in _one_line(err)
    (foreign / "meta.json").write_text(json.dumps({"format": "lerobot", "version": 2}))
    with pytest.raises(DatasetError, match="format 'lerobot'"):
        DatasetReader(foreign)
    (foreign / "meta.json").write_text("{not json")
    with pytest.raises(DatasetError, match="cannot read .*meta.json"):
        DatasetReader(foreign)
    a_file = tmp_path / "file.h5"
    a_file.write_bytes(b"")
    with pytest.raises(DatasetError, match="is not a folder"):
        DatasetReader(a_file)
    # A writer refuses to put a dataset into a foreign, non-empty folder.
    (foreign / "meta.json").unlink()
    with pytest.raises(DatasetError, match="not empty and is not a ReForce dataset"):
        write_dataset(foreign, [synthetic_episode(0)])
    assert sorted(p.name for p in foreign.iterdir()) == ["cat.jpg"]


def test_other_format_version_is_refused(dataset):
    meta_path = dataset.path / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["format_version"] = FORMAT_VERSION + 1
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match=f"format version {FORMAT_VERSION + 1}"):
        DatasetReader(dataset.path)


def test_unreadable_sidecar_gives_dataset_error(dataset):
    sidecar = dataset.path / "shards" / sidecar_file_name(2)
    sidecar.write_text('{"episodes": [')
    with pytest.raises(DatasetError) as err:
        DatasetReader(dataset.path)
    assert sidecar.name in _one_line(err)


def test_shard_without_sidecar_counts_as_absent_and_stale_temporaries_are_removed(dataset):
    (dataset.path / "shards" / sidecar_file_name(1)).unlink()
    stale = dataset.path / "shards" / (shard_file_name(3) + ".tmp")
    stale.write_bytes(b"half a shard")
    reader = DatasetReader(dataset.path)
    assert reader.incomplete_shards == [1]
    assert reader.episode_indices() == [0, 1, 2, 3] + list(range(8, N_EPISODES))
    assert not reader.summary()["complete"]
    with pytest.raises(DatasetError, match="episode 5 is not in"):
        reader.read_episode(5)
    with DatasetWriter(dataset.path, reader.meta) as writer:
        assert stale in writer.removed_temporaries
        assert not writer.shard_is_complete(1) and writer.shard_is_complete(0)
    assert not stale.exists()


def test_writer_checks_records_and_holds_a_lock(tmp_path):
    spec = load_hand_spec()
    meta = build_meta(spec, total_episodes=8, shard_size=4, base_seed=0, generator_config={},
                      control_rate_hz=100.0, physics_rate_hz=500.0, split_seed=0)
    with DatasetWriter(tmp_path / "ds", meta) as writer:
        with pytest.raises(DatasetError, match="another process is writing"):
            DatasetWriter(tmp_path / "ds", meta)
        with pytest.raises(DatasetError, match="does not belong in shard 0"):
            writer.write_shard(0, [synthetic_episode(5)])
        wrong = synthetic_episode(1)
        wrong.split = next(s for s in ("train", "val", "test") if s != wrong.split)
        with pytest.raises(DatasetError, match="belongs to split"):
            writer.write_shard(0, [wrong])
        bad_shape = synthetic_episode(2)
        bad_shape.force = bad_shape.force[:, :2]
        with pytest.raises(ValueError, match="'force' has shape"):
            writer.write_shard(0, [bad_shape])
        assert not (tmp_path / "ds" / "shards" / shard_file_name(0)).exists()
        writer.write_shard(0, [synthetic_episode(i) for i in range(4)])
        assert writer.shard_is_complete(0)
    # The lock is released on close: another writer may continue.
    with DatasetWriter(tmp_path / "ds", meta) as writer:
        assert writer.shard_is_complete(0) and not writer.shard_is_complete(1)


def test_rewriting_a_shard_replaces_it_whole(dataset, records):
    """Extending a dataset rewrites its last, partial shard; readers see the new content only."""
    meta = dict(dataset.meta, total_episodes=N_EPISODES + 2)
    with DatasetWriter(dataset.path, meta) as writer:
        assert not writer.shard_is_complete(3)
        new = [synthetic_episode(i, n_steps=3) for i in range(12, 15)]
        writer.write_shard(3, new)
        assert writer.shard_is_complete(3)
    reader = DatasetReader(dataset.path)
    assert reader.episode_indices() == list(range(N_EPISODES + 2))
    for record in new:
        assert_same_episode(record, reader.read_episode(record.episode_index))
    assert not any(p.name.endswith(".tmp") for p in (dataset.path / "shards").iterdir())
    # A rewrite killed after the new .h5 landed but before its index: detected, not misread.
    shard = dataset.path / "shards" / shard_file_name(3)
    sidecar = dataset.path / "shards" / sidecar_file_name(3)
    old_index = sidecar.read_text()
    with DatasetWriter(dataset.path, meta) as writer:
        writer.write_shard(3, [synthetic_episode(i, n_steps=4) for i in range(12, 15)])
    index = json.loads(old_index)
    index["h5_size_bytes"] = shard.stat().st_size
    sidecar.write_text(json.dumps(index))
    with pytest.raises(DatasetError, match="does not match its index"):
        DatasetReader(dataset.path).read_episode(13)


def test_shrinking_or_changing_a_dataset_is_refused(dataset):
    with pytest.raises(DatasetError, match="not shrink it to 5"):
        DatasetWriter(dataset.path, dict(dataset.meta, total_episodes=5))
    with pytest.raises(DatasetError, match="base_seed differs"):
        DatasetWriter(dataset.path, dict(dataset.meta, base_seed=99))
    with pytest.raises(DatasetError, match=r"generator_config.hold_s differs"):
        DatasetWriter(dataset.path, dict(dataset.meta, generator_config={"hold_s": [1, 2]}))
    assert os.path.exists(dataset.path / "meta.json")
    assert DatasetReader(dataset.path).meta["total_episodes"] == N_EPISODES


def test_a_union_streams_every_episode_of_each_dataset_mixed_through_the_pass(tmp_path):
    from reforce_core.data.storage import DatasetUnion, open_episode_source

    first = write_dataset(tmp_path / "a", [synthetic_episode(i, n_steps=5) for i in range(40)], shard_size=8)
    second = write_dataset(tmp_path / "b", [synthetic_episode(i, n_steps=7) for i in range(20)], shard_size=8)
    union = open_episode_source([tmp_path / "a", tmp_path / "b"])
    assert isinstance(union, DatasetUnion) and len(union) == 60
    assert isinstance(open_episode_source([tmp_path / "a"]), DatasetReader)
    for split in ("train", "val"):
        expected = sorted([(5, i) for i in first.episode_indices(split)] + [(7, i) for i in second.episode_indices(split)])
        streamed = [(r.n_steps, r.episode_index) for r in union.iter_episodes(split, shuffle_seed=4)]
        assert sorted(streamed) == expected                         # each episode of each dataset once
        assert streamed == [(r.n_steps, r.episode_index) for r in union.iter_episodes(split, shuffle_seed=4)]
    # Without a seed the datasets come in turn; with one, both appear in the first half of the pass.
    in_turn = [r.n_steps for r in union.iter_episodes()]
    assert in_turn == [5] * 40 + [7] * 20
    first_half = [r.n_steps for r in union.iter_episodes(shuffle_seed=1)][:30]
    assert 5 in first_half and 7 in first_half
    assert union.summary()["episodes"] == 60 and len(union.summary()["datasets"]) == 2


def test_a_union_refuses_datasets_of_another_hand(tmp_path):
    from dataclasses import replace

    from reforce_core.data.storage import DatasetUnion
    from reforce_core.hand import HandSpecMismatch

    spec = load_hand_spec()
    write_dataset(tmp_path / "a", [synthetic_episode(i, n_steps=5) for i in range(4)], shard_size=4)
    other = replace(spec, name="other_hand")
    write_dataset(tmp_path / "b", [synthetic_episode(i, n_steps=5) for i in range(4)], shard_size=4, hand_spec=other)
    with pytest.raises(HandSpecMismatch, match="other_hand"):
        DatasetUnion([tmp_path / "a", tmp_path / "b"])
