"""Closed-loop evaluation of controllers on held-out episodes: selection, parallel rollouts, results.

``evaluate(EvalConfig(...))`` picks N valid episodes of one split (a seeded
draw), builds one scenario per episode from the suite (``scenarios``), runs
every controller on every scenario and returns a JSON-ready results dict.

Parallelism. Work is cut into chunks of ``chunk_size`` episodes. A chunk is one
task: its episodes are read, turned into scenarios and compiled into MuJoCo
models once, then every controller runs them in lockstep (``rollout_batch``),
one controller after another: all the chunk's simulations advance together
and the controller's ``step_batch`` is called once per control step, so
ReForce's policy and the admittance law run one batched evaluation per step
for the whole chunk. Chunks go to ``parallel.map_tasks``: a process pool
(``backend="process"``) or Ray tasks (``backend="ray"``); results are put back in chunk order, so
the outcome is the same whatever the backend or the number of workers.
Nothing in a rollout depends on wall-clock time or on process identity: the
results are a function of (dataset, controllers, suite, seed, options), except
``worker_cpu_s``, the CPU seconds the workers spent per controller (and on
preparing the chunks), and ``worker_physics_s``, the part of it spent inside
``mj_step``, which ``bench/eval_scale.py`` reads.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from reforce_core.controllers.admittance import load_default_gains
from reforce_core.controllers.admittance_rule import AdmittanceGains
from reforce_core.controllers.reference_delay import check_delay_steps
from reforce_core.controllers.registry import (
    CONTROLLER_NAMES,
    check_controller_name,
    default_checkpoint_path,
    make_controller,
)
from reforce_core.data.splits import check_split_name
from reforce_core.data.storage import DatasetReader, hand_spec_for
from reforce_core.evaluation.error_phases import PhaseErrorAccumulator, phase_error_sums, reference_phases
from reforce_core.evaluation.metrics import (
    EpisodeOutcome,
    active_fingers_time_avg,
    contact_fingers,
    is_over_force,
    is_severe_missing_contact,
    summarize,
)
from reforce_core.evaluation.onset import OnsetAccumulator, onset_windows
from reforce_core.evaluation.rollout import rollout_batch, scenario_model, score_rollout
from reforce_core.evaluation.scenarios import (
    DEFAULT_HORIZON_FRAMES,
    Perturbation,
    ScenarioRef,
    build_scenario,
    check_reference_mode,
    check_suite,
    suite_perturbation,
)
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.sim.hand_sim import SimConfig
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.sensors import ForceSensorConfig
from reforce_core.tracker.checkpoint import load_checkpoint

PLOT_TRAJECTORIES = 1          # episodes whose force curves come back for plotting


@dataclass
class EvalConfig:
    """One evaluation run. ``episodes``: how many episodes of ``split`` (all when more are asked than exist)."""

    data: str
    controllers: tuple[str, ...] = CONTROLLER_NAMES
    split: str = "test"
    episodes: int = 20
    suite: str = "default"
    seed: int = 0
    checkpoint: str | None = None
    admittance_gains: str | dict | None = None   # a gains JSON path, a gains dict, or None (shipped default)
    workers: int = 1
    backend: str = "process"
    chunk_size: int = 32
    horizon_frames: int = DEFAULT_HORIZON_FRAMES
    reference_mode: str = "future_mean"
    metric_force: str = "true"
    ray_address: str | None = None
    onset_frames: tuple[int, int] | None = None   # (before, after) control steps: onset windows (evaluation.onset)
    error_phases: bool = False   # sum each controller's force error by phase of the reference (evaluation.error_phases)
    # ReForce's runtime force guard: "checkpoint" (its runtime_settings, as tracker_node), "off", or a dict.
    reforce_force_guard: str | dict = "checkpoint"
    # ReForce's reference envelope (tracker.reference_envelope): "checkpoint", "off", or a dict.
    reforce_envelope: str | dict = "checkpoint"
    # Control steps by controller name: that controller acts on the reference of so many steps before
    # (controllers.reference_delay; the metric's reference is not delayed). Empty: none delayed.
    reference_delay_steps: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.onset_frames is not None:
            self.onset_frames = tuple(int(v) for v in self.onset_frames)
            if len(self.onset_frames) != 2 or min(self.onset_frames) < 0:
                raise ValueError(f"onset_frames must be two non-negative step counts, got {self.onset_frames}")
        if isinstance(self.controllers, str):
            self.controllers = tuple(c.strip() for c in self.controllers.split(",") if c.strip())
        self.controllers = tuple(self.controllers)
        if not self.controllers:
            raise ValueError(f"name at least one controller; valid controllers: {', '.join(CONTROLLER_NAMES)}")
        for name in self.controllers:
            check_controller_name(name)
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers are named twice: {', '.join(self.controllers)}")
        check_split_name(self.split)
        check_suite(self.suite)
        check_reference_mode(self.reference_mode)
        if self.metric_force not in ("true", "measured"):
            raise ValueError(f"metric_force must be 'true' or 'measured', got {self.metric_force!r}")
        for name in ("episodes", "chunk_size", "horizon_frames"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        ParallelConfig(self.backend, self.workers, self.ray_address)  # validates backend, workers, ray_address
        self.reference_delay_steps = {str(k): check_delay_steps(v) for k, v in dict(self.reference_delay_steps).items()}
        stray = [name for name in self.reference_delay_steps if name not in self.controllers]
        if stray:
            raise ValueError(f"reference delay for {', '.join(stray)}, which is not evaluated "
                             f"(controllers: {', '.join(self.controllers)})")

    @property
    def parallel(self) -> ParallelConfig:
        return ParallelConfig(self.backend, self.workers, self.ray_address)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["controllers"] = list(self.controllers)
        return data


# ------------------------------------------------------------------ preparation
def select_episodes(reader, split: str, count: int, seed: int) -> tuple[list[int], int]:
    """A seeded draw of ``count`` non-failed episodes of ``split``, sorted; also how many failed ones were skipped."""
    indices = reader.episode_indices(split)
    valid = [i for i in indices if not reader.episode_info(i)["failed"]]
    if not valid:
        raise ValueError(f"dataset {reader.path} has no usable '{split}' episodes")
    order = np.random.default_rng([seed, 7]).permutation(len(valid))
    return sorted(valid[i] for i in order[:count]), len(indices) - len(valid)


def sim_config_of(meta: dict):
    """The dataset's simulation settings (rates, sensor model) from its meta.json."""
    generator = meta.get("generator_config") or {}
    sensor = ForceSensorConfig(**generator["sensor"]) if "sensor" in generator else ForceSensorConfig()
    physics = meta.get("physics_rate_hz") or generator.get("physics_rate_hz") or 500.0
    return SimConfig(float(meta["control_rate_hz"]), float(physics), sensor)


