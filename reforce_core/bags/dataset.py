"""Recorded bags -> dataset episodes in the ``reforce gen-data`` format (``data.storage``), so
``reforce train --data DIR`` reads them unchanged.

Roles. A robot bag gives three streams per episode, aligned onto the control clock (default 100 Hz):

- ``q_obs``  measured joints, rad (``/xhand/joint_states``, header stamps);
- ``force``  measured fingertip normal forces, N (``/xhand/fingertip_force``, log time: no header);
- ``q_cmd``  commanded joints, rad (``/xhand/joint_command``, header stamps).

Timing. The clock starts at the first measured joint state at which every stream has a value and
ticks every 1/rate s to the last instant every stream covers. Row k holds the observation as of
tick k (q_obs, force sampled at tau_k) and the command in force over step k, sampled at the step's
end (tau_k + period - 1 ns): that is the generator's order (read, then command, held for one
period), so a bag written from a generated episode comes back to the sample. Every value is the
newest one at or before its sampling instant (``align.align_stream``); none may be older than its
maximum age (default 0.05 s), else the conversion stops with an error naming the bag and topic.

Episodes: one bag is one episode, or a marker topic cuts a bag into episodes (each marker message
starts one; what precedes the first marker is left out). Splits: a permutation of the episodes
drawn with ``split_seed`` gives test, then val, then train their shares of ``split_fractions``
(at least one val episode when there are two or more), so the same bags and seed give the same
splits. Arrays a bag does not observe are filled and named in meta.json ``unobserved_arrays``:
``force_true`` (a copy of ``force``), ``palm_pose`` and ``object_pose`` (identity poses) and
``phase`` (0).
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reforce_core.bags.align import NS_PER_S, AlignmentError, TopicStream, align_stream, control_clock
from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.splits import DEFAULT_FRACTIONS, SPLITS
from reforce_core.data.storage import META_FILE, DatasetError, DatasetReader, write_dataset
from reforce_core.hand.spec import HandSpec

ROLES = ("q_obs", "force", "q_cmd")
ON_GAP = ("error", "split")
"""What a gap longer than a stream's maximum age does: stop with an error, or end the episode there and
start the next one after it (pieces shorter than ``min_steps`` are left out and counted)."""
DEFAULT_MAX_AGE_S = 0.05
IDENTITY_POSE = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)   # position m, quaternion wxyz
UNOBSERVED_ARRAYS = {
    "force_true": "not observable on a recorded robot: a copy of 'force'",
    "palm_pose": "not recorded: the identity pose",
    "object_pose": "not recorded: the identity pose",
    "phase": "not recorded: 0 at every step",
}


@dataclass
class BagDatasetConfig:
    """How bags become episodes. Rates Hz, ages s."""

    control_rate_hz: float = 100.0
    max_age_s: dict = field(default_factory=lambda: {role: DEFAULT_MAX_AGE_S for role in ROLES})
    marker_topic: str | None = None
    on_gap: str = "error"
    split_seed: int = 0
    split_fractions: dict = field(default_factory=lambda: dict(DEFAULT_FRACTIONS))
    min_steps: int = 2

    def __post_init__(self):
        if not self.control_rate_hz > 0:
            raise ValueError(f"control_rate_hz must be > 0 Hz, got {self.control_rate_hz}")
        ages = {role: DEFAULT_MAX_AGE_S for role in ROLES}
        for role, age in dict(self.max_age_s).items():
            if role not in ROLES:
                raise ValueError(f"max_age_s: unknown role {role!r}; roles: {', '.join(ROLES)}")
            if not float(age) > 0:
                raise ValueError(f"max_age_s[{role}] must be > 0 s, got {age}")
            ages[role] = float(age)
        self.max_age_s = ages
        if set(self.split_fractions) != set(SPLITS) or any(v < 0 for v in self.split_fractions.values()) \
                or not math.isclose(sum(self.split_fractions.values()), 1.0, abs_tol=1e-9):
            raise ValueError(f"split_fractions must give {', '.join(SPLITS)} shares >= 0 summing to 1, "
                             f"got {self.split_fractions}")
        if self.on_gap not in ON_GAP:
            raise ValueError(f"on_gap must be one of {', '.join(ON_GAP)}, got {self.on_gap!r}")
        if int(self.min_steps) < 2:
            raise ValueError(f"min_steps must be at least 2, got {self.min_steps}")

    def to_dict(self) -> dict:
        return {"control_rate_hz": self.control_rate_hz, "max_age_s": dict(self.max_age_s),
                "marker_topic": self.marker_topic, "on_gap": self.on_gap, "split_seed": self.split_seed,
                "split_fractions": dict(self.split_fractions), "min_steps": self.min_steps,
                "command_sampled_at": "end of the control step (tau_k + period - 1 ns)"}


@dataclass
class AlignedEpisode:
    """One episode on the control clock: ``clock_ns`` [T] int64 and arrays [T, ·] per role."""

    source: str
    segment: int
    clock_ns: np.ndarray
    arrays: dict

    @property
    def n_steps(self) -> int:
        return int(self.clock_ns.shape[0])


def segment_bounds(marker_times_ns: np.ndarray | None, start_ns: int, end_ns: int) -> list[tuple[int, int]]:
    """[(start, end)] ns windows of the episodes: the whole span, or one per marker up to the next."""
    if marker_times_ns is None:
        return [(int(start_ns), int(end_ns) + 1)]
    marks = np.sort(np.asarray(marker_times_ns, dtype=np.int64))
    edges = list(marks) + [int(end_ns) + 1]
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def gap_free_windows(streams: dict[str, TopicStream], config: BagDatasetConfig, start_ns: int,
                     end_ns: int) -> list[tuple[int, int]]:
    """[(start, end)) ns windows of [start_ns, end_ns) between the gaps longer than a stream's maximum age."""
    gaps = []
    for role, stream in streams.items():
        times = np.sort(stream.times_ns)
        limit = int(config.max_age_s.get(role, DEFAULT_MAX_AGE_S) * NS_PER_S)
        for i in np.flatnonzero(np.diff(times) > limit):
            gaps.append((int(times[i]) + 1, int(times[i + 1])))
    windows, lo = [], int(start_ns)
    for gap_lo, gap_hi in sorted(gaps):
        if gap_lo > lo:
            windows.append((lo, gap_lo))
        lo = max(lo, gap_hi)
    if end_ns > lo:
        windows.append((lo, int(end_ns)))
    return windows


