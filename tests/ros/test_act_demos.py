"""make-act-demos: task demonstrations through human bags and the retargeting path (no DDS needed)."""
import numpy as np

from reforce_core.act.train import demonstrations_from_dataset
from reforce_core.data.storage import DatasetReader
from reforce_core.hand import load_hand_spec
from reforce_ros.act_demos_cli import make_act_demos


def test_act_demos_come_from_human_bags_through_retargeting(tmp_path):
    spec = load_hand_spec()
    report = make_act_demos("paper_cup", 2, tmp_path / "bags", tmp_path / "demos", progress=False)
    assert report["demos"] == 2
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == ["paper_cup_000", "paper_cup_001"]
    for bag in (tmp_path / "bags").iterdir():
        assert (bag / "fsr_calibration.yaml").is_file() and (bag / "scene.json").is_file()
    reader = DatasetReader(tmp_path / "demos")
    assert reader.meta["task"] == "paper_cup"
    record = reader.read_episode(0)
    assert record.params["human_bag"].endswith("paper_cup_000")
    assert np.all(record.q_cmd >= spec.lower - 1e-6) and np.all(record.q_cmd <= spec.upper + 1e-6)
    # Retargeting is kinematic: its joints differ from the demonstrator's own, by a retargeting gap.
    assert 0.0 < report["mean_retargeting_gap_rad"] < 0.5
    assert record.force.max() > 0.1            # the calibrated FSR forces carry the grasp
    demos = demonstrations_from_dataset(tmp_path / "demos")
    assert len(demos) == 2 and demos[0].timeline_s["squeeze_end"] > 0