def check_checkpoint(path: str | Path, hand_spec) -> dict:
    """Refuse (HandSpecMismatch, a ValueError) a checkpoint made for another hand; return its summary."""
    payload = load_checkpoint(path)
    hand_spec.check_same_hand(payload["hand_spec"], what=f"checkpoint {path}")
    return {"path": str(path), "input_variant": payload.get("input_variant"), "epoch": payload.get("epoch"),
            "hand_spec_hash": payload["hand_spec_hash"]}


def controller_options(name: str, config: EvalConfig, control_rate_hz: float) -> dict:
    """Keyword arguments of ``make_controller`` for ``name`` (plain types: they travel to workers)."""
    options = _own_options(name, config, control_rate_hz)
    if config.reference_delay_steps.get(name):
        options["reference_delay_steps"] = config.reference_delay_steps[name]
    return options


def _own_options(name: str, config: EvalConfig, control_rate_hz: float) -> dict:
    if name == "admittance":
        if isinstance(config.admittance_gains, dict):
            gains = AdmittanceGains.from_dict(config.admittance_gains)
        elif config.admittance_gains:
            gains = AdmittanceGains.load(config.admittance_gains)
        else:
            gains = load_default_gains()
        return {"gains": gains.to_dict(), "control_rate_hz": control_rate_hz}
    if name == "reforce":
        return {"checkpoint": str(config.checkpoint or default_checkpoint_path()),
                "force_guard": config.reforce_force_guard, "envelope": config.reforce_envelope}
    return {}