def align_episode(streams: dict[str, TopicStream], config: BagDatasetConfig, where: str = "",
                  source: str = "", segment: int = 0) -> AlignedEpisode:
    """Align one episode's streams (``ROLES`` -> stream) onto the control clock (see the module docstring)."""
    for role in ROLES:
        if role not in streams:
            raise AlignmentError(f"{where}no stream for {role}")
        if len(streams[role]) == 0:
            raise AlignmentError(f"{where}{streams[role].topic}: no messages in this episode")
    streams = {role: streams[role].sorted() for role in ROLES}
    period_ns = NS_PER_S / config.control_rate_hz
    command_offset_ns = int(round(period_ns)) - 1
    joints = streams["q_obs"].times_ns
    earliest = max(int(streams["force"].times_ns[0]), int(streams["q_cmd"].times_ns[0]) - command_offset_ns,
                   int(joints[0]))
    latest = min(int(joints[-1]), int(streams["force"].times_ns[-1]) + int(config.max_age_s["force"] * NS_PER_S),
                 int(streams["q_cmd"].times_ns[-1]) - command_offset_ns
                 + int(config.max_age_s["q_cmd"] * NS_PER_S))
    first = int(np.searchsorted(joints, earliest, side="left"))
    if first >= len(joints) or int(joints[first]) > latest:
        raise AlignmentError(f"{where}the streams {', '.join(s.topic for s in streams.values())} never overlap")
    clock = control_clock(int(joints[first]), latest, config.control_rate_hz)
    if clock.size < config.min_steps:
        raise AlignmentError(f"{where}only {clock.size} control steps where every stream has data "
                             f"(need {config.min_steps})")
    arrays = {"q_obs": align_stream(streams["q_obs"], clock, config.max_age_s["q_obs"], where),
              "force": align_stream(streams["force"], clock, config.max_age_s["force"], where),
              "q_cmd": align_stream(streams["q_cmd"], clock + command_offset_ns, config.max_age_s["q_cmd"], where)}
    return AlignedEpisode(source, segment, clock, arrays)


