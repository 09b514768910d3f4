"""The paper's metrics on hand-made trajectories, with hand-computed values."""
import numpy as np
import pytest

from reforce_core.evaluation.metrics import (
    EpisodeOutcome,
    EpisodeScoreAccumulator,
    active_fingers_time_avg,
    command_chatter,
    contact_fingers,
    force_tracking_error,
    is_over_force,
    is_severe_missing_contact,
    mean_interval,
    over_force_at_first_touch,
    over_force_phase,
    per_finger_error,
    rate_interval,
    score_episode,
    summarize,
)

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def test_force_tracking_error_is_the_mean_over_time_and_fingertips():
    force = np.array([[1.0, 0.0], [0.0, 0.5]])
    ref = np.array([[0.0, 0.0], [1.0, 0.0]])
    # |1| + |0| + |−1| + |0.5| = 2.5 over 2 steps × 2 fingertips
    assert force_tracking_error(force, ref) == pytest.approx(0.625)
    assert np.allclose(per_finger_error(force, ref), [1.0, 0.25])
    with pytest.raises(ValueError):
        force_tracking_error(force, ref[:1])


def _outcome(e_f, n_steps, family="cylinder", **kw):
    base = dict(controller="c", episode_index=kw.pop("episode_index", 0), object_family=family,
                perturbation="nominal", seed=0, n_steps=n_steps, e_f=e_f, per_finger_e_f=[e_f] * 5,
                max_force_n=1.0, threshold_n=3.0, active_fingers=[True] * 5, held=True, success=True)
    base.update(kw)
    return EpisodeOutcome(**base)


def test_episodes_of_different_lengths_weigh_equally():
    # Episode A: 2 steps with |error| 0.25 everywhere; episode B: 6 steps with |error| 1.0.
    a = score_episode("c", 0, "cylinder", "nominal", 0, np.full((2, 5), 0.25), np.zeros((2, 5)),
                      np.full((2, 5), 0.3), 3.0, {"held": True, "object_slip_m": 0.0})
    b = score_episode("c", 1, "box", "nominal", 0, np.full((6, 5), 1.0), np.zeros((6, 5)),
                      np.full((6, 5), 1.0), 3.0, {"held": True, "object_slip_m": 0.0})
    summary = summarize([a, b], FINGERS)
    assert summary["e_f_n"] == pytest.approx(0.625)          # (0.25 + 1.0) / 2, not (2·0.25 + 6·1.0) / 8 = 0.8125
    assert summary["e_f_std_n"] == pytest.approx(np.std([0.25, 1.0], ddof=1))
    assert summary["per_object_family"]["box"]["e_f_n"] == pytest.approx(1.0)
    assert summary["per_finger_e_f_n"]["index"] == pytest.approx(0.625)


def test_contact_missing_contact_and_over_force_thresholds():
    force_true = np.zeros((4, 5))
    force_true[2, 0] = 0.051                                  # touches
    force_true[1, 1] = 0.05                                   # exactly the threshold: no contact
    force_true[3, 2] = 0.9
    active = contact_fingers(force_true)
    assert active.tolist() == [True, False, True, False, False]
    assert is_severe_missing_contact(active)                  # 3 fingers never touched
    active[1] = True
    assert not is_severe_missing_contact(active)              # 2 fingers never touched
    assert is_over_force(force_true, 0.9) and not is_over_force(force_true, 1.0)


def test_force_safe_success_needs_held_safe_and_contact():
    ok = np.zeros((3, 5))
    ok[1] = 0.5
    hold = {"held": True, "object_slip_m": 0.001}
    assert score_episode("c", 0, "paper_cup", "nominal", 0, ok, ok, ok, 1.0, hold).success
    over = ok.copy()
    over[2, 3] = 1.2
    result = score_episode("c", 0, "paper_cup", "nominal", 0, over, ok, over, 1.0, hold)
    assert result.over_force and not result.success
    dropped = score_episode("c", 0, "paper_cup", "nominal", 0, ok, ok, ok, 1.0, {"held": False, "object_slip_m": 0.05})
    assert not dropped.success
    sparse = np.zeros((3, 5))
    sparse[1, :2] = 0.5
    missing = score_episode("c", 0, "paper_cup", "nominal", 0, sparse, sparse, sparse, 1.0, hold)
    assert missing.severe_missing and not missing.success and sum(missing.active_fingers) == 2


def test_summary_counts_failed_simulations_without_averaging_them():
    done = [_outcome(0.1, 10, episode_index=0), _outcome(0.3, 20, episode_index=1, success=False, over_force=True)]
    failed = EpisodeOutcome(controller="c", episode_index=2, object_family="cylinder", perturbation="stiffness",
                            seed=5, n_steps=7, failed=True, failure_reason="diverged", failed_at_step=6)
    summary = summarize(done + [failed], FINGERS)
    assert summary["episodes"] == 3 and summary["completed"] == 2 and summary["sim_failed"] == 1
    assert summary["e_f_n"] == pytest.approx(0.2)
    assert summary["force_safe_success_rate"] == pytest.approx(1 / 3)
    assert summary["over_force"] == 1
    assert summary["sim_failed_episodes"] == [{"episode_index": 2, "seed": 5, "perturbation": "stiffness",
                                               "failed_at_step": 6, "reason": "diverged"}]
    assert summary["mean_active_fingers"] == pytest.approx(5.0)