# ---------------------------------------------------------------------- workers
_WORKER_CACHE: dict = {}


def _cached(key, build):
    if key not in _WORKER_CACHE:
        _WORKER_CACHE[key] = build()
    return _WORKER_CACHE[key]


def run_chunk(task: dict) -> dict:
    """Run one chunk (several scenarios) in lockstep under every controller of the task, one controller
    after another; JSON-ready outcomes per controller, the demonstrations' own safety rows, kept curves
    and the worker's CPU seconds.

    Each episode is read, turned into a scenario and compiled into a MuJoCo model once, for all the
    controllers. ``task``: data, controllers (a list of [name, options]), scenarios (ScenarioRef
    dicts), horizon_frames, reference_mode, metric_force, keep (episode indices whose curves to return).
    """
    started = time.process_time()
    reader = _cached(("reader", task["data"]), lambda: DatasetReader(task["data"]))
    spec = _cached(("spec", task["data"]), lambda: hand_spec_for(reader))
    sim_config = sim_config_of(reader.meta)
    scenarios, demonstrations = [], []
    for ref in task["scenarios"]:
        perturbation = Perturbation(**{**ref["perturbation"],
                                       "finger_offset_rad": tuple(ref["perturbation"]["finger_offset_rad"]),
                                       "shift_m": tuple(ref["perturbation"]["shift_m"])})
        record = reader.read_episode(ref["episode_index"])
        demonstrations.append(demonstration_row(record))
        scenarios.append(build_scenario(record, perturbation, sim_config, spec, task["horizon_frames"],
                                        task["reference_mode"], task["metric_force"], seed=ref["seed"]))
    models = [scenario_model(scenario, spec) for scenario in scenarios]
    cpu_s = {"prepare": time.process_time() - started}
    physics_s: dict = {}
    outcomes, curves = {}, {}
    onset = None
    if task.get("onset_frames"):
        onset = OnsetAccumulator(*task["onset_frames"])
        for scenario in scenarios:
            onset.add("reference", onset_windows(scenario.force_metric_ref, scenario.force_metric_ref,
                                                 *task["onset_frames"])[0])
            onset.add("force_star", onset_windows(scenario.force_ref, scenario.force_metric_ref,
                                                  *task["onset_frames"])[0])
    phases = PhaseErrorAccumulator() if task.get("error_phases") else None
    # Each scenario's reference phases [T, F], shared by every controller.
    reference_phase = ([reference_phases(scenario.force_metric_ref, scenario.control_rate_hz) for scenario in scenarios]
                       if phases is not None else None)
    for name, options in task["controllers"]:
        # Building the controller (once per worker: torch, the checkpoint) is start-up, not its rollouts.
        controller = _cached(("controller", name, json.dumps(options, sort_keys=True)),
                             lambda: make_controller(name, spec, **options))
        started = time.process_time()
        trajectories = rollout_batch(controller, scenarios, spec, models)
        outcomes[name] = [score_rollout(name, scenario, trajectory, task["metric_force"]).to_dict()
                          for scenario, trajectory in zip(scenarios, trajectories)]
        for scenario, trajectory in zip(scenarios, trajectories):
            if scenario.episode_index in task["keep"]:
                curves.setdefault(str(scenario.episode_index), {})[name] = {
                    "force_true": trajectory.force_true.tolist(), "force": trajectory.force.tolist(),
                    "force_metric_ref": scenario.force_metric_ref.tolist(),
                    "force_ref": scenario.force_ref.tolist(), "perturbation": scenario.perturbation.family,
                    "object_family": scenario.object_family, "control_rate_hz": scenario.control_rate_hz}
        if onset is not None:
            for scenario, trajectory in zip(scenarios, trajectories):
                if not trajectory.failed:
                    onset.add(name, onset_windows(trajectory.force_true, scenario.force_metric_ref,
                                                  *task["onset_frames"])[0])
        if phases is not None:
            for scenario, trajectory, phase in zip(scenarios, trajectories, reference_phase):
                if not trajectory.failed:
                    metric = trajectory.force_true if task["metric_force"] == "true" else trajectory.force
                    phases.add(name, phase_error_sums(metric, scenario.force_metric_ref, phase))
        cpu_s[name] = time.process_time() - started
        physics_s[name] = sum(trajectory.physics_s for trajectory in trajectories)
    return {"outcomes": outcomes, "demonstrations": demonstrations, "curves": curves, "cpu_s": cpu_s,
            "onset": None if onset is None else onset.to_dict(),
            "error_phases": None if phases is None else phases.to_dict(),
            "physics_s": physics_s}


