"""The learned-reference tasks (paper §4.1.2): paper-cup grasping and tongs, their thresholds and demos.

A task names its object family, its force threshold (N; 1.0 paper cup, 3.0
tongs), how its demonstrations are drawn (generator overrides: a person
grasps, holds while the palm lifts, releases; no deliberate missed contact)
and what completing it means:

- paper_cup: the cup stays in the hand through the hold (``hold_result``);
- tongs: the tongs stay in the hand AND the item between their tips stays
  with the palm through the hold (its displacement relative to the palm from
  the hold start to the hold end below ``HOLD_SLIP_LIMIT_M``): the hand has
  squeezed the spring hinge shut enough to pinch it.

``simulate_task_demo`` runs the project's force-regulated demonstrator on one
task episode and also records the item; ``generate_task_demos`` keeps the
first ``count`` force-safe successful demonstrations (a person's recorded
demonstrations are the ones that worked), renumbered 0 … count−1, with the
source episode index in ``params['source_episode_index']``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm import tqdm

from reforce_core.data.demonstrator import ForceRegulatedDemonstrator
from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.generator import GeneratorConfig, episode_plan
from reforce_core.data.hold import HOLD_SLIP_LIMIT_M, hold_result
from reforce_core.evaluation.metrics import contact_fingers, is_over_force, is_severe_missing_contact
from reforce_core.hand import HandSpec
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable
from reforce_core.sim.objects import FAMILY_TABLE
from reforce_core.sim.scene import TONGS_HINGE, TONGS_ITEM_BODY

TASK_NAMES = ("paper_cup", "tongs")


@dataclass(frozen=True)
class TaskSpec:
    """One task: its object family, force threshold (N), demonstration generator overrides and the
    file name of its shipped ACT checkpoint in models/."""

    name: str
    object_family: str
    force_threshold_n: float
    generator_overrides: dict = field(default_factory=dict)

    @property
    def checkpoint_file(self) -> str:
        return f"act_{self.name}.pt"

    @property
    def has_item(self) -> bool:
        return self.object_family == "tongs"

    def generator_config(self) -> GeneratorConfig:
        return GeneratorConfig(object_families=(self.object_family,), **self.generator_overrides)


_DEMO_COMMON = dict(missing_contact_prob=0.0, partial_release_prob=0.0, residual_force_prob=0.0,
                    lift_height_m=(0.005, 0.015), hold_s=(0.8, 1.2))
TASKS = {
    "paper_cup": TaskSpec("paper_cup", "paper_cup", 1.0,
                          dict(_DEMO_COMMON, compliant_force_level_mean_n=0.5,
                               compliant_force_level_range_n=(0.3, 0.8))),
    "tongs": TaskSpec("tongs", "tongs", 3.0,
                      dict(_DEMO_COMMON, force_level_mean_n=0.8, force_level_range_n=(0.4, 1.3))),
}
for _task in TASKS.values():
    assert FAMILY_TABLE[_task.object_family]["force_threshold_n"] == _task.force_threshold_n


def task_spec(name: str) -> TaskSpec:
    if name not in TASKS:
        raise ValueError(f"unknown task '{name}'; valid tasks: {', '.join(TASK_NAMES)}")
    return TASKS[name]


def item_hold_result(item_position: np.ndarray, palm_pose: np.ndarray, timeline_s: dict, control_rate_hz: float,
                     slip_limit_m: float = HOLD_SLIP_LIMIT_M) -> dict:
    """Did the tongs' item stay with the palm through the hold? Its displacement relative to the palm
    (m) from the hold start to the hold end (``hold_result``'s rule on the item)."""
    pose = np.concatenate([np.asarray(item_position), np.zeros((len(item_position), 4))], axis=1)
    return hold_result(pose, palm_pose, timeline_s, control_rate_hz, slip_limit_m)


def task_completed(task: TaskSpec, object_pose: np.ndarray, palm_pose: np.ndarray, item_position: np.ndarray | None,
                   timeline_s: dict, control_rate_hz: float) -> tuple[bool, dict]:
    """(completed, details): the object held, and for tongs the item held too."""
    held = hold_result(object_pose, palm_pose, timeline_s, control_rate_hz)
    details = {"object_held": bool(held["held"]), "object_slip_m": float(held["object_slip_m"])}
    done = bool(held["held"])
    if task.has_item:
        item = item_hold_result(item_position, palm_pose, timeline_s, control_rate_hz)
        details.update(item_held=bool(item["held"]), item_slip_m=float(item["object_slip_m"]))
        done = done and bool(item["held"])
    return done, details


class TaskParts:
    """Reads a task scene's extra parts (the tongs' item position, m, and hinge angle, rad)."""

    def __init__(self, sim: HandSim):
        model = sim.model
        self._data = sim.data
        self._item = model.body(TONGS_ITEM_BODY).id if _has_body(model, TONGS_ITEM_BODY) else None
        self._hinge = model.joint(TONGS_HINGE).qposadr[0] if _has_joint(model, TONGS_HINGE) else None

    def item_position(self) -> np.ndarray:
        return np.zeros(3) if self._item is None else self._data.xpos[self._item].copy()

    def hinge_angle(self) -> float:
        return 0.0 if self._hinge is None else float(self._data.qpos[self._hinge])


def _has_body(model, name: str) -> bool:
    try:
        model.body(name)
    except KeyError:
        return False
    return True


def _has_joint(model, name: str) -> bool:
    try:
        model.joint(name)
    except KeyError:
        return False
    return True


def simulate_task_demo(task: TaskSpec, episode_index: int, base_seed: int, spec: HandSpec) \
        -> tuple[EpisodeRecord, dict]:
    """One demonstration of ``task`` by the force-regulated demonstrator (``data.generator``'s loop),
    with the task's outcome: completed, max force, fingers in contact."""
    config = task.generator_config()
    drawn = episode_plan(config, episode_index, base_seed, spec)
    sim = HandSim(spec, drawn.family.obj, drawn.placement, config.sim_config, sensor_seed=drawn.sensor_seed)
    sim.reset(drawn.q_plan[0])
    parts = TaskParts(sim)
    demonstrator = ForceRegulatedDemonstrator(drawn.regulated, spec, sim.config.control_dt_s)
    n = drawn.q_plan.shape[0]
    rec = {k: np.zeros((n, w)) for k, w in (("q_obs", spec.n_joints), ("q_cmd", spec.n_joints),
                                            ("force", spec.n_fingers), ("force_true", spec.n_fingers),
                                            ("palm_pose", 7), ("object_pose", 7))}
    item = np.zeros((n, 3))
    timeline = drawn.plan_params["timeline_s"]
    palm_home = np.asarray(drawn.family.placement.palm_position_m, dtype=float)
    failed, reason, recorded = False, "", n
    for t in range(n):
        sim.read_into(rec["q_obs"][t], rec["force"][t], rec["force_true"][t], rec["palm_pose"][t],
                      rec["object_pose"][t])
        item[t] = parts.item_position()
        rec["q_cmd"][t] = demonstrator.command(t, rec["force"][t])
        if t * sim.config.control_dt_s >= timeline["squeeze_end"]:
            sim.set_object_supported(False)
        sim.set_palm_pose(palm_home + np.array([0.0, 0.0, drawn.lift[t]]))
        try:
            sim.step(rec["q_cmd"][t])
        except SimulationUnstable as err:
            failed, reason, recorded = True, str(err), t + 1
            break
    arrays = {k: v[:recorded].astype(np.float32) for k, v in rec.items()}
    family_params = drawn.family.to_dict()
    family_params["object_in_base_m"] = list(drawn.placement.object_in_base_m)
    params = dict(family=family_params, plan=drawn.plan_params, sensor_seed=drawn.sensor_seed, task=task.name,
                  generator_config=config.to_dict(), source_episode_index=episode_index, source_seed=base_seed)
    record = EpisodeRecord(episode_index=episode_index, family_index=drawn.family_index, seed=base_seed,
                           split="train", control_rate_hz=config.control_rate_hz, phase=drawn.phase[:recorded],
                           params=params, failed=failed, failure_reason=reason, **arrays)
    if failed:
        return record, {"completed": False, "failed": True, "reason": reason}
    done, details = task_completed(task, arrays["object_pose"], arrays["palm_pose"], item[:recorded], timeline,
                                   config.control_rate_hz)
    active = contact_fingers(arrays["force_true"])
    over = is_over_force(arrays["force_true"], task.force_threshold_n)
    severe = is_severe_missing_contact(active)
    outcome = dict(details, completed=done, failed=False, over_force=over, severe_missing=severe,
                   max_force_n=float(arrays["force_true"].max()), active_fingers=int(active.sum()),
                   force_safe_success=done and not over and not severe)
    return record, outcome


def generate_task_demos(task: TaskSpec, count: int, spec: HandSpec, base_seed: int = 0,
                        max_attempts: int | None = None, progress: bool = True) -> tuple[list[EpisodeRecord], dict]:
    """The first ``count`` force-safe successful demonstrations of ``task`` (episodes 0, 1, … of
    ``base_seed``), renumbered 0 … count−1; and a summary of the attempts."""
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    max_attempts = max_attempts or 6 * count
    kept: list[EpisodeRecord] = []
    rejected: dict[str, int] = {}
    bar = tqdm(total=count, desc=f"demos {task.name}", unit="demo", disable=not progress)
    attempts = 0
    while len(kept) < count and attempts < max_attempts:
        record, outcome = simulate_task_demo(task, attempts, base_seed, spec)
        attempts += 1
        if outcome.get("force_safe_success"):
            kept.append(replace(record, episode_index=len(kept), family_index=len(kept)))
            bar.update(1)
        else:
            why = ("sim failed" if outcome.get("failed") else "over force" if outcome["over_force"]
                   else "severe missing contact" if outcome["severe_missing"] else "not completed")
            rejected[why] = rejected.get(why, 0) + 1
    bar.close()
    if len(kept) < count:
        raise ValueError(f"only {len(kept)} of {count} {task.name} demonstrations succeeded in {attempts} attempts "
                         f"(rejected: {json.dumps(rejected)})")
    return kept, {"task": task.name, "kept": len(kept), "attempts": attempts, "rejected": rejected,
                  "base_seed": base_seed, "generator_config": task.generator_config().to_dict()}
