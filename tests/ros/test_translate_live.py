"""The offline translation and the live ROS graph (driver + reference player + controller node over Fast
DDS) give the same E_F on the shipped bag. The live graph runs as ``reforce demo`` runs it, in lockstep
(``reforce_ros.demo.LOCKSTEP_PARAMETERS``: the driver holds the scene until the first command and waits
for each step's command; the controller steps once per driver sample and takes a later reference into
that step), which is the offline run's own timing (--command-delay-steps 0)."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.evaluation.force_tracking import score_recording
from reforce_core.sim.scene_file import load_scene
from reforce_ros.bag_pipeline import translate_bag
from reforce_ros.demo import default_bag, run_graph

DOMAIN_BASE = 159
SLOW_GRAPH = 0.25    # the graph at a quarter of real time: a loaded 2-core machine keeps its 100 Hz periods
# What is left between the two: the scoring's alignment on the first reference's arrival, and the
# reference's own timing on /clock (16 Dec: replay 1.863 vs 1.852 N, reforce 0.256 vs 0.241 N).
TOLERANCE_N = {"replay": 0.03, "reforce": 0.03}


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
                            command_delay_steps=0)["metrics"]["e_f"]
    assert abs(live - offline) < TOLERANCE_N[controller], f"live {live:.4f} N, offline {offline:.4f} N"
