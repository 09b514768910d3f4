"""``reforce translate-live``: the offline translation of a bag run again live through the ROS graph, recorded by
recorder_node, and the two paths' figures side by side.

    reforce translate-live bags/cylinder_human --out runs/live_check --controller reforce

1. ``reforce translate`` of the bag (``bag_pipeline.translate_bag``) with the graph's timing and E_F on the
   measured force, into ``OUT/offline``: in lockstep (below) that is the evaluation's own timing
   (``command_delay_steps=0``); with the driver on its timer a command lands about one period late
   (``command_delay_steps=1``).
   That robot bag holds the reference the rollout tracked (for a human bag: its retargeted q*, F*) and the
   scene, so it is what the live graph plays.
2. On its own DDS domain: ``recorder_node`` (simulation time) records the robot and reference topics into
   ``OUT/live``, and ``graph_runner --sim-time`` runs ``sim_driver_node`` (the scene), ``reference_player_node``
   (the reference of ``OUT/offline``) and the controller node (tracker / admittance / replay) until the
   reference has been played; then the recorder is stopped with SIGINT, which closes the bag. The driver holds its
   first step and the player its playback until the controller and the recorder have both matched their topics
   (``--min-subscribers 2``), so the bag has the run from its start on a machine where discovery is slow. By default the
   graph runs in lockstep: the driver steps only once the command answering its last measurement arrived
   (``sim_driver_node lockstep:=true``; the controller steps on each driver sample and redoes the step for a
   later reference: ``tick_on_force``, ``revise_on_reference``), so the run does not depend on the machine's
   timing and repeats to 1e-4 N; the driver holds the scene still until the first command, so the episode
   starts as the offline rollout does.
3. The live bag is scored as the offline rollout is: the measured force, as-of sampled on the control clock
   from the first reference message, against the same F_ref (the scene's demonstration force, held past its
   end) over the same number of steps. ``OUT/translate_live.json`` holds both figures and their difference.

Without lockstep (``lockstep=False``: the driver steps on its timer, as a real hand does) the two differ by
DDS timing: a command lands zero, one or two periods after the reading it answers, depending on when
messages arrive; offline it is exactly one. The module imports no rclpy: the nodes run in child processes.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from reforce_core.evaluation.force_tracking import score_recording
from reforce_core.hand.spec import HandSpec, load_hand_spec
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.bags import read_robot_streams
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.bag_pipeline import TRANSLATION_FILE, translate_bag
from reforce_ros.lockstep import PLAYER_LOCKSTEP_PARAMETERS, parameter_args

LIVE_FILE = "translate_live.json"
START_DELAY_S = 1.5        # simulated s between the first /clock and the reference's start: DDS discovery
TAIL_S = 0.3               # simulated s the graph runs on after the reference's last message
RECORDER_READY = "recording"   # recorder_node's log line once its subscriptions exist
MIN_SUBSCRIBERS = 2        # the controller and the recorder: the simulation and the playback wait for both to match
LOCKSTEP_ROS_ARGS = parameter_args(PLAYER_LOCKSTEP_PARAMETERS)
"""Parameters every node of the graph gets in lockstep (the driver and the controller declare them)."""
LIVE_TOPICS = (DEFAULT_TOPICS.xhand_joint_states, DEFAULT_TOPICS.xhand_fingertip_force,
               DEFAULT_TOPICS.xhand_joint_command, DEFAULT_TOPICS.reference_joint_states,
               DEFAULT_TOPICS.reference_fingertip_force)


def ros_child_env(domain_id: int) -> dict:
    """The environment of a node process on DDS domain ``domain_id``, discovery on this host only."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(int(domain_id)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def metric_reference(scene, steps: int) -> np.ndarray:
    """[steps, F] N: the F_ref the offline rollout scores E_F on the measured force against (the scene's
    demonstration sensor force, its last frame held past its end)."""
    demo = np.asarray(scene.demo_force_n, dtype=float)
    return demo[np.minimum(np.arange(int(steps)), demo.shape[0] - 1)]


def score_live_bag(bag, reference_force_n: np.ndarray, rate_hz: float, spec: HandSpec | None = None) -> dict:
    """E_F (N) of a recorded robot bag: /xhand/fingertip_force (log times) as-of sampled at the control rate
    from the first reference joint state, against ``reference_force_n`` [T, F] N; with message counts."""
    spec = spec or load_hand_spec()
    streams, _ = read_robot_streams(bag, spec, roles=("force", "q_ref", "q_cmd"), required=("force", "q_ref", "q_cmd"))
    force, reference = streams["force"].sorted(), streams["q_ref"].sorted()
    start_ns = int(reference.times_ns[0])
    if int(force.times_ns[0]) > start_ns:
        raise BagError(f"bag {bag}: the first force message comes after the reference started (the recorder "
                       f"missed the start of the run)")
    recording = {"force_t_s": (force.times_ns - start_ns) / 1e9, "force_n": force.values,
                 "reference_start_s": 0.0}
    score = score_recording(recording, reference_force_n, rate_hz)
    score.pop("measured")
    score.update(messages={"force": len(force), "reference": len(reference), "command": len(streams["q_cmd"])})
    return score


