"""make-human-bag: the synthetic operator's bag reads back as the glove and FSRs that made it."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.data.generator import GeneratorConfig, generate_episode
from reforce_core.data.storage import write_dataset
from reforce_core.human.glove_skeleton import GloveSkeletonConfig, skeleton_to_keypoints
from reforce_core.retarget.keypoints import FINGERTIPS
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.human_bags import FSR, SKELETON, HumanBagSchedule, read_human_bag
from reforce_ros.human_bag_cli import BAG_START_NS, make_human_bag


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("human") / "bag"
    summary = make_human_bag(out)
    return out, summary


def test_bag_streams_rates_and_stamps(made, hand_spec):
    out, summary = made
    bag = read_human_bag(out, hand_spec)
    assert bag.skeleton_m.shape == (summary["skeletons"], 25, 3)
    assert bag.fsr_counts.shape == (summary["fsr_samples"], hand_spec.n_fingers)
    assert np.array_equal(bag.skeleton_stamp_ns, bag.skeleton_ns)          # header stamp = log time
    assert bag.skeleton_ns[0] == BAG_START_NS
    assert np.median(np.diff(bag.skeleton_ns)) / 1e9 == pytest.approx(1 / 90, rel=1e-3)
    assert np.median(np.diff(bag.fsr_ns)) / 1e9 == pytest.approx(1 / 100, rel=1e-3)
    assert bag.fsr_counts.min() >= 0 and bag.fsr_counts.max() <= 4095
    assert summary["size_kb"] < 2048


def test_glove_frame_and_hand_size_are_a_right_human_hand(made, hand_spec):
    out, _ = made
    bag = read_human_bag(out, hand_spec)
    config = GloveSkeletonConfig()
    keypoints = np.stack([skeleton_to_keypoints(s, config) for s in bag.skeleton_m])   # raises for a left hand
    tip_distance = np.linalg.norm(keypoints[:, FINGERTIPS], axis=2)
    # An adult's fingertips are 13-20 cm from the wrist with the hand open, closer when curled.
    assert 0.12 < tip_distance.max() < 0.22
    # The hand moves (the grasp closes) and the fingertips' distance from the wrist shrinks.
    assert np.ptp(tip_distance[:, 1]) > 0.01


def test_fsr_counts_follow_the_demonstration_force(made, hand_spec):
    out, _ = made
    bag = read_human_bag(out, hand_spec)
    scene = load_scene(out)
    force = scene.demo_force_n[: bag.fsr_counts.shape[0]]
    for finger in range(hand_spec.n_fingers):
        if force[:, finger].max() > 0.3:
            assert np.corrcoef(force[:, finger], bag.fsr_counts[: len(force), finger])[0, 1] > 0.8


def test_side_files_and_refusal_to_overwrite(made):
    out, _ = made
    assert (out / "scene.json").exists() and (out / "retarget.yaml").exists()
    assert (out / "fsr_calibration_pairs.csv").exists()
    assert load_scene(out).source["human_bag"] == "reforce_core.human.synthetic_operator"
    with pytest.raises(FileExistsError):
        make_human_bag(out)


def test_schedule_plays_in_record_order_and_loops(made, hand_spec):
    out, _ = made
    bag = read_human_bag(out, hand_spec)
    schedule = HumanBagSchedule(bag, loop=True)
    schedule.start(1_000)
    first = schedule.due(1_000)
    assert first and first[0][2] == 1_000
    length = int(max(bag.skeleton_ns[-1], bag.fsr_ns[-1]) - bag.start_ns)
    events = schedule.due(1_000 + length)
    kinds = [k for k, _, _ in first + events]
    assert kinds.count(SKELETON) == bag.skeleton_ns.size and kinds.count(FSR) == bag.fsr_ns.size
    assert schedule.playing and schedule.plays == 2


def test_from_a_dataset_folder_checks_the_split(tmp_path, hand_spec):
    config = GeneratorConfig()
    record = generate_episode(config, 45, 0, hand_spec)
    write_dataset(tmp_path / "data", [record], hand_spec=hand_spec, generator_config=config.to_dict(),
                  check_splits=False)
    summary = make_human_bag(tmp_path / "bag", data=str(tmp_path / "data"), split="test", episode_index=45)
    assert summary["episode_index"] == 45 and summary["split"] == "test"
    assert load_scene(tmp_path / "bag").source["dataset"] == str(tmp_path / "data")
    with pytest.raises(ValueError, match="in the test split, not train"):
        make_human_bag(tmp_path / "bag2", data=str(tmp_path / "data"), split="train", episode_index=45)
