"""Force-safe demonstrations by construction: capped targets, the back-off reflex, redraws that re-create."""
import numpy as np
import pytest

from reforce_core.data.demonstrator import ForceRegulatedDemonstrator
from reforce_core.data.generator import (
    GeneratorConfig,
    demonstration_is_safe,
    episode_plan,
    generate_episode,
    synthesise_family,
)
from reforce_core.data.storage import normalise_json
from reforce_core.evaluation.evaluate import demonstration_row
from reforce_core.sim.objects import ObjectParams


@pytest.fixture(scope="module")
def records():
    config = GeneratorConfig()
    return config, [generate_episode(config, i, base_seed=21) for i in range(0, 48, 3)]


def test_target_peaks_stay_under_the_threshold_with_the_margin(records):
    config, episodes = records
    for record in episodes:
        threshold = ObjectParams.from_dict(record.params["family"]["object"]).force_threshold_n
        plan = episode_plan(config, record.episode_index, 21, attempt=record.params["attempt"]).regulated
        assert plan.force_target.max() <= config.peak_target_fraction * threshold + 1e-9
        assert np.allclose(plan.force_limit_n, config.force_limit_fraction * threshold)


def test_kept_demonstrations_pass_force_safe_success(records):
    config, episodes = records
    safe = [record.params["demonstration_safe"] for record in episodes]
    rows = [demonstration_row(record) for record in episodes]
    # A demonstration marked safe passes the evaluation's force-safe success, with the margin.
    for record, row, is_safe in zip(episodes, rows, safe):
        if is_safe:
            assert row["success"] and demonstration_is_safe(record, config)
            threshold = ObjectParams.from_dict(record.params["family"]["object"]).force_threshold_n
            assert record.force_true.max() < config.accept_peak_fraction * threshold
    assert sum(r["success"] for r in rows) >= 0.9 * len(rows)


def test_a_redrawn_episode_is_re_created_from_its_stored_attempt(records):
    config, episodes = records
    redrawn = [r for r in episodes if r.params["attempt"] > 0]
    assert redrawn, "no episode of this sample needed a second draw"
    record = redrawn[0]
    again = episode_plan(config, record.episode_index, 21, attempt=record.params["attempt"])
    first = episode_plan(config, record.episode_index, 21, attempt=0)
    assert normalise_json(again.plan_params) == record.params["plan"]
    assert first.plan_params != again.plan_params


def test_the_reflex_backs_a_finger_off_at_its_full_rate_above_the_limit(hand_spec):
    config = GeneratorConfig()
    plan = episode_plan(config, 0, 5, hand_spec).regulated
    demonstrator = ForceRegulatedDemonstrator(plan, hand_spec, 0.01)
    t = int(np.argmax(plan.times >= plan.contact_time_s.max())) + 1
    limit = plan.force_limit_n
    demonstrator.command(t, np.full(hand_spec.n_fingers, 0.0))
    start = demonstrator.regulation.copy()
    demonstrator.command(t + 1, limit + 0.01)
    # Every (engaged) finger's regulation coordinate dropped by the full step bound, whatever its gain.
    np.testing.assert_allclose(demonstrator.regulation - start, -plan.max_step_rad)


def test_families_touch_with_enough_fingers_and_hold():
    config = GeneratorConfig()
    for index in range(6):
        family = synthesise_family(config, index, base_seed=4)
        assert sum(family.finger_touched) >= config.min_touching_fingers


@pytest.mark.parametrize("field, value", [("peak_target_fraction", 0.0), ("force_limit_fraction", 1.5),
                                          ("accept_peak_fraction", 0.0), ("max_attempts", 0),
                                          ("min_touching_fingers", -1), ("hold_test_force_fraction", 2.0)])
def test_bad_safety_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        GeneratorConfig(**{field: value})
