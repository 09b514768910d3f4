"""RetargetConfig: validation on construction, YAML round trip, build() checks, the shipped file."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reforce_core.hand import load_hand_spec
from reforce_core.paths import shipped_dir
from reforce_core.retarget.config import RetargetConfig, RetargetConfigError
from reforce_core.retarget.retargeter import Retargeter

SHIPPED = "retarget/xhand_right.yaml"


@pytest.mark.parametrize("field, value", [
    ("objective", "position"),
    ("hand", ""),
    ("finger_scaling", (1.0, -1.0, 1.0, 1.0, 1.0)),
    ("finger_scaling", (1.0, float("nan"), 1.0, 1.0, 1.0)),
    ("finger_scaling", "big"),
    ("finger_weights", (0.0, 0.0, 0.0, 0.0, 0.0)),
    ("operator_to_hand_rotation", ((1, 0, 0), (0, 1, 0))),
    ("operator_to_hand_rotation", ((2, 0, 0), (0, 1, 0), (0, 0, 1))),
    ("operator_to_hand_rotation", ((-1, 0, 0), (0, 1, 0), (0, 0, 1))),
    ("max_iterations", 0),
    ("max_iterations", 2.5),
    ("tolerance_rad", -1e-5),
    ("tolerance_rad", 0.0),
    ("damping", float("inf")),
    ("regularization", -1.0),
    ("filter_cutoff_hz", 0.0),
    ("filter_rate_hz", "fast"),
    ("release_distance_m", 0.01),
    ("pinch_weight", True),
])
def test_bad_values_are_refused_naming_the_field(field, value):
    with pytest.raises(RetargetConfigError, match=field):
        RetargetConfig(**{field: value})


def test_yaml_round_trip_keeps_every_field(tmp_path):
    config = RetargetConfig(objective="dexpilot", finger_scaling=(1.1, 1.2, 1.3, 1.25, 1.4),
                            finger_weights=(2.0, 1.0, 1.0, 0.5, 0.5),
                            operator_to_hand_rotation=((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                            max_iterations=7, tolerance_rad=2e-5, filter_cutoff_hz=8.0, filter_rate_hz=90.0,
                            pinch_distance_m=0.025, release_distance_m=0.045, wrist_weight=5.0)
    path = tmp_path / "retarget.yaml"
    config.to_yaml(path)
    assert RetargetConfig.from_yaml(path) == config
    assert dataclasses.asdict(RetargetConfig.from_yaml(path)) == dataclasses.asdict(config)


def test_yaml_errors_name_the_file_and_the_fault(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("objective: vector\nscale: 2\n")
    with pytest.raises(RetargetConfigError, match=r"bad.yaml.*unknown fields: scale"):
        RetargetConfig.from_yaml(path)
    path.write_text("objective: [unclosed\n")
    with pytest.raises(RetargetConfigError, match="cannot read"):
        RetargetConfig.from_yaml(path)
    with pytest.raises(RetargetConfigError, match="cannot read"):
        RetargetConfig.from_yaml(tmp_path / "missing.yaml")
    path.write_text("max_iterations: -3\n")
    with pytest.raises(RetargetConfigError, match="max_iterations"):
        RetargetConfig.from_yaml(path)


def test_shipped_config_loads_and_builds_for_the_shipped_hand():
    path = shipped_dir("config") / SHIPPED
    config = RetargetConfig.from_yaml(path)
    assert config.hand == "xhand_right"
    retargeter = config.build()
    assert isinstance(retargeter, Retargeter)
    assert retargeter.spec.name == config.hand
    # Every field of the dataclass is written out in the shipped file (documented there).
    text = path.read_text()
    for field in dataclasses.fields(RetargetConfig):
        assert f"\n{field.name}:" in text, f"{field.name} missing from {path}"


def test_shipped_config_is_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert RetargetConfig.from_yaml(SHIPPED) == RetargetConfig.from_yaml(shipped_dir("config") / SHIPPED)
    assert RetargetConfig.shipped("xhand_right") == RetargetConfig.from_yaml(SHIPPED)
    with pytest.raises(RetargetConfigError, match="cannot read"):
        RetargetConfig.shipped("no_such_hand")


def test_build_refuses_another_hand_or_a_wrong_finger_count(hand_spec):
    other = dataclasses.replace(hand_spec, name="other_hand")
    with pytest.raises(RetargetConfigError, match="'xhand_right'.*'other_hand'"):
        RetargetConfig().build(other)
    with pytest.raises(RetargetConfigError, match="finger_scaling.*4 values.*5 fingers"):
        RetargetConfig(finger_scaling=(1.0, 1.0, 1.0, 1.0)).build(hand_spec)


def test_set_finger_scaling_checks_its_values(hand_spec):
    retargeter = RetargetConfig().build(load_hand_spec())
    with pytest.raises(ValueError, match="finger scaling"):
        retargeter.set_finger_scaling(np.ones(3))
    with pytest.raises(ValueError, match="finger scaling"):
        retargeter.set_finger_scaling(np.array([1.0, 0.0, 1.0, 1.0, 1.0]))
