"""The learned-reference evaluation (``reforce eval-learned``, paper Table 2) through the ROS graph.

    reforce eval-learned-ros --task paper_cup --trials 2 --json runs/act_ros.json

Each (trial, composition) runs in its own process on its own DDS domain, on simulation time:
``sim_driver_node`` (the trial's world as a scene file: object, placement, initial joints, sensor seed,
support release at the hold start and the palm lift), ``act_node`` (the task's ACT policy, history from the
commands) and the composition's controller node (``replay_controller`` for the policy alone,
``admittance_node``, ``tracker_node``), all unchanged, talking over Fast DDS: act_node -> controller ->
sim_driver_node -> back. The trial starts at the driver's first joint command and lasts the policy's nominal
duration, as in the in-process run (``reforce_core.evaluation.learned.run_trial``).

The figures need what the topics do not carry (the contact solver's force, the object's and the tongs'
item's poses): a ``GroundTruthTap`` wraps the driver's simulation in this process and, before each step
after the first command, reads the same rows the in-process run reads, with F* the newest reference force
on the wire. ``learned.score_trial`` then scores both runs alike. In lockstep act_node restarts its phase
clock at the first command (``phase_from_first_command``), when the held scene starts stepping, as the
in-process run's phase starts at its first step; before that fix the phase started at the first joint
state, a startup-dependent few periods early, and the open-loop policy's E_F moved by up to 20 %. The
figures still differ by DDS timing (the commanded history is the newest command on the wire at a query).

The joint-offset perturbation adds a retargeting error to q* inside the in-process loop; act_node has no
such input, so trials whose perturbation is a joint offset are refused (use a suite without it, e.g. the
default ``nominal`` here).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float32MultiArray

from reforce_core.act.runtime import ACTReferencePolicy
from reforce_core.data.generator import LIFT_DURATION_S
from reforce_core.evaluation.learned import (
    COMPOSITIONS,
    LearnedEvalConfig,
    TrialWorld,
    evaluate_learned,
    score_trial,
    summarize_composition,
    trial_rows,
    trial_world,
)
from reforce_core.evaluation.tasks import TaskParts, task_spec
from reforce_core.force_cap_presets import node_cap_parameters
from reforce_core.hand import HandSpec, load_hand_spec
from reforce_core.sim.scene_file import SCENE_FILE, SceneDescription
from reforce_msgs_py.conversions import force_msg_to_array
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.act_node import ACTNode
from reforce_ros.common import main_guard, run_nodes
from reforce_ros.controller_node import ControllerNode
from reforce_ros.lockstep import LOCKSTEP_REFERENCE_WAIT_S
from reforce_ros.sim_driver_node import SimDriverNode
from reforce_ros.translate_live import ros_child_env

DEFAULT_SUITE = "nominal"
DEFAULT_DOMAIN_ID = 216
COMPARED = ("force_safe_success", "e_f_n", "over_force", "severe_missing_contact", "mean_active_fingers",
            "mean_active_fingers_time_avg", "completed")
"""Table 2 figures put side by side, ROS graph against in-process."""


def trial_scene(world: TrialWorld, spec: HandSpec, task: str, support_release_steps: int = 0) -> SceneDescription:
    """The trial's world as the scene file sim_driver_node simulates: object, placement, initial joints, sim
    config, sensor seed, support release at the hold start (softened over ``support_release_steps`` control
    periods) and the palm lift (times after the first command)."""
    return SceneDescription(
        hand=spec.name, object=world.obj.to_dict(), palm_position_m=tuple(map(float, world.placement.palm_position_m)),
        object_in_base_m=tuple(map(float, world.placement.object_in_base_m)),
        initial_joint_positions_rad={n: float(q) for n, q in zip(spec.joint_names, world.q_initial)},
        release_support_after_s=float(world.timeline_s["squeeze_end"]),
        support_release_s=int(support_release_steps) * world.sim_config.control_dt_s,
        palm_lift_height_m=float(world.lift_height_m),
        palm_lift_duration_s=LIFT_DURATION_S, sim_config=world.sim_config.to_dict(), sensor_seed=int(world.sensor_seed),
        control_rate_hz=float(world.sim_config.control_rate_hz),
        source={"task": task, "trial": world.trial, "perturbation": world.perturbation.family})


class ReferenceForceProbe(Node):
    """The newest F* (N) on the reference topic, as the controller node receives it."""

    def __init__(self, spec: HandSpec, **kwargs):
        super().__init__("reference_force_probe", **kwargs)
        self.spec, self.latest = spec, None
        self.create_subscription(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force, self._on, sensor_qos())

    def _on(self, msg) -> None:
        try:
            self.latest = force_msg_to_array(msg, self.spec)
        except MessageRejected:
            pass


class GroundTruthTap:
    """Wraps a driver's ``ScriptedHandSim`` (every attribute passes through): before each step after the first
    command it reads the trial's rows (``learned.trial_rows``: joints, sensor and solver forces, palm, object and
    item poses, the held command, F* from ``reference_force()``) until ``n_steps`` are filled."""

    def __init__(self, hand, n_steps: int, spec: HandSpec, reference_force):
        self._hand, self.n_steps, self._reference_force = hand, int(n_steps), reference_force
        self.rows = trial_rows(self.n_steps, spec)
        self._parts = TaskParts(hand.sim)
        self.steps = 0
        self.failure: str | None = None

    def __getattr__(self, name):
        return getattr(self._hand, name)

    @property
    def done(self) -> bool:
        return self.steps >= self.n_steps or self.failure is not None

    def step(self):
        recording = self._hand.script.first_command_s is not None and not self.done
        if recording:
            t, rows, sim = self.steps, self.rows, self._hand.sim
            sim.read_into(rows["q_obs"][t], rows["force"][t], rows["force_true"][t], rows["palm_pose"][t],
                          rows["object_pose"][t])
            rows["item"][t] = self._parts.item_position()
            rows["q_cmd"][t] = self._hand.q_cmd
            force_ref = self._reference_force()
            if force_ref is not None:
                rows["force_ref"][t] = force_ref
            self.steps += 1
        tick = self._hand.step()
        if recording and tick.failure is not None:
            self.failure = tick.failure
        return tick


def check_graph_trial(world: TrialWorld, config: LearnedEvalConfig) -> None:
    """Refuse (ValueError, one line) a trial the graph cannot run as the in-process loop does."""
    if np.any(world.joint_offset):
        raise ValueError(f"trial {world.trial} of suite {config.suite!r} has a joint_offset perturbation, which "
                         f"act_node cannot add to q*; pick a suite without it (e.g. nominal)")


def run_graph_trial(config: LearnedEvalConfig, trial: int, composition: str, real_time_factor: float = 1.0,
                    args: list[str] | None = None, lockstep: bool = False) -> dict:
    """One composition on one trial world through the ROS graph in this process (rclpy on $ROS_DOMAIN_ID).

    ``lockstep``: the driver steps only once the command answering its last measurement arrived
    (``lockstep:=true``), the controller steps on each driver sample and redoes the step when a newer
    reference comes (``tick_on_force``, ``revise_on_reference``): the in-process loop's timing."""
    spec = load_hand_spec()
    task = task_spec(config.task)
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=task.name, spec=spec)
    world = trial_world(task, policy, trial, config.seed, config.suite, spec)
    check_graph_trial(world, config)
    workdir = Path(tempfile.mkdtemp(prefix="reforce_learned_graph_"))
    scene_path = workdir / SCENE_FILE
    trial_scene(world, spec, task.name, config.support_release_steps).write(scene_path)
    sim_time = [Parameter("use_sim_time", value=True)]
    nodes: dict = {}

    def build():
        nodes["probe"] = ReferenceForceProbe(spec, parameter_overrides=sim_time)
        act_params = [Parameter("task", value=task.name), Parameter("checkpoint", value=str(config.act_checkpoint_path)),
                      Parameter("query_rate_hz", value=float(config.query_rate_hz)),
                      Parameter("recency", value=float(config.recency)),
                      Parameter("approach_rate_rad", value=float(config.approach_rate_rad)),
                      Parameter("approach_force_n", value=float(config.approach_force_n)),
                      Parameter("approach_preview_steps", value=int(config.approach_preview_steps)),
                      Parameter("approach_contact_closure_rad",
                                value=[float(v) for v in config.approach_contact_closure_rad]
                                or [0.0] * spec.n_fingers),
                      Parameter("history_source", value=config.history_source), *sim_time]
        if lockstep:   # the driver holds the scene until its first command: count the phase from there, and give
            # each sample its reference with the command answering the sample before it in the history
            act_params += [Parameter("phase_from_first_command", value=True), Parameter("tick_on_sample", value=True)]
        # In lockstep each chunk is in at the step it was asked for, as in the in-process evaluation; in real
        # time the query runs on act_node's worker thread (its default) and joins a tick or two later.
        act_params.append(Parameter("background_query", value=not lockstep))
        nodes["act"] = ACTNode(parameter_overrides=act_params)
        # The controller node runs the config's force cap (none without one) from its own parameters.
        controller_params = list(sim_time) + [Parameter(name, value=value)
                                              for name, value in node_cap_parameters(config).items()]
        if lockstep:
            controller_params += [Parameter("tick_on_force", value=True), Parameter("revise_on_reference", value=True),
                                  Parameter("reference_wait_s", value=LOCKSTEP_REFERENCE_WAIT_S)]
        if COMPOSITIONS[composition] == "reforce" and config.reforce_checkpoint:
            controller_params.append(Parameter("checkpoint", value=str(config.reforce_checkpoint)))
        nodes["controller"] = ControllerNode(COMPOSITIONS[composition], parameter_overrides=controller_params)
        driver = SimDriverNode(parameter_overrides=[Parameter("scene_file", value=str(scene_path)),
                                                    Parameter("publish_clock", value=True),
                                                    Parameter("lockstep", value=bool(lockstep)),
                                                    Parameter("real_time_factor", value=float(real_time_factor))])
        nodes["tap"] = driver.hand = GroundTruthTap(driver.hand, world.n_steps, spec, lambda: nodes["probe"].latest)
        nodes["driver"] = driver
        return [nodes["probe"], nodes["act"], nodes["controller"], driver]

    status = run_nodes(build, args or ["learned_graph"], should_stop=lambda: "tap" in nodes and nodes["tap"].done,
                       spin_period_s=0.02)
    if status != 0 or "tap" not in nodes:
        raise RuntimeError(f"the graph of trial {trial} ({composition}) did not run (exit {status})")
    tap = nodes["tap"]
    if tap.steps < tap.n_steps and tap.failure is None:
        raise RuntimeError(f"the graph of trial {trial} ({composition}) stopped after {tap.steps} of "
                           f"{tap.n_steps} steps")
    return score_trial(tap.rows, world, composition, task, tap.steps, tap.failure, nodes["act"].runtime.stats())


