"""Force-cap presets (config/force_cap/<task>.yaml): one file that eval-learned and the nodes read alike."""
import argparse

import pytest
import yaml

from reforce_core.evaluation.cli import learned_config_from_args, register_learned
from reforce_core.force_cap_presets import (
    APPROACH_PARAMETERS,
    CAP_PARAMETERS,
    ForceCapPresetError,
    live_loop_cap_settings,
    load_force_cap_preset,
    preset_path,
)
from reforce_core.live_loop import LiveLoopConfig

# Each task's evaluated setting as eval-learned flags (docs/act.md: the cup's whole-hand gate since session 26, its
# back-off lag limit since session 27; the tongs' ring and pinky closures since session 28, its look-ahead from contact
# since session 30).
FLAGS = {
    "paper_cup": "--force-cap 0.8 --cap-hold-fraction 0.6 --cap-from-observed --cap-max-lag 0.03 --cap-lookahead 2 "
                 "--cap-backoff-gain 0.05 "
                 "--cap-max-lead 0.03 --cap-lead-above 0.05 --cap-contact-step 0.02 --cap-lead-whole-hand",
    "tongs": "--force-cap 2.5 --cap-hold-fraction 0.6 --cap-from-observed --cap-lookahead 2 --cap-lookahead-from 0.1 "
             "--cap-backoff-gain 0.05 "
             "--approach-rate 0.01 --cap-anti-windup --cap-stall-lead 0.08 --cap-stall-ref-below 0.5 "
             "--approach-closure 0 0 0 2.2 2.2",
}


def learned_config(argv: list[str]):
    parser = argparse.ArgumentParser()
    register_learned(parser.add_subparsers(dest="command"))
    return learned_config_from_args(parser.parse_args(["eval-learned", *argv]))


@pytest.mark.parametrize("task", sorted(FLAGS))
def test_a_shipped_preset_is_its_tasks_long_flags(task):
    with_preset = learned_config(["--task", task, "--cap-preset", task])
    with_flags = learned_config(["--task", task, *FLAGS[task].split()])
    assert with_preset == with_flags
    assert with_preset.force_cap_n is not None


def test_a_flag_beside_the_preset_overrides_that_setting_only():
    preset = learned_config(["--task", "tongs", "--cap-preset", "tongs"])
    changed = learned_config(["--task", "tongs", "--cap-preset", "tongs", "--force-cap", "2.0", "--no-cap-anti-windup"])
    assert (changed.force_cap_n, changed.cap_anti_windup) == (2.0, False)
    assert (preset.force_cap_n, preset.cap_anti_windup) == (2.5, True)
    same = {k: v for k, v in vars(changed).items() if k not in ("force_cap_n", "cap_anti_windup")}
    assert same == {k: v for k, v in vars(preset).items() if k not in ("force_cap_n", "cap_anti_windup")}


def test_a_flag_of_zero_switches_a_presets_limit_off_as_on_the_nodes():
    preset = learned_config(["--task", "paper_cup", "--cap-preset", "paper_cup"])
    assert (preset.cap_backoff_max_lag_rad, preset.cap_max_lead_rad, preset.cap_lead_above_n) == (0.03, 0.03, 0.05)
    undone = learned_config(["--task", "paper_cup", "--cap-preset", "paper_cup", "--cap-max-lag", "0",
                             "--cap-max-lead", "0", "--cap-lead-above", "-1"])
    assert (undone.cap_backoff_max_lag_rad, undone.cap_max_lead_rad, undone.cap_lead_above_n) == (None, None, None)
    assert undone.force_cap_n == preset.force_cap_n


def test_without_a_preset_or_flags_there_is_no_cap():
    config = learned_config(["--task", "paper_cup"])
    assert config.force_cap_n is None and config.approach_rate_rad == 0.0
    assert config.live_loop_config == LiveLoopConfig()


def test_node_conventions_map_to_the_live_loop():
    settings = live_loop_cap_settings({"force_cap_n": [1.0, 3.0, 3.0, 3.0, 3.0], "cap_max_lead_rad": 0.0,
                                       "cap_lead_above_n": -1.0, "cap_contact_step_rad": 0.01,
                                       "cap_stall_ref_below_n": 0.0, "cap_anti_windup": True,
                                       "cap_lookahead_from_n": 0.0}, 5)
    assert settings == {"force_cap_n": (1.0, 3.0, 3.0, 3.0, 3.0), "cap_max_lead_rad": None, "cap_lead_above_n": None,
                        "cap_contact_step_rad": 0.01, "cap_stall_ref_below_n": None, "cap_anti_windup": True,
                        "cap_lookahead_from_n": None}
    assert live_loop_cap_settings({"force_cap_n": []}, 5) == {"force_cap_n": None}
    with pytest.raises(ValueError, match="1 or 5 values"):
        live_loop_cap_settings({"force_cap_n": [1.0, 2.0]}, 5)
    with pytest.raises(ValueError, match="unknown force-cap parameter 'cap_speed'"):
        live_loop_cap_settings({"cap_speed": 1.0}, 5)
    with pytest.raises(ValueError, match="cap_anti_windup must be true or false"):
        live_loop_cap_settings({"cap_anti_windup": 1}, 5)


