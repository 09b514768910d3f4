"""Closed-loop training samples: the tracker's own rollouts, labelled by the demonstrator (DAgger).

Behaviour cloning only shows the policy the demonstrator's states. In closed
loop its small errors take it to states no demonstration visits (a finger a
little deeper, a contact a little later) and it has to guess there. One round
of DAgger (Ross, Gordon and Bagnell, 2011) closes that gap with the simulator:

1. roll a trained tracker out on *training-split* episodes under the
   evaluation's perturbation families (``evaluation.scenarios``; the default
   suite mixes nominal, joint-reference offsets, object shifts, stiffness and
   sensor changes), with the episode's reference (q*, F*) exactly as in
   evaluation;
2. re-create the episode's force-regulated demonstrator
   (``data.generator.episode_plan``; the generator is a pure function of its
   seed) and run it on the forces the rollout measured. Its command
   increments c_{t+1} − c_t are the label: before a finger engages, the
   planned path's increment; after, dt·g·(F_target − F) on its flexion joints;
3. keep (q_obs_t, F_t, q*_t, F*_t) of the rollout, the command in force and
   the reference d steps back (q*_{t−d}, F*_{t−d}; ``reference_history_frames``)
   with that label.

With ``held_demos_only`` the episodes whose demonstration dropped its object
are not rolled out: after the drop their F* falls to 0 while the re-created
demonstrator still chases its planned force, so its labels would teach the
policy to squeeze against a zero force reference.

With ``expert_gain_scale`` k ≠ 1 (not in the paper) the re-created
demonstrator regulates force with k times its own integral gain: a more
decisive expert for the states where the rollout has drifted from the
demonstration (a joint-reference offset, a shifted object), where the
demonstrator's own gain (0.1–0.6 rad/(N·s)) recovers slowly.

With ``expert_force_target`` "reference" (not in the paper) the re-created
demonstrator regulates toward the force reference F* the rollout was given
instead of its planned target profile. The demonstrations track their
target to a few tenths of a newton, so for a demonstration that held its
object the two nearly agree; for one that dropped it F* falls to 0 after
the drop and the expert opens the fingers where the planned target would
keep squeezing, so such rollouts can be kept (no ``held_demos_only``) and
teach the policy to let go when the reference does. With "demonstration" it
regulates toward the demonstration's instantaneous contact force instead, the
F_ref that the error metric measures against: F* is a mean over the next
frames and runs ahead of it, so an expert chasing F* presses early on a
rising force.

The label is the demonstrator's *increment*, not "go to the demonstrator's
pose": the demonstrator never drove the rollout, so its absolute command
carries an integrator state built from forces it did not cause.

``reforce closed-loop-samples`` writes them to an ``.npz``; ``reforce train
--closed-loop-samples PATH`` mixes them into every batch. The validation
and test splits are never touched.
"""
from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.tracker.config import DEFAULT_REFERENCE_HISTORY_FRAMES, LABEL_TIMING_LAG
from reforce_core.tracker.samples import SAMPLE_FIELDS, SampleBatch, demonstration_held, past_values

FORMAT = "reforce-closed-loop-samples"
FORMAT_VERSION = 3   # 2: with q_cmd, the command in force; 3: with the reference d steps back
# What the relabelling demonstrator regulates toward: its planned target profile, the rollout's F*,
# or the demonstration's own instantaneous force (the error metric's F_ref).
EXPERT_FORCE_TARGETS = ("plan", "reference", "demonstration")


