"""``reforce eval-learned-ros``: the learned-reference evaluation through the ROS graph (act_node with the
shipped models/act_paper_cup.pt -> replay_controller / admittance_node / tracker_node -> sim_driver_node, over
Fast DDS on simulation time) gives the in-process run's figures within DDS timing, on one paper-cup trial.

Seed 3's first world is one where the compositions differ (+ admittance completes the grasp with all five
fingers, + ReForce touches with two, the policy alone with none), so agreement is not agreement on zeros.
"""
from __future__ import annotations

import json

import pytest

from reforce_ros.cli import main
from reforce_ros.learned_graph import COMPARED

DOMAIN = 216
SEED = 3
# DDS timing: the ACT phase clock starts a period or two before the first command and a command may land a
# period late, so contact starts a step or so apart; E_F and the time-averaged contact count move a little.
E_F_TOLERANCE_N = 0.01
TIME_AVG_FINGERS_TOLERANCE = 0.3
EXACT = ("force_safe_success", "over_force", "severe_missing_contact", "completed")


def test_eval_learned_through_the_graph_matches_in_process(tmp_path, tracker_checkpoint, capsys):
    out = tmp_path / "act_ros.json"
    assert main(["eval-learned-ros", "--task", "paper_cup", "--trials", "1", "--seed", str(SEED),
                 "--checkpoint", str(tracker_checkpoint), "--domain-id", str(DOMAIN), "--work-dir",
                 str(tmp_path / "work"), "--json", str(out)]) == 0
    assert "ROS graph" in capsys.readouterr().out
    results = json.loads(out.read_text())
    assert set(results["compositions"]) == {"reference", "admittance", "reforce"}
    for name, row in results["compositions"].items():
        ros, local = row["ros"], row["in_process"]
        assert set(ros) == set(COMPARED)
        for key in EXACT:
            assert ros[key] == local[key], (name, key, ros, local)
        assert ros["e_f_n"] == pytest.approx(local["e_f_n"], abs=E_F_TOLERANCE_N), (name, ros, local)
        assert abs(ros["mean_active_fingers"] - local["mean_active_fingers"]) <= 1, (name, ros, local)
        assert abs(ros["mean_active_fingers_time_avg"] - local["mean_active_fingers_time_avg"]) \
            <= TIME_AVG_FINGERS_TOLERANCE, (name, ros, local)
    # Every ROS trial ran the whole nominal duration through the graph, with the policy queried at 10 Hz.
    for pair in results["pairs"]:
        assert pair["steps_ros"] == pair["steps_in_process"] > 200
    for outcome in results["ros_trials"]:
        assert not outcome["failed"] and outcome["act"]["queries"] >= outcome["steps"] // 10
    # The world differs between compositions: the comparison is not one of zeros.
    assert results["compositions"]["admittance"]["in_process"]["mean_active_fingers"] >= 3


def test_a_joint_offset_suite_is_refused(tmp_path):
    from reforce_core.evaluation.learned import LearnedEvalConfig
    from reforce_ros.learned_graph import evaluate_learned_via_ros

    config = LearnedEvalConfig(task="paper_cup", trials=1, suite="joint_offset", compositions=("reference",))
    with pytest.raises(RuntimeError, match="failed"):
        evaluate_learned_via_ros(config, domain_id=DOMAIN + 1, work_dir=tmp_path, echo=lambda *_: None)
    assert "joint_offset" in (tmp_path / "trial0_reference.log").read_text()