# ----------------------------------------------------------------------- results
def demonstration_row(record) -> dict:
    """One demonstration's own safety figures (its force_true; E_F is 0 by definition)."""
    threshold = ObjectParams.from_dict(record.params["family"]["object"]).force_threshold_n
    active = contact_fingers(record.force_true)
    over = is_over_force(record.force_true, threshold)
    severe = is_severe_missing_contact(active)
    held = bool((record.params.get("hold_result") or {}).get("held", False))
    return {"success": bool(held and not over and not severe), "over_force": bool(over), "held": held,
            "severe_missing_contact": bool(severe), "active_fingers": int(active.sum()),
            "active_fingers_time_avg": active_fingers_time_avg(record.force_true)}


def demonstration_summary(rows: list[dict]) -> dict:
    """The paper's safety metrics over demonstrations (``demonstration_row`` of each)."""
    n = len(rows)
    return {"episodes": n, "force_safe_success": sum(r["success"] for r in rows),
            "force_safe_success_rate": sum(r["success"] for r in rows) / n if n else float("nan"),
            "over_force": sum(r["over_force"] for r in rows),
            "severe_missing_contact": sum(r["severe_missing_contact"] for r in rows),
            "held": sum(r.get("held", False) for r in rows),
            "mean_active_fingers": float(np.mean([r["active_fingers"] for r in rows])) if rows else float("nan"),
            "mean_active_fingers_time_avg": (float(np.mean([r["active_fingers_time_avg"] for r in rows]))
                                             if rows else float("nan"))}


def _paired_values(outcomes: list[EpisodeOutcome], numerator: str, denominator: str, field: str = "e_f"):
    """Per-episode ``field`` of two controllers (an EpisodeOutcome field: e_f in N, or a boolean such as held, as
    0/1) on the episodes both completed, as two aligned float arrays; None when either has none."""
    by = {}
    for o in outcomes:
        if not o.failed:
            by.setdefault(o.controller, {})[o.episode_index] = getattr(o, field)
    if numerator not in by or denominator not in by:
        return None
    common = sorted(set(by[numerator]) & set(by[denominator]))
    if not common:
        return None
    return (np.array([by[numerator][i] for i in common], dtype=float),
            np.array([by[denominator][i] for i in common], dtype=float))


def paired_ratio(outcomes: list[EpisodeOutcome], numerator: str, denominator: str) -> float | None:
    """E_F(numerator) / E_F(denominator) over the episodes both completed (equal weights)."""
    errors = _paired_values(outcomes, numerator, denominator)
    if errors is None:
        return None
    num, den = errors
    return float(num.mean()) / float(den.mean()) if den.mean() > 0 else None