@dataclass(frozen=True)
class ExpertConfig:
    """The DAgger expert: the re-created demonstrator with these changes (not in the paper).

    - ``gain_scale``: k, its integral force gain is k times the demonstrator's (1: its own);
    - ``force_target``: what it regulates toward, "plan" (the demonstrator's planned target
      profile), "reference" (the force reference F* the rollout was given: the future-window
      mean, which runs ahead of the demonstration by about half its window) or "demonstration"
      (the demonstration's instantaneous contact force, the F_ref the error metric compares with);
    - ``excess_gain_scale``: the gain's scale while the measured force exceeds the target
      (None: ``gain_scale`` both ways);
    - ``max_step_rad``: the largest change of a finger's regulation coordinate per control step
      (None: the demonstrator's, ``data.generator.MAX_REGULATION_STEP_RAD`` = 0.02 rad). The
      demonstrator's bound caps how fast any gain can back off a large excess (2 rad/s); the
      tracker's own bound on a joint update is 0.088 rad per step.
    """

    gain_scale: float = 1.0
    force_target: str = "plan"
    excess_gain_scale: float | None = None
    max_step_rad: float | None = None

    def __post_init__(self):
        for name in ("gain_scale", "excess_gain_scale", "max_step_rad"):
            value = getattr(self, name)
            if (value is not None or name == "gain_scale") and not (
                    isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"expert {name} must be finite and > 0, got {value!r}")
        if self.force_target not in EXPERT_FORCE_TARGETS:
            raise ValueError(f"unknown expert force target '{self.force_target}'; "
                             f"valid: {', '.join(EXPERT_FORCE_TARGETS)}")

    def plan_for(self, plan, force_reference: np.ndarray, demonstration_force: np.ndarray | None = None):
        """The demonstrator's ``plan`` as this expert runs it. ``force_reference`` [T, F] (N) is the
        rollout's F*, the target for ``force_target`` "reference"; ``demonstration_force`` [T, F] (N)
        the demonstration's instantaneous force, the target for "demonstration" (over their first T
        steps)."""
        from dataclasses import replace

        own_gain = np.asarray(plan.gain, dtype=np.float64)
        if self.excess_gain_scale is not None and self.excess_gain_scale != self.gain_scale:
            plan = replace(plan, excess_gain=own_gain * self.excess_gain_scale)
        if self.gain_scale != 1.0:
            plan = replace(plan, gain=own_gain * self.gain_scale)
        if self.max_step_rad is not None:
            plan = replace(plan, max_step_rad=float(self.max_step_rad))
        if self.force_target != "plan":
            wanted = force_reference if self.force_target == "reference" else demonstration_force
            if wanted is None:
                raise ValueError(f"an expert with force target '{self.force_target}' needs that force profile")
            target = np.array(plan.force_target, dtype=np.float64)
            steps = min(len(target), len(wanted))
            target[:steps] = np.asarray(wanted, dtype=np.float64)[:steps]
            plan = replace(plan, force_target=target)
        return plan


def demonstrator_commands(plan, spec, control_dt_s: float, measured_force: np.ndarray) -> np.ndarray:
    """[T, J] rad: the force-regulated demonstrator's commands for the measured forces [T, F] (N)."""
    from reforce_core.data.generator import ForceRegulatedDemonstrator

    demonstrator = ForceRegulatedDemonstrator(plan, spec, control_dt_s)
    steps = min(len(measured_force), len(plan.times))
    return np.stack([demonstrator.command(t, measured_force[t]) for t in range(steps)])


def relabel_rollout(scenario, trajectory, plan, spec,
                    reference_history_frames: int = DEFAULT_REFERENCE_HISTORY_FRAMES,
                    label_timing: str = "next_command", expert: ExpertConfig = ExpertConfig()) -> SampleBatch | None:
    """Samples of one rollout: its inputs and the demonstrator's increments as labels.

    ``label_timing`` as ``SampleConfig.label_timing``: "next_command" gives states t = 0 … T−2 the
    increment c_{t+1} − c_t; "response" gives states t = 1 … T−2 the increment c_t − c_{t−1}, the
    demonstrator's answer to the reading of state t (c_t = its command for the rollout's F_t).
    ``expert``: how the re-created demonstrator that labels them differs from the one that made the data.
    """
    lag = LABEL_TIMING_LAG[label_timing]
    force = np.asarray(trajectory.force, dtype=np.float64)
    if force.shape[0] < 2:
        return None
    expert_plan = expert.plan_for(plan, np.asarray(scenario.force_ref, dtype=np.float64),
                                  np.asarray(scenario.force_metric_ref, dtype=np.float64))
    commands = demonstrator_commands(expert_plan, spec, 1.0 / scenario.control_rate_hz, force)
    n = commands.shape[0] - 1
    if n < 1 + lag:
        return None
    states = np.arange(lag, n)
    q_obs = np.asarray(trajectory.q_obs[:n], dtype=np.float64)
    # The command in force at step t: the rollout's command of t−1 (the controller starts from q_obs[0]).
    in_force = np.concatenate([q_obs[:1], np.asarray(trajectory.q_cmd[:n - 1], dtype=np.float64)])
    q_ref = np.asarray(scenario.q_ref[:n], dtype=np.float64)
    force_ref = np.asarray(scenario.force_ref[:n], dtype=np.float64)
    return SampleBatch(q_obs=q_obs[states], force=force[states].copy(), q_star=q_ref[states],
                       force_star=force_ref[states], delta_q=commands[states + 1 - lag] - commands[states - lag],
                       q_cmd=in_force[states],
                       q_star_past=past_values(q_ref, reference_history_frames)[states],
                       force_star_past=past_values(force_ref, reference_history_frames)[states],
                       kind=np.full(len(states), -1, dtype=np.int8), frame=states.astype(np.int32))


