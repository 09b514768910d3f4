"""Closed-loop evaluation with a learned reference (paper §4.1.2, Table 2).

Per trial (a task world and a perturbation of the default suite), each
composition runs the same world in MuJoCo:

- ``reference``: the ACT policy's output replayed (q_cmd = q*);
- ``admittance``: the admittance controller on the policy's (q*, F*);
- ``reforce``: the ReForce tracker on the policy's (q*, F*).

Every control step t (100 Hz): read q, F; feed the ACT runtime its history
source (the previous command, or the observed joints); ``ACTRuntime.tick``
(a query every 10th step, temporally ensembled) gives (q*, F*); the
perturbation's joint offset is added to q* (a retargeting error); the
composition's controller behind ``LiveLoop`` (the nodes' loop: step bound,
optional per-finger force cap) gives q_cmd; the supports are released at the
hold start, softened over ``support_release_steps`` control steps first, and
the palm lifts as in the demonstrations.

Worlds: trial i is the task's episode i drawn with base seed
``WORLD_SEED_BASE + seed`` (the demonstrations use seed 0, so no world is a
training world), its object, placement, palm lift and sensor seed; its
perturbation is ``suite_perturbation(suite, i, seed)``. The trial lasts the
policy's nominal duration; the hold starts and ends at the demonstrations'
mean timeline fractions.

Metrics per trial: tracking error E_F = mean |F_true − F*| over steps and
fingertips (N, F* the policy's force reference); over-force (max F_true ≥
the task threshold); active fingers two ways, ``active_fingers`` (fingers
that ever touched, F_true > 0.05 N) and ``active_fingers_time_avg`` (the
number of fingers in contact, averaged over the trial's steps: what the
paper's fractional figures imply); severe missing contact (≥ 3 fingers never
touched); completion (``tasks.task_completed``); force-safe success =
completed, no over-force, no severe missing contact. Intervals: Wilson 95 %
for counts, a seeded bootstrap 95 % for means.
"""
from __future__ import annotations

import json
from collections import deque
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch

from reforce_core.act.approach import ApproachLimitConfig, ApproachLimiter
from reforce_core.act.ensembling import DEFAULT_RECENCY
from reforce_core.act.runtime import DEFAULT_QUERY_RATE_HZ, HISTORY_SOURCES, ACTReferencePolicy, ACTRuntime
from reforce_core.controllers.registry import make_controller
from reforce_core.data.generator import episode_plan
from reforce_core.evaluation.metrics import (
    active_fingers_time_avg,
    contact_fingers,
    is_over_force,
    is_severe_missing_contact,
    rate_interval,
)
from reforce_core.evaluation.scenarios import (
    Perturbation,
    check_suite,
    palm_lift_profile,
    perturbed_world,
    suite_perturbation,
)
from reforce_core.evaluation.tasks import TaskParts, TaskSpec, task_completed, task_spec
from reforce_core.hand import HandSpec, load_hand_spec
from reforce_core.live_loop import LiveLoop, LiveLoopConfig
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.paths import models_dir
from reforce_core.sim.episode_script import SupportRelease
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable
from reforce_core.sim.scene import ScenePlacement

COMPOSITIONS = {"reference": "replay", "admittance": "admittance", "reforce": "reforce"}
WORLD_SEED_BASE = 1000
BOOTSTRAP_RESAMPLES = 2000
DEFAULT_SUPPORT_RELEASE_STEPS = 10
"""Control steps (0.1 s at 100 Hz) the task's support takes to go at the hold's start (``SupportRelease``)."""


# LiveLoopConfig's force-cap settings, which LearnedEvalConfig carries under the same names.
CAP_FIELDS = tuple(f.name for f in fields(LiveLoopConfig) if f.name == "force_cap_n" or f.name.startswith("cap_"))


