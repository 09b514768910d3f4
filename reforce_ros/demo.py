"""``reforce make-bag`` and ``reforce demo``: reference bags and the ROS 2 graph as the main job.

The scene file written beside each bag (``scene.json``: the world the sim
driver re-creates and the demonstration's forces) is
``reforce_core.sim.scene_file``.

``reforce make-bag --out bags/NAME`` generates one held-out-style episode,
computes the reference the tracker is trained for (q*, F*: the future-window
mean of up to 16 frames of the demonstration's q_cmd and measured force,
``evaluation.scenarios.future_mean_reference``), writes it as an mcap bag
with ``reforce_msgs_py.bags.write_reference_bag`` and the scene file beside it.

``reforce demo --out DIR`` runs the ROS 2 node graph (driver + reference
player + controller node) once per controller, each in its own process on its
own DDS domain (``python -m reforce_ros.graph_runner --sim-time``: the driver
publishes /clock, so a loaded machine slows the graph instead of
desynchronising it; in lockstep, ``LOCKSTEP_PARAMETERS``, so the figures repeat and match offline
``reforce translate``), then scores the
measured forces against the demonstration's (``reforce_core.evaluation.force_tracking``). It lives in reforce_ros because
it writes bags through the wire contract and runs the nodes; it imports no
rclpy itself: the graph runs in a child process and hands back an ``.npz``
recording.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from reforce_core.data.scenes import scene_from_episode
from reforce_core.evaluation.force_tracking import (
    DEFAULT_PLOT_TITLE,
    aligned_force,
    error_ratios,
    plot_force_tracking,
    score_recording,
)
from reforce_core.hand.spec import HandSpec, load_hand_spec
from reforce_core.paths import DEFAULT_BAG_NAME, default_bag
from reforce_core.sim.scene_file import SCENE_FILE, SceneDescription, load_scene
from reforce_ros.lockstep import LOCKSTEP_PARAMETERS, PLAYER_LOCKSTEP_PARAMETERS, parameter_args

DEFAULT_EPISODE_INDEX = 45     # a test-split cylinder: all five fingers in contact, held through the lift
DEFAULT_EPISODE_SEED = 0
DEFAULT_PERTURBATION = "nominal"
REFERENCE_HORIZON_FRAMES = 16
DEMO_CONTROLLERS = ("reforce", "replay", "admittance")
DEMO_DOMAIN_BASE = 200         # the demo's own DDS domains 200-202 (ROS tests use 100-160, msgs tests 170+)
DEMO_START_DELAY_S = 1.5       # time for DDS discovery before the reference starts
DEMO_TAIL_S = 0.3
DEMO_WALL_CAP_FACTOR = 10.0    # a starved machine may run the graph this much slower than real time
DEFAULT_HUMAN_BAG_NAME = "cylinder_human"   # make-human-bag of the same held-out episode 45
TELEOP_DOMAIN_BASE = 203       # the teleoperation runs' domains 203-205
HUMAN_REFERENCE_LABEL = "F* from the glove FSRs"
TELEOP_REAL_TIME_FACTOR = 0.5
TELEOP_PLOT_TITLE = "teleoperation (human bag -> glove, FSR pty, retarget nodes): force vs the demonstration's"


# =================================================================== make-bag
def make_bag(out: Path | str, episode_index: int = DEFAULT_EPISODE_INDEX, episode_seed: int = DEFAULT_EPISODE_SEED,
             perturbation: str = DEFAULT_PERTURBATION, storage: str = "mcap",
             spec: HandSpec | None = None, start_ns: int | None = None) -> tuple[Path, SceneDescription, object]:
    """Generate episode (``episode_index``, ``episode_seed``), write its reference bag at ``out`` and the scene file.

    The reference and the world come from ``evaluation.scenarios.build_scenario`` under the
    perturbation family ``perturbation`` (drawn with ``suite_perturbation``): q*, F* are the
    future-window mean of up to 16 frames of the demonstration's q_cmd and measured force,
    with the perturbation applied (e.g. ``joint_offset``: a kinematic retargeting error on q*).
    The bag starts at ``start_ns`` (ns since the epoch; default: now), and every JointState
    header stamp equals its record time. Returns (bag path, scene, episode record). Refuses an
    existing ``out``.
    """
    from reforce_core.data.generator import GeneratorConfig, generate_episode
    from reforce_core.evaluation.scenarios import build_scenario, suite_perturbation
    from reforce_msgs_py.bags import write_reference_bag

    spec = spec or load_hand_spec()
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose a new bag directory")
    config = GeneratorConfig()
    record = generate_episode(config, episode_index, episode_seed, spec)
    if record.failed:
        raise ValueError(f"episode {episode_index} (seed {episode_seed}) diverged: {record.failure_reason}")
    drawn = suite_perturbation(perturbation, episode_index, episode_seed, spec.n_fingers)
    scenario = build_scenario(record, drawn, config.sim_config, spec, horizon_frames=REFERENCE_HORIZON_FRAMES,
                              metric_force="measured", seed=episode_seed)
    times = np.arange(scenario.n_steps) / scenario.control_rate_hz
    write_reference_bag(out, times, scenario.q_ref, scenario.force_ref, spec, storage=storage, start_ns=start_ns)
    source = {"generator": "reforce_core.data.generator", "generator_config": "GeneratorConfig()",
              "episode_index": int(episode_index), "base_seed": int(episode_seed), "split": record.split,
              "perturbation": drawn.to_dict(),
              "reference": f"future-window mean of up to {REFERENCE_HORIZON_FRAMES} frames of q_cmd and force "
                           "(evaluation.scenarios.build_scenario)", "bag_storage": storage}
    scene = scene_from_episode(record, spec, config, source)
    # The scenario may change the world (object_shift, stiffness, sensor): the driver simulates that one.
    scene = replace(scene, object=scenario.obj.to_dict(), palm_position_m=tuple(scenario.placement.palm_position_m),
                    object_in_base_m=tuple(scenario.placement.object_in_base_m),
                    sim_config=scenario.sim_config.to_dict(), sensor_seed=int(scenario.sensor_seed))
    scene.write(out / SCENE_FILE)
    return out, scene, record


def _make_bag_command(args) -> int:
    out, scene, record = make_bag(args.out, args.episode_index, args.episode_seed, args.perturbation,
                                  args.storage, start_ns=args.start_ns)
    touched = np.max(record.force_true, axis=0) > 0.1
    fingers = [n for n, t in zip(load_hand_spec().finger_names, touched) if t]
    size_kb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1024
    print(f"wrote {out} ({record.n_steps} samples, {record.n_steps / record.control_rate_hz:.2f} s, "
          f"{scene.object['family']}, split {record.split}, contact: {', '.join(fingers)}, "
          f"held: {record.params['hold_result']['held']}, {size_kb:.0f} kB)")
    return 0


# =================================================================== demo
def default_human_bag() -> Path:
    from reforce_core.paths import bags_dir

    return bags_dir() / DEFAULT_HUMAN_BAG_NAME



def run_graph(bag: Path, controller: str, record_path: Path, domain_id: int, duration_s: float,
              checkpoint: str | None = None, log_path: Path | None = None, timeout_s: float = 120.0,
              human: bool = False, real_time_factor: float = 1.0, lockstep: bool = True) -> Path:
    """Run ``reforce_ros.graph_runner`` in a child process on its own DDS domain; return its recording.

    ``human``: ``bag`` is a human bag, played through the teleoperation chain (``--human-bag``).
    ``lockstep``: run with ``LOCKSTEP_PARAMETERS`` (default; False: the free-running timers)."""
    cmd = [sys.executable, "-m", "reforce_ros.graph_runner", "--human-bag" if human else "--bag", str(bag),
           "--controller", controller,
           "--sim-time", "--until-bag-end", f"{DEMO_TAIL_S}", "--duration", f"{duration_s:.3f}",
           "--start-delay", f"{DEMO_START_DELAY_S}", "--record", str(record_path),
           "--real-time-factor", f"{real_time_factor:g}"]
    if checkpoint:
        cmd += ["--checkpoint", str(checkpoint)]
    if lockstep:
        # A reference bag's player runs on the driver's clock: each sample waits for its own instant's reference.
        cmd += ["--ros-args", *parameter_args(LOCKSTEP_PARAMETERS if human else PLAYER_LOCKSTEP_PARAMETERS)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    with open(log_path or os.devnull, "w") as log:
        proc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, timeout=timeout_s)
    if proc.returncode != 0 or not record_path.exists():
        where = f"; see {log_path}" if log_path else ""
        raise RuntimeError(f"graph run for '{controller}' failed (exit {proc.returncode}){where}")
    return record_path


def run_demo(out: Path | str, bag: Path | str | None = None, controllers=DEMO_CONTROLLERS,
             checkpoint: str | None = None, domain_base: int = DEMO_DOMAIN_BASE, echo=print,
             human: bool = False, real_time_factor: float = 1.0) -> dict:
    """Run the graph once per controller on ``bag``, score E_F, write ``summary.json`` and ``force_tracking.png``.

    ``human``: ``bag`` is a human bag driving the teleoperation chain (glove_node, fsr_node on a
    pty, retarget_node); files are then ``teleop_*`` and the summary ``teleop_summary.json``."""
    spec = load_hand_spec()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag = Path(bag) if bag else default_bag()
    scene = load_scene(bag)
    if scene.demo_force_n is None:
        raise ValueError(f"scene file of {bag} holds no demonstration force to score against")
    bag_length_s = (scene.demo_force_n.shape[0] - 1) / scene.control_rate_hz
    # The graph runs on simulation time and stops after the bag; this is only a wall-clock cap.
    duration = DEMO_WALL_CAP_FACTOR * (DEMO_START_DELAY_S + bag_length_s + DEMO_TAIL_S) / real_time_factor
    results, measured = {}, {}
    prefix = "teleop_" if human else ""
    human_reference = None
    for k, name in enumerate(controllers):
        started = time.perf_counter()
        recording_path = run_graph(bag, name, out / f"{prefix}{name}_recording.npz", domain_base + k, duration,
                                   checkpoint=checkpoint if name == "reforce" else None,
                                   log_path=out / f"{prefix}{name}_graph.log", human=human,
                                   real_time_factor=real_time_factor, timeout_s=max(120.0, 2 * duration))
        with np.load(recording_path) as data:
            recording = {key: data[key] for key in data.files}
        score = score_recording(recording, scene.demo_force_n, scene.control_rate_hz)
        if human and human_reference is None and recording.get("reference_force_n", np.zeros(0)).size:
            human_reference = aligned_force(recording["reference_force_t_s"], recording["reference_force_n"],
                                            float(recording["reference_start_s"]), scene.demo_force_n.shape[0],
                                            scene.control_rate_hz)
        measured[name] = score.pop("measured")
        score["commands"] = int(recording["command_t_s"].size)
        score["wall_s"] = time.perf_counter() - started
        results[name] = score
        echo(f"  {name:<11s} E_F = {score['e_f_n']:.4f} N   ({score['commands']} commands, {score['wall_s']:.1f} s)")
    e_f = {name: r["e_f_n"] for name, r in results.items()}
    curves, errors = dict(measured), dict(e_f)
    if human_reference is not None:   # the operator's force as retarget_node passed it on (F*), for comparison
        curves[HUMAN_REFERENCE_LABEL] = human_reference
        errors[HUMAN_REFERENCE_LABEL] = float(np.mean(np.abs(human_reference - scene.demo_force_n)))
    plot = plot_force_tracking(out / f"{prefix}force_tracking.png", scene.demo_force_n, scene.control_rate_hz,
                               curves, errors, spec.finger_names, title=TELEOP_PLOT_TITLE if human else
                               DEFAULT_PLOT_TITLE,
                               styles={HUMAN_REFERENCE_LABEL: {"color": "grey", "linestyle": "--"}})
    summary = {"bag": str(bag), "path": "teleoperation" if human else "reference bag", "controllers": results,
               "plot": str(plot),
               "metric": "E_F = mean |F - F_ref| over time and fingertips (N); F: measured force on "
                         "/xhand/fingertip_force, F_ref: the demonstration's measured force at the same time"}
    if human_reference is not None:
        summary["human_reference_error_n"] = errors[HUMAN_REFERENCE_LABEL]
    if "reforce" in e_f:
        summary["ratios"] = error_ratios(e_f, "reforce")
    (out / f"{prefix}summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _demo_command(args) -> int:
    from reforce_core.controllers.registry import default_checkpoint_path

    checkpoint = args.checkpoint
    controllers = tuple(args.controllers.split(",")) if args.controllers else DEMO_CONTROLLERS
    if "reforce" in controllers and not checkpoint and not default_checkpoint_path().exists():
        raise FileNotFoundError(f"the ReForce checkpoint {default_checkpoint_path()} is not there yet; "
                                "pass --checkpoint RUN/tracker.pt (reforce train) or --controllers replay,admittance")
    bag = Path(args.bag) if args.bag else default_bag()
    print(f"ReForce demo: ROS 2 graph (sim_driver + reference_player + controller) on {bag}")
    summary = run_demo(args.out, bag, controllers, checkpoint)
    rows = summary["controllers"]
    print()
    print(f"{'controller':<12s}{'E_F (N)':>10s}   " + "  ".join(f"{f:>7s}" for f in load_hand_spec().finger_names))
    for name, r in rows.items():
        print(f"{name:<12s}{r['e_f_n']:>10.4f}   " + "  ".join(f"{v:7.3f}" for v in r["per_finger_e_f_n"]))
    for label, ratio in summary.get("ratios", {}).items():
        print(f"E_F ratio {label}: {ratio:.3f}")
    print(f"plot: {summary['plot']}\nsummary: {Path(args.out) / 'summary.json'}")
    human_bag = Path(args.human_bag) if args.human_bag else default_human_bag()
    if args.no_teleop or not human_bag.exists():
        if not args.no_teleop:
            print(f"teleoperation skipped: no human bag at {human_bag} (reforce make-human-bag --out {human_bag})")
        return 0
    print(f"\nTeleoperation: human bag {human_bag} -> human_bag_player (glove skeleton, FSR lines on a pty) -> "
          "glove_node, fsr_node -> retarget_node -> controller -> sim_driver")
    teleop = run_demo(args.out, human_bag, controllers, checkpoint, domain_base=TELEOP_DOMAIN_BASE, human=True,
                      real_time_factor=args.teleop_real_time_factor)
    print()
    print(f"{'path':<20s}{'controller':<12s}{'E_F (N)':>10s}")
    for path, result in (("reference bag", summary), ("teleoperation", teleop)):
        for name, r in result["controllers"].items():
            print(f"{path:<20s}{name:<12s}{r['e_f_n']:>10.4f}")
    for label, ratio in teleop.get("ratios", {}).items():
        print(f"teleoperation E_F ratio {label}: {ratio:.3f}")
    print(f"plot: {teleop['plot']}\nsummary: {Path(args.out) / 'teleop_summary.json'}")
    return 0


def register(sub) -> None:
    from reforce_core.evaluation.scenarios import SUITES

    p = sub.add_parser("make-bag", help="write a reference bag (q*, F*) and its scene file from a generated episode",
                       description="Generate one episode, compute the tracker's future-window reference and write "
                                   "it as a rosbag2 bag (mcap) with scene.json (world, timing, demonstration force).")
    p.add_argument("--out", required=True, help="new bag directory, e.g. bags/cylinder_grasp")
    p.add_argument("--episode-seed", type=int, default=DEFAULT_EPISODE_SEED,
                   help=f"generator base seed (default {DEFAULT_EPISODE_SEED})")
    p.add_argument("--episode-index", type=int, default=DEFAULT_EPISODE_INDEX,
                   help=f"episode index; its family decides the split (default {DEFAULT_EPISODE_INDEX}, test split)")
    p.add_argument("--perturbation", default=DEFAULT_PERTURBATION, choices=SUITES,
                   help="perturbation of evaluation.scenarios applied to the reference / world "
                        f"(default {DEFAULT_PERTURBATION}; joint_offset = a kinematic retargeting error on q*)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="rosbag2 storage (default mcap)")
    p.add_argument("--start-ns", type=int, default=None,
                   help="record time of the first sample, ns since the epoch (default: now)")
    p.set_defaults(func=_make_bag_command)

    d = sub.add_parser("demo", help="run the ROS 2 graph with reforce, replay and admittance; print E_F and plot",
                       description="For each controller: driver + reference player (shipped bag) + controller node "
                                   "in one process on real rclpy/DDS (own domain id); prints the force-tracking "
                                   "error E_F of each and their ratios, writes DIR/force_tracking.png.")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--bag", default=None, help=f"reference bag with scene.json (default bags/{DEFAULT_BAG_NAME})")
    d.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    d.add_argument("--controllers", default=None, help="comma-separated subset of reforce,replay,admittance")
    d.add_argument("--human-bag", default=None,
                   help=f"human bag for the teleoperation runs (default bags/{DEFAULT_HUMAN_BAG_NAME})")
    d.add_argument("--no-teleop", action="store_true", help="skip the teleoperation runs")
    d.add_argument("--teleop-real-time-factor", type=float, default=TELEOP_REAL_TIME_FACTOR,
                   help="simulated s per wall s of the teleoperation runs (default "
                        f"{TELEOP_REAL_TIME_FACTOR:g}: its seven nodes share one process, so the simulation runs "
                        "slower than real time and every node keeps its period on a 2-core machine)")
    d.set_defaults(func=_demo_command)