def _stop(proc: subprocess.Popen, timeout_s: float = 30.0) -> int:
    """SIGINT (the recorder closes its bag), then wait; SIGKILL only if it does not end."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def _wait_for_line(path: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text():
            return
        if proc.poll() is not None:
            raise RuntimeError(f"recorder_node exited ({proc.returncode}) before it was ready; see {path}")
        time.sleep(0.1)
    raise RuntimeError(f"recorder_node was not ready within {timeout_s:.0f} s; see {path}")


def run_live(reference_bag: Path, live_bag: Path, controller: str, domain_id: int, *, checkpoint: str | None = None,
             real_time_factor: float = 1.0, timeout_s: float = 600.0, log_dir: Path | None = None,
             extra_ros_args: tuple[str, ...] = ()) -> Path:
    """Record ``graph_runner --bag reference_bag`` (sim time) with recorder_node into ``live_bag``; returns it.

    Both run as child processes on ``domain_id``; ``extra_ros_args`` go to the graph's ``--ros-args``
    (e.g. ``-p lockstep:=true`` for a driver that has it)."""
    log_dir = Path(log_dir or live_bag.parent)
    env = ros_child_env(domain_id)
    topics = "[" + ",".join(f"'{t}'" for t in LIVE_TOPICS) + "]"
    recorder_log = log_dir / "recorder.log"
    graph_log = log_dir / "graph.log"
    with open(recorder_log, "w") as rlog:
        recorder = subprocess.Popen([sys.executable, "-m", "reforce_ros.recorder_node", "--ros-args",
                                     "-p", f"out:={live_bag}", "-p", f"topics:={topics}", "-p", "use_sim_time:=true"],
                                    env=env, stdout=rlog, stderr=subprocess.STDOUT)
    try:
        _wait_for_line(recorder_log, RECORDER_READY, recorder, 60.0)
        cmd = [sys.executable, "-m", "reforce_ros.graph_runner", "--bag", str(reference_bag), "--controller", controller,
               "--sim-time", "--until-bag-end", f"{TAIL_S}", "--start-delay", f"{START_DELAY_S}",
               "--min-subscribers", f"{MIN_SUBSCRIBERS}",
               "--real-time-factor", f"{real_time_factor:g}", "--duration", f"{timeout_s:.0f}"]
        if checkpoint:
            cmd += ["--checkpoint", str(checkpoint)]
        if extra_ros_args:
            cmd += ["--ros-args", *extra_ros_args]
        with open(graph_log, "w") as glog:
            graph = subprocess.run(cmd, env=env, stdout=glog, stderr=subprocess.STDOUT, timeout=timeout_s + 60)
        if graph.returncode != 0:
            raise RuntimeError(f"the graph for '{controller}' failed (exit {graph.returncode}); see {graph_log}")
    finally:
        status = _stop(recorder)
    if status != 0 or not (live_bag / "metadata.yaml").exists():
        raise RuntimeError(f"recorder_node did not close its bag (exit {status}); see {recorder_log}")
    return live_bag


def translate_live(bag, out, controller: str, *, domain_id: int, checkpoint: str | None = None,
                   real_time_factor: float = 1.0, timeout_s: float = 600.0, spec: HandSpec | None = None,
                   lockstep: bool = True, extra_ros_args: tuple[str, ...] = ()) -> dict:
    """The offline and the live translation of ``bag`` with ``controller`` (module docstring); the comparison,
    also written to ``OUT/translate_live.json``. ``OUT`` is a new folder or one this command wrote."""
    spec = spec or load_hand_spec()
    out = Path(out)
    if out.exists():
        if not (out / LIVE_FILE).exists() and any(out.iterdir()):
            raise FileExistsError(f"{out} exists and is not a translate-live folder (no {LIVE_FILE}); refusing "
                                  f"to replace it")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    delay = 0 if lockstep else 1
    offline = translate_bag(bag, out / "offline", controller, checkpoint=checkpoint, metric_force="measured",
                            command_delay_steps=delay, spec=spec)
    if offline["metrics"]["failed"]:
        raise RuntimeError(f"the offline translation of {bag} failed: {offline['metrics']['failure_reason']}")
    scene = load_scene(out / "offline")
    if scene.demo_force_n is None:
        raise ValueError(f"the scene of {bag} holds no demonstration force to score against")
    live_bag = run_live(out / "offline", out / "live", controller, domain_id, checkpoint=checkpoint,
                        real_time_factor=real_time_factor, timeout_s=timeout_s, log_dir=out,
                        extra_ros_args=(*(LOCKSTEP_ROS_ARGS if lockstep else ()), *extra_ros_args))
    live = score_live_bag(live_bag, metric_reference(scene, offline["steps"]), scene.control_rate_hz, spec)
    e_f_offline = float(offline["metrics"]["e_f"])
    result = {"bag": str(bag), "controller": controller, "steps": offline["steps"],
              "control_rate_hz": scene.control_rate_hz, "real_time_factor": real_time_factor,
              "lockstep": bool(lockstep), "command_delay_steps": delay,
              "e_f_live_n": live["e_f_n"], "e_f_offline_n": e_f_offline,
              "difference_n": live["e_f_n"] - e_f_offline,
              "per_finger_e_f_live_n": live["per_finger_e_f_n"],
              "per_finger_e_f_offline_n": offline["metrics"]["per_finger_e_f"],
              "live_messages": live["messages"], "offline_bag": str(out / "offline"),
              "offline_translation": str(out / "offline" / TRANSLATION_FILE), "live_bag": str(live_bag),
              "metric": "E_F = mean |F - F_ref| over control steps and fingertips (N), F the measured (sensor) "
                        "force, F_ref the scene's demonstration sensor force"}
    (out / LIVE_FILE).write_text(json.dumps(result, indent=1) + "\n")
    return result