def assign_splits(n_episodes: int, config: BagDatasetConfig) -> list[str]:
    """The split of each episode: a ``split_seed`` permutation cut into test, val, train shares."""
    order = np.random.default_rng([config.split_seed, 15]).permutation(n_episodes)
    n_test = int(math.floor(n_episodes * config.split_fractions["test"]))
    n_val = int(round(n_episodes * config.split_fractions["val"]))
    if n_episodes >= 2 and config.split_fractions["val"] > 0:
        n_val = max(n_val, 1)
    n_test = min(n_test, max(n_episodes - n_val - 1, 0))
    splits = ["train"] * n_episodes
    for rank, episode in enumerate(order):
        splits[episode] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    return splits


def episode_record(episode: AlignedEpisode, index: int, split: str, config: BagDatasetConfig) -> EpisodeRecord:
    """The dataset record of an aligned episode (unobserved arrays filled, see ``UNOBSERVED_ARRAYS``)."""
    n = episode.n_steps
    force = episode.arrays["force"]
    pose = np.tile(np.asarray(IDENTITY_POSE), (n, 1))
    params = {"source": "bag", "bag": episode.source, "segment": int(episode.segment),
              "start_ns": int(episode.clock_ns[0]), "control_rate_hz": config.control_rate_hz}
    return EpisodeRecord(episode_index=index, family_index=index, seed=int(config.split_seed), split=split,
                         control_rate_hz=float(config.control_rate_hz), q_obs=episode.arrays["q_obs"],
                         q_cmd=episode.arrays["q_cmd"], force=force, force_true=force.copy(), palm_pose=pose,
                         object_pose=pose.copy(), phase=np.zeros(n, dtype=np.int8), params=params)


def write_bag_dataset(out, episodes: list[AlignedEpisode], spec: HandSpec, config: BagDatasetConfig,
                      report: dict, shard_size: int = 64) -> DatasetReader:
    """Write the episodes as a dataset at ``out``, atomically: into a temporary folder beside it, then
    renamed into place. An existing dataset at ``out`` is replaced (a re-run); any other existing
    folder is refused. Returns a reader of the result."""
    out = Path(out)
    if not episodes:
        raise DatasetError("no episodes to write")
    if out.exists() and not (out / META_FILE).is_file():
        raise DatasetError(f"{out} exists and is not a ReForce dataset; refusing to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    splits = assign_splits(len(episodes), config)
    records = [episode_record(e, i, s, config) for i, (e, s) in enumerate(zip(episodes, splits))]
    temporary = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        write_dataset(temporary / "dataset", records, hand_spec=spec, shard_size=shard_size,
                      split_seed=config.split_seed, split_fractions=config.split_fractions,
                      generator_config={"source": "bags", **config.to_dict()}, check_splits=False,
                      meta_extra={"source": "bags", "bags": sorted({e.source for e in episodes}),
                                  "split_method": "seeded permutation of the bag episodes "
                                                  "(reforce_core.bags.dataset.assign_splits)",
                                  "unobserved_arrays": UNOBSERVED_ARRAYS, "bag_report": report})
        previous = None
        if out.exists():
            previous = out.with_name(f".{out.name}.previous")
            if previous.exists():
                shutil.rmtree(previous)
            os.replace(out, previous)
        os.replace(temporary / "dataset", out)
        if previous is not None:
            shutil.rmtree(previous)
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    return DatasetReader(out)
