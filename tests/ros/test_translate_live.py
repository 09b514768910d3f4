"""The offline translation and the live ROS graph (driver + reference player + controller node over Fast
DDS) give the same E_F on the shipped bag, within DDS timing, when the offline run takes the graph's
timing (a command lands one control period late: --command-delay-steps 1)."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.evaluation.force_tracking import score_recording
from reforce_core.sim.scene_file import load_scene
from reforce_ros.bag_pipeline import translate_bag
from reforce_ros.demo import default_bag, run_graph

DOMAIN_BASE = 159
SLOW_GRAPH = 0.25    # the graph at a quarter of real time: a loaded 2-core machine keeps its 100 Hz periods
# A command lands one or two periods late in the graph, depending on DDS timing; offline it is exactly one.
TOLERANCE_N = {"replay": 0.03, "reforce": 0.06}


@pytest.mark.parametrize("controller", ["replay", "reforce"])
def test_offline_translation_matches_the_live_graph(tmp_path, tracker_checkpoint, controller):
    bag = default_bag()
    scene = load_scene(bag)
    checkpoint = str(tracker_checkpoint) if controller == "reforce" else None
    recording_path = run_graph(bag, controller, tmp_path / "live.npz", DOMAIN_BASE + (controller == "reforce"),
                               120.0, checkpoint=checkpoint, log_path=tmp_path / "graph.log",
                               real_time_factor=SLOW_GRAPH, timeout_s=300)
    with np.load(recording_path) as data:
        live = score_recording({k: data[k] for k in data.files}, scene.demo_force_n, scene.control_rate_hz)["e_f_n"]
    offline = translate_bag(bag, tmp_path / "robot", controller, checkpoint=checkpoint, metric_force="measured",
                            command_delay_steps=1)["metrics"]["e_f"]
    assert abs(live - offline) < TOLERANCE_N[controller], f"live {live:.4f} N, offline {offline:.4f} N"
