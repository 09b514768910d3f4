"""On-disk dataset format: a folder of HDF5 shards (one group per episode) with a JSON description.

``DIR/meta.json`` says what the dataset is (HandSpec and hash, rates in Hz,
array units, generator config, seeds, splits); ``DIR/shards/shard_NNNNNN.h5``
holds the episodes, each with ``q_obs`` / ``q_cmd`` [T, J] rad, ``force`` /
``force_true`` [T, F] N, ``palm_pose`` / ``object_pose`` [T, 7] (m, quaternion
w x y z) and ``phase`` [T]; ``shard_NNNNNN.index.json`` beside each shard is its
index and its commit record. The full format is docs/dataset_format.md.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import uuid
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable, Iterator

import h5py
import numpy as np

from reforce_core.data.episode import ARRAY_FIELDS, PHASES, EpisodeRecord
from reforce_core.data.splits import DEFAULT_FRACTIONS, SPLITS, check_split_name, split_of_family
from reforce_core.hand import HandSpec, load_hand_spec

FORMAT_NAME = "reforce-dataset"
FORMAT_VERSION = 1
META_FILE = "meta.json"
SHARDS_DIR = "shards"
LOCK_FILE = ".lock"
TEMP_SUFFIX = ".tmp"
EPISODE_GROUP_DIGITS = 7
SHARD_DIGITS = 6

ARRAY_DESCRIPTIONS = {
    "q_obs": "measured joint positions",
    "q_cmd": "commanded joint positions (actuator set-points)",
    "force": "fingertip normal force as the sensor reports it (noise, bias, latency)",
    "force_true": "fingertip normal force from the contact solver",
    "palm_pose": "palm (hand base) pose in the world",
    "object_pose": "object pose in the world",
    "phase": "episode phase per step, index into meta.json 'phases'",
}

# meta.json keys that define what a dataset is: a writer continuing an
# existing folder must agree on all of them.
IDENTITY_FIELDS = ("hand_spec_hash", "generator_config", "base_seed", "shard_size", "control_rate_hz",
                   "physics_rate_hz", "split_seed", "split_fractions")


class DatasetError(ValueError):
    """A dataset folder is missing, foreign, incompatible or damaged (a problem the user can fix)."""


# --------------------------------------------------------------------- naming
def shard_file_name(shard_index: int) -> str:
    return f"shard_{shard_index:0{SHARD_DIGITS}d}.h5"


def sidecar_file_name(shard_index: int) -> str:
    return f"shard_{shard_index:0{SHARD_DIGITS}d}.index.json"


def episode_group_name(episode_index: int) -> str:
    return f"episode_{episode_index:0{EPISODE_GROUP_DIGITS}d}"


def shard_of_episode(episode_index: int, shard_size: int) -> int:
    return episode_index // shard_size


def shard_episode_range(shard_index: int, shard_size: int, total_episodes: int) -> range:
    """Episode indices that shard ``shard_index`` holds when the dataset plans ``total_episodes``."""
    return range(shard_index * shard_size, min((shard_index + 1) * shard_size, total_episodes))


def shard_count(total_episodes: int, shard_size: int) -> int:
    return math.ceil(total_episodes / shard_size)


# ----------------------------------------------------------------------- meta
def _to_json_ready(value):
    """JSON default hook: numpy scalars and arrays, tuples, paths."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot store {type(value).__name__} in JSON")


def normalise_json(value):
    """``value`` as it reads back from JSON (tuples become lists, numpy becomes Python)."""
    return json.loads(json.dumps(value, default=_to_json_ready))


