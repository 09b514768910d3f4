"""reforce export-lerobot: a dataset in the LeRobot v3.0 layout, read back with pyarrow.

LeRobot itself needs torch < 2.11 and lerobot-dataset 0.4.4 would move numpy, so the check is against the
published v3.0 format (LeRobot's info.json template, default features, path templates, episodes and
tasks tables), frame by frame."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from reforce_core.bags.lerobot import export_lerobot
from reforce_core.data.reference import future_mean_reference
from reforce_core.data.storage import DatasetError, DatasetReader, write_dataset
from reforce_ros.cli import main

INFO_KEYS = {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
             "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path",
             "features"}
DEFAULT_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
                    "task_index": "int64"}
EPISODE_COLUMNS = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                   "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, episodes, spec):
    # Three episodes of three families: give them three splits by hand (the export keeps the dataset's).
    records = [replace(record, split=split) for record, split in zip(episodes.values(), ("test", "train", "val"))]
    path = tmp_path_factory.mktemp("lerobot") / "data"
    write_dataset(path, records, hand_spec=spec, check_splits=False)
    return DatasetReader(path)


def test_layout_and_round_trip(dataset, spec, tmp_path):
    out = tmp_path / "lerobot"
    export_lerobot(dataset, out)
    info = json.loads((out / "meta/info.json").read_text())
    assert set(info) == INFO_KEYS and info["codebase_version"] == "v3.0"
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["fps"] == 100 and info["video_path"] is None
    features = info["features"]
    for key, dtype in DEFAULT_FEATURES.items():
        assert features[key]["dtype"] == dtype and features[key]["shape"] == [1]
    assert features["observation.state"] == {"dtype": "float32", "shape": [spec.n_joints],
                                             "names": list(spec.joint_names), "unit": "rad"}
    assert features["observation.fingertip_force"]["names"] == list(spec.finger_names)
    assert features["observation.fingertip_force"]["unit"] == "N"
    assert {"observation.reference.joints", "observation.reference.force", "action"} <= set(features)

    data = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    assert set(data.column_names) == set(features)
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), spec.n_joints)
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert EPISODE_COLUMNS <= set(episodes[0])
    assert info["total_episodes"] == len(episodes) == 3 and info["total_frames"] == data.num_rows
    # Train first, then val, then test: each split is one episode range.
    assert info["splits"] == {"train": "0:1", "val": "1:2", "test": "2:3"}
    reforce = json.loads((out / "meta/reforce.json").read_text())
    rows = data.to_pydict()
    assert rows["index"] == list(range(data.num_rows))
    for episode, source in zip(episodes, reforce["episodes"]):
        record = dataset.read_episode(source["source_episode_index"])
        lo, hi = episode["dataset_from_index"], episode["dataset_to_index"]
        assert hi - lo == episode["length"] == record.n_steps
        assert set(rows["episode_index"][lo:hi]) == {episode["episode_index"]}
        assert rows["frame_index"][lo:hi] == list(range(record.n_steps))
        np.testing.assert_allclose(rows["timestamp"][lo:hi], np.arange(record.n_steps) / 100.0, atol=1e-6)
        for key, expected in (("observation.state", record.q_obs), ("observation.fingertip_force", record.force),
                              ("action", record.q_cmd),
                              ("observation.reference.joints", future_mean_reference(record.q_cmd, 16)),
                              ("observation.reference.force", future_mean_reference(record.force, 16))):
            np.testing.assert_array_equal(np.array(rows[key][lo:hi]), expected.astype(np.float32))
        assert episode["stats/observation.state/count"] == [record.n_steps]
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column("task_index").to_pylist() == list(range(info["total_tasks"]))
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    assert {t for e in episodes for t in e["tasks"]} == set(tasks.column("task").to_pylist())
    stats = json.loads((out / "meta/stats.json").read_text())
    assert set(stats) == set(features)
    forces = np.array(rows["observation.fingertip_force"])
    np.testing.assert_allclose(stats["observation.fingertip_force"]["max"], forces.max(axis=0), rtol=1e-6)
    assert stats["observation.state"]["count"] == [data.num_rows]
    assert reforce["units"]["observation.fingertip_force"] == "N" and reforce["control_rate_hz"] == 100.0


def test_rerun_replaces_and_foreign_folders_are_refused(dataset, tmp_path, capsys):
    out = tmp_path / "lerobot"
    assert main(["export-lerobot", str(dataset.path), "--out", str(out), "--quiet"]) == 0
    assert "LeRobot v3.0, 3 episodes" in capsys.readouterr().out
    assert main(["export-lerobot", str(dataset.path), "--out", str(out), "--quiet"]) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    (tmp_path / "mine").mkdir()
    with pytest.raises(DatasetError, match="not a LeRobot export"):
        export_lerobot(dataset, tmp_path / "mine")
