"""Generate a dataset in parallel, shard by shard, resumably.

Plan: shard ``k`` holds episodes ``[k * shard_size, (k + 1) * shard_size)``.
Shards already complete on disk are skipped, so running again on the same
folder continues a killed run, and a larger episode count extends a dataset.
A folder made with another generator config, seed, hand, shard size or split
setting is refused, naming the field that differs.

Work is split into tasks of consecutive episodes of one object family
within one shard (so a worker synthesises each family's grasp once, and the
generator's family cache hits), run by :mod:`reforce_core.parallel` (a
spawn-context process pool, or a Ray task each, on a cluster at
``ray_address`` or a local Ray instance). Workers only
compute; the parent alone writes, a whole shard at a time, atomically (see
:mod:`reforce_core.data.storage`), so workers need no shared file system and
a killed run loses at most the shards it had in flight. The parent holds at
most ``shard_size + (2 * workers + 1) * episodes_per_family`` episodes at
once, so memory stays flat however many episodes are asked for.
With ``workers == 1`` and the process backend, episodes run in the parent
process (no pool).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from tqdm import tqdm

from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.generator import GeneratorConfig, generate_episode
from reforce_core.data.splits import DEFAULT_FRACTIONS
from reforce_core.data.storage import DatasetWriter, build_meta, shard_count, shard_episode_range, shard_of_episode
from reforce_core.hand import HandSpec, load_hand_spec
from reforce_core.parallel import ParallelConfig, TaskExecutor

DEFAULT_SHARD_SIZE = 64

# (config, episode_index, base_seed) -> EpisodeRecord; must be picklable (a module-level function).
EpisodeFunction = Callable[[object, int, int], EpisodeRecord]


@dataclass(frozen=True)
class RunSettings:
    """How a generation run is carried out (not what it generates: that is the generator config)."""

    out_dir: Path
    episodes: int
    base_seed: int = 0
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    shard_size: int = DEFAULT_SHARD_SIZE
    progress: bool = True

    def __post_init__(self):
        for name in ("episodes", "shard_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"'{name}' must be a whole number of at least 1, got {value!r}")
        if isinstance(self.base_seed, bool) or int(self.base_seed) != self.base_seed or self.base_seed < 0:
            raise ValueError(f"'base_seed' must be a non-negative integer, got {self.base_seed!r}")
        ParallelConfig(self.backend, self.workers, self.ray_address)  # validates backend, workers, ray_address

    @property
    def parallel(self) -> ParallelConfig:
        return ParallelConfig(self.backend, self.workers, self.ray_address)

    @property
    def max_in_flight(self) -> int:
        """Tasks submitted and not yet returned, at most (keeps every worker busy)."""
        return 2 * self.workers

    def max_pending(self, task_size: int) -> int:
        """Episodes submitted but not yet written, at most (bounds the parent's memory)."""
        return self.shard_size + (self.max_in_flight + 1) * task_size


def run_episodes(episode_fn: EpisodeFunction | None, config, episode_indices: list[int],
                 base_seed: int) -> list[EpisodeRecord]:
    """Worker entry point: some episodes (the real generator unless ``episode_fn`` is given)."""
    fn = episode_fn if episode_fn is not None else generate_episode
    records = []
    for episode_index in episode_indices:
        try:
            record = fn(config, episode_index, base_seed)
        except Exception as err:
            raise RuntimeError(f"generating episode {episode_index} (base seed {base_seed}) failed: {err!r}") from err
        if record.episode_index != episode_index:
            raise RuntimeError(f"the generator returned episode {record.episode_index} when asked for {episode_index}")
        records.append(record)
    return records


def plan_tasks(episode_indices: list[int], shard_size: int, episodes_per_family: int) -> list[list[int]]:
    """Group sorted episode indices into tasks of consecutive episodes sharing a shard and a family."""
    tasks: list[list[int]] = []
    key = None
    for episode_index in episode_indices:
        this_key = (episode_index // shard_size, episode_index // episodes_per_family)
        if this_key != key or episode_index != tasks[-1][-1] + 1:
            tasks.append([])
            key = this_key
        tasks[-1].append(episode_index)
    return tasks


# ----------------------------------------------------------------- executor
class _EpisodeExecutor:
    """Episode tasks on ``parallel.TaskExecutor``: ``submit(task)``, ``next_done()`` -> its records
    (among finished tasks, the one with the lowest first episode)."""

    def __init__(self, settings: RunSettings, episode_fn, config):
        self._base_seed = settings.base_seed
        self._executor = TaskExecutor(run_episodes, settings.parallel, shared=(episode_fn, config),
                                      describe=lambda first_last: f"episodes {first_last[0]}..{first_last[1]}")

    def submit(self, task: list[int]) -> None:
        self._executor.submit((task[0], task[-1]), task, self._base_seed)

    def next_done(self) -> list[EpisodeRecord]:
        return self._executor.next_done()[1]

    def close(self) -> None:
        self._executor.close()


def _make_executor(settings: RunSettings, episode_fn, config) -> _EpisodeExecutor:
    return _EpisodeExecutor(settings, episode_fn, config)


# ---------------------------------------------------------------------- run
def dataset_meta_for(config, hand_spec: HandSpec, settings: RunSettings) -> dict:
    """The meta.json a run with these settings writes (rates in Hz)."""
    return build_meta(
        hand_spec,
        total_episodes=settings.episodes,
        shard_size=settings.shard_size,
        base_seed=settings.base_seed,
        generator_config=config.to_dict(),
        control_rate_hz=config.control_rate_hz,
        physics_rate_hz=getattr(config, "physics_rate_hz", None),
        split_seed=config.split_seed,
        split_fractions=dict(getattr(config, "split_fractions", DEFAULT_FRACTIONS)),
    )


def generate_dataset(out_dir: Path | str, episodes: int, base_seed: int = 0, config=None, workers: int = 1,
                     backend: str = "process", ray_address: str | None = None,
                     shard_size: int = DEFAULT_SHARD_SIZE, progress: bool = True, *,
                     episode_fn: EpisodeFunction | None = None) -> dict:
    """Generate (or continue) a dataset of ``episodes`` episodes into ``out_dir``.

    ``config`` is a ``GeneratorConfig`` (default: ``GeneratorConfig()``);
    ``episode_fn`` replaces ``reforce_core.data.generator.generate_episode``
    (tests). Everything is validated (run settings, the folder against its
    meta.json) before any episode is generated. Returns a report: episodes
    and shards planned, skipped and written, and the wall time (s).
    """
    settings = RunSettings(Path(out_dir), episodes, base_seed, workers, backend, ray_address, shard_size, progress)
    if config is None:
        config = GeneratorConfig()
    hand_spec = load_hand_spec()  # the hand the generator simulates (its default HandSpec)
    meta = dataset_meta_for(config, hand_spec, settings)
    started = time.perf_counter()
    with DatasetWriter(settings.out_dir, meta) as writer:
        planned_shards = range(shard_count(settings.episodes, settings.shard_size))
        missing_shards = [k for k in planned_shards if not writer.shard_is_complete(k)]
        todo = [i for k in missing_shards for i in shard_episode_range(k, settings.shard_size, settings.episodes)]
        report = {
            "out_dir": str(settings.out_dir),
            "episodes_planned": settings.episodes,
            "episodes_on_disk_before": settings.episodes - len(todo),
            "episodes_generated": 0,
            "shards_planned": len(planned_shards),
            "shards_skipped": len(planned_shards) - len(missing_shards),
            "shards_written": 0,
            "stale_temporaries_removed": len(writer.removed_temporaries),
        }
        if todo:
            _run_missing(settings, writer, config, episode_fn, todo, report)
    report["wall_s"] = time.perf_counter() - started
    return report


def _run_missing(settings: RunSettings, writer: DatasetWriter, config, episode_fn, todo: list[int],
                 report: dict) -> None:
    episodes_per_family = int(getattr(config, "episodes_per_family", 1))
    tasks = plan_tasks(todo, settings.shard_size, episodes_per_family)
    max_pending = settings.max_pending(max(len(t) for t in tasks))
    remaining_in_shard: dict[int, int] = {}
    for episode_index in todo:
        shard = shard_of_episode(episode_index, settings.shard_size)
        remaining_in_shard[shard] = remaining_in_shard.get(shard, 0) + 1
    buffered: dict[int, list[EpisodeRecord]] = {}
    n_pending = n_in_flight = next_task = 0   # n_pending: episodes submitted and not yet written
    bar = tqdm(total=settings.episodes, initial=settings.episodes - len(todo), unit="episode",
               desc=f"gen-data {settings.out_dir.name}", disable=not settings.progress, dynamic_ncols=True)
    executor = _make_executor(settings, episode_fn, config)
    try:
        while next_task < len(tasks) or n_in_flight:
            # Submission runs in episode order; the bound on pending episodes keeps memory flat and
            # cannot stall: while the oldest open shard has unsubmitted tasks, nothing later is buffered.
            while (next_task < len(tasks) and n_in_flight < settings.max_in_flight
                   and n_pending + len(tasks[next_task]) <= max_pending):
                executor.submit(tasks[next_task])
                n_pending += len(tasks[next_task])
                next_task += 1
                n_in_flight += 1
            records = executor.next_done()
            n_in_flight -= 1
            bar.update(len(records))
            for record in records:
                shard = shard_of_episode(record.episode_index, settings.shard_size)
                buffered.setdefault(shard, []).append(record)
                remaining_in_shard[shard] -= 1
                if remaining_in_shard[shard] == 0:
                    shard_records = buffered.pop(shard)
                    writer.write_shard(shard, shard_records)
                    n_pending -= len(shard_records)
                    report["episodes_generated"] += len(shard_records)
                    report["shards_written"] += 1
            del records
    finally:
        executor.close()
        bar.close()