@dataclass(frozen=True)
class LearnedEvalConfig:
    """One learned-reference evaluation. force_cap_n: None or a per-finger cap (N) for every
    composition; cap_hold_fraction (fraction of the cap), cap_backoff_rad (rad per tick),
    cap_backoff_gain_rad_per_n (rad per N), cap_backoff_from_observed, cap_backoff_max_lag_rad (rad or None),
    cap_lookahead_steps (ticks), cap_lookahead_from_n (N or None),
    cap_max_lead_rad (rad or None), cap_lead_above_n (N or None), cap_contact_step_rad (rad per tick
    or None), cap_lead_hold_s (s) and
    cap_lead_whole_hand, cap_anti_windup, cap_stall_lead_rad (rad or None), cap_stall_speed_rad (rad per
    tick), cap_stall_below_n (N), cap_stall_ref_below_n (N or None): the cap's settings, as
    ``LiveLoopConfig`` documents them;
    approach_rate_rad (rad per control step, 0 = off), approach_force_n (N), approach_preview_steps
    (control steps), approach_contact_closure_rad (rad per finger, empty or 0: none): the reference server's
    slow approach where contact is expected (``reforce_core.act.approach``; it shapes the reference every
    composition gets);
    support_release_steps (control steps, >= 0): at the hold's start the task's support (a stiff weld standing in
    for the table) softens over this many steps, its time constant growing geometrically to
    SUPPORT_RELEASE_SOFTNESS times the scene's, and is then switched off (``reforce_core.sim.episode_script.
    SupportRelease``); default DEFAULT_SUPPORT_RELEASE_STEPS (since session 29); 0: switched off at once, as
    every figure before session 29;
    act_checkpoint: default models/act_<task>.pt; reforce_checkpoint: default the shipped tracker."""

    task: str
    trials: int = 20
    compositions: tuple[str, ...] = tuple(COMPOSITIONS)
    seed: int = 0
    suite: str = "default"
    # The force cap: LiveLoopConfig's fields of the same names, with its defaults (CAP_FIELDS).
    force_cap_n: float | None = LiveLoopConfig.force_cap_n
    cap_hold_fraction: float = LiveLoopConfig.cap_hold_fraction
    cap_backoff_from_observed: bool = LiveLoopConfig.cap_backoff_from_observed
    cap_backoff_max_lag_rad: float | None = LiveLoopConfig.cap_backoff_max_lag_rad
    cap_backoff_rad: float = LiveLoopConfig.cap_backoff_rad
    cap_backoff_gain_rad_per_n: float = LiveLoopConfig.cap_backoff_gain_rad_per_n
    cap_lookahead_steps: float = LiveLoopConfig.cap_lookahead_steps
    cap_lookahead_from_n: float | None = LiveLoopConfig.cap_lookahead_from_n
    cap_max_lead_rad: float | None = LiveLoopConfig.cap_max_lead_rad
    cap_lead_above_n: float | None = LiveLoopConfig.cap_lead_above_n
    cap_contact_step_rad: float | None = LiveLoopConfig.cap_contact_step_rad
    cap_lead_hold_s: float = LiveLoopConfig.cap_lead_hold_s
    cap_lead_whole_hand: bool = LiveLoopConfig.cap_lead_whole_hand
    cap_anti_windup: bool = LiveLoopConfig.cap_anti_windup
    cap_stall_lead_rad: float | None = LiveLoopConfig.cap_stall_lead_rad
    cap_stall_speed_rad: float = LiveLoopConfig.cap_stall_speed_rad
    cap_stall_below_n: float = LiveLoopConfig.cap_stall_below_n
    cap_stall_ref_below_n: float | None = LiveLoopConfig.cap_stall_ref_below_n
    history_source: str = "commanded"
    command_delay_steps: int = 0     # periods a command lands late: 0 this loop's timing, 1 the ROS graph's
    query_rate_hz: float = DEFAULT_QUERY_RATE_HZ
    recency: float = DEFAULT_RECENCY
    approach_rate_rad: float = ApproachLimitConfig.closing_rate_rad
    approach_force_n: float = ApproachLimitConfig.expect_force_n
    approach_preview_steps: int = ApproachLimitConfig.preview_steps
    approach_contact_closure_rad: tuple[float, ...] = ApproachLimitConfig.contact_closure_rad
    support_release_steps: int = DEFAULT_SUPPORT_RELEASE_STEPS
    act_checkpoint: str | None = None
    reforce_checkpoint: str | None = None
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None

    def __post_init__(self):
        task_spec(self.task)
        check_suite(self.suite)
        if self.trials < 1:
            raise ValueError(f"trials must be at least 1, got {self.trials}")
        unknown = [c for c in self.compositions if c not in COMPOSITIONS]
        if unknown or not self.compositions:
            raise ValueError(f"unknown composition(s) {unknown}; valid: {', '.join(COMPOSITIONS)}")
        if self.history_source not in HISTORY_SOURCES:
            raise ValueError(f"history_source must be one of {', '.join(HISTORY_SOURCES)}, "
                             f"got {self.history_source!r}")
        if isinstance(self.support_release_steps, bool) or int(self.support_release_steps) != \
                self.support_release_steps or self.support_release_steps < 0:
            raise ValueError(f"support_release_steps must be a whole number of control steps >= 0, "
                             f"got {self.support_release_steps!r}")
        if int(self.command_delay_steps) < 0:
            raise ValueError(f"command_delay_steps must be >= 0, got {self.command_delay_steps}")
        if self.force_cap_n is not None and not self.force_cap_n > 0:
            raise ValueError(f"force_cap_n must be positive Newtons, got {self.force_cap_n}")
        self.live_loop_config   # validates the cap's settings
        approach = self.approach_config
        object.__setattr__(self, "approach_contact_closure_rad", approach.contact_closure_rad)
        ApproachLimiter(approach, load_hand_spec())   # validates the slow approach for the hand
        self.parallel   # validates workers, backend and ray_address

    @property
    def live_loop_config(self) -> LiveLoopConfig:
        """The nodes' loop every composition runs behind: step bound and this evaluation's force cap."""
        return LiveLoopConfig(**{name: getattr(self, name) for name in CAP_FIELDS})

    @property
    def approach_config(self) -> ApproachLimitConfig:
        """The reference server's slow approach (off when approach_rate_rad is 0)."""
        return ApproachLimitConfig(closing_rate_rad=self.approach_rate_rad, expect_force_n=self.approach_force_n,
                                   preview_steps=self.approach_preview_steps,
                                   contact_closure_rad=tuple(self.approach_contact_closure_rad))

    @property
    def parallel(self) -> ParallelConfig:
        """Where the trials run: the project's one process-pool / Ray executor."""
        return ParallelConfig(backend=self.backend, workers=self.workers, ray_address=self.ray_address)

    @property
    def act_checkpoint_path(self) -> Path:
        return Path(self.act_checkpoint) if self.act_checkpoint else models_dir() / task_spec(self.task).checkpoint_file

    def to_dict(self) -> dict:
        data = asdict(self)
        data["compositions"] = list(self.compositions)
        data["approach_contact_closure_rad"] = list(self.approach_contact_closure_rad)
        data["act_checkpoint"] = str(self.act_checkpoint_path)
        return data


