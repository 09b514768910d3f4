"""The episode generator: reproducible, validated, and shaped like the paper's data."""
import numpy as np
import pytest

from reforce_core.data.episode import PHASES
from reforce_core.data.generator import GeneratorConfig, generate_episode, synthesise_family
from reforce_core.data.splits import SPLITS, split_of_family


@pytest.fixture(scope="module")
def episodes():
    config = GeneratorConfig()
    return [generate_episode(config, i, base_seed=11) for i in range(0, 40, 2)]


def test_same_seed_gives_identical_episode():
    config = GeneratorConfig()
    a = generate_episode(config, 5, base_seed=3)
    b = generate_episode(config, 5, base_seed=3)
    for name, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, b.arrays()[name], err_msg=name)
    assert a.params == b.params
    c = generate_episode(config, 5, base_seed=4)
    assert not np.array_equal(a.q_cmd, c.q_cmd) or a.q_cmd.shape != c.q_cmd.shape


def test_episodes_of_a_family_share_object_and_grasp():
    config = GeneratorConfig(episodes_per_family=3)
    first, second = generate_episode(config, 3, 0), generate_episode(config, 5, 0)
    assert first.family_index == second.family_index == 1
    shared = {k: v for k, v in first.params["family"].items() if k != "object_in_base_m"}
    assert shared == {k: v for k, v in second.params["family"].items() if k != "object_in_base_m"}
    # Each episode jitters the object a little off the synthesised placement.
    assert first.params["family"]["object_in_base_m"] != second.params["family"]["object_in_base_m"]
    assert first.split == second.split == split_of_family(1, config.split_seed)


@pytest.mark.parametrize("field, value, message", [
    ("object_families", ("cylinder", "teapot"), "object_families.*teapot"),
    ("episodes_per_family", 0, "episodes_per_family"),
    ("physics_rate_hz", 450.0, "physics_rate_hz"),
    ("hold_s", (1.0, 0.5), "hold_s"),
    ("missing_contact_prob", 1.5, "missing_contact_prob"),
])
def test_invalid_config_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        GeneratorConfig(**{field: value})


def test_config_round_trips_through_dict():
    config = GeneratorConfig(episodes_per_family=2, object_families=("box", "paper_cup"))
    assert GeneratorConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown generator config field"):
        GeneratorConfig.from_dict({"episodes": 3})


def test_episode_arrays_are_consistent(episodes, hand_spec):
    for ep in episodes:
        ep.validate(hand_spec.n_joints, hand_spec.n_fingers)
        assert ep.split in SPLITS
        assert not ep.failed
        assert np.all(ep.q_cmd >= hand_spec.lower - 1e-6) and np.all(ep.q_cmd <= hand_spec.upper + 1e-6)
        assert set(np.unique(ep.phase)) <= set(range(len(PHASES)))
        assert ep.params["family"]["object"]["family"] in GeneratorConfig().object_families


def test_force_distribution_is_concentrated_near_zero_with_a_tail(episodes):
    forces = np.concatenate([ep.force_true for ep in episodes]).ravel()
    assert np.median(forces) < 0.1
    assert np.percentile(forces, 99) > 1.0
    assert forces.max() < 30.0
    contact = forces > 0.05
    assert 0.05 < contact.mean() < 0.8


def test_data_holds_missing_contacts_and_releases(episodes):
    never_touched = [(ep.force_true > 0.05).sum(axis=0) == 0 for ep in episodes]
    assert any(row.any() for row in never_touched), "some finger should never touch (missing contact)"
    assert any(ep.params["plan"]["partial_release"] for ep in episodes)
    # Contact ends: forces after the release are smaller than at the hold.
    ratios = []
    for ep in episodes:
        hold = ep.phase == PHASES.index("hold")
        rest = ep.phase == PHASES.index("rest")
        if hold.any() and rest.any() and ep.force_true[hold].sum() > 0:
            ratios.append(ep.force_true[rest].sum(axis=1).mean() / ep.force_true[hold].sum(axis=1).mean())
    assert np.median(ratios) < 0.5


def test_force_regulated_demonstrations_track_their_target(episodes):
    """Fingers that should press reach a force near their target level during the hold."""
    reached = []
    for ep in episodes:
        hold = np.flatnonzero(ep.phase == PHASES.index("hold"))
        for finger, p in enumerate(ep.params["plan"]["fingers"]):
            if p["force_level_n"] > 0.3 and hold.size > 20:
                achieved = np.median(ep.force_true[hold[len(hold) // 2:], finger])
                reached.append(0.4 * p["force_level_n"] < achieved < 2.5 * p["force_level_n"])
    assert len(reached) > 10 and np.mean(reached) > 0.6


def test_most_grasps_hold_the_object(episodes):
    held = [ep.params["hold_result"]["held"] for ep in episodes]
    assert np.mean(held) > 0.5


def test_grasp_synthesis_touches_with_most_fingers():
    config = GeneratorConfig()
    touched = [sum(synthesise_family(config, f, base_seed=2).finger_touched) for f in range(6)]
    assert np.mean(touched) >= 3