def test_paired_ratio_and_its_bootstrap_interval():
    from reforce_core.evaluation.evaluate import paired_ratio, paired_ratio_interval

    def pair(errors_a, errors_b):
        return ([_outcome(e, 10, controller="a", episode_index=i) for i, e in enumerate(errors_a)] +
                [_outcome(e, 10, controller="b", episode_index=i) for i, e in enumerate(errors_b)])

    # Every episode at the same ratio: every resample gives it, so the interval is that point.
    same = pair([0.05, 0.1, 0.4, 0.2], [0.1, 0.2, 0.8, 0.4])
    assert paired_ratio(same, "a", "b") == pytest.approx(0.5)
    assert paired_ratio_interval(same, "a", "b") == pytest.approx([0.5, 0.5])
    # Ratios that vary: an interval around the ratio of means, narrower with more episodes,
    # and the same for the same seed.
    rng = np.random.default_rng(3)
    den = rng.uniform(0.05, 0.5, 400)
    num = den * rng.uniform(0.5, 1.2, 400)
    few, many = pair(num[:40], den[:40]), pair(num, den)
    low, high = paired_ratio_interval(many, "a", "b")
    assert low < paired_ratio(many, "a", "b") < high
    few_low, few_high = paired_ratio_interval(few, "a", "b")
    assert few_high - few_low > high - low
    assert paired_ratio_interval(many, "a", "b") == [low, high]
    # Only the episodes both completed count; no common episode: no ratio, no interval.
    failed = pair([0.1, 0.2], [0.2, 0.4]) + [_outcome(None, 3, controller="a", episode_index=5, failed=True),
                                             _outcome(9.0, 10, controller="b", episode_index=5)]
    assert paired_ratio(failed, "a", "b") == pytest.approx(0.5)
    assert paired_ratio_interval(failed, "a", "b") == pytest.approx([0.5, 0.5])
    assert paired_ratio_interval(pair([0.1], [0.2]), "a", "missing") is None


def test_active_fingers_ever_touched_and_time_averaged_on_a_hand_made_episode():
    # 4 steps, 5 fingers: thumb in contact at every step, index at steps 2-3, middle at step 3 only,
    # ring never, pinky only at step 0 (a brief touch).
    force_true = np.zeros((4, 5))
    force_true[:, 0] = 0.5
    force_true[2:, 1] = 0.2
    force_true[3, 2] = 0.1
    force_true[0, 4] = 0.06
    # Per step in contact: 2, 1, 2, 3 fingers -> time average 8 / 4 = 2.0; ever touched: 4 fingers.
    assert active_fingers_time_avg(force_true) == pytest.approx(2.0)
    outcome = score_episode("c", 0, "box", "nominal", 0, force_true, force_true, force_true, 3.0,
                            {"held": True, "object_slip_m": 0.0})
    assert sum(outcome.active_fingers) == 4 and outcome.active_fingers_time_avg == pytest.approx(2.0)
    # A second episode: one finger in contact at one of two steps -> ever 1, time average 0.5.
    other = np.zeros((2, 5))
    other[1, 3] = 1.0
    second = score_episode("c", 1, "box", "nominal", 0, other, other, other, 3.0, {"held": True, "object_slip_m": 0.0})
    summary = summarize([outcome, second], FINGERS)
    assert summary["mean_active_fingers"] == pytest.approx((4 + 1) / 2)
    assert summary["mean_active_fingers_time_avg"] == pytest.approx((2.0 + 0.5) / 2)
    with pytest.raises(ValueError, match="force_true"):
        active_fingers_time_avg(np.zeros((0, 5)))


def test_intervals_of_the_mean_and_of_a_rate_match_hand_computed_values():
    # values 1, 2, 3: mean 2, sample std 1, half width 1.96 / sqrt(3) = 1.1316
    low, high = mean_interval([1.0, 2.0, 3.0])
    assert low == pytest.approx(2 - 1.96 / np.sqrt(3)) and high == pytest.approx(2 + 1.96 / np.sqrt(3))
    assert mean_interval([0.4]) == [0.4, 0.4]
    # Wilson: 5 of 10, z = 1.96: centre 0.5, half width 1.96 sqrt(0.025 + 0.0096) / 1.38416 = 0.2634
    low, high = rate_interval(5, 10)
    assert low == pytest.approx(0.2366, abs=1e-4) and high == pytest.approx(0.7634, abs=1e-4)
    assert rate_interval(0, 10)[0] == 0.0 and rate_interval(0, 10)[1] > 0   # never below zero
    summary = summarize([_outcome(0.1, 10, episode_index=0), _outcome(0.3, 10, episode_index=1)], FINGERS)
    assert summary["ci95"]["e_f_n"][0] < 0.2 < summary["ci95"]["e_f_n"][1]


