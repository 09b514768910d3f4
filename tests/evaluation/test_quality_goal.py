"""Issue 17's quality goal checked criterion by criterion on eval / shift-suite results."""
import gzip
import json

import pytest

from reforce_core.cli import main
from reforce_core.evaluation.quality_goal import GOAL, check_results, check_set, load_result, set_meets_goal


def _controller(success, over_force, severe, held):
    return {"force_safe_success": success, "over_force": over_force, "severe_missing_contact": severe, "held": held}


def _set(ratio_adm=0.75, ratio_replay=0.3, reforce=(110, 40, 5, 180), admittance=(100, 50, 9, 178), replay=True):
    controllers = {"reforce": _controller(*reforce), "admittance": _controller(*admittance)}
    result = {"controllers": controllers, "reforce_over_admittance": ratio_adm}
    if replay:
        controllers["replay"] = _controller(90, 60, 20, 170)
        result["reforce_over_replay"] = ratio_replay
    return result


def test_a_set_ahead_on_everything_meets_the_goal():
    checked = check_set(_set())
    assert [c.met for c in checked] == [True] * len(GOAL)
    assert set_meets_goal(checked)


@pytest.mark.parametrize("change, failing", [
    (dict(ratio_adm=0.81), "E_F / admittance"),
    (dict(ratio_replay=0.61), "E_F / replay"),
    (dict(reforce=(99, 40, 5, 180)), "force-safe successes"),
    (dict(reforce=(110, 51, 5, 180)), "over-force episodes"),
    (dict(reforce=(110, 40, 10, 180)), "severe missing contact"),
    (dict(reforce=(110, 40, 5, 177)), "objects held"),
])
def test_each_criterion_fails_on_its_own(change, failing):
    checked = check_set(_set(**change))
    assert [c.criterion.name for c in checked if not c.met] == [failing]
    assert not set_meets_goal(checked)


def test_ties_meet_the_count_criteria_and_the_bound_is_inclusive():
    checked = check_set(_set(ratio_adm=0.80, ratio_replay=0.6, reforce=(100, 50, 9, 178)))
    assert set_meets_goal(checked)


def test_a_missing_baseline_is_not_measured_and_not_met():
    checked = check_set(_set(replay=False))
    replay = [c for c in checked if c.criterion.baseline == "replay"]
    assert [c.met for c in replay] == [None]
    assert replay[0].cell() == "not measured"
    assert not set_meets_goal(checked)


def test_a_result_without_reforce_is_refused():
    with pytest.raises(ValueError, match="no 'reforce' controller"):
        check_set({"controllers": {"admittance": _controller(1, 1, 1, 1)}})


def test_shift_suite_layout_gives_one_entry_per_set_and_eval_layout_one():
    assert set(check_results({"sets": {"mass": _set(), "combined": _set(ratio_adm=0.9)}})) == {"mass", "combined"}
    assert set(check_results(_set())) == {"all"}


def test_command_reads_plain_and_gzipped_results_and_reports_unmet_sets(tmp_path, capsys):
    plain = tmp_path / "shift.json"
    plain.write_text(json.dumps({"sets": {"mass": _set(), "combined": _set(reforce=(95, 96, 4, 174),
                                                                           admittance=(99, 94, 9, 172))}}))
    zipped = tmp_path / "heldout.json.gz"
    with gzip.open(zipped, "wt") as f:
        json.dump(_set(), f)
    assert main(["goal-check", str(plain), str(zipped)]) == 0
    out = capsys.readouterr().out
    assert "| shift | combined |" in out and "95 / 99 NO" in out and "96 / 94 NO" in out
    assert "2 of 3 sets meet every criterion." in out
    assert main(["goal-check", "--fail-unmet", str(plain)]) == 1
    assert main(["goal-check", "--fail-unmet", str(zipped)]) == 0


def test_corrupt_and_missing_files_get_clear_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not a readable results JSON"):
        load_result(bad)
    with pytest.raises(FileNotFoundError, match="no results file"):
        load_result(tmp_path / "missing.json")
    assert main(["goal-check", str(bad)]) == 2


def test_shift_suite_prints_the_goal_check_of_its_sets(tmp_path, capsys):
    # One tiny shift set (two episodes, a heavier object), admittance and ReForce: the command's output ends with the
    # goal check of that set, with the replay criterion not measured (replay was not run).
    shift = tmp_path / "shift_heavy.yaml"
    shift.write_text("split_fractions: {train: 0.0, val: 0.0, test: 1.0}\nobject_mass_scale: [2.0, 2.0]\n"
                     "episodes_per_family: 1\nhold_s: [0.2, 0.3]\nclose_s: [0.3, 0.4]\n")
    assert main(["shift-suite", "--out", str(tmp_path / "sets"), "--configs", str(shift), "--episodes", "2",
                 "--controllers", "admittance,reforce", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "Issue 17's quality goal on each set" in out
    assert "| shift | heavy |" in out and "not measured" in out
    assert "0 of 1 sets meet every criterion." in out


def test_a_count_cell_shows_the_difference_interval_without_changing_the_verdict():
    result = _set(reforce=(110, 40, 5, 177))
    result["reforce_minus_admittance"] = {"held": {"difference": -1, "ci95": [-6.0, 4.0], "episodes": 200}}
    checked = {c.criterion.name: c for c in check_set(result)}
    assert checked["objects held"].cell() == "177 / 178 NO [-6, +4]"
    assert checked["objects held"].met is False
    assert checked["force-safe successes"].cell() == "110 / 100 yes"


def test_a_ratio_cell_shows_its_interval():
    result = _set(ratio_adm=0.82)
    result["reforce_over_admittance_ci95"] = [0.79, 0.86]
    checked = {c.criterion.name: c for c in check_set(result)}
    assert checked["E_F / admittance"].cell() == "0.820 NO [0.790, 0.860]"
    assert checked["E_F / replay"].cell() == "0.300 yes"
