"""reforce translate on a human bag (glove skeleton + FSR counts): retargeted as the live graph does
(glove conversion, FSR calibration, TeleopReference at 100 Hz), then executed closed loop."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from reforce_core.bags.human import human_reference
from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.paths import bags_dir
from reforce_core.retarget.config import RetargetConfig
from reforce_msgs_py.bags import iter_bag_messages
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.human_bags import read_human_bag
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.bag_pipeline import is_human_bag, translate_bag

HUMAN_BAG = bags_dir() / "cylinder_human"


def test_human_bag_is_retargeted_then_translated(tmp_path, spec):
    assert is_human_bag(HUMAN_BAG) and not is_human_bag(bags_dir() / "cylinder_offset")
    recorded = read_human_bag(HUMAN_BAG, spec)
    expected = human_reference(recorded.skeleton_stamp_ns, recorded.skeleton_m, recorded.fsr_ns, recorded.fsr_counts,
                               spec, RetargetConfig.from_yaml(HUMAN_BAG / "retarget.yaml"),
                               FsrCalibration.from_yaml(HUMAN_BAG / "fsr_calibration.yaml"))
    results = {name: translate_bag(HUMAN_BAG, tmp_path / name, name, spec=spec) for name in ("replay", "reforce")}
    for result in results.values():
        assert result["source"]["kind"] == "human" and result["steps"] == len(expected.clock_ns)
        assert np.isfinite(result["metrics"]["e_f"]) and not result["metrics"]["failed"]
    messages = list(iter_bag_messages(tmp_path / "replay", [DEFAULT_TOPICS.reference_joint_states,
                                                            DEFAULT_TOPICS.xhand_joint_command]))
    q_ref = np.stack([m.msg.position for m in messages if m.topic == DEFAULT_TOPICS.reference_joint_states])
    np.testing.assert_array_equal(q_ref, expected.q_ref)
    assert [m.timestamp_ns for m in messages if m.topic == DEFAULT_TOPICS.reference_joint_states] == \
        expected.clock_ns.tolist()
    # Force-aware tracking beats replaying the retargeted kinematics on the operator's forces.
    assert results["reforce"]["metrics"]["e_f"] < results["replay"]["metrics"]["e_f"]


def test_human_bag_without_a_calibration(tmp_path, spec):
    bag = tmp_path / "human"
    shutil.copytree(HUMAN_BAG, bag)
    (bag / "fsr_calibration.yaml").unlink()
    with pytest.raises(BagError, match=rf"bag {bag} is a human bag but has no fsr_calibration.yaml"):
        translate_bag(bag, tmp_path / "out", "replay", spec=spec)