def _trial_command(config: LearnedEvalConfig, trial: int, composition: str, out: Path,
                   real_time_factor: float, lockstep: bool) -> list[str]:
    return [sys.executable, "-m", "reforce_ros.learned_graph", "--config", json.dumps(config.to_dict()),
            "--trial", str(trial), "--composition", composition, "--out", str(out),
            "--real-time-factor", f"{real_time_factor:g}", *(["--lockstep"] if lockstep else [])]


def evaluate_learned_via_ros(config: LearnedEvalConfig, domain_id: int = DEFAULT_DOMAIN_ID,
                             real_time_factor: float = 0.5, timeout_s: float = 600.0, work_dir=None,
                             echo=print, lockstep: bool = True) -> dict:
    """Every (trial, composition) of ``config`` through the ROS graph, each in a child process on
    ``domain_id``, and the same trials in process (``evaluate_learned``); both Table 2 rows and the
    per-trial pairs. JSON-ready.

    ``lockstep`` (default): the graph runs in lockstep (``run_graph_trial``), repeatable run to run, against
    ``reforce eval-learned`` as it runs (its own timing, ``command_delay_steps=0``); without it the driver
    steps on its timer and the in-process run takes one period of command latency (``command_delay_steps=1``)."""
    config = replace(config, command_delay_steps=0 if lockstep else 1)
    spec, task = load_hand_spec(), task_spec(config.task)
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=task.name, spec=spec)
    for trial in range(config.trials):
        check_graph_trial(trial_world(task, policy, trial, config.seed, config.suite, spec), config)
    work_dir = Path(work_dir or tempfile.mkdtemp(prefix="reforce_eval_learned_ros_"))
    work_dir.mkdir(parents=True, exist_ok=True)
    env = ros_child_env(domain_id)
    outcomes = []
    for trial in range(config.trials):
        for composition in config.compositions:
            out = work_dir / f"trial{trial}_{composition}.json"
            log = work_dir / f"trial{trial}_{composition}.log"
            with open(log, "w") as handle:
                proc = subprocess.run(_trial_command(config, trial, composition, out, real_time_factor, lockstep),
                                      env=env,
                                      stdout=handle, stderr=subprocess.STDOUT, timeout=timeout_s)
            if proc.returncode != 0 or not out.exists():
                raise RuntimeError(f"trial {trial} ({composition}) through the ROS graph failed (exit "
                                   f"{proc.returncode}); see {log}")
            outcome = json.loads(out.read_text())
            outcomes.append(outcome)
            echo(f"  trial {trial} {composition:<10s} ROS graph: E_F {outcome.get('e_f', float('nan')):.4f} N, "
                 f"success {outcome['success']}")
    in_process = evaluate_learned(config, progress=False)
    ros_rows = {name: summarize_composition([o for o in outcomes if o["composition"] == name], config.seed)
                for name in config.compositions}
    pairs = []
    for o in outcomes:
        twin = next(t for t in in_process["trials"] if t["trial"] == o["trial"] and t["composition"] == o["composition"])
        pairs.append({"trial": o["trial"], "composition": o["composition"],
                      **{f"{k}_{side}": row.get(k) for k in ("steps", "e_f", "success", "over_force", "severe_missing",
                                                             "active_fingers", "active_fingers_time_avg", "completed")
                         for side, row in (("ros", o), ("in_process", twin))}})
    return {"task": config.task, "config": config.to_dict(), "domain_id": domain_id,
            "real_time_factor": real_time_factor, "lockstep": bool(lockstep),
            "compositions": {name: {"ros": {k: ros_rows[name][k] for k in COMPARED},
                                    "in_process": {k: in_process["compositions"][name][k] for k in COMPARED}}
                             for name in config.compositions},
            "pairs": pairs, "ros_trials": outcomes}


