"""Teleoperation end to end over Fast DDS, on its own domains, on simulation time, in lockstep.

Three processes: sim_driver, the human side (graph_runner --human-bag --no-controller) and the
controller. The shipped human bag (bags/cylinder_human: the held-out demonstration through the
synthetic operator) drives human_bag_player -> /manus/skeleton -> glove_node -> retarget_node, and its FSR
counts go as serial lines through a pseudo-terminal that fsr_node reads -> /human/fingertip_force
-> retarget_node -> (q*, F*) -> the controller -> sim_driver (a separate process). Both ReForce and
kinematic replay of the same retargeted reference close the hand onto the object with the operator's
force in F*, no command leaves the joint limits, and ReForce tracks the demonstration's force better
(lower E_F) than replay.

The comparison is deterministic enough to assert because nothing in the loop depends on the machine's
timing: the driver runs in lockstep (``lockstep:=true``: it holds the scene in its initial state until
the first command, then each simulation step waits for the command that answers the last measurement),
the controller is event-driven (``tick_on_force:=true``: one step per driver sample, stamped with it)
and takes a reference that arrives after its step into that step (``revise_on_reference:=true``), and
every node runs on the driver's /clock. The loop is then the offline closed loop's
(tests/bags/test_translate_human.py: ReForce 0.298 N, replay 0.420 N): 0.31-0.35 N against 0.43 N here
on 16 Dec, before the reference envelope. That ordering is fragile in the simulation itself: one command
period of delay, or one simulation step (hence sensor-noise draw) before the episode starts, makes
ReForce lose this grasp
(E_F 0.44 N offline), which is why the run without lockstep moved with the machine's load (ReForce
0.33-0.68 N, replay 0.42-0.61 N).
"""
from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import NodeProcess, Probe, Recorder, wait_until
from std_srvs.srv import Trigger

from reforce_core.evaluation.force_tracking import score_recording
from reforce_core.hand import load_hand_spec
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.human_bag_player_node import default_human_bag

DOMAINS = {"reforce": 142, "replay": 143}
# The simulation runs at a quarter of real time: seven processes' worth of nodes (the human side alone is
# four, with a retargeting solve per glove frame) share CI's two loaded cores, and on sim time a slower
# clock gives every node the CPU its control period needs instead of starving the chain.
REAL_TIME_FACTOR = 0.25
# What makes the run independent of the machine's timing (see the module docstring).
LOCKSTEP_DRIVER = {"lockstep": True, "lockstep_timeout_s": 5.0}
EVENT_DRIVEN_CONTROLLER = {"tick_on_force": True, "revise_on_reference": True}
# Each controller in its own process, as in the reference-bag closed-loop test.
CONTROLLERS = {"reforce": ("tracker_node", {}, []),
               "replay": ("graph_runner", {}, ["--controller", "replay", "--no-driver", "--no-player"])}


def run_teleop(controller: str, checkpoint, log_dir) -> tuple[dict, dict, str]:
    """Driver process + teleop process (player, glove_node, fsr_node, retarget_node, controller);
    returns (recording, exit codes, the teleop process's log tail)."""
    spec = load_hand_spec()
    bag = default_human_bag()
    domain = DOMAINS[controller]
    probe = Probe(domain, sim_time=True)
    recorder = Recorder(probe, spec)
    module, params, args = CONTROLLERS[controller]
    params = {**params, **EVENT_DRIVEN_CONTROLLER}
    if controller == "reforce":
        params = {**params, "checkpoint": str(checkpoint)}
    processes = []
    try:
        driver = NodeProcess("sim_driver_node", domain, log_dir, {"scene_file": str(bag), "publish_clock": True,
                                                                  "real_time_factor": REAL_TIME_FACTOR,
                                                                  **LOCKSTEP_DRIVER})
        control = NodeProcess(module, domain, log_dir, {**params, "use_sim_time": True}, args=args)
        # autostart:=false reaches the player only (no other node declares it): the test starts the bag.
        human_logs = log_dir / f"human_{controller}"
        human_logs.mkdir(exist_ok=True)
        teleop = NodeProcess("graph_runner", domain, human_logs, {"autostart": False},
                             args=["--human-bag", str(bag), "--no-controller", "--no-driver", "--sim-time"])
        processes += [driver, control, teleop]
        driver.wait_for_log("simulating")
        control.wait_for_log("controller at")
        teleop.wait_for_log("FSR serial device")
        wait_until(lambda: recorder.count("joints") > 20, 60, "joint states from the driver")
        for topic in (DEFAULT_TOPICS.xhand_joint_command, DEFAULT_TOPICS.reference_joint_states):
            wait_until(lambda t=topic: probe.node.count_publishers(t) > 0, 60, f"a publisher on {topic}")
        client = probe.node.create_client(Trigger, "/human_bag_player/start")
        assert client.wait_for_service(timeout_sec=60), teleop.output()[-3000:]
        client.call_async(Trigger.Request())
        teleop.wait_for_log("finished:", timeout_s=120)
        wait_until(lambda: recorder.count("command") > 0, 30, "commands")
        codes = {p.module: p.interrupt() for p in processes}
        recording = recorder.recording()
        recording["reference_force_n"] = recorder.arrays("reference_force")[1]
        return recording, codes, control.output()[-3000:] + teleop.output()[-3000:] + driver.output()[-2000:]
    finally:
        for p in processes:
            p.kill()
        probe.close()


@pytest.fixture(scope="module")
def runs(tracker_checkpoint, tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("teleop")
    return {name: run_teleop(name, tracker_checkpoint, log_dir) for name in DOMAINS}


def test_the_chain_runs_over_dds_and_commands_stay_in_limits(runs):
    spec = load_hand_spec()
    n_frames = load_scene(default_human_bag()).demo_force_n.shape[0]
    for name, (run, codes, log_tail) in runs.items():
        assert set(codes.values()) == {0}, (name, codes, log_tail)
        assert run["command_t_s"].size > 0.5 * n_frames, f"{name}: {run['command_t_s'].size} commands\n{log_tail}"
        command = run["command_rad"]
        assert np.all(np.isfinite(command))
        assert np.all(command >= spec.lower - 1e-9) and np.all(command <= spec.upper + 1e-9), name
        assert np.max(run["force_n"]) > 0.3, f"{name}: no contact\n{log_tail}"
        # The glove moved the hand: the retargeted reference closes the fingers.
        assert np.ptp(command, axis=0).max() > 0.1, name
        # fsr_node read the pty: the operator's force (only fsr_node publishes it) reached F*.
        assert np.max(run["reference_force_n"]) > 0.3, f"{name}: no human force in F*\n{log_tail}"


def test_reforce_tracks_the_operators_force_better_than_replay(runs):
    scene = load_scene(default_human_bag())
    e_f = {name: score_recording(run, scene.demo_force_n, scene.control_rate_hz)["e_f_n"]
           for name, (run, _, _) in runs.items()}
    print(f"teleop over DDS, lockstep: E_F {e_f}")
    assert e_f["reforce"] < e_f["replay"], (e_f, runs["reforce"][2][-3000:])
    for name, (_, _, log_tail) in runs.items():   # lockstep held: no step went ahead without its command
        assert "lockstep: no command" not in log_tail, f"{name}\n{log_tail}"
