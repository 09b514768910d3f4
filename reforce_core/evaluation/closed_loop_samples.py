"""DAgger's closed-loop samples: roll a trained tracker out on training-split episodes and label every
state it visits with the re-created demonstrator (``tracker.closed_loop`` holds the labelling and
the file format; this module runs the rollouts, on ``parallel.map_tasks``).

``reforce closed-loop-samples`` writes them to an ``.npz``; ``reforce train`` mixes them into every
batch. The validation and test splits are never touched.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from reforce_core.controllers.registry import make_controller
from reforce_core.data.generator import GeneratorConfig, episode_plan
from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.evaluate import _cached, check_checkpoint, hand_spec_for, sim_config_of
from reforce_core.evaluation.rollout import rollout_batch
from reforce_core.evaluation.scenarios import build_scenario, check_suite, suite_perturbation
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.tracker.closed_loop import (FORMAT, FORMAT_VERSION, ExpertConfig, check_plan_matches,
                                              relabel_rollout, write_closed_loop_samples)
from reforce_core.tracker.config import DEFAULT_REFERENCE_HISTORY_FRAMES, LABEL_TIMING_LAG
from reforce_core.tracker.samples import SAMPLE_FIELDS, SampleBatch, demonstration_held


def closed_loop_chunk(task: dict) -> dict:
    """Roll one chunk of episodes out with the checkpoint and relabel them; arrays (float32) by field."""
    # One reader, hand and controller per worker process, as evaluation.run_chunk keeps them.
    reader = _cached(("reader", task["data"]), lambda: DatasetReader(task["data"]))
    spec = _cached(("spec", task["data"]), lambda: hand_spec_for(reader))
    sim_config = sim_config_of(reader.meta)
    generator_config = GeneratorConfig.from_dict(reader.meta["generator_config"])
    if generator_config.motion_mode != "force_regulated":
        raise ValueError(f"{task['data']}: closed-loop samples need force-regulated demonstrations "
                         f"(this dataset's motion_mode is {generator_config.motion_mode!r})")
    controller = _cached(("controller", "reforce", task["checkpoint"]),
                         lambda: make_controller("reforce", spec, checkpoint=task["checkpoint"]))
    scenarios, plans = [], []
    skipped_dropped = 0
    for episode_index in task["episodes"]:
        record = reader.read_episode(episode_index)
        if task["held_demos_only"] and not demonstration_held(record):
            skipped_dropped += 1
            continue
        drawn = episode_plan(generator_config, episode_index, int(reader.meta["base_seed"]), spec)
        check_plan_matches(record, drawn)
        perturbation = suite_perturbation(task["suite"], episode_index, task["seed"], spec.n_fingers)
        scenarios.append(build_scenario(record, perturbation, sim_config, spec, seed=task["seed"]))
        plans.append(drawn.regulated)
    batches = []
    for scenario, trajectory, plan in zip(scenarios, rollout_batch(controller, scenarios, spec), plans):
        if trajectory.failed:
            continue
        samples = relabel_rollout(scenario, trajectory, plan, spec, task["reference_history_frames"],
                                  task["label_timing"], ExpertConfig(**task["expert"]))
        if samples is not None:
            batches.append(samples)
    if not batches:
        return ({name: np.zeros((0, 1), np.float32) for name in SAMPLE_FIELDS}
                | {"episodes": 0, "skipped_dropped": skipped_dropped})
    merged = SampleBatch.concatenate(batches)
    return ({name: getattr(merged, name).astype(np.float32) for name in SAMPLE_FIELDS}
            | {"episodes": len(batches), "skipped_dropped": skipped_dropped})


@dataclass
class ClosedLoopConfig:
    """Which rollouts make the samples: ``episodes`` training-split episodes (the first ones of a
    seeded shuffle), perturbations of ``suite`` drawn with ``seed``, in chunks of ``chunk_size`` on
    ``workers`` processes (``backend`` "process") or Ray tasks (``backend`` "ray", ``ray_address``).
    ``reference_history_frames``: d of the stored past reference (as ``SampleConfig``'s; training
    refuses a file made with another). ``held_demos_only``: skip episodes whose demonstration
    dropped its object (as ``SampleConfig.held_demos_only``). ``label_timing``: as
    ``SampleConfig.label_timing`` (training refuses a file made with another). ``expert``: the
    relabelling demonstrator's changes (``ExpertConfig``; default: none)."""

    data: str
    checkpoint: str
    episodes: int = 1000
    suite: str = "default"
    seed: int = 1
    chunk_size: int = 8
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    reference_history_frames: int = DEFAULT_REFERENCE_HISTORY_FRAMES
    held_demos_only: bool = False
    label_timing: str = "next_command"
    expert: ExpertConfig = field(default_factory=ExpertConfig)


def generate_closed_loop_samples(config: ClosedLoopConfig, out: Path | str, progress: bool = True) -> dict:
    """Write the samples to ``out`` (.npz, atomically); returns the summary stored beside them."""
    check_suite(config.suite)
    if config.episodes < 1 or config.chunk_size < 1 or config.reference_history_frames < 1:
        raise ValueError("episodes, chunk_size and reference_history_frames must be at least 1")
    parallel = ParallelConfig(config.backend, config.workers, config.ray_address)
    if config.label_timing not in LABEL_TIMING_LAG:
        raise ValueError(f"unknown label timing '{config.label_timing}'; valid: {', '.join(LABEL_TIMING_LAG)}")
    reader = DatasetReader(config.data)
    hand_spec = hand_spec_for(reader)
    check_checkpoint(config.checkpoint, hand_spec)
    train = reader.episode_indices("train")
    if not train:
        raise ValueError(f"{config.data} has no training-split episodes")
    order = np.random.default_rng(config.seed).permutation(len(train))
    chosen = sorted(int(train[i]) for i in order[:config.episodes])
    tasks = [dict(data=str(config.data), checkpoint=str(config.checkpoint), suite=config.suite, seed=config.seed,
                  reference_history_frames=config.reference_history_frames, held_demos_only=config.held_demos_only,
                  label_timing=config.label_timing, expert=asdict(config.expert), episodes=chosen[i:i + config.chunk_size])
             for i in range(0, len(chosen), config.chunk_size)]
    parts = map_tasks(closed_loop_chunk, tasks, parallel, progress=progress, desc="closed-loop rollouts",
                      unit="episode", size=lambda task: len(task["episodes"]))
    kept = [p for p in parts if p["episodes"]]
    skipped_dropped = int(sum(p["skipped_dropped"] for p in parts))
    if not kept:
        raise ValueError("no rollout gave samples (every simulation failed"
                         + (f"; {skipped_dropped} demonstrations that dropped their object were skipped)"
                            if skipped_dropped else ")"))
    arrays = {name: np.concatenate([p[name] for p in kept]) for name in SAMPLE_FIELDS}
    summary = dict(format=FORMAT, format_version=FORMAT_VERSION, data=str(config.data),
                   checkpoint=str(config.checkpoint), suite=config.suite, seed=config.seed,
                   episodes_requested=len(chosen), episodes_kept=int(sum(p["episodes"] for p in kept)),
                   held_demos_only=config.held_demos_only, skipped_dropped_demos=skipped_dropped,
                   samples=int(arrays["q_obs"].shape[0]), hand_spec_hash=hand_spec.hash,
                   reference_history_frames=config.reference_history_frames, label_timing=config.label_timing,
                   expert=asdict(config.expert))
    write_closed_loop_samples(out, arrays, summary)
    return summary