def format_comparison(results: dict) -> str:
    """One line per composition and figure: ROS graph | in process."""
    lines = [f"{'composition':<11s} {'figure':<30s} {'ROS graph':>10s} {'in process':>11s}"]
    for name, row in results["compositions"].items():
        for key in COMPARED:
            ros, local = row["ros"][key], row["in_process"][key]
            lines.append(f"{name:<11s} {key:<30s} {ros:>10.4g} {local:>11.4g}")
    return "\n".join(lines)


@main_guard
def main(args: list[str] | None = None) -> int:
    """One trial in this process (what ``evaluate_learned_via_ros`` starts): writes its outcome JSON."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog="learned_graph", description="one eval-learned trial through the ROS graph")
    parser.add_argument("--config", required=True, help="LearnedEvalConfig as JSON")
    parser.add_argument("--trial", type=int, required=True)
    parser.add_argument("--composition", choices=tuple(COMPOSITIONS), required=True)
    parser.add_argument("--out", required=True, help="outcome JSON to write")
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    parser.add_argument("--lockstep", action="store_true", help="driver lockstep, event-driven controller")
    opts = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    data = json.loads(opts.config)
    config = LearnedEvalConfig(**{**data, "compositions": tuple(data["compositions"])})
    outcome = run_graph_trial(config, opts.trial, opts.composition, opts.real_time_factor, argv, opts.lockstep)
    Path(opts.out).write_text(json.dumps(outcome, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    raise SystemExit(main())
