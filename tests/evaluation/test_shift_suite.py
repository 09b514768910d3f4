"""The shift suite: its configs move settings outside the training ranges; the command generates and evaluates."""
import dataclasses
import json

import pytest

from reforce_core.data.cli import load_config_file
from reforce_core.data.generator import GeneratorConfig
from reforce_core.evaluation.shift import (
    ShiftSuiteConfig,
    default_shift_configs,
    format_shift_table,
    run_shift_suite,
    shift_name,
    wide_shift_configs,
)


def _outside(value, default) -> bool:
    """Whether a shifted range (or number) leaves the default's range."""
    if isinstance(default, tuple):
        return value[0] < default[0] or value[1] > default[1]
    return value != default


def test_every_shipped_shift_config_is_test_only_and_leaves_the_training_ranges():
    configs = default_shift_configs()
    names = {shift_name(p) for p in configs}
    assert {"contact_timing", "placement", "force_levels", "hold_modulation", "object_size", "mass", "friction",
            "stiffness", "combined"} <= names
    default = GeneratorConfig()
    for path in configs:
        fields = load_config_file(path)
        config = GeneratorConfig.from_dict(fields)
        assert config.split_fractions == {"train": 0.0, "val": 0.0, "test": 1.0}, path
        moved = [name for name in fields if name != "split_fractions"
                 and _outside(getattr(config, name), getattr(default, name))]
        assert moved, f"{path} moves no setting outside the training ranges"
    combined = load_config_file([p for p in configs if shift_name(p) == "combined"][0])
    assert len(combined) - 1 >= 8   # every axis at once


def test_every_wide_shift_config_is_test_only_and_moves_every_setting_it_names_outside_training():
    configs = wide_shift_configs()
    assert {shift_name(p) for p in configs} == {
        "contact_timing_far", "contact_timing_slow", "placement_far", "palm_close", "object_size_small", "mass_light",
        "friction_high", "stiffness_soft", "force_levels_low"}
    default = GeneratorConfig()
    shipped = {shift_name(p): load_config_file(p) for p in default_shift_configs()}
    for path in configs:
        fields = load_config_file(path)
        config = GeneratorConfig.from_dict(fields)
        assert config.split_fractions == {"train": 0.0, "val": 0.0, "test": 1.0}, path
        for name in fields:
            if name == "split_fractions":
                continue
            assert _outside(getattr(config, name), getattr(default, name)), f"{path}: {name} is inside training"
    # The two "far" sets go further than the shipped suite's sets on the same axis.
    far = load_config_file([p for p in configs if shift_name(p) == "contact_timing_far"][0])
    assert far["close_s"][1] < shipped["contact_timing"]["close_s"][1]
    assert far["contact_stagger_s"] > shipped["contact_timing"]["contact_stagger_s"]
    placement = load_config_file([p for p in configs if shift_name(p) == "placement_far"][0])
    assert placement["object_jitter_m"][1] > shipped["placement"]["object_jitter_m"][1]


def test_the_suite_generates_each_set_and_evaluates_every_controller(tmp_path):
    shift = tmp_path / "shift_heavy.yaml"
    shift.write_text("split_fractions: {train: 0.0, val: 0.0, test: 1.0}\nobject_mass_scale: [2.0, 2.0]\n"
                     "episodes_per_family: 1\nhold_s: [0.2, 0.3]\nclose_s: [0.3, 0.4]\n")
    config = ShiftSuiteConfig(out_dir=str(tmp_path / "sets"), configs=(str(shift),), episodes=2,
                              controllers="replay,admittance")
    result = run_shift_suite(config, progress=False)
    row = result["sets"]["heavy"]
    assert set(row["controllers"]) == {"replay", "admittance"}
    assert row["controllers"]["replay"]["episodes"] == 2 and row["demonstration"]["episodes"] == 2
    meta = json.loads((tmp_path / "sets" / "heavy" / "meta.json").read_text())
    assert meta["generator_config"]["object_mass_scale"] == [2.0, 2.0]
    table = format_shift_table(result)
    assert "| heavy | replay |" in table and "| heavy | (demo) |" in table
    replay = row["controllers"]["replay"]
    assert 0 <= replay["over_force_at_first_touch"] <= replay["over_force"]
    assert f"| {replay['over_force']} ({replay['over_force_at_first_touch']}) |" in table
    older = json.loads(json.dumps(result))                   # a result written before the count existed
    del older["sets"]["heavy"]["controllers"]["replay"]["over_force_at_first_touch"]
    assert f"/{replay['episodes']} | {replay['over_force']} |" in format_shift_table(older)
    # A second run reuses the generated set (nothing generated again) and gives the same figures.
    again = run_shift_suite(config, progress=False)
    assert again["sets"]["heavy"]["controllers"] == row["controllers"]
    # ReForce (the shipped model) runs with the envelope asked for, and the result says which.
    runs = {envelope: run_shift_suite(dataclasses.replace(config, controllers=("reforce",), reforce_envelope=envelope),
                                      progress=False) for envelope in ("checkpoint", "off")}
    assert runs["off"]["config"]["reforce_envelope"] == "off"
    assert (runs["off"]["sets"]["heavy"]["controllers"]["reforce"]["e_f_n"]
            != runs["checkpoint"]["sets"]["heavy"]["controllers"]["reforce"]["e_f_n"])
    # A reference delay reaches the evaluation: the delayed controller's figures change, the other's do not.
    delayed = run_shift_suite(dataclasses.replace(config, reference_delay_steps={"replay": 8}), progress=False)
    assert delayed["config"]["reference_delay_steps"] == {"replay": 8}
    figures = delayed["sets"]["heavy"]["controllers"]
    assert figures["admittance"] == row["controllers"]["admittance"]
    assert figures["replay"]["e_f_n"] != row["controllers"]["replay"]["e_f_n"]
    with pytest.raises(ValueError, match="episodes"):
        ShiftSuiteConfig(out_dir=str(tmp_path), configs=(str(shift),), episodes=0)
