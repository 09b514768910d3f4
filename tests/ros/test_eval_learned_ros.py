"""``reforce eval-learned-ros``: the learned-reference evaluation through the ROS graph (act_node with the
shipped models/act_paper_cup.pt -> replay_controller / admittance_node / tracker_node -> sim_driver_node in
lockstep, over Fast DDS on simulation time) gives the in-process run's figures within DDS timing, on one
paper-cup trial.

Seed 3's first world is one where the compositions differ (the policy alone crushes the cup with five
fingers, + admittance and + ReForce complete the grasp force-safe at different errors), so agreement is
not agreement on zeros.
"""
from __future__ import annotations

import json

import pytest

from reforce_ros.cli import main
from reforce_ros.learned_graph import COMPARED

DOMAIN = 216
SEED = 3
# With the driver in lockstep, the controller event-driven and act_node's phase clock restarted at the stamp of
# the first command (the driver sample it answers), the graph repeats the in-process rollout up to DDS timing
# inside a period: the policy's commanded history is the newest command on the wire at its query. Session 29,
# softened support release, five graph runs of ReForce: 0.0386-0.0387 N against 0.0396 N in process, and three
# runs of every composition: policy alone 0.091 (1 over-force) against 0.0936 N (1), admittance 0.0458-0.0460
# against 0.0461 N. Before the phase restart used the stamp it counted from the command's arrival, a period or two
# later in some runs, and the figures split into modes: ReForce 0.0311-0.0398 N, the policy alone 0.065 N without
# its over-force in half the runs. So every composition is now compared exactly on its counts and within 10 % on E_F.
E_F_RELATIVE_TOLERANCE = 0.1
TIME_AVG_FINGERS_TOLERANCE = 0.3
EXACT = ("force_safe_success", "over_force", "severe_missing_contact", "completed")


def test_eval_learned_through_the_graph_matches_in_process(tmp_path, tracker_checkpoint, capsys):
    out = tmp_path / "act_ros.json"
    assert main(["eval-learned-ros", "--task", "paper_cup", "--trials", "1", "--seed", str(SEED),
                 "--checkpoint", str(tracker_checkpoint), "--domain-id", str(DOMAIN), "--work-dir",
                 str(tmp_path / "work"), "--json", str(out)]) == 0
    assert "lockstep" in capsys.readouterr().out
    results = json.loads(out.read_text())
    assert results["lockstep"] and results["config"]["command_delay_steps"] == 0
    assert set(results["compositions"]) == {"reference", "admittance", "reforce"}
    for name, row in results["compositions"].items():
        ros, local = row["ros"], row["in_process"]
        assert set(ros) == set(COMPARED)
        for key in EXACT:
            assert ros[key] == local[key], (name, key, ros, local)
        assert abs(ros["mean_active_fingers"] - local["mean_active_fingers"]) <= 1, (name, ros, local)
        assert ros["e_f_n"] == pytest.approx(local["e_f_n"], rel=E_F_RELATIVE_TOLERANCE), (name, ros, local)
        assert abs(ros["mean_active_fingers_time_avg"] - local["mean_active_fingers_time_avg"]) \
            <= TIME_AVG_FINGERS_TOLERANCE, (name, ros, local)
    # Every ROS trial ran the whole nominal duration through the graph, with the policy queried at 10 Hz.
    for pair in results["pairs"]:
        assert pair["steps_ros"] == pair["steps_in_process"] > 200
    for outcome in results["ros_trials"]:
        assert not outcome["failed"] and outcome["act"]["queries"] >= outcome["steps"] // 10
    # The world differs between compositions: the comparison is not one of zeros.
    assert results["compositions"]["admittance"]["in_process"]["mean_active_fingers"] >= 3


def test_a_joint_offset_suite_is_refused_before_any_graph_runs(tmp_path):
    from reforce_core.evaluation.learned import LearnedEvalConfig
    from reforce_ros.learned_graph import evaluate_learned_via_ros

    config = LearnedEvalConfig(task="paper_cup", trials=1, suite="joint_offset", compositions=("reference",))
    with pytest.raises(ValueError, match="trial 0 of suite 'joint_offset' has a joint_offset perturbation"):
        evaluate_learned_via_ros(config, domain_id=DOMAIN, work_dir=tmp_path, echo=lambda *_: None)
    assert not list(tmp_path.iterdir())