@dataclass
class TrialWorld:
    """What one trial simulates: object, placement, sensor, timeline (s) and palm lift (m per step)."""

    trial: int
    perturbation: Perturbation
    obj: object
    placement: ScenePlacement
    sim_config: object
    sensor_seed: int
    q_initial: np.ndarray
    n_steps: int
    timeline_s: dict
    lift_m: np.ndarray
    joint_offset: np.ndarray
    lift_height_m: float = 0.0   # the palm lift's height (m): lift_m rises to it over LIFT_DURATION_S


def joint_offset_of(perturbation: Perturbation, spec: HandSpec) -> np.ndarray:
    """[J] rad: the per-finger offset on the flexion joints of q* (zero without a joint_offset)."""
    offset = np.zeros(spec.n_joints)
    if perturbation.finger_offset_rad:
        for f, joints in enumerate(spec.finger_joint_indices):
            for j in joints:
                if spec.flexion_mask[j]:
                    offset[j] = perturbation.finger_offset_rad[f]
    return offset


def trial_world(task: TaskSpec, policy: ACTReferencePolicy, trial: int, seed: int, suite: str,
                spec: HandSpec) -> TrialWorld:
    config = task.generator_config()
    drawn = episode_plan(config, trial, WORLD_SEED_BASE + seed, spec)
    perturbation = suite_perturbation(suite, trial, seed, spec.n_fingers)
    obj, placement, sim_config = perturbed_world(drawn.family.obj, drawn.placement, config.sim_config, perturbation)
    rate = config.control_rate_hz
    duration = policy.nominal_duration_s
    n_steps = int(round(duration * rate)) + 1
    fractions = policy.timeline_fractions
    timeline = {"squeeze_end": fractions.get("squeeze_end", 0.45) * duration,
                "hold_end": fractions.get("hold_end", 0.8) * duration}
    height = float(drawn.plan_params["lift_height_m"])
    lift = palm_lift_profile(n_steps, rate, timeline["squeeze_end"], height)
    return TrialWorld(trial, perturbation, obj, placement, sim_config, drawn.sensor_seed, drawn.q_plan[0].copy(),
                      n_steps, timeline, lift, joint_offset_of(perturbation, spec), height)


