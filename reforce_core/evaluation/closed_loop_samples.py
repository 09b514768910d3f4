"""DAgger's closed-loop samples: roll a trained tracker out on training-split episodes and label every
state it visits with the re-created demonstrator (``tracker.closed_loop`` holds the labelling and
the file format; this module runs the rollouts, on ``parallel.map_tasks``).

``reforce closed-loop-samples`` writes them to an ``.npz``; ``reforce train`` mixes them into every
batch. The validation and test splits are never touched.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from reforce_core.controllers.registry import make_controller
from reforce_core.data.generator import GeneratorConfig, episode_plan
from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.evaluate import _cached, check_checkpoint, hand_spec_for, sim_config_of
from reforce_core.evaluation.rollout import rollout_batch
from reforce_core.evaluation.scenarios import build_scenario, check_suite, suite_perturbation
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.recipes import apply_overrides, check_keys, load_recipe
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.closed_loop import (
    FORMAT,
    FORMAT_VERSION,
    ExpertConfig,
    check_plan_matches,
    checkpoint_label_timing,
    relabel_rollout,
    write_closed_loop_samples,
)
from reforce_core.tracker.samples import SAMPLE_FIELDS, SampleBatch, demonstration_held

KEEP_ALL = "all"
KEEP_POLICY_STATES = "policy_states"      # no joint's command moved by the runtime layers
KEEP_NOT_HELD_BACK = "not_held_back"      # no flexion joint held open of the policy's command
KEEP_CHOICES = (KEEP_ALL, KEEP_POLICY_STATES, KEEP_NOT_HELD_BACK)


def layer_changed_states(changes: np.ndarray, keep: str, tolerance_rad: float, flexion: np.ndarray) -> np.ndarray:
    """[T, B] bool: the steps whose state ``keep`` drops, from the runtime layers' changes ``changes`` [T, B, J]
    (rad, enveloped minus policy command): "policy_states" any joint moved by more than ``tolerance_rad``;
    "not_held_back" any flexion joint (``flexion`` [J] bool) moved open by more than it; "all" none."""
    if keep == KEEP_POLICY_STATES:
        return (np.abs(changes) > tolerance_rad).any(axis=2)
    if keep == KEEP_NOT_HELD_BACK:
        return (changes[:, :, flexion] < -tolerance_rad).any(axis=2)
    return np.zeros(changes.shape[:2], dtype=bool)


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
    controller.record_layer_changes(task["keep"] != KEEP_ALL)
    scenarios, plans = [], []
    skipped_dropped = 0
    for episode_index in task["episodes"]:
        record = reader.read_episode(episode_index)
        if task["held_demos_only"] and not demonstration_held(record):
            skipped_dropped += 1
            continue
        drawn = episode_plan(generator_config, episode_index, int(reader.meta["base_seed"]), spec,
                             attempt=int(record.params.get("attempt", 0)))
        check_plan_matches(record, drawn)
        perturbation = suite_perturbation(task["suite"], episode_index, task["seed"], spec.n_fingers)
        scenarios.append(build_scenario(record, perturbation, sim_config, spec, seed=task["seed"]))
        plans.append(drawn.regulated)
    batches = []
    dropped_by_layers = 0
    trajectories = rollout_batch(controller, scenarios, spec)
    # [T, B]: the runtime layers changed the command at step t of episode b as ``keep`` counts it.
    layer_changed = (None if task["keep"] == KEEP_ALL else
                     layer_changed_states(np.stack(controller.layer_changes), task["keep"], task["keep_tolerance_rad"],
                                          np.asarray(spec.flexion_mask, dtype=bool)))
    for b, (scenario, trajectory, plan) in enumerate(zip(scenarios, trajectories, plans)):
        if trajectory.failed:
            continue
        samples = relabel_rollout(scenario, trajectory, plan, spec, task["label_timing"],
                                  ExpertConfig(**task["expert"]))
        if samples is None:
            continue
        if layer_changed is not None:
            policy_states = ~layer_changed[samples.frame, b]
            dropped_by_layers += int(len(samples) - policy_states.sum())
            samples = samples.take(policy_states)
        batches.append(samples)
    counts = {"episodes": len(batches), "skipped_dropped": skipped_dropped, "dropped_by_layers": dropped_by_layers}
    if not batches:
        return {name: np.zeros((0, 1), np.float32) for name in SAMPLE_FIELDS} | counts
    merged = SampleBatch.concatenate(batches)
    return {name: getattr(merged, name).astype(np.float32) for name in SAMPLE_FIELDS} | counts


@dataclass
class ClosedLoopConfig:
    """Which rollouts make the samples: ``episodes`` training-split episodes (the first ones of a
    seeded shuffle) of the dataset ``data``, rolled out with the tracker ``checkpoint`` under
    perturbations of ``suite`` drawn with ``seed``, in chunks of ``chunk_size`` on ``workers``
    processes (``backend`` "process") or Ray tasks (``backend`` "ray", ``ray_address``).
    ``held_demos_only``: skip episodes whose demonstration dropped its object (as
    ``SampleConfig.held_demos_only``). ``expert``: the relabelling demonstrator's changes
    (``ExpertConfig`` or a dict of its fields; default: none). The label timing is the
    checkpoint's own (its training configuration), so the samples always match the run they
    continue. ``keep``: which visited states become samples (``layer_changed_states``): "all";
    "policy_states", those where the checkpoint's runtime layers (force guard, reference envelope) moved
    no joint's command from the tracker's own by more than ``keep_tolerance_rad`` (rad); or
    "not_held_back", those where they held no flexion joint open of it by more. A state where the
    envelope held a finger back teaches the policy to press harder: the expert's label there answers a
    force deficit that the envelope, not the policy, made."""

    data: str
    checkpoint: str
    episodes: int = 1000
    suite: str = "default"
    seed: int = 1
    chunk_size: int = 8
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    held_demos_only: bool = False
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    keep: str = KEEP_ALL
    keep_tolerance_rad: float = 1e-3

    def __post_init__(self):
        if isinstance(self.expert, dict):
            unknown = sorted(set(self.expert) - {f.name for f in fields(ExpertConfig)})
            if unknown:
                raise ValueError(f"closed_loop.expert: unknown fields {', '.join(unknown)}; valid: "
                                 f"{', '.join(f.name for f in fields(ExpertConfig))}")
            self.expert = ExpertConfig(**self.expert)
        check_suite(self.suite)
        if self.keep not in KEEP_CHOICES:
            raise ValueError(f"closed_loop.keep must be one of {', '.join(KEEP_CHOICES)}, got {self.keep!r}")
        if not (isinstance(self.keep_tolerance_rad, (int, float)) and math.isfinite(self.keep_tolerance_rad)
                and self.keep_tolerance_rad >= 0):
            raise ValueError(f"closed_loop.keep_tolerance_rad must be a finite number >= 0, got "
                             f"{self.keep_tolerance_rad!r}")
        if self.episodes < 1 or self.chunk_size < 1:
            raise ValueError("episodes and chunk_size must be at least 1")
        ParallelConfig(self.backend, self.workers, self.ray_address)  # validates backend, workers, ray_address


CLOSED_LOOP_RECIPE_KEYS = ("description", "data", "checkpoint", "out", "closed_loop")
# Fields of ClosedLoopConfig a recipe's ``closed_loop`` section may set (where the work runs is the
# command line's: it does not change the samples).
CLOSED_LOOP_SECTION_KEYS = ("episodes", "suite", "seed", "chunk_size", "held_demos_only", "expert", "keep",
                            "keep_tolerance_rad")


def load_closed_loop_recipe(path: Path | str | None, overrides=(), *, data: str | None = None,
                            checkpoint: str | None = None, out: str | None = None,
                            parallel: ParallelConfig = ParallelConfig()) -> tuple[ClosedLoopConfig, Path]:
    """(config, output .npz) of a closed-loop samples recipe (None: the defaults) with ``dotted.key=value``
    overrides; ``data``, ``checkpoint`` and ``out`` given here replace the recipe's."""
    what = f"closed-loop samples recipe {path or '(defaults)'}"
    recipe = apply_overrides(load_recipe(path) if path is not None else {}, overrides)
    check_keys(recipe, CLOSED_LOOP_RECIPE_KEYS, what)
    section = recipe.get("closed_loop") or {}
    check_keys(section, CLOSED_LOOP_SECTION_KEYS, f"{what}, section closed_loop")
    chosen = {"data": data or recipe.get("data"), "checkpoint": checkpoint or recipe.get("checkpoint"),
              "out": out or recipe.get("out")}
    missing = [name for name, value in chosen.items() if not value]
    if missing:
        raise ValueError(f"{what}: name {', '.join(missing)} (in the recipe or as --{' / --'.join(missing)})")
    config = ClosedLoopConfig(data=str(chosen["data"]), checkpoint=str(chosen["checkpoint"]), **section,
                              workers=parallel.workers, backend=parallel.backend, ray_address=parallel.ray_address)
    return config, Path(chosen["out"])


