"""`reforce demo` end to end for one controller: graph_runner in a child process (sim time, stops after
the bag), the recording scored against the demonstration, summary.json and the plot written."""
from __future__ import annotations

import json

import numpy as np

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import load_scene
from reforce_ros.demo import run_demo

DOMAIN = 108


def test_demo_runs_the_graph_and_scores_it(tmp_path):
    summary = run_demo(tmp_path, controllers=("replay",), domain_base=DOMAIN, echo=lambda *_: None)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["controllers"].keys() == {"replay"}
    replay = written["controllers"]["replay"]
    n_frames = load_scene(default_bag()).demo_force_n.shape[0]
    # The whole bag was played to the controller (the player waits for it) and it commanded throughout.
    assert replay["commands"] > 0.5 * n_frames
    assert replay["e_f_n"] > 0 and len(replay["per_finger_e_f_n"]) == load_hand_spec().n_fingers
    assert np.isclose(np.mean(replay["per_finger_e_f_n"]), replay["e_f_n"])
    assert (tmp_path / "force_tracking.png").stat().st_size > 1000
    assert summary["controllers"]["replay"]["e_f_n"] == replay["e_f_n"]
    assert "ratios" not in written   # no reforce run, no ratio