def trial_rows(n_steps: int, spec: HandSpec) -> dict[str, np.ndarray]:
    """What a trial records per control step (zeros): joints (rad), forces (N), poses [7], the tongs' item (m)."""
    return {k: np.zeros((n_steps, w)) for k, w in (("q_obs", spec.n_joints), ("q_cmd", spec.n_joints),
                                                  ("force", spec.n_fingers), ("force_true", spec.n_fingers),
                                                  ("palm_pose", 7), ("object_pose", 7),
                                                  ("force_ref", spec.n_fingers), ("item", 3))}


def score_trial(rows: dict, world: TrialWorld, composition: str, task: TaskSpec, steps: int, failure: str | None,
                act_stats: dict) -> dict:
    """A trial's metrics (module docstring) from its ``trial_rows`` (the first ``steps`` filled): the
    in-process run's and the ROS graph's (``reforce_ros.learned_graph``) alike."""
    common = {"composition": composition, "trial": world.trial, "perturbation": world.perturbation.family,
              "steps": steps, "act": act_stats}
    if failure is not None:
        return dict(common, failed=True, failure_reason=failure, success=False)
    force_true = rows["force_true"]
    active = contact_fingers(force_true)
    over = is_over_force(force_true, task.force_threshold_n)
    severe = is_severe_missing_contact(active)
    done, details = task_completed(task, rows["object_pose"], rows["palm_pose"], rows["item"], world.timeline_s,
                                   world.sim_config.control_rate_hz)
    return dict(common, failed=False, e_f=float(np.mean(np.abs(force_true - rows["force_ref"]))),
                max_force_n=float(force_true.max()), over_force=bool(over), severe_missing=bool(severe),
                active_fingers=int(active.sum()),
                active_fingers_time_avg=active_fingers_time_avg(force_true),
                completed=bool(done), **details, success=bool(done and not over and not severe))


def run_trial(world: TrialWorld, composition: str, controller, policy: ACTReferencePolicy, task: TaskSpec,
              spec: HandSpec, config: LearnedEvalConfig) -> dict:
    """One composition on one world; the trial's metrics (see the module docstring)."""
    rows, steps, failure, act_stats = simulate_trial(world, controller, policy, spec, config)
    return score_trial(rows, world, composition, task, steps, failure, act_stats)


