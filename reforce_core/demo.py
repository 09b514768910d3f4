"""``reforce make-bag`` and ``reforce demo``, and the scene file that travels with a reference bag.

Scene file (``scene.json`` next to a bag): everything the simulation driver
needs to re-create the demonstration's world, written from a generator
episode's ``params``: the object, the palm and object placement, the initial
joints (by name), when the object's support is released and how the palm is
lifted (s after the first joint command), the sensor model and seed, plus the
demonstration's instantaneous fingertip forces (N, 100 Hz) for the error metric.

``reforce make-bag --out bags/NAME`` generates one held-out-style episode,
computes the reference the tracker is trained for (q*, F*: the future-window
mean of up to 16 frames of the demonstration's q_cmd and measured force,
``evaluation.scenarios.future_mean_reference``), writes it as an mcap bag
with ``reforce_msgs_py.bags.write_reference_bag`` and the scene file beside it.

``reforce demo --out DIR`` runs the ROS 2 node graph (driver + reference
player + controller node) once per controller, each in its own process on its
own DDS domain (``python -m reforce_ros.graph_runner --sim-time``: the driver
publishes /clock, so a loaded machine slows the graph instead of
desynchronising it), then scores the
measured forces against the demonstration's. This module imports no ROS: the
graph runs in a child process and hands back an ``.npz`` recording.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from reforce_core.hand.spec import HandSpec, load_hand_spec

SCENE_FILE = "scene.json"
SCENE_FORMAT = "reforce-scene"
SCENE_VERSION = 1
DEFAULT_BAG_NAME = "cylinder_offset"
DEFAULT_EPISODE_INDEX = 45     # a test-split cylinder: all five fingers in contact, held through the lift
DEFAULT_EPISODE_SEED = 0
DEFAULT_PERTURBATION = "nominal"
REFERENCE_HORIZON_FRAMES = 16
DEMO_CONTROLLERS = ("reforce", "replay", "admittance")
DEMO_DOMAIN_BASE = 200         # the demo's own DDS domains 200-202 (ROS tests use 100-160, msgs tests 170+)
DEMO_START_DELAY_S = 1.5       # time for DDS discovery before the reference starts
DEMO_TAIL_S = 0.3
DEMO_WALL_CAP_FACTOR = 10.0    # a starved machine may run the graph this much slower than real time


# =================================================================== scene file
@dataclass(frozen=True)
class SceneDescription:
    """A simulation scene. Lengths m, angles rad, times s after the first joint command, forces N."""

    hand: str
    object: dict                       # ObjectParams.to_dict()
    palm_position_m: tuple[float, float, float]
    object_in_base_m: tuple[float, float, float]
    initial_joint_positions_rad: dict  # joint name -> rad
    release_support_after_s: float | None = None
    palm_lift_height_m: float = 0.0
    palm_lift_duration_s: float = 0.0
    sim_config: dict | None = None     # SimConfig.to_dict(); None: SimConfig()
    sensor_seed: int = 0
    control_rate_hz: float = 100.0
    demo_force_n: np.ndarray | None = None        # [T, F] sensor reading of the demonstration
    demo_force_true_n: np.ndarray | None = None   # [T, F] contact-solver force of the demonstration
    source: dict | None = None
    episode_params: dict | None = None

    # ---------------------------------------------------------------- builders
    def object_params(self):
        from reforce_core.sim.objects import ObjectParams

        return ObjectParams.from_dict(self.object)

    def placement(self):
        from reforce_core.sim.scene import ScenePlacement

        return ScenePlacement(tuple(self.palm_position_m), tuple(self.object_in_base_m))

    def simulation_config(self, control_rate_hz: float | None = None):
        """The SimConfig of the scene, optionally at another control rate (Hz)."""
        from dataclasses import replace

        from reforce_core.sim.hand_sim import SimConfig

        config = SimConfig.from_dict(self.sim_config) if self.sim_config else SimConfig()
        if control_rate_hz is not None and control_rate_hz != config.control_rate_hz:
            config = replace(config, control_rate_hz=float(control_rate_hz))
        return config

    def initial_q(self, spec: HandSpec) -> np.ndarray:
        """Initial joints [J] rad in spec order (a joint the file lacks starts at 0, clipped)."""
        unknown = set(self.initial_joint_positions_rad) - set(spec.joint_names)
        if unknown:
            raise ValueError(f"scene names joints the hand {spec.name} lacks: {', '.join(sorted(unknown))}")
        q = np.array([float(self.initial_joint_positions_rad.get(n, 0.0)) for n in spec.joint_names])
        return spec.clip(q)

    def build_sim(self, spec: HandSpec, control_rate_hz: float | None = None, sensor_seed: int | None = None):
        """A HandSim of this scene, reset to the initial joints."""
        from reforce_core.sim.hand_sim import HandSim

        sim = HandSim(spec, self.object_params(), self.placement(), self.simulation_config(control_rate_hz),
                      sensor_seed=self.sensor_seed if sensor_seed is None else sensor_seed)
        sim.reset(self.initial_q(spec))
        return sim

    def palm_lift_m(self, seconds_after_first_command: float) -> float:
        """Palm height above its home (m): minimum-jerk rise from the support release over the lift duration."""
        from reforce_core.evaluation.scenarios import min_jerk

        if self.release_support_after_s is None or self.palm_lift_height_m == 0.0:
            return 0.0
        elapsed = seconds_after_first_command - self.release_support_after_s
        if self.palm_lift_duration_s <= 0:
            return self.palm_lift_height_m if elapsed >= 0 else 0.0
        return float(self.palm_lift_height_m * min_jerk(np.asarray(elapsed / self.palm_lift_duration_s)))

    # -------------------------------------------------------------------- I/O
    def to_dict(self) -> dict:
        def rows(arr):
            return None if arr is None else [[round(float(v), 6) for v in row] for row in np.asarray(arr)]

        return {
            "format": SCENE_FORMAT, "version": SCENE_VERSION,
            "units": "lengths m, angles rad, times s after the first joint command, forces N",
            "hand": self.hand, "object": self.object,
            "palm_position_m": list(self.palm_position_m), "object_in_base_m": list(self.object_in_base_m),
            "initial_joint_positions_rad": dict(self.initial_joint_positions_rad),
            "release_support_after_s": self.release_support_after_s,
            "palm_lift": {"height_m": self.palm_lift_height_m, "duration_s": self.palm_lift_duration_s,
                          "starts": "at the support release"},
            "sim_config": self.sim_config, "sensor_seed": self.sensor_seed,
            "control_rate_hz": self.control_rate_hz,
            "demonstration": {"rate_hz": self.control_rate_hz, "force_n": rows(self.demo_force_n),
                              "force_true_n": rows(self.demo_force_true_n)},
            "source": self.source, "episode_params": self.episode_params,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "SceneDescription":
        if data.get("format") != SCENE_FORMAT:
            raise ValueError(f"not a ReForce scene file (format {data.get('format')!r}, expected {SCENE_FORMAT!r})")
        if int(data.get("version", 0)) > SCENE_VERSION:
            raise ValueError(f"scene file version {data['version']} is newer than this reader ({SCENE_VERSION})")
        demo = data.get("demonstration") or {}
        lift = data.get("palm_lift") or {}

        def arr(key):
            return None if demo.get(key) is None else np.asarray(demo[key], dtype=float)

        release = data.get("release_support_after_s")
        return cls(hand=data["hand"], object=dict(data["object"]), palm_position_m=tuple(data["palm_position_m"]),
                   object_in_base_m=tuple(data["object_in_base_m"]),
                   initial_joint_positions_rad=dict(data.get("initial_joint_positions_rad") or {}),
                   release_support_after_s=None if release is None else float(release),
                   palm_lift_height_m=float(lift.get("height_m", 0.0)),
                   palm_lift_duration_s=float(lift.get("duration_s", 0.0)),
                   sim_config=data.get("sim_config"), sensor_seed=int(data.get("sensor_seed", 0)),
                   control_rate_hz=float(data.get("control_rate_hz", 100.0)),
                   demo_force_n=arr("force_n"), demo_force_true_n=arr("force_true_n"),
                   source=data.get("source"), episode_params=data.get("episode_params"))

    def write(self, path: Path | str) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path


def load_scene(path: Path | str) -> SceneDescription:
    """Read a scene file; a bag directory means its ``scene.json``. Raises ValueError / FileNotFoundError."""
    path = Path(path)
    if path.is_dir():
        path = path / SCENE_FILE
    if not path.exists():
        raise FileNotFoundError(f"no scene file at {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"scene file {path} is not valid JSON: {err}") from None
    return SceneDescription.from_dict(data)


def scene_from_episode(record, spec: HandSpec, generator_config=None, source: dict | None = None) -> SceneDescription:
    """The scene of a generator episode (``EpisodeRecord``): its world, release time, lift and forces."""
    from reforce_core.data.generator import LIFT_DURATION_S, GeneratorConfig

    config = generator_config or GeneratorConfig()
    family = record.params["family"]
    plan = record.params["plan"]
    q0 = np.asarray(record.q_cmd[0], dtype=float)
    return SceneDescription(
        hand=spec.name, object=dict(family["object"]), palm_position_m=tuple(family["palm_position_m"]),
        object_in_base_m=tuple(family["object_in_base_m"]),
        initial_joint_positions_rad={n: float(v) for n, v in zip(spec.joint_names, q0)},
        release_support_after_s=float(plan["timeline_s"]["squeeze_end"]),
        palm_lift_height_m=float(plan["lift_height_m"]), palm_lift_duration_s=float(LIFT_DURATION_S),
        sim_config=config.sim_config.to_dict(), sensor_seed=int(record.params["sensor_seed"]),
        control_rate_hz=float(record.control_rate_hz),
        demo_force_n=np.asarray(record.force, dtype=float),
        demo_force_true_n=np.asarray(record.force_true, dtype=float),
        source=source, episode_params=record.params)


def scene_for_family(family: str, seed: int, spec: HandSpec) -> SceneDescription:
    """A scene with one object of ``family`` (drawn with ``seed``), fingers open, support never released."""
    from reforce_core.data.generator import GeneratorConfig, synthesise_family

    config = GeneratorConfig(object_families=(family,))
    grasp = synthesise_family(config, 0, seed, spec)
    return SceneDescription(
        hand=spec.name, object=grasp.obj.to_dict(), palm_position_m=tuple(grasp.placement.palm_position_m),
        object_in_base_m=tuple(grasp.placement.object_in_base_m),
        initial_joint_positions_rad={n: float(v) for n, v in zip(spec.joint_names, grasp.q_open)},
        sim_config=config.sim_config.to_dict(), sensor_seed=seed,
        source={"object_family": family, "seed": seed})


# =================================================================== make-bag
def make_bag(out: Path | str, episode_index: int = DEFAULT_EPISODE_INDEX, episode_seed: int = DEFAULT_EPISODE_SEED,
             perturbation: str = DEFAULT_PERTURBATION, storage: str = "mcap",
             spec: HandSpec | None = None) -> tuple[Path, SceneDescription, object]:
    """Generate episode (``episode_index``, ``episode_seed``), write its reference bag at ``out`` and the scene file.

    The reference and the world come from ``evaluation.scenarios.build_scenario`` under the
    perturbation family ``perturbation`` (drawn with ``suite_perturbation``): q*, F* are the
    future-window mean of up to 16 frames of the demonstration's q_cmd and measured force,
    with the perturbation applied (e.g. ``joint_offset``: a kinematic retargeting error on q*).
    Returns (bag path, scene, episode record). Refuses an existing ``out``.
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
    write_reference_bag(out, times, scenario.q_ref, scenario.force_ref, spec, storage=storage)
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
                                  args.storage)
    touched = np.max(record.force_true, axis=0) > 0.1
    fingers = [n for n, t in zip(load_hand_spec().finger_names, touched) if t]
    size_kb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1024
    print(f"wrote {out} ({record.n_steps} samples, {record.n_steps / record.control_rate_hz:.2f} s, "
          f"{scene.object['family']}, split {record.split}, contact: {', '.join(fingers)}, "
          f"held: {record.params['hold_result']['held']}, {size_kb:.0f} kB)")
    return 0