def generate_closed_loop_samples(config: ClosedLoopConfig, out: Path | str, progress: bool = True) -> dict:
    """Write the samples to ``out`` (.npz, atomically); returns the summary stored beside them."""
    parallel = ParallelConfig(config.backend, config.workers, config.ray_address)
    reader = DatasetReader(config.data)
    hand_spec = hand_spec_for(reader)
    check_checkpoint(config.checkpoint, hand_spec)
    label_timing = checkpoint_label_timing(load_checkpoint(config.checkpoint))
    train = reader.episode_indices("train")
    if not train:
        raise ValueError(f"{config.data} has no training-split episodes")
    order = np.random.default_rng(config.seed).permutation(len(train))
    chosen = sorted(int(train[i]) for i in order[:config.episodes])
    tasks = [dict(data=str(config.data), checkpoint=str(config.checkpoint), suite=config.suite, seed=config.seed,
                  held_demos_only=config.held_demos_only, keep=config.keep,
                  keep_tolerance_rad=config.keep_tolerance_rad,
                  label_timing=label_timing, expert=asdict(config.expert), episodes=chosen[i:i + config.chunk_size])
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
    dropped_by_layers = int(sum(p["dropped_by_layers"] for p in parts))
    if arrays["q_obs"].shape[0] == 0:
        raise ValueError(f"keep={config.keep!r}: the checkpoint's runtime layers changed the command (by more than "
                         f"{config.keep_tolerance_rad} rad) in every one of the {dropped_by_layers} visited states, "
                         "so no sample is left")
    summary = dict(format=FORMAT, format_version=FORMAT_VERSION, data=str(config.data),
                   checkpoint=str(config.checkpoint), suite=config.suite, seed=config.seed,
                   episodes_requested=len(chosen), episodes_kept=int(sum(p["episodes"] for p in kept)),
                   held_demos_only=config.held_demos_only, skipped_dropped_demos=skipped_dropped,
                   keep=config.keep, keep_tolerance_rad=config.keep_tolerance_rad,
                   samples_dropped_by_layers=dropped_by_layers,
                   samples=int(arrays["q_obs"].shape[0]), hand_spec_hash=hand_spec.hash,
                   label_timing=label_timing,
                   expert=asdict(config.expert))
    write_closed_loop_samples(out, arrays, summary)
    return summary
