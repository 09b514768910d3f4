"""Export a ReForce dataset (gen-data or bag2dataset output) as a LeRobot dataset, format v3.0.

Layout (LeRobot ``CODEBASE_VERSION = "v3.0"``: many episodes per Parquet file, relational metadata)::

    OUT/
      meta/info.json                               codebase_version "v3.0", fps, features, path templates,
                                                   splits as episode ranges ("train": "0:N", ...)
      meta/stats.json                              per feature: min, max, mean, std, count
      meta/tasks.parquet                           task_index, with the task text as the (pandas) index
      meta/episodes/chunk-000/file-000.parquet     per episode: episode_index, tasks, length,
                                                   dataset_from_index / dataset_to_index, data/chunk_index,
                                                   data/file_index, meta/episodes/*, stats/<feature>/<stat>
      data/chunk-000/file-000.parquet              one row per frame (more files past ~100 MB)
      meta/reforce.json                            units, rates and definitions (ReForce's own record)

Features per frame (float32 vectors, names in the hand's order):

- ``observation.state``             q, measured joints, rad (joint names)
- ``observation.fingertip_force``   F, measured fingertip normal forces, N (finger names) - its own feature
- ``observation.reference.joints``  q*, the tracker's reference, rad
- ``observation.reference.force``   F*, the tracker's reference, N
- ``action``                        q_cmd, commanded joints, rad
- ``timestamp`` (s since the episode start, float32), ``frame_index``, ``episode_index``, ``index``,
  ``task_index`` (int64), as LeRobot's default features.

q*, F* are the post-hoc future-window mean of the next 16 frames of q_cmd and F
(``data.reference.future_mean_reference``): the reference ReForce trains and is evaluated with.
Episodes go train first, then val, then test, so each split is one episode range. The export is
written to a temporary folder and renamed into place; an existing export at OUT is replaced.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from reforce_core.data.reference import future_mean_reference
from reforce_core.data.splits import SPLITS
from reforce_core.data.storage import DatasetError, DatasetReader

CODEBASE_VERSION = "v3.0"
CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE_PATTERN + ".parquet"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE_PATTERN + ".parquet"
TASKS_PATH = "meta/tasks.parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
REFORCE_META_PATH = "meta/reforce.json"
CHUNKS_SIZE = 1000
DATA_FILE_SIZE_MB = 100
VIDEO_FILE_SIZE_MB = 200
REFERENCE_HORIZON_FRAMES = 16
ROBOT_TYPE = "xhand"
STATS = ("min", "max", "mean", "std", "count")
DEFAULT_TASK = "grasp and hold the object with force-aware retargeting"

VECTOR_FEATURES = {   # key -> (source, width "J" or "F", unit, description)
    "observation.state": ("q_obs", "J", "rad", "measured joint positions q"),
    "observation.fingertip_force": ("force", "F", "N", "measured fingertip normal forces F"),
    "observation.reference.joints": ("q_ref", "J", "rad",
                                     f"reference q*: mean of the next {REFERENCE_HORIZON_FRAMES} frames of q_cmd"),
    "observation.reference.force": ("force_ref", "F", "N",
                                    f"reference F*: mean of the next {REFERENCE_HORIZON_FRAMES} frames of F"),
    "action": ("q_cmd", "J", "rad", "commanded joint positions q_cmd"),
}
INDEX_FEATURES = ("frame_index", "episode_index", "index", "task_index")


def _task_of(record) -> str:
    family = ((record.params or {}).get("family") or {}).get("object", {}).get("family")
    return f"grasp and hold the {family} with force-aware retargeting" if family else DEFAULT_TASK


def _features(spec) -> dict:
    names = {"J": list(spec.joint_names), "F": list(spec.finger_names)}
    features = {key: {"dtype": "float32", "shape": [len(names[width])], "names": names[width], "unit": unit}
                for key, (_, width, unit, _) in VECTOR_FEATURES.items()}
    features["timestamp"] = {"dtype": "float32", "shape": [1], "names": None, "unit": "s"}
    for key in INDEX_FEATURES:
        features[key] = {"dtype": "int64", "shape": [1], "names": None}
    return features


def _stats(values: np.ndarray) -> dict:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    return {"min": values.min(axis=0).tolist(), "max": values.max(axis=0).tolist(),
            "mean": values.mean(axis=0).tolist(), "std": values.std(axis=0).tolist(), "count": [int(len(values))]}


def _vector_column(values: np.ndarray) -> pa.Array:
    values = np.ascontiguousarray(values, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _tasks_table(tasks: list[str]) -> pa.Table:
    """tasks.parquet as pandas writes it: task_index column, the task text as the index named "task"."""
    table = pa.table({"task_index": pa.array(range(len(tasks)), type=pa.int64()), "task": pa.array(tasks)})
    pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def export_lerobot(dataset, out, *, include_failed: bool = False, progress: bool = False) -> dict:
    """Write ``dataset`` (a folder or ``DatasetReader``) as a LeRobot v3.0 dataset at ``out``; return info.json."""
    reader = dataset if isinstance(dataset, DatasetReader) else DatasetReader(dataset)
    spec = reader.hand_spec
    out = Path(out)
    if out.exists() and not (out / INFO_PATH).is_file():
        raise DatasetError(f"{out} exists and is not a LeRobot export; refusing to replace it")
    order = [i for split in SPLITS for i in reader.episode_indices(split)
             if include_failed or not reader.episode_info(i)["failed"]]
    if not order:
        raise DatasetError(f"dataset {reader.path} has no episodes to export")
    fps = float(reader.meta["control_rate_hz"])
    features = _features(spec)
    bytes_per_frame = 4 * sum(f["shape"][0] for f in features.values() if f["dtype"] == "float32") + 8 * 4
    frames_per_file = max(1, DATA_FILE_SIZE_MB * 1024 * 1024 // bytes_per_frame)
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        tasks: list[str] = []
        episodes_rows: list[dict] = []
        totals: dict[str, list[np.ndarray]] = {key: [] for key in features}
        split_ranges: dict[str, list[int]] = {}
        pending: list[pa.Table] = []
        pending_frames = 0
        file_index = 0
        index = 0

        def flush() -> None:
            nonlocal pending, pending_frames, file_index
            if not pending:
                return
            path = temporary / DATA_PATH.format(chunk_index=file_index // CHUNKS_SIZE,
                                                file_index=file_index % CHUNKS_SIZE)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.concat_tables(pending), path)
            pending, pending_frames = [], 0
            file_index += 1

        for new_index, episode_index in enumerate(tqdm(order, unit="episode", desc="export-lerobot",
                                                       disable=not progress)):
            record = reader.read_episode(episode_index)
            n = record.n_steps
            task = _task_of(record)
            if task not in tasks:
                tasks.append(task)
            arrays = {"q_obs": record.q_obs, "force": record.force, "q_cmd": record.q_cmd,
                      "q_ref": future_mean_reference(record.q_cmd, REFERENCE_HORIZON_FRAMES),
                      "force_ref": future_mean_reference(record.force, REFERENCE_HORIZON_FRAMES)}
            columns = {key: arrays[source].astype(np.float32) for key, (source, *_) in VECTOR_FEATURES.items()}
            columns["timestamp"] = (np.arange(n) / fps).astype(np.float32)
            columns["frame_index"] = np.arange(n, dtype=np.int64)
            columns["episode_index"] = np.full(n, new_index, dtype=np.int64)
            columns["index"] = np.arange(index, index + n, dtype=np.int64)
            columns["task_index"] = np.full(n, tasks.index(task), dtype=np.int64)
            if pending_frames and pending_frames + n > frames_per_file:
                flush()
            table = pa.table({key: _vector_column(v) if v.ndim == 2 else pa.array(v) for key, v in columns.items()})
            pending.append(table)
            pending_frames += n
            row = {"episode_index": new_index, "tasks": [task], "length": n,
                   "data/chunk_index": file_index // CHUNKS_SIZE, "data/file_index": file_index % CHUNKS_SIZE,
                   "dataset_from_index": index, "dataset_to_index": index + n,
                   "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                   "reforce/source_episode_index": int(episode_index), "reforce/split": record.split}
            for key, values in columns.items():
                totals[key].append(values)
                for stat, value in _stats(values).items():
                    row[f"stats/{key}/{stat}"] = value
            episodes_rows.append(row)
            split_ranges.setdefault(record.split, [new_index, new_index + 1])[1] = new_index + 1
            index += n
        flush()
        (temporary / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(episodes_rows),
                       temporary / EPISODES_PATH.format(chunk_index=0, file_index=0))
        pq.write_table(_tasks_table(tasks), temporary / TASKS_PATH)
        stats = {key: _stats(np.concatenate(values)) for key, values in totals.items()}
        (temporary / STATS_PATH).write_text(json.dumps(stats, indent=1) + "\n")
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE, "total_episodes": len(order),
                "total_frames": index, "total_tasks": len(tasks), "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": DATA_FILE_SIZE_MB, "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
                "fps": int(round(fps)) if float(fps).is_integer() else fps,
                "splits": {s: f"{a}:{b}" for s, (a, b) in split_ranges.items()},
                "data_path": DATA_PATH, "video_path": None, "features": features}
        (temporary / INFO_PATH).write_text(json.dumps(info, indent=4) + "\n")
        reforce = {"source_dataset": str(reader.path), "hand": spec.name, "hand_spec_hash": spec.hash,
                   "control_rate_hz": fps, "physics_rate_hz": reader.meta.get("physics_rate_hz"),
                   "units": {key: f.get("unit") for key, f in features.items()},
                   "definitions": {key: desc for key, (_, _, _, desc) in VECTOR_FEATURES.items()},
                   "reference_horizon_frames": REFERENCE_HORIZON_FRAMES,
                   "joint_names": list(spec.joint_names), "finger_names": list(spec.finger_names),
                   "episodes": [{"episode_index": r["episode_index"], "source_episode_index":
                                 r["reforce/source_episode_index"], "split": r["reforce/split"]} for r in episodes_rows]}
        (temporary / REFORCE_META_PATH).write_text(json.dumps(reforce, indent=1) + "\n")
        if out.exists():
            shutil.rmtree(out)
        os.replace(temporary, out)
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    return info