def simulate_trial(world: TrialWorld, controller, policy: ACTReferencePolicy, spec: HandSpec,
                   config: LearnedEvalConfig) -> tuple[dict, int, str | None, dict]:
    """Run one world closed loop: (its ``trial_rows``, the steps filled, the divergence message or None,
    the ACT runtime's stats)."""
    sim = HandSim(spec, world.obj, world.placement, world.sim_config, sensor_seed=world.sensor_seed)
    sim.reset(world.q_initial)
    parts = TaskParts(sim)
    runtime = ACTRuntime(policy, control_rate_hz=world.sim_config.control_rate_hz,
                         query_rate_hz=config.query_rate_hz, recency=config.recency,
                         approach=config.approach_config)
    loop = LiveLoop(controller, spec, config.live_loop_config)
    n, dt = world.n_steps, world.sim_config.control_dt_s
    rows = trial_rows(n, spec)
    palm_home = np.asarray(world.placement.palm_position_m, dtype=float)
    runtime.reset(world.q_initial, start_s=0.0)
    q_prev_cmd = world.q_initial.copy()
    # Commands land config.command_delay_steps periods late; until the first does, the hand holds its start.
    in_flight = deque([world.q_initial.copy()] * config.command_delay_steps)
    failure = None
    steps = n
    release = SupportRelease(sim, config.support_release_steps)
    for t in range(n):
        now = t * dt
        sim.read_into(rows["q_obs"][t], rows["force"][t], rows["force_true"][t], rows["palm_pose"][t],
                      rows["object_pose"][t])
        rows["item"][t] = parts.item_position()
        runtime.observe(q_prev_cmd if config.history_source == "commanded" else rows["q_obs"][t])
        tick = runtime.tick(now)
        q_ref = spec.clip(tick.q_ref + world.joint_offset)
        rows["force_ref"][t] = tick.force_ref
        loop.update("joint_states", rows["q_obs"][t], now)
        loop.update("fingertip_force", rows["force"][t], now)
        loop.update("reference_joints", q_ref, now)
        loop.update("reference_force", tick.force_ref, now)
        q_cmd = loop.tick(now).q_cmd
        rows["q_cmd"][t] = q_cmd
        q_prev_cmd = q_cmd
        in_flight.append(q_cmd)
        release.step(now >= world.timeline_s["squeeze_end"])
        sim.set_palm_pose(palm_home + np.array([0.0, 0.0, world.lift_m[t]]))
        try:
            sim.step(in_flight.popleft())
        except SimulationUnstable as err:
            failure, steps = str(err), t + 1
            break
    return rows, steps, failure, runtime.stats()


# ------------------------------------------------------------------ workers
_WORKER: dict = {}


def _worker_setup(config_dict: dict) -> None:
    """Build this process's policy and controllers for ``config_dict`` (once per process and config)."""
    key = json.dumps(config_dict, sort_keys=True)
    if _WORKER.get("key") == key:
        return
    torch.set_num_threads(1)
    config = LearnedEvalConfig(**{**config_dict, "compositions": tuple(config_dict["compositions"]),
                                  "act_checkpoint": config_dict["act_checkpoint"]})
    spec = load_hand_spec()
    task = task_spec(config.task)
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=task.name, spec=spec)
    controllers = {}
    for name in config.compositions:
        kwargs = {"checkpoint": config.reforce_checkpoint} if COMPOSITIONS[name] == "reforce" and \
            config.reforce_checkpoint else {}
        controllers[name] = make_controller(COMPOSITIONS[name], spec, **kwargs)
    _WORKER.update(key=key, config=config, spec=spec, task=task, policy=policy, controllers=controllers)


def _run_trials(task_args: tuple[dict, list[int]]) -> list[dict]:
    """One task of the executor: (the config as a dict, the trial indices) -> their outcomes."""
    config_dict, trials = task_args
    _worker_setup(config_dict)
    config, spec, task, policy = _WORKER["config"], _WORKER["spec"], _WORKER["task"], _WORKER["policy"]
    out = []
    for trial in trials:
        world = trial_world(task, policy, trial, config.seed, config.suite, spec)
        for name in config.compositions:
            out.append(run_trial(world, name, _WORKER["controllers"][name], policy, task, spec, config))
    return out


def run_outcomes(config: LearnedEvalConfig, progress: bool = True) -> list[dict]:
    """Every (trial, composition) outcome, in trial order (the same whatever the backend and workers)."""
    config_dict = config.to_dict()
    chunks = [(config_dict, list(range(i, min(i + 2, config.trials)))) for i in range(0, config.trials, 2)]
    results = map_tasks(_run_trials, chunks, config.parallel, progress=progress,
                        desc=f"eval-learned {config.task}", unit="trial", size=lambda chunk: len(chunk[1]))
    return [outcome for chunk in results for outcome in chunk]


