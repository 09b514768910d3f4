"""`reforce demo`'s teleoperation path for one controller: the human bag through glove_node, fsr_node (on a
pty) and retarget_node in graph_runner's child process; scored, summarised and plotted as teleop_*."""
from __future__ import annotations

import json

from reforce_core.hand import load_hand_spec
from reforce_core.sim.scene_file import load_scene
from reforce_ros.demo import default_human_bag, run_demo

DOMAIN = 144


def test_teleop_demo_runs_the_chain_and_scores_it(tmp_path):
    bag = default_human_bag()
    run_demo(tmp_path, bag, controllers=("replay",), domain_base=DOMAIN, echo=lambda *_: None, human=True,
             real_time_factor=0.25)
    written = json.loads((tmp_path / "teleop_summary.json").read_text())
    assert written["path"] == "teleoperation" and written["controllers"].keys() == {"replay"}
    replay = written["controllers"]["replay"]
    n_frames = load_scene(bag).demo_force_n.shape[0]
    assert replay["commands"] > 0.5 * n_frames
    assert len(replay["per_finger_e_f_n"]) == load_hand_spec().n_fingers
    # The operator's force came through the FSR pty and its calibration: F* follows the demonstration's
    # force to within the FSRs' hysteresis and noise (the fit's residual is about 0.1 N).
    assert 0 < written["human_reference_error_n"] < 0.2
    assert (tmp_path / "teleop_force_tracking.png").stat().st_size > 1000
    assert not (tmp_path / "summary.json").exists()      # the reference-bag path's files are apart
