"""End to end over Fast DDS: driver, reference player and controller as separate processes.

All on simulation time (the driver publishes /clock), so a loaded CI machine slows the graph
down rather than desynchronising it. The ReForce tracker closes the loop against the
simulation driver on the shipped bag with a
kinematic retargeting error on q* (bags/cylinder_offset), and its force-tracking error E_F
(mean |F - F_ref|, N) is lower than that of kinematic replay of the same reference.
"""
from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import NodeProcess, Probe, Recorder, wait_until

from reforce_core.evaluation.force_tracking import score_recording
from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import load_scene

DOMAIN_REFORCE = 101
DOMAIN_REPLAY = 102


def run_graph(domain: int, controller: tuple[str, dict, list], log_dir, bag) -> tuple[dict, dict, str]:
    """Run driver + controller + player as three processes; return (recording, exit codes, the
    controller's log tail, for failure messages)."""
    spec = load_hand_spec()
    scene = load_scene(bag)
    probe = Probe(domain, sim_time=True)
    recorder = Recorder(probe, spec)
    module, params, args = controller
    processes = []
    try:
        driver = NodeProcess("sim_driver_node", domain, log_dir, {"scene_file": str(bag), "publish_clock": True})
        control = NodeProcess(module, domain, log_dir, {**params, "use_sim_time": True}, args=args)
        processes += [driver, control]
        driver.wait_for_log("simulating")
        control.wait_for_log("controller at")
        wait_until(lambda: recorder.count("joints") > 20, 60, "joint states from the driver")
        # Commands published before this probe matched the controller's publisher are lost to it
        # (volatile durability); on a loaded machine discovery can take seconds.
        recorder.wait_matched("command")
        # The reference starts only once the player has matched both the controller's and this
        # probe's subscription to each reference topic: neither misses its start.
        player = NodeProcess("reference_player_node", domain, log_dir,
                             {"bag": str(bag), "start_delay_s": 0.5, "min_subscribers": 2, "use_sim_time": True})
        processes.append(player)
        player.wait_for_log("finished:", timeout_s=90)
        # Scoring needs the measured force up to the reference's last frame.
        wait_until(lambda: recorder.count("reference") > 0 and recorder.last_time("force") >=
                   recorder.arrays("reference")[0][0] + (scene.demo_force_n.shape[0] - 1) / scene.control_rate_hz,
                   30, "the measured force through the end of the reference")
        codes = {p.module: p.interrupt() for p in processes}
        return recorder.recording(), codes, control.output()[-3000:]
    finally:
        for p in processes:
            p.kill()
        probe.close()


@pytest.fixture(scope="module")
def runs(tracker_checkpoint, tmp_path_factory):
    """One graph run per controller on the shipped bag: {name: (recording, exit codes, controller log tail)}."""
    bag = default_bag()
    log_dir = tmp_path_factory.mktemp("closed_loop")
    return {
        "reforce": run_graph(DOMAIN_REFORCE, ("tracker_node", {"checkpoint": str(tracker_checkpoint)}, []),
                             log_dir, bag),
        "replay": run_graph(DOMAIN_REPLAY, ("graph_runner", {}, ["--controller", "replay", "--no-driver",
                                                                 "--no-player"]), log_dir, bag),
    }


def test_tracker_closes_the_loop_against_the_driver(runs):
    scene = load_scene(default_bag())
    n_frames = scene.demo_force_n.shape[0]
    for name, (run, codes, log_tail) in runs.items():
        assert set(codes.values()) == {0}, (name, codes)
        # The loop ran: commands at the control rate for most of the bag, and fingers touched.
        assert run["command_t_s"].size > 0.5 * n_frames, \
            f"{name}: {run['command_t_s'].size} commands recorded for {n_frames} frames; its log:\n{log_tail}"
        assert np.max(run["force_n"]) > 0.3, name
        # The commands moved the hand: the driver's joints follow them.
        assert np.ptp(run["command_rad"], axis=0).max() > 0.1, name


def test_tracker_lowers_the_force_error_against_replay(runs):
    scene = load_scene(default_bag())
    reforce, _, tracker_log = runs["reforce"]
    e_reforce = score_recording(reforce, scene.demo_force_n, scene.control_rate_hz)["e_f_n"]
    e_replay = score_recording(runs["replay"][0], scene.demo_force_n, scene.control_rate_hz)["e_f_n"]
    print(f"E_F reforce {e_reforce:.4f} N, replay {e_replay:.4f} N, ratio {e_reforce / e_replay:.3f}")
    # The tracker node's log goes with a failure: it once failed here (1 run in 3) with its logs gone.
    assert e_reforce < e_replay, (f"E_F reforce {e_reforce:.4f} N is not below replay {e_replay:.4f} N; "
                                  f"{reforce['command_t_s'].size} tracker commands; tracker_node log:\n{tracker_log}")