# ------------------------------------------------------------------ summary
def bootstrap_interval(values, seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES) -> list[float]:
    """95 % percentile bootstrap interval of the mean (seeded)."""
    values = np.asarray(list(values), dtype=float)
    if values.size == 0:
        return [float("nan"), float("nan")]
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, values.size, size=(resamples, values.size))].mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def summarize_composition(outcomes: list[dict], seed: int = 0) -> dict:
    """One composition's Table 2 row; counts over all trials (a diverged simulation is not a success)."""
    n = len(outcomes)
    done = [o for o in outcomes if not o["failed"]]
    success = sum(o["success"] for o in outcomes)
    over = sum(o["over_force"] for o in done)
    severe = sum(o["severe_missing"] for o in done)
    completed = sum(o["completed"] for o in done)

    def mean(key):
        return float(np.mean([o[key] for o in done])) if done else float("nan")

    return {
        "trials": n, "sim_failed": n - len(done),
        "force_safe_success": int(success), "force_safe_success_rate": success / n if n else float("nan"),
        "force_safe_success_ci95": rate_interval(success, n),
        "completed": int(completed),
        "e_f_n": mean("e_f"), "e_f_n_ci95": bootstrap_interval([o["e_f"] for o in done], seed),
        "over_force": int(over), "over_force_ci95": rate_interval(over, len(done)),
        "severe_missing_contact": int(severe), "severe_missing_contact_ci95": rate_interval(severe, len(done)),
        "mean_active_fingers": mean("active_fingers"),
        "mean_active_fingers_ci95": bootstrap_interval([o["active_fingers"] for o in done], seed),
        "mean_active_fingers_time_avg": mean("active_fingers_time_avg"),
        "mean_active_fingers_time_avg_ci95": bootstrap_interval([o["active_fingers_time_avg"] for o in done], seed),
        "max_force_n_mean": mean("max_force_n"),
        "missed_query_deadlines": int(sum(o["act"]["missed_deadlines"] for o in outcomes)),
        "per_perturbation": {p: {"trials": len(m), "force_safe_success": int(sum(o["success"] for o in m)),
                                 "over_force": int(sum(o.get("over_force", False) for o in m)),
                                 "severe_missing_contact": int(sum(o.get("severe_missing", False) for o in m))}
                             for p in sorted({o["perturbation"] for o in outcomes})
                             for m in [[o for o in outcomes if o["perturbation"] == p]]},
    }


def evaluate_learned(config: LearnedEvalConfig, progress: bool = True) -> dict:
    """The Table 2 evaluation of one task: a JSON-ready dict with ``compositions.{name}`` rows."""
    outcomes = run_outcomes(config, progress)
    payload = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=config.task).payload
    return {
        "task": config.task,
        "force_threshold_n": task_spec(config.task).force_threshold_n,
        "config": config.to_dict(),
        "act_checkpoint": {"path": str(config.act_checkpoint_path),
                           "dataset_summary": {k: v for k, v in payload["dataset_summary"].items()
                                               if k != "episode_indices"}},
        "compositions": {name: summarize_composition([o for o in outcomes if o["composition"] == name], config.seed)
                         for name in config.compositions},
        "trials": outcomes,
    }


METHOD_LABELS = {"reference": "Reference policy", "admittance": "Reference policy + Admittance",
                 "reforce": "Reference policy + ReForce"}


def format_table(results: dict) -> str:
    """The paper's Table 2 layout, one row per composition, 95 % intervals in brackets."""
    head = ("Task", "Method", "Force-safe success", "Tracking error (N)", "Over-force", "Severe missing contact",
            "Active fingers (ever)", "Active fingers (time-avg)")
    rows = [head]
    for name, row in results["compositions"].items():
        lo, hi = row["force_safe_success_ci95"]
        e_lo, e_hi = row["e_f_n_ci95"]
        a_lo, a_hi = row["mean_active_fingers_ci95"]
        t_lo, t_hi = row["mean_active_fingers_time_avg_ci95"]
        done = row["trials"] - row["sim_failed"]
        rows.append((results["task"], METHOD_LABELS[name],
                     f"{100 * row['force_safe_success_rate']:.1f}% [{100 * lo:.0f}–{100 * hi:.0f}]",
                     f"{row['e_f_n']:.3f} [{e_lo:.3f}–{e_hi:.3f}]", f"{row['over_force']}/{done}",
                     f"{row['severe_missing_contact']}/{done}", f"{row['mean_active_fingers']:.2f} [{a_lo:.2f}–{a_hi:.2f}]",
                     f"{row['mean_active_fingers_time_avg']:.2f} [{t_lo:.2f}–{t_hi:.2f}]"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(r, widths)) for r in rows)


def write_json(results: dict, path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1))
    return path
