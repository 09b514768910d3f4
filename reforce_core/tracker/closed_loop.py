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
3. keep (q_obs_t, F_t, q*_t, F*_t) of the rollout with that label.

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
teach the policy to let go when the reference does.

The label is the demonstrator's *increment*, not "go to the demonstrator's
pose": the demonstrator never drove the rollout, so its absolute command
carries an integrator state built from forces it did not cause.

``reforce closed-loop-samples`` (``evaluation.closed_loop_samples``, which runs
the rollouts) writes them to an ``.npz``; a training recipe's
``train.closed_loop_samples`` mixes them into every batch. The validation and
test splits are never touched.
"""
from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from reforce_core.data.demonstrator import ForceRegulatedDemonstrator
from reforce_core.data.storage import normalise_json
from reforce_core.tracker.config import LABEL_TIMING_LAG
from reforce_core.tracker.samples import SAMPLE_FIELDS, SampleBatch

FORMAT = "reforce-closed-loop-samples"
FORMAT_VERSION = 4   # 4: the samples' fields only (3 also held the command in force and the past reference)
READABLE_FORMAT_VERSIONS = (3, 4)   # a version-3 file's extra arrays are not read
# What the relabelling demonstrator regulates toward: its planned target profile or the rollout's F*.
EXPERT_FORCE_TARGETS = ("plan", "reference")


@dataclass(frozen=True)
class ExpertConfig:
    """The DAgger expert: the re-created demonstrator with these changes (not in the paper).

    - ``gain_scale``: k, its integral force gain is k times the demonstrator's (1: its own);
    - ``force_target``: what it regulates toward, "plan" (the demonstrator's planned target
      profile) or "reference" (the force reference F* the rollout was given: the future-window
      mean, which runs ahead of the demonstration by about half its window);
    - ``excess_gain_scale``: the gain's scale while the measured force exceeds the target
      (None: ``gain_scale`` both ways);
    - ``max_step_rad``: the largest change of a finger's regulation coordinate per control step
      (None: the demonstrator's, ``data.demonstrator.MAX_REGULATION_STEP_RAD`` = 0.02 rad). The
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

    def plan_for(self, plan, force_reference: np.ndarray | None):
        """The demonstrator's ``plan`` as this expert runs it. ``force_reference`` [T, F] (N) is the
        rollout's F*, the target for ``force_target`` "reference" (over its first T steps)."""
        own_gain = np.asarray(plan.gain, dtype=np.float64)
        if self.excess_gain_scale is not None and self.excess_gain_scale != self.gain_scale:
            plan = replace(plan, excess_gain=own_gain * self.excess_gain_scale)
        if self.gain_scale != 1.0:
            plan = replace(plan, gain=own_gain * self.gain_scale)
        if self.max_step_rad is not None:
            plan = replace(plan, max_step_rad=float(self.max_step_rad))
        if self.force_target == "reference":
            wanted = force_reference
            if wanted is None:
                raise ValueError(f"an expert with force target '{self.force_target}' needs that force profile")
            target = np.array(plan.force_target, dtype=np.float64)
            steps = min(len(target), len(wanted))
            target[:steps] = np.asarray(wanted, dtype=np.float64)[:steps]
            plan = replace(plan, force_target=target)
        return plan


def demonstrator_commands(plan, spec, control_dt_s: float, measured_force: np.ndarray) -> np.ndarray:
    """[T, J] rad: the force-regulated demonstrator's commands for the measured forces [T, F] (N)."""
    demonstrator = ForceRegulatedDemonstrator(plan, spec, control_dt_s)
    steps = min(len(measured_force), len(plan.times))
    return np.stack([demonstrator.command(t, measured_force[t]) for t in range(steps)])


def relabel_rollout(scenario, trajectory, plan, spec, label_timing: str = "next_command",
                    expert: ExpertConfig = ExpertConfig()) -> SampleBatch | None:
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
    expert_plan = expert.plan_for(plan, np.asarray(scenario.force_ref, dtype=np.float64))
    commands = demonstrator_commands(expert_plan, spec, 1.0 / scenario.control_rate_hz, force)
    n = commands.shape[0] - 1
    if n < 1 + lag:
        return None
    states = np.arange(lag, n)
    q_obs = np.asarray(trajectory.q_obs[:n], dtype=np.float64)
    q_ref = np.asarray(scenario.q_ref[:n], dtype=np.float64)
    force_ref = np.asarray(scenario.force_ref[:n], dtype=np.float64)
    return SampleBatch(q_obs=q_obs[states], force=force[states].copy(), q_star=q_ref[states],
                       force_star=force_ref[states], delta_q=commands[states + 1 - lag] - commands[states - lag],
                       kind=np.full(len(states), -1, dtype=np.int8), frame=states.astype(np.int32))


def check_plan_matches(record, drawn) -> None:
    """Refuse to relabel an episode whose re-created plan differs from the one stored with it."""
    if normalise_json(drawn.plan_params) != record.params.get("plan"):
        raise ValueError(f"episode {record.episode_index}: the generator no longer re-creates its plan "
                         "(the dataset was made by another generator version); regenerate the dataset")


def checkpoint_label_timing(payload: dict) -> str:
    """The label timing a tracker checkpoint was trained with: closed-loop samples for a run that
    continues it are labelled the same way."""
    samples = (payload.get("training_config") or {}).get("samples") or {}
    label_timing = samples.get("label_timing", "next_command")
    if label_timing not in LABEL_TIMING_LAG:
        raise ValueError(f"the checkpoint's label timing {label_timing!r} is not one of {', '.join(LABEL_TIMING_LAG)}")
    return label_timing


def write_closed_loop_samples(out: Path | str, arrays: dict[str, np.ndarray], summary: dict) -> Path:
    """Write closed-loop samples (arrays by ``SAMPLE_FIELDS`` name, and the summary stored beside them,
    which names ``FORMAT`` and ``FORMAT_VERSION``) to ``out`` (.npz), atomically."""
    if summary.get("format") != FORMAT or summary.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"closed-loop samples summary must name format {FORMAT!r} version {FORMAT_VERSION}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, summary=np.array(json.dumps(summary)), **arrays)
    os.replace(tmp, out)
    return out


def load_closed_loop_samples(path: Path | str, hand_spec,
                             label_timing: str = "next_command") -> tuple[dict[str, np.ndarray], dict]:
    """(arrays by field, summary) of a closed-loop samples file; clear errors for foreign or bad files,
    and for one labelled with another ``label_timing`` than training's."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"closed-loop samples {path} do not exist (make them with reforce closed-loop-samples)")
    try:
        with np.load(path, allow_pickle=False) as data:
            summary = json.loads(str(data["summary"]))
            if summary.get("format") != FORMAT:
                raise ValueError(f"{path} is not a closed-loop samples file (format {summary.get('format')!r})")
            if summary.get("format_version") not in READABLE_FORMAT_VERSIONS:
                raise ValueError(f"{path} is closed-loop samples format {summary.get('format_version')}, this "
                                 f"version reads {FORMAT_VERSION}; make it again with reforce closed-loop-samples")
            arrays = {name: np.asarray(data[name], dtype=np.float32) for name in SAMPLE_FIELDS}
    except (OSError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as err:
        raise ValueError(f"{path} is not a closed-loop samples file: {err}") from None
    if summary.get("hand_spec_hash") != hand_spec.hash:
        raise ValueError(f"{path} was made for another hand (HandSpec hash {summary['hand_spec_hash']})")
    if summary.get("label_timing", "next_command") != label_timing:
        raise ValueError(f"{path} has labels timed '{summary.get('label_timing')}', training asks for "
                         f"'{label_timing}' (train.samples.label_timing); make it again from a checkpoint trained that way")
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