# =================================================================== demo
def default_bag() -> Path:
    from reforce_core.paths import bags_dir

    return bags_dir() / DEFAULT_BAG_NAME


def run_graph(bag: Path, controller: str, record_path: Path, domain_id: int, duration_s: float,
              checkpoint: str | None = None, log_path: Path | None = None, timeout_s: float = 120.0) -> Path:
    """Run ``reforce_ros.graph_runner`` in a child process on its own DDS domain; return its recording."""
    cmd = [sys.executable, "-m", "reforce_ros.graph_runner", "--bag", str(bag), "--controller", controller,
           "--sim-time", "--until-bag-end", f"{DEMO_TAIL_S}", "--duration", f"{duration_s:.3f}",
           "--start-delay", f"{DEMO_START_DELAY_S}", "--record", str(record_path)]
    if checkpoint:
        cmd += ["--checkpoint", str(checkpoint)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    with open(log_path or os.devnull, "w") as log:
        proc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, timeout=timeout_s)
    if proc.returncode != 0 or not record_path.exists():
        where = f"; see {log_path}" if log_path else ""
        raise RuntimeError(f"graph run for '{controller}' failed (exit {proc.returncode}){where}")
    return record_path


def aligned_measured_force(recording: dict, n_frames: int, rate_hz: float) -> np.ndarray:
    """[n_frames, F] N: the measured force at each demonstration frame time (zero-order hold).

    Frame k is at ``k / rate_hz`` s after the first reference message arrived
    (bag time 0); before the first force message the first one is used.
    """
    t_force = recording["force_t_s"] - float(recording["reference_start_s"])
    force = recording["force_n"]
    frame_t = np.arange(n_frames) / rate_hz
    index = np.clip(np.searchsorted(t_force, frame_t, side="right") - 1, 0, len(t_force) - 1)
    return force[index]