def write_preset(tmp_path, parameters, name="mine.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}))
    return path


def shipped_parameters(task="tongs"):
    return yaml.safe_load(preset_path(task).read_text())["/**"]["ros__parameters"]


def test_a_preset_file_by_path_loads(tmp_path):
    parameters = {**shipped_parameters(), "force_cap_n": 2.0}
    preset = load_force_cap_preset(write_preset(tmp_path, parameters), 5)
    assert preset.cap["force_cap_n"] == 2.0 and preset.approach["approach_rate_rad"] == 0.01
    assert set(preset.cap) == set(CAP_PARAMETERS) and set(preset.approach) == set(APPROACH_PARAMETERS)


def test_bad_presets_are_refused_naming_the_file_and_the_problem(tmp_path):
    with pytest.raises(ForceCapPresetError, match="no force-cap preset named 'cup'.*paper_cup, tongs"):
        load_force_cap_preset("cup", 5)
    with pytest.raises(ForceCapPresetError, match="does not exist"):
        load_force_cap_preset(tmp_path / "none.yaml", 5)
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**: [unclosed")
    with pytest.raises(ForceCapPresetError, match="broken.yaml is not readable YAML"):
        load_force_cap_preset(broken, 5)
    node_file = tmp_path / "node.yaml"
    node_file.write_text(yaml.safe_dump({"tracker": {"ros__parameters": {"force_cap_n": 1.0}}}))
    with pytest.raises(ForceCapPresetError, match=r"needs a '/\*\*: ros__parameters:' section"):
        load_force_cap_preset(node_file, 5)
    with pytest.raises(ForceCapPresetError, match="unknown parameter.*rate_hz"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(), "rate_hz": 100.0}), 5)
    partial = {k: v for k, v in shipped_parameters().items() if k != "cap_stall_lead_rad"}
    with pytest.raises(ForceCapPresetError, match="does not set cap_stall_lead_rad"):
        load_force_cap_preset(write_preset(tmp_path, partial), 5)
    with pytest.raises(ForceCapPresetError, match="mine.yaml: force_cap_n must be positive"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(), "force_cap_n": -1.0}), 5)
    with pytest.raises(ForceCapPresetError, match="sets no force_cap_n"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(), "force_cap_n": None}), 5)
    with pytest.raises(ForceCapPresetError, match="approach_preview_steps must be a finite number"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(), "approach_preview_steps": "x"}), 5)


def test_eval_learned_refuses_a_bad_preset_with_a_clear_error(capsys):
    from reforce_core.cli import main

    assert main(["eval-learned", "--task", "tongs", "--trials", "1", "--cap-preset", "cup", "--quiet"]) != 0
    assert "no force-cap preset named 'cup'" in capsys.readouterr().err


def test_the_approach_closures_come_from_the_preset_or_the_flag_and_a_wrong_count_is_refused(tmp_path):
    preset = learned_config(["--task", "tongs", "--cap-preset", "tongs"])
    flagged = learned_config(["--task", "tongs", "--cap-preset", "tongs", "--approach-closure", "0", "0", "0", "2.2",
                              "2.1"])
    assert flagged.approach_contact_closure_rad == (0.0, 0.0, 0.0, 2.2, 2.1)
    assert flagged.approach_config.contact_closure_rad == (0.0, 0.0, 0.0, 2.2, 2.1)
    off = learned_config(["--task", "tongs", "--cap-preset", "tongs", "--approach-closure", "0", "0", "0", "0", "0"])
    assert off.approach_contact_closure_rad == ()
    assert preset.approach_rate_rad == flagged.approach_rate_rad == 0.01
    with pytest.raises(ValueError, match="2 values.*thumb, index, middle, ring, pinky"):
        learned_config(["--task", "tongs", "--approach-closure", "2.2", "2.1"])
    with pytest.raises(ForceCapPresetError, match="approach_contact_closure_rad must be a list"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(), "approach_contact_closure_rad": 2.3}), 5)
    with pytest.raises(ForceCapPresetError, match="needs 5 values, one per finger"):
        load_force_cap_preset(write_preset(tmp_path, {**shipped_parameters(),
                                                      "approach_contact_closure_rad": [2.3, 2.3]}), 5)
