"""eval-learned: the ACT policy alone, + admittance, + ReForce, closed loop in MuJoCo (Table 2 layout)."""
import json

import pytest

from reforce_core.act.config import ACTConfig, ACTTrainConfig
from reforce_core.act.dataset import Demonstration
from reforce_core.act.train import train_act
from reforce_core.cli import main
from reforce_core.evaluation.learned import LearnedEvalConfig, run_outcomes, summarize_composition
from reforce_core.evaluation.metrics import rate_interval
from reforce_core.evaluation.tasks import generate_task_demos, task_spec

TINY = ACTConfig(history_frames=9, chunk_length=32, context_widths=(16,), model_width=16, decoder_layers=1,
                 attention_heads=2, feedforward_width=32, dropout=0.0)
KEYS = ("force_safe_success", "trials", "e_f_n", "over_force", "severe_missing_contact", "mean_active_fingers",
        "mean_active_fingers_time_avg")


@pytest.fixture(scope="module")
def cup_policy(tmp_path_factory, hand_spec):
    records, _ = generate_task_demos(task_spec("paper_cup"), 3, hand_spec, progress=False)
    demos = [Demonstration.from_record(r) for r in records]
    run = tmp_path_factory.mktemp("cup_act")
    return train_act(demos, "paper_cup", hand_spec, run, ACTTrainConfig(policy=TINY, epochs=3), progress=False)


def test_config_is_validated():
    with pytest.raises(ValueError, match="valid tasks"):
        LearnedEvalConfig(task="cup")
    with pytest.raises(ValueError, match="composition"):
        LearnedEvalConfig(task="tongs", compositions=("replay",))
    with pytest.raises(ValueError, match="history_source"):
        LearnedEvalConfig(task="tongs", history_source="reference")
    with pytest.raises(ValueError, match="force_cap_n"):
        LearnedEvalConfig(task="tongs", force_cap_n=0.0)
    with pytest.raises(ValueError, match="cap_max_lead_rad"):
        LearnedEvalConfig(task="tongs", force_cap_n=1.0, cap_max_lead_rad=0.0)
    with pytest.raises(ValueError, match="cap_lookahead_steps"):
        LearnedEvalConfig(task="tongs", force_cap_n=1.0, cap_lookahead_steps=-2.0)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="support_release_steps"):
            LearnedEvalConfig(task="tongs", support_release_steps=bad)


def test_the_rate_interval_brackets_the_rate():
    lo, hi = rate_interval(7, 10)
    assert lo < 0.7 < hi and 0.0 <= lo and hi <= 1.0
    assert rate_interval(0, 10)[0] == 0.0


def test_eval_learned_writes_the_three_compositions(cup_policy, tmp_path, capsys):
    out = tmp_path / "learned.json"
    assert main(["eval-learned", "--task", "paper_cup", "--trials", "2", "--act-checkpoint",
                 str(cup_policy.checkpoint), "--json", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "Reference policy + ReForce" in printed and "Active fingers (time-avg)" in printed
    results = json.loads(out.read_text())
    assert set(results["compositions"]) == {"reference", "admittance", "reforce"}
    for row in results["compositions"].values():
        for key in KEYS:
            assert key in row
        assert row["trials"] == 2
        assert 0 <= row["force_safe_success"] <= 2
        assert row["mean_active_fingers_time_avg"] <= row["mean_active_fingers"] + 1e-12
    # A trial of every composition sees the same world and perturbation.
    by_trial = {}
    for o in results["trials"]:
        by_trial.setdefault(o["trial"], set()).add(o["perturbation"])
    assert all(len(p) == 1 for p in by_trial.values())
    assert results["force_threshold_n"] == 1.0


def test_eval_learned_cap_flags_reach_the_live_loop(cup_policy, tmp_path, capsys):
    out = tmp_path / "capped.json"
    assert main(["eval-learned", "--task", "paper_cup", "--trials", "1", "--compositions", "reforce",
                 "--act-checkpoint", str(cup_policy.checkpoint), "--force-cap", "0.8", "--cap-lookahead", "2",
                 "--cap-backoff-gain", "0.05", "--cap-max-lead", "0.03", "--cap-lead-above", "0.05",
                 "--cap-contact-step", "0.01", "--json", str(out), "--quiet"]) == 0
    assert "look-ahead 2 ticks" in capsys.readouterr().out
    config = LearnedEvalConfig(**{**json.loads(out.read_text())["config"], "compositions": ("reforce",)})
    loop = config.live_loop_config
    assert (loop.force_cap_n, loop.cap_lookahead_steps, loop.cap_backoff_gain_rad_per_n, loop.cap_max_lead_rad,
            loop.cap_lead_above_n, loop.cap_contact_step_rad) == (0.8, 2.0, 0.05, 0.03, 0.05, 0.01)


def test_outcomes_are_reproducible(cup_policy):
    base = dict(task="paper_cup", trials=1, compositions=("reforce",), act_checkpoint=str(cup_policy.checkpoint))
    first = run_outcomes(LearnedEvalConfig(**base), progress=False)
    second = run_outcomes(LearnedEvalConfig(**base), progress=False)
    strip = [{k: v for k, v in o.items() if k != "act"} for o in first + second]
    assert strip[0] == strip[1]
    row = summarize_composition(first)
    assert row["trials"] == 1


def test_two_workers_give_the_outcomes_of_one(cup_policy):
    """The trials run on the project's one executor (reforce_core.parallel): a pool gives the same outcomes."""
    base = dict(task="paper_cup", trials=3, compositions=("reference", "reforce"),
                act_checkpoint=str(cup_policy.checkpoint))
    inline = run_outcomes(LearnedEvalConfig(**base), progress=False)
    pooled = run_outcomes(LearnedEvalConfig(**base, workers=2), progress=False)
    strip = [[{k: v for k, v in o.items() if k != "act"} for o in run] for run in (inline, pooled)]
    assert strip[0] == strip[1] and len(strip[0]) == 6
    with pytest.raises(ValueError, match="ray_address"):
        LearnedEvalConfig(**base, ray_address="10.0.0.1:6379")