def check_plan_matches(record, drawn) -> None:
    """Refuse to relabel an episode whose re-created plan differs from the one stored with it."""
    from reforce_core.data.storage import normalise_json

    if normalise_json(drawn.plan_params) != record.params.get("plan"):
        raise ValueError(f"episode {record.episode_index}: the generator no longer re-creates its plan "
                         "(the dataset was made by another generator version); regenerate the dataset")


def closed_loop_chunk(task: dict) -> dict:
    """Roll one chunk of episodes out with the checkpoint and relabel them; arrays (float32) by field."""
    from reforce_core.controllers.registry import make_controller
    from reforce_core.data.generator import GeneratorConfig, episode_plan
    from reforce_core.data.storage import DatasetReader
    from reforce_core.evaluation.evaluate import _cached, hand_spec_for, sim_config_of
    from reforce_core.evaluation.rollout import rollout_batch
    from reforce_core.evaluation.scenarios import build_scenario, suite_perturbation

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
        drawn = episode_plan(generator_config, episode_index, int(reader.meta["base_seed"]), spec,
                             attempt=int(record.params.get("attempt", 0)))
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
    from reforce_core.data.storage import DatasetReader
    from reforce_core.evaluation.evaluate import check_checkpoint, hand_spec_for
    from reforce_core.evaluation.scenarios import check_suite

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
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, summary=np.array(json.dumps(summary)), **arrays)
    os.replace(tmp, out)
    return summary


def load_closed_loop_samples(path: Path | str, hand_spec,
                             reference_history_frames: int = DEFAULT_REFERENCE_HISTORY_FRAMES,
                             label_timing: str = "next_command") -> tuple[dict[str, np.ndarray], dict]:
    """(arrays by field, summary) of a closed-loop samples file; clear errors for foreign or bad files,
    and for one whose past reference looks another number of steps back than ``reference_history_frames``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"closed-loop samples {path} do not exist (make them with reforce closed-loop-samples)")
    try:
        with np.load(path, allow_pickle=False) as data:
            summary = json.loads(str(data["summary"]))
            if summary.get("format") != FORMAT:
                raise ValueError(f"{path} is not a closed-loop samples file (format {summary.get('format')!r})")
            if summary.get("format_version") != FORMAT_VERSION:
                raise ValueError(f"{path} is closed-loop samples format {summary.get('format_version')}, this "
                                 f"version reads {FORMAT_VERSION}; make it again with reforce closed-loop-samples")
            arrays = {name: np.asarray(data[name], dtype=np.float32) for name in SAMPLE_FIELDS}
    except (OSError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as err:
        raise ValueError(f"{path} is not a closed-loop samples file: {err}") from None
    if summary.get("hand_spec_hash") != hand_spec.hash:
        raise ValueError(f"{path} was made for another hand (HandSpec hash {summary['hand_spec_hash']})")
    if summary.get("reference_history_frames") != reference_history_frames:
        raise ValueError(f"{path} holds the reference {summary.get('reference_history_frames')} steps back, training "
                         f"asks for {reference_history_frames} (--reference-history-frames); make it again with "
                         "the same value")
    if summary.get("label_timing", "next_command") != label_timing:
        raise ValueError(f"{path} has labels timed '{summary.get('label_timing')}', training asks for "
                         f"'{label_timing}' (--label-timing); make it again with the same value")
    width = {"J": hand_spec.n_joints, "F": hand_spec.n_fingers}
    rows = arrays["q_obs"].shape[0]
    for name, w in SAMPLE_FIELDS.items():
        if arrays[name].shape != (rows, width[w]):
            raise ValueError(f"{path}: '{name}' has shape {arrays[name].shape}, expected ({rows}, {width[w]})")
        if not np.all(np.isfinite(arrays[name])):
            raise ValueError(f"{path}: '{name}' holds non-finite values")
    if rows == 0:
        raise ValueError(f"{path} holds no samples")
    return arrays, summary