def test_an_over_force_is_placed_in_the_phase_where_it_first_happens():
    timeline = {"squeeze_end": 0.03, "hold_end": 0.06}
    force = np.zeros((8, 5))
    force[4, 2] = 3.2          # step 4 = 0.04 s: in the hold
    force[7, 1] = 5.0          # later, in the release: the first one counts
    assert over_force_phase(force, 3.0, timeline, 100.0) == "hold"
    force[1, 0] = 3.0          # step 1: at the threshold, during the squeeze
    assert over_force_phase(force, 3.0, timeline, 100.0) == "onset"
    assert over_force_phase(force, 6.0, timeline, 100.0) is None
    outcome = score_episode("c", 0, "box", "nominal", 0, force, force, force, 3.0,
                            {"held": True, "object_slip_m": 0.0}, timeline_s=timeline, control_rate_hz=100.0)
    summary = summarize([outcome], FINGERS)
    assert outcome.over_force_phase == "onset"
    assert summary["over_force_by_phase"] == {"onset": 1, "hold": 0, "release": 0}


def test_an_over_force_on_a_first_sample_in_contact_is_an_impact():
    force = np.zeros((8, 5))
    force[3, 2] = 0.04         # under the 0.05 N contact level: the middle finger is still free at step 3
    force[4, 2] = 3.5          # ... and reads 3.5 N at step 4: an impact
    assert over_force_at_first_touch(force, 3.0)
    force[3, 2] = 1.0          # in contact one step before: a rise feedback could have seen
    assert not over_force_at_first_touch(force, 3.0)
    force[4, 4] = 3.1          # another finger crosses on the same step from free space: still an impact
    assert over_force_at_first_touch(force, 3.0)
    assert not over_force_at_first_touch(force, 4.0)    # never over this threshold
    first = np.zeros((3, 5))
    first[0, 0] = 3.0          # over on the episode's first step
    assert over_force_at_first_touch(first, 3.0)
    assert not over_force_at_first_touch(np.zeros((3, 5)), 3.0)


@pytest.mark.parametrize("chunk", [1, 2, 4, 8])
def test_the_impact_flag_is_the_same_scored_whole_or_chunk_by_chunk(chunk):
    timeline = {"squeeze_end": 0.03, "hold_end": 0.06}
    pose = np.zeros((8, 7))
    for before in (0.0, 1.0):          # an impact, then a rise from contact
        force = np.zeros((8, 5))
        force[3, 1] = before
        force[4, 1] = 3.4
        whole = score_episode("c", 0, "box", "nominal", 0, force, force, force, 3.0,
                              {"held": True, "object_slip_m": 0.0}, timeline_s=timeline, control_rate_hz=100.0)
        scorer = EpisodeScoreAccumulator(5, 3.0, 100.0, watch_steps=[3, 6, 7])
        for start in range(0, 8, chunk):
            part = slice(start, start + chunk)
            scorer.update(force[part], force[part], force[part], pose[part], pose[part])
        chunked = scorer.outcome("c", 0, "box", "nominal", 0, timeline)
        assert whole.over_force_at_first_touch == chunked.over_force_at_first_touch == (before == 0.0)
        summary = summarize([whole], FINGERS)
        assert summary["over_force_at_first_touch"] == int(before == 0.0)
        assert summary["per_perturbation"]["nominal"]["over_force_at_first_touch"] == int(before == 0.0)


def test_command_chatter_counts_reversals_of_a_flexion_command_in_contact_only(hand_spec):
    # The index's first flexion joint swings +0.08 / -0.08 rad on alternate ticks from tick 1 on; its force is
    # 1 N on ticks 0-5 and 0 after. Steps 0->1 .. 7->8 alternate in sign, so every tick from 2 on reverses the
    # step before it: ticks 2..8. In contact (force on that tick or the one before): ticks 2..6.
    index = hand_spec.finger_names.index("index")
    joint = next(j for j in hand_spec.finger_joint_indices[index] if hand_spec.flexion_mask[j])
    q = np.zeros((9, hand_spec.n_joints))
    q[1::2, joint] = 0.08
    force = np.zeros((9, hand_spec.n_fingers))
    force[:6, index] = 1.0
    assert command_chatter(q, force, hand_spec) == (5, 6)
    # Steps of 0.04 rad are not over the 0.04 rad reversal size; a non-flexion joint never counts.
    assert command_chatter(q * 0.5, force, hand_spec) == (0, 6)
    other = next(j for j in range(hand_spec.n_joints) if not hand_spec.flexion_mask[j])
    swinging = np.zeros_like(q)
    swinging[1::2, other] = 0.08
    assert command_chatter(swinging, force, hand_spec) == (0, 6)
    assert command_chatter(q[:2], force[:2], hand_spec) == (0, 2)
