"""scripts/first_touch_events.py: finger-level over-force events that agree with reforce eval's counts."""
import json

from reforce_core.evaluation.evaluate import EvalConfig, evaluate


def test_the_events_agree_with_the_evaluations_counts(load_script, eval_dataset, tmp_path):
    script = load_script("first_touch_events")
    config = EvalConfig(data=str(eval_dataset), split="test", episodes=6, controllers=("replay",), suite="joint_offset")
    results = evaluate(config, progress=False)
    figures = results["controllers"]["replay"]
    assert figures["over_force"] > 0 and figures["over_force_at_first_touch"] > 0   # a joint offset drives fingers in
    out = tmp_path / "events.json"
    assert script.main([str(eval_dataset), "--split", "test", "--episodes", "6", "--controller", "replay",
                        "--suite", "joint_offset", "--quiet", "--json", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written["summary"]["over_force_episodes"] == figures["over_force"]
    assert written["summary"]["at_first_touch"] == figures["over_force_at_first_touch"]
    for row in written["episodes"]:
        assert row["events"] and all(e["true_at_crossing_n"] >= row["threshold_n"] for e in row["events"])
    only = script.episode_events(config, "replay", perturbation="joint_offset", progress=False)
    assert all(r["perturbation"] == "joint_offset" for r in only)