def build_meta(hand_spec: HandSpec, *, total_episodes: int, shard_size: int, base_seed: int,
               generator_config: dict, control_rate_hz: float, physics_rate_hz: float | None,
               split_seed: int, split_fractions: dict[str, float] = DEFAULT_FRACTIONS,
               extra: dict | None = None) -> dict:
    """The ``meta.json`` content of a dataset (rates in Hz)."""
    if int(total_episodes) < 1:
        raise DatasetError(f"total_episodes must be at least 1, got {total_episodes}")
    if int(shard_size) < 1:
        raise DatasetError(f"shard_size must be at least 1, got {shard_size}")
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "created_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "hand_spec": hand_spec.to_dict(),
        "hand_spec_hash": hand_spec.hash,
        "joint_names": list(hand_spec.joint_names),
        "finger_names": list(hand_spec.finger_names),
        "control_rate_hz": float(control_rate_hz),
        "physics_rate_hz": None if physics_rate_hz is None else float(physics_rate_hz),
        "arrays": {name: {"unit": unit, "trailing_shape": trailing, "description": ARRAY_DESCRIPTIONS[name]}
                   for name, (unit, trailing) in ARRAY_FIELDS.items()},
        "phases": list(PHASES),
        "generator_config": generator_config,
        "base_seed": int(base_seed),
        "shard_size": int(shard_size),
        "total_episodes": int(total_episodes),
        "split_seed": int(split_seed),
        "split_fractions": dict(split_fractions),
    }
    for key, value in (extra or {}).items():
        if key in meta:
            raise DatasetError(f"extra metadata key '{key}' would overwrite a standard meta.json key")
        meta[key] = value
    return normalise_json(meta)


def describe_difference(existing: dict, requested: dict) -> str | None:
    """The first identity field on which two meta dicts differ, as a sentence; None when they agree."""
    for key in IDENTITY_FIELDS:
        old, new = existing.get(key), requested.get(key)
        if old == new:
            continue
        if isinstance(old, dict) and isinstance(new, dict):
            for sub in sorted(set(old) | set(new)):
                if old.get(sub) != new.get(sub):
                    return f"{key}.{sub} differs (existing: {old.get(sub, '<absent>')!r}, requested: " \
                           f"{new.get(sub, '<absent>')!r})"
        return f"{key} differs (existing: {old!r}, requested: {new!r})"
    return None


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as handle:
        os.fsync(handle.fileno())


def _write_json_atomic(path: Path, content: dict) -> None:
    temporary = path.with_name(path.name + TEMP_SUFFIX)
    with open(temporary, "w") as handle:
        json.dump(content, handle, indent=2, default=_to_json_ready)
        handle.write("\n")
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)