def test_the_trial_scene_carries_the_softened_support_release_to_sim_driver_node(hand_spec):
    """The graph's driver softens the support as the in-process loop does: the trial's scene file says over how
    long (eval-learned's default, 10 control steps), and the driver's ScriptedHandSim takes that many periods."""
    from reforce_core.act.runtime import ACTReferencePolicy
    from reforce_core.evaluation.learned import DEFAULT_SUPPORT_RELEASE_STEPS, LearnedEvalConfig, trial_world
    from reforce_core.evaluation.tasks import task_spec
    from reforce_core.sim.episode_script import ScriptedHandSim
    from reforce_ros.learned_graph import trial_scene

    config = LearnedEvalConfig(task="tongs", trials=1, suite="nominal")
    assert config.support_release_steps == DEFAULT_SUPPORT_RELEASE_STEPS == 10
    task = task_spec("tongs")
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task="tongs", spec=hand_spec)
    world = trial_world(task, policy, 0, config.seed, config.suite, hand_spec)
    scene = trial_scene(world, hand_spec, "tongs", config.support_release_steps)
    assert scene.support_release_s == pytest.approx(10 * world.sim_config.control_dt_s)
    assert ScriptedHandSim(scene, hand_spec).release.steps == 10
    assert ScriptedHandSim(trial_scene(world, hand_spec, "tongs", 0), hand_spec).release.steps == 0


def test_the_slow_approach_runs_in_act_node_as_in_process(tmp_path, tracker_checkpoint):
    """act_node's slow approach (approach_rate_rad) shapes the reference in the graph as ACTRuntime does
    in process: on one tongs trial it holds fingers back on some steps in both runs, and the counts agree."""
    out = tmp_path / "approach_ros.json"
    assert main(["eval-learned-ros", "--task", "tongs", "--trials", "1", "--seed", str(SEED), "--compositions",
                 "reforce", "--approach-rate", "0.02", "--checkpoint", str(tracker_checkpoint), "--domain-id",
                 str(DOMAIN + 1), "--work-dir", str(tmp_path / "work"), "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["config"]["approach_rate_rad"] == 0.02
    (outcome,) = results["ros_trials"]
    assert not outcome["failed"] and outcome["act"]["approach_limited_steps"] > 0
    row = results["compositions"]["reforce"]
    for key in EXACT:
        assert row["ros"][key] == row["in_process"][key], (key, row)


def test_a_force_cap_preset_runs_in_the_controller_node_as_in_process(tmp_path, tracker_checkpoint, capsys):
    """``--cap-preset tongs`` gives tracker_node the preset's cap parameters and act_node its slow approach: the
    graph's trial agrees with the in-process one, which runs the same LiveLoopConfig."""
    out = tmp_path / "preset_ros.json"
    assert main(["eval-learned-ros", "--task", "tongs", "--trials", "1", "--seed", str(SEED), "--compositions",
                 "reforce", "--cap-preset", "tongs", "--checkpoint", str(tracker_checkpoint), "--domain-id",
                 str(DOMAIN + 2), "--work-dir", str(tmp_path / "work"), "--json", str(out)]) == 0
    assert "stall lead limit 0.08 rad" in capsys.readouterr().out
    results = json.loads(out.read_text())
    config = results["config"]
    assert (config["force_cap_n"], config["cap_anti_windup"], config["cap_stall_lead_rad"],
            config["approach_rate_rad"]) == (2.5, True, 0.08, 0.01)
    (outcome,) = results["ros_trials"]
    assert not outcome["failed"] and outcome["act"]["approach_limited_steps"] > 0
    row = results["compositions"]["reforce"]
    for key in EXACT:
        assert row["ros"][key] == row["in_process"][key], (key, row)
    assert row["ros"]["e_f_n"] == pytest.approx(row["in_process"]["e_f_n"], rel=E_F_RELATIVE_TOLERANCE)
