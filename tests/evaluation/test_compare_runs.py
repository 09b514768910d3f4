"""scripts/compare_runs.py: one controller of a result against one of another run, paired by episode."""
import json

import pytest

from reforce_core.evaluation.evaluate import EvalConfig, evaluate, write_json


@pytest.fixture(scope="module")
def two_runs(eval_dataset, tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    common = dict(data=str(eval_dataset), episodes=3, suite="default", seed=2, chunk_size=2)
    plain = evaluate(EvalConfig(controllers=("replay", "admittance"), **common), progress=False)
    delayed = evaluate(EvalConfig(controllers=("admittance",), reference_delay_steps={"admittance": 8}, **common),
                       progress=False)
    other_seed = evaluate(EvalConfig(controllers=("admittance",), **{**common, "seed": 3}), progress=False)
    return (plain, write_json(plain, folder / "plain.json"), write_json(delayed, folder / "delayed.json"),
            write_json(other_seed, folder / "seed3.json"))


def test_a_cross_run_pair_gives_what_one_run_would(load_script, two_runs, tmp_path, capsys):
    plain, plain_path, delayed_path, _ = two_runs
    compare = load_script("compare_runs")
    out = tmp_path / "cmp.json"
    assert compare.main([f"{plain_path}:replay", f"{plain_path}:admittance", "--json", str(out)]) == 0
    same_run = json.loads(out.read_text())
    replay = plain["controllers"]["replay"]["e_f_n"]
    admittance = plain["controllers"]["admittance"]["e_f_n"]
    assert same_run["e_f_ratio"] == pytest.approx(replay / admittance)
    assert same_run["first_minus_second"]["force_safe_success"]["difference"] == (
        plain["controllers"]["replay"]["force_safe_success"] - plain["controllers"]["admittance"]["force_safe_success"])
    # admittance against itself delayed: a different controller, so a ratio other than 1
    assert compare.main([f"{delayed_path}:admittance", f"{plain_path}:admittance", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["e_f_ratio"] != pytest.approx(1.0)
    assert "E_F ratio first / second" in capsys.readouterr().out


def test_runs_of_other_episodes_or_a_missing_controller_are_refused(load_script, two_runs, capsys):
    _, plain_path, delayed_path, seed3_path = two_runs
    compare = load_script("compare_runs")
    with pytest.raises(SystemExit):
        compare.main([f"{plain_path}:admittance", f"{seed3_path}:admittance"])
    assert "differ in seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare.main([f"{delayed_path}:reforce", f"{plain_path}:admittance"])
    assert "no per-episode outcomes of 'reforce'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare.main([str(plain_path), f"{plain_path}:admittance"])
    assert "RESULT.json:CONTROLLER" in capsys.readouterr().err