def read_meta(path: Path | str) -> dict:
    """Read and check ``DIR/meta.json``; raise DatasetError unless DIR is a dataset this code reads."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"dataset folder {path} does not exist")
    if not path.is_dir():
        raise DatasetError(f"{path} is not a folder (a dataset is a folder holding meta.json and shards/)")
    meta_path = path / META_FILE
    if not meta_path.is_file():
        raise DatasetError(f"{path} is not a ReForce dataset: it has no {META_FILE}")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetError(f"cannot read {meta_path}: {err}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise DatasetError(f"{meta_path} does not describe a ReForce dataset (format {found!r}, "
                           f"expected {FORMAT_NAME!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{meta_path} is format version {meta.get('format_version')!r}; "
                           f"this code reads version {FORMAT_VERSION}")
    missing = [k for k in ("hand_spec", "hand_spec_hash", "shard_size", "total_episodes", "split_seed",
                           "split_fractions", "control_rate_hz") if k not in meta]
    if missing:
        raise DatasetError(f"{meta_path} lacks keys: {', '.join(missing)}")
    return meta


# ------------------------------------------------------------------ h5 values
def _seed_attr(seed: int):
    seed = int(seed)
    return np.uint64(seed) if seed > np.iinfo(np.int64).max else np.int64(seed)


def _attr_str(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _write_episode_group(h5file, record: EpisodeRecord, compression: str | None, compression_level: int | None):
    group = h5file.create_group(episode_group_name(record.episode_index))
    for name, array in record.arrays().items():
        array = np.asarray(array)
        options = {}
        if compression is not None and array.size > 0:
            options = dict(compression=compression, shuffle=True)
            if compression == "gzip" and compression_level is not None:
                options["compression_opts"] = compression_level
        dataset = group.create_dataset(name, data=array, **options)
        dataset.attrs["unit"] = ARRAY_FIELDS[name][0]
    group.attrs["episode_index"] = int(record.episode_index)
    group.attrs["family_index"] = int(record.family_index)
    group.attrs["seed"] = _seed_attr(record.seed)
    group.attrs["split"] = record.split
    group.attrs["control_rate_hz"] = float(record.control_rate_hz)
    group.attrs["params"] = json.dumps(record.params, sort_keys=True, default=_to_json_ready)
    group.attrs["failed"] = bool(record.failed)
    group.attrs["failure_reason"] = str(record.failure_reason)


def _read_episode_group(h5file, episode_index: int, file_path: Path) -> EpisodeRecord:
    name = episode_group_name(episode_index)
    if name not in h5file:
        raise DatasetError(f"{file_path}: episode group '{name}' is missing")
    group = h5file[name]
    arrays = {}
    for array_name in ARRAY_FIELDS:
        if array_name not in group:
            raise DatasetError(f"{file_path}: episode group '{name}' lacks array '{array_name}'")
        arrays[array_name] = group[array_name][()]
    attrs = group.attrs
    missing = [k for k in ("episode_index", "family_index", "seed", "split", "control_rate_hz", "params",
                           "failed", "failure_reason") if k not in attrs]
    if missing:
        raise DatasetError(f"{file_path}: episode group '{name}' lacks attributes: {', '.join(missing)}")
    return EpisodeRecord(
        episode_index=int(attrs["episode_index"]),
        family_index=int(attrs["family_index"]),
        seed=int(attrs["seed"]),
        split=_attr_str(attrs["split"]),
        control_rate_hz=float(attrs["control_rate_hz"]),
        params=json.loads(_attr_str(attrs["params"])),
        failed=bool(attrs["failed"]),
        failure_reason=_attr_str(attrs["failure_reason"]),
        **arrays,
    )


# --------------------------------------------------------------------- writer
class DatasetWriter:
    """Writes shards into a dataset folder; creates the folder or continues a compatible one.

    Only one writer may hold a folder at a time (an ``flock`` on ``DIR/.lock``,
    released by the OS if the writer dies). Opening removes temporary files a
    killed writer left behind. Continuing an existing folder requires the same
    identity fields (generator config, seeds, hand, shard size, rates, split
    settings); ``total_episodes`` may grow, never shrink.
    """

    def __init__(self, path: Path | str, meta: dict, compression: str | None = "gzip",
                 compression_level: int | None = 4, check_splits: bool = True):
        self.path = Path(path)
        self.shards_path = self.path / SHARDS_DIR
        self.compression = compression
        self.compression_level = compression_level
        self.check_splits = check_splits
        meta = normalise_json(meta)
        if meta.get("format") != FORMAT_NAME or meta.get("format_version") != FORMAT_VERSION:
            raise DatasetError("meta must come from build_meta() (format and format_version missing)")
        if self.path.exists() and not self.path.is_dir():
            raise DatasetError(f"{self.path} exists and is not a folder")
        if self.path.is_dir() and not (self.path / META_FILE).exists() and any(self.path.iterdir()):
            raise DatasetError(f"{self.path} exists, is not empty and is not a ReForce dataset (no {META_FILE}); "
                               "choose an empty or new folder")
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock_handle = open(self.path / LOCK_FILE, "a")
        try:
            fcntl.flock(self._lock_handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_handle.close()
            raise DatasetError(f"another process is writing {self.path} (it holds {self.path / LOCK_FILE})") from None
        try:
            if (self.path / META_FILE).exists():
                existing = read_meta(self.path)
                difference = describe_difference(existing, meta)
                if difference is not None:
                    raise DatasetError(f"{self.path} already holds a dataset made with other settings: {difference}; "
                                       "use a new folder or the same settings")
                if meta["total_episodes"] < existing["total_episodes"]:
                    raise DatasetError(f"{self.path} already plans {existing['total_episodes']} episodes; "
                                       f"a run may extend it but not shrink it to {meta['total_episodes']}")
                meta["created_at"] = existing.get("created_at", meta["created_at"])
            self.shards_path.mkdir(exist_ok=True)
            self.removed_temporaries = self._remove_temporaries()
            _write_json_atomic(self.path / META_FILE, meta)
            _fsync_dir(self.path)
        except BaseException:
            self.close()
            raise
        self.meta = meta
        self.hand_spec = HandSpec.from_dict(meta["hand_spec"])
        self.shard_size = int(meta["shard_size"])

    def _remove_temporaries(self) -> list[Path]:
        removed = []
        for candidate in list(self.shards_path.iterdir()) + list(self.path.iterdir()):
            if candidate.is_file() and candidate.name.endswith(TEMP_SUFFIX):
                candidate.unlink()
                removed.append(candidate)
        return removed

    # ----------------------------------------------------------- lifecycle
    def close(self) -> None:
        if self._lock_handle is not None and not self._lock_handle.closed:
            fcntl.flock(self._lock_handle.fileno(), fcntl.LOCK_UN)
            self._lock_handle.close()

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------- queries
    def shard_episodes_on_disk(self, shard_index: int) -> list[int] | None:
        """Episode indices of a committed shard, or None if the shard is absent or unreadable."""
        sidecar = self.shards_path / sidecar_file_name(shard_index)
        shard = self.shards_path / shard_file_name(shard_index)
        if not sidecar.is_file() or not shard.is_file():
            return None
        try:
            index = json.loads(sidecar.read_text())
            if shard.stat().st_size != index["h5_size_bytes"]:
                return None
            return [int(e["episode_index"]) for e in index["episodes"]]
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def shard_is_complete(self, shard_index: int) -> bool:
        """True when the shard on disk holds exactly the episodes the current plan puts in it."""
        expected = list(shard_episode_range(shard_index, self.shard_size, self.meta["total_episodes"]))
        return self.shard_episodes_on_disk(shard_index) == expected

    # --------------------------------------------------------------- write
    def _check_records(self, shard_index: int, records: list[EpisodeRecord]) -> None:
        if not records:
            raise DatasetError(f"shard {shard_index}: no episodes to write")
        seen = set()
        fractions = self.meta["split_fractions"]
        for record in records:
            if shard_of_episode(record.episode_index, self.shard_size) != shard_index:
                raise DatasetError(f"episode {record.episode_index} does not belong in shard {shard_index} "
                                   f"(shard size {self.shard_size})")
            if record.episode_index in seen:
                raise DatasetError(f"episode {record.episode_index} appears twice in shard {shard_index}")
            seen.add(record.episode_index)
            check_split_name(record.split)
            if self.check_splits:
                expected = split_of_family(record.family_index, self.meta["split_seed"], fractions)
                if record.split != expected:
                    raise DatasetError(f"episode {record.episode_index}: family {record.family_index} belongs to "
                                       f"split '{expected}' (split_seed {self.meta['split_seed']}), "
                                       f"not '{record.split}'")
            record.validate(self.hand_spec.n_joints, self.hand_spec.n_fingers)

    def write_shard(self, shard_index: int, records: Iterable[EpisodeRecord]) -> Path:
        """Write shard ``shard_index`` atomically; replaces a shard of that index already on disk.

        Order: drop the old sidecar (the shard is now absent), write the .h5
        to a temporary name, fsync, rename; write the sidecar the same way.
        The sidecar appearing is the commit.
        """
        records = sorted(records, key=lambda r: r.episode_index)
        self._check_records(shard_index, records)
        shard_path = self.shards_path / shard_file_name(shard_index)
        sidecar_path = self.shards_path / sidecar_file_name(shard_index)
        temporary = shard_path.with_name(shard_path.name + TEMP_SUFFIX)
        if sidecar_path.exists():
            sidecar_path.unlink()
            _fsync_dir(self.shards_path)
        token = uuid.uuid4().hex
        index = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "shard_index": int(shard_index),
            "shard_token": token,
            "h5_file": shard_path.name,
            "episodes": [{"episode_index": int(r.episode_index), "family_index": int(r.family_index),
                          "seed": int(r.seed), "split": r.split, "n_steps": r.n_steps, "failed": bool(r.failed)}
                         for r in records],
        }
        with h5py.File(temporary, "w") as h5file:
            h5file.attrs["format"] = FORMAT_NAME
            h5file.attrs["format_version"] = FORMAT_VERSION
            h5file.attrs["shard_index"] = int(shard_index)
            h5file.attrs["shard_token"] = token
            h5file.attrs["index_json"] = json.dumps(index["episodes"])
            for record in records:
                _write_episode_group(h5file, record, self.compression, self.compression_level)
        _fsync_file(temporary)
        os.replace(temporary, shard_path)
        index["h5_size_bytes"] = shard_path.stat().st_size
        _write_json_atomic(sidecar_path, index)
        _fsync_dir(self.shards_path)
        return shard_path


def write_dataset(path: Path | str, records: Iterable[EpisodeRecord], meta_extra: dict | None = None, *,
                  hand_spec: HandSpec | None = None, shard_size: int = 64, base_seed: int = 0,
                  split_seed: int = 0, split_fractions: dict[str, float] = DEFAULT_FRACTIONS,
                  generator_config: dict | None = None, physics_rate_hz: float | None = None,
                  check_splits: bool = True) -> "DatasetReader":
    """Write ``records`` (any order) as a complete dataset and return a reader of it.

    A convenience for tests and small tools: it groups the records by shard
    in memory. ``total_episodes`` is one past the largest episode index.
    Record splits must agree with ``split_of_family(family, split_seed,
    split_fractions)`` unless ``check_splits`` is False.
    """
    records = list(records)
    if not records:
        raise DatasetError("write_dataset needs at least one episode")
    spec = hand_spec if hand_spec is not None else load_hand_spec()
    by_shard: dict[int, list[EpisodeRecord]] = {}
    for record in records:
        by_shard.setdefault(shard_of_episode(record.episode_index, shard_size), []).append(record)
    meta = build_meta(spec, total_episodes=max(r.episode_index for r in records) + 1, shard_size=shard_size,
                      base_seed=base_seed, generator_config=generator_config or {},
                      control_rate_hz=records[0].control_rate_hz, physics_rate_hz=physics_rate_hz,
                      split_seed=split_seed, split_fractions=split_fractions, extra=meta_extra)
    with DatasetWriter(path, meta, check_splits=check_splits) as writer:
        for shard_index in sorted(by_shard):
            writer.write_shard(shard_index, by_shard[shard_index])
    return DatasetReader(path)


# --------------------------------------------------------------------- reader
class DatasetReader:
    """Reads a dataset folder: metadata, episode index, episodes one at a time.

    Opening reads ``meta.json`` and the shard sidecars only. Shards whose
    sidecar is missing (an interrupted write) are left out and listed in
    ``incomplete_shards``; planned shards with no file at all are listed in
    ``missing_shards``.
    """

    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.meta = read_meta(self.path)
        self.shards_path = self.path / SHARDS_DIR
        try:
            self.hand_spec = HandSpec.from_dict(self.meta["hand_spec"])
        except ValueError as err:
            raise DatasetError(f"{self.path / META_FILE}: bad hand_spec: {err}") from None
        if self.hand_spec.hash != self.meta["hand_spec_hash"]:
            raise DatasetError(f"{self.path / META_FILE}: hand_spec does not match hand_spec_hash")
        self.shard_size = int(self.meta["shard_size"])
        self.total_episodes = int(self.meta["total_episodes"])
        self._shards: dict[int, dict] = {}      # shard index -> sidecar content
        self._episodes: dict[int, dict] = {}    # episode index -> sidecar entry (+ "shard_index")
        self.incomplete_shards: list[int] = []
        self._load_index()
        planned = range(shard_count(self.total_episodes, self.shard_size))
        self.missing_shards = [k for k in planned if k not in self._shards and k not in self.incomplete_shards]

    def _load_index(self) -> None:
        if not self.shards_path.is_dir():
            raise DatasetError(f"{self.path} has no {SHARDS_DIR}/ folder")
        for shard_path in sorted(self.shards_path.glob("shard_*.h5")):
            shard_index = int(shard_path.stem.split("_")[1])
            sidecar_path = self.shards_path / sidecar_file_name(shard_index)
            if not sidecar_path.exists():
                self.incomplete_shards.append(shard_index)
                continue
            try:
                index = json.loads(sidecar_path.read_text())
                episodes = index["episodes"]
                _ = index["shard_token"], index["h5_size_bytes"]
            except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
                raise DatasetError(f"cannot read shard index {sidecar_path}: {err}") from None
            self._shards[shard_index] = index
            for entry in episodes:
                self._episodes[int(entry["episode_index"])] = {**entry, "shard_index": shard_index}

    # ------------------------------------------------------------- queries
    def __len__(self) -> int:
        return len(self._episodes)

    @property
    def shard_indices(self) -> list[int]:
        """Committed shards, in order."""
        return sorted(self._shards)

    def episode_indices(self, split: str | None = None) -> list[int]:
        """Sorted indices of the episodes on disk, optionally of one split only."""
        if split is not None:
            check_split_name(split)
        return sorted(i for i, e in self._episodes.items() if split is None or e["split"] == split)

    def episode_info(self, episode_index: int) -> dict:
        """The index entry of one episode: family_index, seed, split, n_steps, failed, shard_index."""
        try:
            return dict(self._episodes[episode_index])
        except KeyError:
            raise DatasetError(f"episode {episode_index} is not in {self.path} "
                               f"({len(self)} episodes on disk)") from None

    # --------------------------------------------------------------- reads
    def _open_shard(self, shard_index: int):
        shard_path = self.shards_path / shard_file_name(shard_index)
        index = self._shards[shard_index]
        try:
            size = shard_path.stat().st_size
        except OSError as err:
            raise DatasetError(f"cannot read shard {shard_path}: {err.strerror}") from None
        if size != index["h5_size_bytes"]:
            raise DatasetError(f"shard {shard_path} is damaged: it has {size} bytes, its index records "
                               f"{index['h5_size_bytes']} (truncated or overwritten)")
        try:
            h5file = h5py.File(shard_path, "r")
        except OSError as err:
            raise DatasetError(f"shard {shard_path} is unreadable (truncated or not HDF5): {err}") from None
        try:
            token = _attr_str(h5file.attrs.get("shard_token", ""))
        except (OSError, RuntimeError) as err:
            h5file.close()
            raise DatasetError(f"shard {shard_path} is unreadable: {err}") from None
        if token != index["shard_token"]:
            h5file.close()
            raise DatasetError(f"shard {shard_path} does not match its index {sidecar_file_name(shard_index)} "
                               "(an interrupted rewrite); rerun the generator on this folder to repair it")
        return h5file, shard_path

    def _read_from(self, h5file, shard_path: Path, episode_indices: Iterable[int]) -> Iterator[EpisodeRecord]:
        for episode_index in episode_indices:
            try:
                record = _read_episode_group(h5file, episode_index, shard_path)
            except DatasetError:
                raise
            except (OSError, RuntimeError, KeyError, ValueError, TypeError) as err:
                raise DatasetError(f"shard {shard_path}: cannot read {episode_group_name(episode_index)} "
                                   f"(damaged file?): {err}") from None
            yield record

    def read_episode(self, episode_index: int) -> EpisodeRecord:
        """One episode, by index (opens its shard only)."""
        shard_index = self.episode_info(episode_index)["shard_index"]
        h5file, shard_path = self._open_shard(shard_index)
        with h5file:
            return next(self._read_from(h5file, shard_path, [episode_index]))

    def _iter_shard(self, shard_index: int, split: str | None, rng: np.random.Generator | None):
        wanted = [int(e["episode_index"]) for e in self._shards[shard_index]["episodes"]
                  if split is None or e["split"] == split]
        if not wanted:
            return
        if rng is not None:
            wanted = [wanted[i] for i in rng.permutation(len(wanted))]
        h5file, shard_path = self._open_shard(shard_index)
        with h5file:
            yield from self._read_from(h5file, shard_path, wanted)

    def iter_episodes(self, split: str | None = None, shuffle_seed: int | None = None) -> Iterator[EpisodeRecord]:
        """Stream episodes shard by shard (one shard file open at a time, one episode in memory).

        Without ``shuffle_seed``: episode order. With it: shard order and the
        order within each shard are permuted by ``numpy.random.default_rng(shuffle_seed)``,
        the same way every time.
        """
        if split is not None:
            check_split_name(split)
        shards = self.shard_indices
        rng = None
        if shuffle_seed is not None:
            rng = np.random.default_rng(shuffle_seed)
            shards = [shards[i] for i in rng.permutation(len(shards))]
        for shard_index in shards:
            yield from self._iter_shard(shard_index, split, rng)

    def summary(self) -> dict:
        """Counts from the index (no HDF5 access): episodes and frames per split, failures, shards."""
        per_split = {s: {"episodes": 0, "frames": 0, "failed": 0, "families": set()} for s in SPLITS}
        for entry in self._episodes.values():
            row = per_split[entry["split"]]
            row["episodes"] += 1
            row["frames"] += int(entry["n_steps"])
            row["failed"] += int(bool(entry["failed"]))
            row["families"].add(int(entry["family_index"]))
        for row in per_split.values():
            row["families"] = len(row["families"])
        return {
            "path": str(self.path),
            "format_version": self.meta["format_version"],
            "hand": self.hand_spec.name,
            "hand_spec_hash": self.meta["hand_spec_hash"],
            "control_rate_hz": self.meta["control_rate_hz"],
            "physics_rate_hz": self.meta.get("physics_rate_hz"),
            "base_seed": self.meta.get("base_seed"),
            "planned_episodes": self.total_episodes,
            "episodes": len(self),
            "frames": sum(row["frames"] for row in per_split.values()),
            "failed": sum(row["failed"] for row in per_split.values()),
            "splits": per_split,
            "shard_size": self.shard_size,
            "shards_on_disk": len(self._shards),
            "incomplete_shards": list(self.incomplete_shards),
            "missing_shards": list(self.missing_shards),
            "complete": len(self) == self.total_episodes,
        }


def hand_spec_for(reader: DatasetReader) -> HandSpec:
    """The shipped HandSpec (with its URDF / MJCF paths) of the dataset's hand; refuses a mismatch."""
    spec = load_hand_spec(reader.hand_spec.name)
    spec.check_same_hand(reader.hand_spec, what=f"dataset {reader.path}")
    return spec


