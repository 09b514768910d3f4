"""A task's force-cap preset loads into the nodes with --params-file, after each node's own file.

tracker_node gets the tongs preset on top of config/tracker.yaml (which has no cap) and its live loop runs the
preset's cap: the startup log describes the cap ``LiveLoopConfig`` builds from the same file in process, as
``reforce eval-learned --cap-preset tongs`` does. act_node, started with the same file, runs its slow approach.
"""
from __future__ import annotations

from ros_helpers import REPO, NodeProcess

from reforce_core.act.approach import ApproachLimitConfig
from reforce_core.force_cap_presets import APPROACH_PARAMETERS, load_force_cap_preset, preset_path
from reforce_core.hand import load_hand_spec
from reforce_core.live_loop import LiveLoopConfig

DOMAIN = 163


def test_the_tongs_preset_reaches_the_tracker_and_act_node(tracker_checkpoint, tmp_path):
    spec = load_hand_spec()
    preset = load_force_cap_preset("tongs", spec.n_fingers)
    expected_cap = LiveLoopConfig(**preset.cap).describe_cap()
    preset_file = str(preset_path("tongs"))
    tracker = NodeProcess("tracker_node", DOMAIN, tmp_path, {"checkpoint": str(tracker_checkpoint)},
                          ros_args=["--params-file", str(REPO / "config" / "tracker.yaml"),
                                    "--params-file", preset_file])
    act = NodeProcess("act_node", DOMAIN, tmp_path, {"task": "tongs"},
                      ros_args=["--params-file", str(REPO / "config" / "act_server.yaml"),
                                "--params-file", preset_file])
    try:
        tracker.wait_for_log("controller at")
        act.wait_for_log("ACT reference server")
        assert tracker.interrupt() == 0 and act.interrupt() == 0
    finally:
        tracker.kill()
        act.kill()
    assert f"force cap {expected_cap})" in tracker.stderr()
    assert "stall lead limit 0.08 rad" in expected_cap and "anti-windup" in expected_cap
    assert "look-ahead 2 ticks (rises from above 0.1 N)" in expected_cap   # cap_lookahead_from_n reaches the node
    approach = ApproachLimitConfig(**{APPROACH_PARAMETERS[k]: v for k, v in preset.approach.items()})
    assert f"{approach.describe(spec.finger_names)}, nominal duration" in act.stderr()
    assert preset.approach["approach_rate_rad"] > 0
    assert "Traceback" not in tracker.stderr() + act.stderr()


def test_the_cup_preset_reaches_the_admittance_node(tmp_path):
    """The cup's preset on admittance_node: its whole-hand lead gate and back-off lag limit are in the node's loop."""
    spec = load_hand_spec()
    preset = load_force_cap_preset("paper_cup", spec.n_fingers)
    expected_cap = LiveLoopConfig(**preset.cap).describe_cap()
    admittance = NodeProcess("admittance_node", DOMAIN, tmp_path, {},
                             ros_args=["--params-file", str(REPO / "config" / "admittance.yaml"),
                                       "--params-file", str(preset_path("paper_cup"))])
    try:
        admittance.wait_for_log("controller at")
        assert admittance.interrupt() == 0
    finally:
        admittance.kill()
    assert f"force cap {expected_cap})" in admittance.stderr()
    assert "at most 0.03 rad behind the observed joints" in expected_cap and "whole hand" in expected_cap
    assert "Traceback" not in admittance.stderr()