def score_recording(recording: dict, scene: SceneDescription) -> dict:
    """E_F (N) of one run against the demonstration's instantaneous measured force, per finger too."""
    from reforce_core.evaluation.metrics import force_tracking_error, per_finger_error

    reference = scene.demo_force_n
    measured = aligned_measured_force(recording, reference.shape[0], scene.control_rate_hz)
    return {"e_f_n": force_tracking_error(measured, reference),
            "per_finger_e_f_n": [float(v) for v in per_finger_error(measured, reference)],
            "measured": measured}


def write_force_plot(path: Path, scene: SceneDescription, measured: dict, spec: HandSpec, e_f: dict) -> Path:
    """Per-finger force curves: the demonstration's (reference) and each controller's measured force."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fingers = spec.finger_names
    times = np.arange(scene.demo_force_n.shape[0]) / scene.control_rate_hz
    figure = Figure(figsize=(10, 2.0 * len(fingers)))
    FigureCanvasAgg(figure)
    colours = {"reforce": "tab:red", "replay": "tab:blue", "admittance": "tab:green"}
    for i, finger in enumerate(fingers):
        axes = figure.add_subplot(len(fingers), 1, i + 1)
        axes.plot(times, scene.demo_force_n[:, i], color="black", linewidth=2, label="reference (demonstration)")
        for name, force in measured.items():
            axes.plot(times, force[:, i], color=colours.get(name), linewidth=1,
                      label=f"{name} (E_F {e_f[name]:.3f} N)")
        axes.set_ylabel(f"{finger} (N)")
        axes.grid(True, alpha=0.3)
        if i == 0:
            axes.legend(loc="upper right", fontsize=7)
    axes.set_xlabel("time since the reference started (s)")
    figure.suptitle("fingertip normal force: reference vs measured, ROS 2 graph on the shipped bag")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    return path


def run_demo(out: Path | str, bag: Path | str | None = None, controllers=DEMO_CONTROLLERS,
             checkpoint: str | None = None, domain_base: int = DEMO_DOMAIN_BASE, echo=print) -> dict:
    """Run the graph once per controller on ``bag``, score E_F, write ``summary.json`` and ``force_tracking.png``."""
    spec = load_hand_spec()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag = Path(bag) if bag else default_bag()
    scene = load_scene(bag)
    if scene.demo_force_n is None:
        raise ValueError(f"scene file of {bag} holds no demonstration force to score against")
    bag_length_s = (scene.demo_force_n.shape[0] - 1) / scene.control_rate_hz
    # The graph runs on simulation time and stops after the bag; this is only a wall-clock cap.
    duration = DEMO_WALL_CAP_FACTOR * (DEMO_START_DELAY_S + bag_length_s + DEMO_TAIL_S)
    results, measured = {}, {}
    for k, name in enumerate(controllers):
        started = time.perf_counter()
        recording_path = run_graph(bag, name, out / f"{name}_recording.npz", domain_base + k, duration,
                                   checkpoint=checkpoint if name == "reforce" else None,
                                   log_path=out / f"{name}_graph.log")
        with np.load(recording_path) as data:
            recording = {key: data[key] for key in data.files}
        score = score_recording(recording, scene)
        measured[name] = score.pop("measured")
        score["commands"] = int(recording["command_t_s"].size)
        score["wall_s"] = time.perf_counter() - started
        results[name] = score
        echo(f"  {name:<11s} E_F = {score['e_f_n']:.4f} N   ({score['commands']} commands, {score['wall_s']:.1f} s)")
    e_f = {name: r["e_f_n"] for name, r in results.items()}
    plot = write_force_plot(out / "force_tracking.png", scene, measured, spec, e_f)
    summary = {"bag": str(bag), "controllers": results, "plot": str(plot),
               "metric": "E_F = mean |F - F_ref| over time and fingertips (N); F: measured force on "
                         "/xhand/fingertip_force, F_ref: the demonstration's measured force at the same time"}
    if "reforce" in e_f:
        summary["ratios"] = {f"reforce/{n}": e_f["reforce"] / e_f[n] for n in e_f if n != "reforce" and e_f[n] > 0}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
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
    p.set_defaults(func=_make_bag_command)

    d = sub.add_parser("demo", help="run the ROS 2 graph with reforce, replay and admittance; print E_F and plot",
                       description="For each controller: driver + reference player (shipped bag) + controller node "
                                   "in one process on real rclpy/DDS (own domain id); prints the force-tracking "
                                   "error E_F of each and their ratios, writes DIR/force_tracking.png.")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--bag", default=None, help=f"reference bag with scene.json (default bags/{DEFAULT_BAG_NAME})")
    d.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    d.add_argument("--controllers", default=None, help="comma-separated subset of reforce,replay,admittance")
    d.set_defaults(func=_demo_command)