class DatasetUnion:
    """Several dataset folders of one hand read as one episode source (training on more than one generator).

    ``iter_episodes`` interleaves the datasets' streams at random, each step drawing the next episode from a
    dataset with probability proportional to the episodes it has left in the split, so every part of a pass
    (and so every training buffer) holds the datasets in their overall proportions. With ``shuffle_seed`` the
    order is the same every time; without it the datasets are read in turn, each in episode order.
    """

    def __init__(self, paths: Iterable[Path | str]):
        self.readers = [DatasetReader(p) for p in paths]
        if not self.readers:
            raise DatasetError("a dataset union needs at least one dataset folder")
        self.hand_spec = self.readers[0].hand_spec
        for reader in self.readers[1:]:
            self.hand_spec.check_same_hand(reader.hand_spec, what=f"dataset {reader.path}")
        rates = {float(r.meta["control_rate_hz"]) for r in self.readers}
        if len(rates) > 1:
            raise DatasetError("the datasets of a union must share one control rate; got "
                               + ", ".join(f"{r.path}: {r.meta['control_rate_hz']} Hz" for r in self.readers))

    def __len__(self) -> int:
        return sum(len(r) for r in self.readers)

    def iter_episodes(self, split: str | None = None, shuffle_seed: int | None = None) -> Iterator[EpisodeRecord]:
        if shuffle_seed is None:
            for reader in self.readers:
                yield from reader.iter_episodes(split)
            return
        rng = np.random.default_rng(shuffle_seed)
        streams = [reader.iter_episodes(split, shuffle_seed=int(rng.integers(2**31))) for reader in self.readers]
        left = np.array([len(reader.episode_indices(split)) for reader in self.readers], dtype=float)
        while left.sum() > 0:
            k = int(rng.choice(len(streams), p=left / left.sum()))
            record = next(streams[k], None)
            if record is None:      # fewer on disk than indexed cannot happen; stop drawing from it anyway
                left[k] = 0
                continue
            left[k] -= 1
            yield record

    def summary(self) -> dict:
        """Each dataset's ``summary()`` under ``datasets``, with the episode and frame totals."""
        parts = [r.summary() for r in self.readers]
        return {"datasets": parts, "episodes": sum(p["episodes"] for p in parts),
                "frames": sum(p["frames"] for p in parts), "hand": self.hand_spec.name}


def open_episode_source(data: "str | Path | list[str | Path]"):
    """A ``DatasetReader`` for one folder, a ``DatasetUnion`` for a list of several."""
    if isinstance(data, (list, tuple)):
        return DatasetReader(data[0]) if len(data) == 1 else DatasetUnion(data)
    return DatasetReader(data)