BOOTSTRAP_RESAMPLES = 2000


def _bootstrap_picks(n: int, resamples: int, seed: int):
    """Paired-bootstrap resamples of ``n`` episodes (indices drawn with replacement), seeded, in blocks of
    [at most 200, n] index arrays so that memory stays small."""
    rng = np.random.default_rng(seed)
    for start in range(0, resamples, 200):
        yield rng.integers(0, n, (min(200, resamples - start), n))


def _percentile_interval(samples: np.ndarray, level: float) -> list[float]:
    """[low, high]: the central ``level`` percentile interval of ``samples`` (NaN ignored)."""
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.nanpercentile(samples, [tail, 100.0 - tail])
    return [float(low), float(high)]


def paired_ratio_interval(outcomes: list[EpisodeOutcome], numerator: str, denominator: str,
                          level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES,
                          seed: int = 0) -> list[float] | None:
    """[low, high]: the ``level`` percentile interval of ``paired_ratio`` under a paired bootstrap
    (episodes drawn with replacement, each keeping both controllers' errors), seeded, so that a
    reader sees how far the ratio of a few hundred closed-loop episodes can be trusted."""
    errors = _paired_values(outcomes, numerator, denominator)
    if errors is None or not errors[1].mean() > 0:
        return None
    num, den = errors
    ratios = []
    for picks in _bootstrap_picks(len(num), resamples, seed):
        den_means = den[picks].mean(axis=1)
        ratios.append(num[picks].mean(axis=1) / np.where(den_means > 0, den_means, np.nan))
    return _percentile_interval(np.concatenate(ratios), level)


# The count criteria of the quality goal: the summary's key and the EpisodeOutcome field behind it.
PAIRED_COUNTS = {"force_safe_success": "success", "over_force": "over_force",
                 "severe_missing_contact": "severe_missing", "held": "held"}


def paired_count_difference(outcomes: list[EpisodeOutcome], numerator: str, denominator: str, field: str,
                            level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> dict | None:
    """How many more episodes ``numerator`` than ``denominator`` has with the boolean ``field`` (an EpisodeOutcome
    field: success, held, ...) over the episodes both completed, and the ``level`` percentile interval of that
    difference under a paired bootstrap over episodes (seeded): {"difference": int, "ci95": [low, high], "episodes":
    int}, or None when either controller is missing. A count difference of a few episodes on a 200-episode set is
    often inside its interval: the interval says whether it is."""
    values = _paired_values(outcomes, numerator, denominator, field)
    if values is None:
        return None
    d = values[0] - values[1]
    sums = [d[picks].sum(axis=1) for picks in _bootstrap_picks(len(d), resamples, seed)]
    return {"difference": int(d.sum()), "ci95": _percentile_interval(np.concatenate(sums), level),
            "episodes": len(d)}


def paired_count_differences(outcomes: list[EpisodeOutcome], numerator: str, denominator: str) -> dict | None:
    """``paired_count_difference`` for every count of PAIRED_COUNTS, keyed like the summaries; None when either
    controller is missing."""
    names = {o.controller for o in outcomes}
    if numerator not in names or denominator not in names:
        return None
    return {key: paired_count_difference(outcomes, numerator, denominator, field)
            for key, field in PAIRED_COUNTS.items()}


def evaluate(config: EvalConfig, progress: bool = True) -> dict:
    """Run the evaluation; return the results dict (see module docstring)."""
    reader = DatasetReader(config.data)
    spec = hand_spec_for(reader)
    checkpoint_info = None
    if "reforce" in config.controllers:
        checkpoint_info = check_checkpoint(config.checkpoint or default_checkpoint_path(), spec)
    control_rate_hz = float(reader.meta["control_rate_hz"])
    options = {name: controller_options(name, config, control_rate_hz) for name in config.controllers}
    episodes, skipped_failed = select_episodes(reader, config.split, config.episodes, config.seed)
    refs = [ScenarioRef(i, suite_perturbation(config.suite, i, config.seed, spec.n_fingers), config.seed)
            for i in episodes]
    keep = set(episodes[:PLOT_TRAJECTORIES])
    # One task per chunk of episodes runs every controller on it: the episode is read, turned into a
    # scenario and compiled once. The chunks (and so each lockstep batch) are the same whatever the
    # controllers, workers or backend.
    tasks = []
    for start in range(0, len(refs), config.chunk_size):
        chunk = refs[start:start + config.chunk_size]
        tasks.append({"data": str(config.data), "controllers": [[name, options[name]] for name in config.controllers],
                      "scenarios": [{"episode_index": r.episode_index, "perturbation": r.perturbation.to_dict(),
                                     "seed": r.seed} for r in chunk],
                      "horizon_frames": config.horizon_frames, "reference_mode": config.reference_mode,
                      "metric_force": config.metric_force, "keep": sorted(keep),
                      "onset_frames": list(config.onset_frames) if config.onset_frames else None,
                      "error_phases": config.error_phases})
    chunk_results = map_tasks(run_chunk, tasks, config.parallel, progress=progress, desc="eval", unit="episode",
                              size=lambda task: len(task["scenarios"]))
    outcomes = [EpisodeOutcome.from_dict(o) for name in config.controllers
                for r in chunk_results for o in r["outcomes"][name]]
    curves: dict = {}
    for result in chunk_results:
        for episode, by_controller in result["curves"].items():
            curves.setdefault(episode, {}).update(by_controller)
    cpu_s: dict = {}
    physics_s: dict = {}
    for result in chunk_results:
        for part, seconds in result["cpu_s"].items():
            cpu_s[part] = cpu_s.get(part, 0.0) + seconds
        for name, seconds in result["physics_s"].items():
            physics_s[name] = physics_s.get(name, 0.0) + seconds
    summaries = {name: summarize([o for o in outcomes if o.controller == name], spec.finger_names)
                 for name in config.controllers}
    return {
        "config": config.to_dict(),
        "dataset": {"path": str(config.data), "episodes_on_disk": len(reader), "hand": spec.name,
                    "hand_spec_hash": spec.hash, "split": config.split,
                    "split_episodes": len(reader.episode_indices(config.split)),
                    "skipped_failed_demonstrations": skipped_failed, "evaluated_episodes": episodes},
        "checkpoint": checkpoint_info,
        "admittance_gains": options.get("admittance", {}).get("gains"),
        "reforce_over_replay": paired_ratio(outcomes, "reforce", "replay"),
        "reforce_over_admittance": paired_ratio(outcomes, "reforce", "admittance"),
        "reforce_over_replay_ci95": paired_ratio_interval(outcomes, "reforce", "replay"),
        "reforce_over_admittance_ci95": paired_ratio_interval(outcomes, "reforce", "admittance"),
        "reforce_minus_admittance": paired_count_differences(outcomes, "reforce", "admittance"),
        "controllers": summaries,
        "demonstration": demonstration_summary([row for r in chunk_results for row in r["demonstrations"]]),
        "worker_cpu_s": cpu_s,
        "worker_physics_s": physics_s,
        "outcomes": [o.to_dict() for o in outcomes],
        "curves": curves,
        "onset": _onset_summary(chunk_results, config, control_rate_hz),
        "error_phases": _error_phase_sums(chunk_results) if config.error_phases else None,
    }


def _error_phase_sums(chunk_results: list[dict]) -> dict:
    """The chunks' force-error sums by reference phase, per controller (``evaluation.error_phases``)."""
    total = PhaseErrorAccumulator()
    for result in chunk_results:
        if result.get("error_phases"):
            total.merge(result["error_phases"])
    return total.to_dict()


def _onset_summary(chunk_results: list[dict], config: EvalConfig, control_rate_hz: float) -> dict | None:
    """The chunks' onset windows averaged into one curve per controller (``evaluation.onset``)."""
    if not config.onset_frames:
        return None
    total = OnsetAccumulator(*config.onset_frames)
    for result in chunk_results:
        if result.get("onset"):
            total.merge(result["onset"])
    return total.summary(control_rate_hz)


def format_table(results: dict) -> str:
    """One plain-text table: a row per controller (and the demonstrations' own safety figures).
    act.fing: fingers that ever touch; act.t-avg: fingers in contact, averaged over time."""
    header = (f"{'controller':<12} {'E_F (N)':>16} {'success':>9} {'over-F':>7} {'sev.miss':>8} "
              f"{'held':>6} {'act.fing':>8} {'act.t-avg':>9} {'sim fail':>8}")
    lines = [header, "-" * len(header)]
    for name, s in results["controllers"].items():
        e_f = f"{s['e_f_n']:.4f} ± {s['e_f_std_n']:.4f}" if s["completed"] > 1 else f"{s['e_f_n']:.4f}"
        lines.append(f"{name:<12} {e_f:>16} {s['force_safe_success']:>4}/{s['episodes']:<4} {s['over_force']:>7} "
                     f"{s['severe_missing_contact']:>8} {s['held']:>6} {s['mean_active_fingers']:>8.2f} "
                     f"{s.get('mean_active_fingers_time_avg', float('nan')):>9.2f} {s['sim_failed']:>8}")
    d = results["demonstration"]
    lines.append(f"{'(demo)':<12} {'—':>16} {d['force_safe_success']:>4}/{d['episodes']:<4} {d['over_force']:>7} "
                 f"{d['severe_missing_contact']:>8} {d.get('held', 0):>6} {d['mean_active_fingers']:>8.2f} "
                 f"{d.get('mean_active_fingers_time_avg', float('nan')):>9.2f} {'':>8}")
    for key in ("reforce_over_replay", "reforce_over_admittance"):
        if results.get(key) is not None:
            interval = results.get(f"{key}_ci95")
            spread = (f"  (95 % paired bootstrap over episodes: {interval[0]:.3f}–{interval[1]:.3f})"
                      if interval else "")
            lines.append(f"{key} = {results[key]:.3f}{spread}")
    if results.get("reforce_minus_admittance"):
        lines.append("reforce - admittance, episodes (95 % paired bootstrap): "
                     + format_count_differences(results["reforce_minus_admittance"]))
    return "\n".join(lines)


def format_count_differences(differences: dict) -> str:
    """'success +12 [+4, +20], over-F -30 [-41, -19], ...' from ``paired_count_differences``."""
    labels = {"force_safe_success": "success", "over_force": "over-F", "severe_missing_contact": "sev.miss",
              "held": "held"}
    parts = []
    for key, label in labels.items():
        row = differences.get(key)
        if row:
            low, high = row["ci95"]
            parts.append(f"{label} {row['difference']:+d} [{low:+.0f}, {high:+.0f}]")
    return ", ".join(parts)


def format_timing(results: dict) -> str:
    """One line: the workers' CPU seconds for preparing the chunks and per controller, with the share
    spent inside mj_step (the physics, which bounds how fast an evaluation can run)."""
    cpu, physics = results.get("worker_cpu_s", {}), results.get("worker_physics_s", {})
    parts = [f"prepare {cpu['prepare']:.1f} s"] if "prepare" in cpu else []
    for name in results["controllers"]:
        if name in cpu:
            share = f" (mj_step {100.0 * physics[name] / cpu[name]:.0f} %)" if physics.get(name) and cpu[name] > 0 else ""
            parts.append(f"{name} {cpu[name]:.1f} s{share}")
    return "workers' CPU: " + ", ".join(parts)


def write_json(results: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1, allow_nan=True))
    return path
