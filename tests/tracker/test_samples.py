"""Post-hoc targets, action labels, augmentations and the streaming sample buffer."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.tracker.config import FIVE_DEGREES_RAD, SampleConfig, TrackerConfigError
from reforce_core.tracker.samples import (KIND_BASE, KIND_DRIFT, KIND_STALL, SampleBatch, SampleBuilder,
                                          SampleStream, apply_observation_noise, apply_pose_drift,
                                          apply_reference_stall, episode_targets)
from tracker_synthetic import synthetic_episode

QUIET = dict(joint_noise_std_rad=0.0, force_noise_std_n=0.0, force_dropout_prob=0.0)


def five_frame_episode(hand):
    """q_cmd_t = t² · v, q_obs_t = q_cmd_t − 0.01, force_t = [0, 1, 3, 2, 0.5]_t · w."""
    record = synthetic_episode(hand, 0, n_steps=5)
    v = np.linspace(0.01, 0.12, hand.n_joints)
    w = np.arange(1, hand.n_fingers + 1, dtype=float)
    t = np.arange(5, dtype=float)[:, None]
    record.q_cmd = t ** 2 * v
    record.q_obs = record.q_cmd - 0.01
    record.force = np.array([0.0, 1.0, 3.0, 2.0, 0.5])[:, None] * w
    return record, v, w


def base_batch(targets, rows=None):
    rows = np.arange(len(targets)) if rows is None else rows
    return SampleBatch(q_obs=targets.q_obs[rows].copy(), force=targets.force[rows].copy(),
                       q_star=targets.q_star[rows].copy(), force_star=targets.force_star[rows].copy(),
                       delta_q=targets.delta_q[rows].copy(), kind=np.zeros(len(rows), np.int8),
                       frame=rows.astype(np.int32))


def test_targets_and_labels_by_hand_with_shortened_window(hand_spec):
    record, v, w = five_frame_episode(hand_spec)
    targets = episode_targets(record, hand_spec, SampleConfig())
    # T = 5: states t = 0..3, windows K_t = min(16, 4 − t) = 4, 3, 2, 1; the last frame gives no sample.
    assert len(targets) == 4
    np.testing.assert_array_equal(targets.window, [4, 3, 2, 1])
    # q*_t = mean of (t+k)², k = 1..K_t: (1+4+9+16)/4, (4+9+16)/3, (9+16)/2, 16.
    np.testing.assert_allclose(targets.q_star, np.array([7.5, 29 / 3, 12.5, 16.0])[:, None] * v, rtol=1e-12)
    # F*_t = mean of force_{t+1..t+K_t}: (1+3+2+.5)/4, (3+2+.5)/3, (2+.5)/2, .5.
    np.testing.assert_allclose(targets.force_star, np.array([1.625, 5.5 / 3, 1.25, 0.5])[:, None] * w, rtol=1e-12)
    # Δq_t = q_cmd_{t+1} − q_cmd_t = (2t+1) v; the state input is the measured q_obs.
    np.testing.assert_allclose(targets.delta_q, np.array([1.0, 3, 5, 7])[:, None] * v, rtol=1e-12)
    np.testing.assert_allclose(targets.q_obs, record.q_obs[:4])
    np.testing.assert_allclose(targets.force, record.force[:4])


def test_response_label_timing_pairs_each_state_with_the_answer_to_its_own_reading(hand_spec):
    record, v, w = five_frame_episode(hand_spec)
    targets = episode_targets(record, hand_spec, SampleConfig(label_timing="response"))
    # States t = 1..3 (t = 0 has no command before it); Δq_t = q_cmd_t − q_cmd_{t−1} = (2t − 1) v,
    # inputs and targets are those of state t.
    assert len(targets) == 3
    np.testing.assert_allclose(targets.delta_q, np.array([1.0, 3, 5])[:, None] * v, rtol=1e-12)
    np.testing.assert_allclose(targets.q_demo_next, record.q_cmd[1:4])
    np.testing.assert_allclose(targets.q_obs, record.q_obs[1:4])
    np.testing.assert_allclose(targets.force, record.force[1:4])
    np.testing.assert_allclose(targets.q_star, np.array([29 / 3, 12.5, 16.0])[:, None] * v, rtol=1e-12)
    np.testing.assert_array_equal(targets.window, [3, 2, 1])
    # Two frames give no response sample.
    short = synthetic_episode(hand_spec, 0, n_steps=2)
    assert episode_targets(short, hand_spec, SampleConfig(label_timing="response")) is None
    assert len(episode_targets(short, hand_spec, SampleConfig())) == 1


def test_horizon_caps_the_window(hand_spec):
    record, v, _ = five_frame_episode(hand_spec)
    targets = episode_targets(record, hand_spec, SampleConfig(future_horizon_frames=2))
    np.testing.assert_array_equal(targets.window, [2, 2, 2, 1])
    np.testing.assert_allclose(targets.q_star, np.array([2.5, 6.5, 12.5, 16.0])[:, None] * v, rtol=1e-12)


def test_observed_label_joints_use_q_obs(hand_spec):
    record, v, _ = five_frame_episode(hand_spec)
    record.q_obs = record.q_cmd * 0.5
    targets = episode_targets(record, hand_spec, SampleConfig(label_joints="observed"))
    np.testing.assert_allclose(targets.delta_q, 0.5 * np.array([1.0, 3, 5, 7])[:, None] * v, rtol=1e-12)
    np.testing.assert_allclose(targets.q_star[0], 0.5 * 7.5 * v, rtol=1e-12)


def test_one_frame_episode_gives_no_samples_and_bad_arrays_are_named(hand_spec):
    assert SampleBuilder(hand_spec, SampleConfig()).build(synthetic_episode(hand_spec, 0, n_steps=1),
                                                           np.random.default_rng(0)) is None
    record = synthetic_episode(hand_spec, 0, n_steps=5)
    record.force[2, 1] = np.nan
    with pytest.raises(ValueError, match="'force' holds non-finite"):
        episode_targets(record, hand_spec, SampleConfig())


def test_reference_stall_changes_only_flexion_references_of_force_active_fingers(hand_spec):
    record = synthetic_episode(hand_spec, 3, n_steps=60)
    config = SampleConfig(**QUIET)
    targets = episode_targets(record, hand_spec, config)
    states = np.arange(1, len(targets))
    batch = base_batch(targets, states)
    apply_reference_stall(batch, targets, np.arange(len(states)), states, hand_spec, config, np.random.default_rng(1))

    for name in ("q_obs", "force", "force_star", "delta_q"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(targets, name)[states], err_msg=name)
    active = targets.force_star[states] >= 0.1
    may_change = active[:, hand_spec.joint_finger] & hand_spec.flexion_mask
    changed = batch.q_star != targets.q_star[states]
    assert changed.any(), "the episode should have force-active fingers"
    assert not (changed & ~may_change).any(), "stall touched an exempt joint or a low-force finger"
    # Each stalled row holds q* of one earlier frame t − k, k in [1, 16], on all its stalled joints.
    for row in np.flatnonzero(changed.any(axis=1)):
        t = states[row]
        cols = may_change[row]
        matches = [s for s in range(max(t - 16, 0), t)
                   if np.array_equal(batch.q_star[row, cols], targets.q_star[s, cols])]
        assert matches, f"row {row}: stalled reference is not an earlier q*"
        np.testing.assert_array_equal(batch.q_star[row, ~cols], targets.q_star[t, ~cols])


def test_stall_offset_shifts_each_stalled_finger_by_one_bounded_offset(hand_spec):
    record = synthetic_episode(hand_spec, 3, n_steps=60)
    config = SampleConfig(**QUIET, stall_offset_max_rad=0.2)
    pure = SampleConfig(**QUIET)
    targets = episode_targets(record, hand_spec, config)
    states = np.arange(1, len(targets))
    rows = np.arange(len(states))
    shifted, stalled = base_batch(targets, states), base_batch(targets, states)
    apply_reference_stall(shifted, targets, rows, states, hand_spec, config, np.random.default_rng(1))
    apply_reference_stall(stalled, targets, rows, states, hand_spec, pure, np.random.default_rng(1))
    for name in ("q_obs", "force", "force_star", "delta_q"):
        np.testing.assert_array_equal(getattr(shifted, name), getattr(targets, name)[states], err_msg=name)
    offset = shifted.q_star - stalled.q_star   # same lags (same generator draws first), plus the offsets
    active = targets.force_star[states] >= 0.1
    may_change = active[:, hand_spec.joint_finger] & hand_spec.flexion_mask
    assert np.all(offset[~may_change] == 0.0)
    assert np.all(np.abs(offset) <= 0.2 + 1e-12) and np.abs(offset[may_change]).max() > 0.05
    for finger, joints in enumerate(hand_spec.finger_joint_indices):
        flex = [j for j in joints if hand_spec.flexion_mask[j]]
        finger_offsets = offset[:, flex]
        np.testing.assert_allclose(finger_offsets, finger_offsets[:, :1].repeat(len(flex), axis=1), atol=1e-12)


def test_pose_drift_changes_only_low_force_fingers_observation_and_label(hand_spec):
    record = synthetic_episode(hand_spec, 3, n_steps=60)
    config = SampleConfig(**QUIET)
    targets = episode_targets(record, hand_spec, config)
    states = np.arange(len(targets))
    batch = base_batch(targets, states)
    apply_pose_drift(batch, targets, states, states, hand_spec, config, np.random.default_rng(2))

    for name in ("force", "q_star", "force_star"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(targets, name), err_msg=name)
    low = (targets.force_star < 0.1)[:, hand_spec.joint_finger]
    assert low.any() and (~low).any()
    np.testing.assert_array_equal(batch.q_obs[~low], targets.q_obs[~low])
    np.testing.assert_array_equal(batch.delta_q[~low], targets.delta_q[~low])
    # Drifted joints lie between q and one limit, with one direction and one fraction per finger.
    q, q_drift = targets.q_obs, batch.q_obs
    for row in range(len(states)):
        for finger, joints in enumerate(hand_spec.finger_joint_indices):
            j = list(joints)
            if not low[row, j[0]]:
                continue
            fractions = []
            for limit in (hand_spec.lower[j], hand_spec.upper[j]):
                gap = limit - q[row, j]
                ok = np.abs(gap) > 1e-9
                if ok.any():
                    fractions.append(((q_drift[row, j] - q[row, j])[ok] / gap[ok]))
            assert any(np.all(f >= -1e-9) and np.all(f <= 0.5 + 1e-9) and np.ptp(f) < 1e-9 for f in fractions)
    recovery = np.clip(targets.q_demo_next - q_drift, -FIVE_DEGREES_RAD, FIVE_DEGREES_RAD)
    np.testing.assert_allclose(batch.delta_q[low], recovery[low], rtol=0, atol=1e-15)
    assert np.all(np.abs(batch.delta_q[low]) <= FIVE_DEGREES_RAD + 1e-15)


def test_observation_noise_touches_only_measurements_and_dropout_reads_zero(hand_spec):
    record = synthetic_episode(hand_spec, 5, n_steps=400)
    targets = episode_targets(record, hand_spec, SampleConfig())
    batch = base_batch(targets)
    config = SampleConfig(joint_noise_std_rad=0.01, force_noise_std_n=0.1, force_dropout_prob=0.3)
    apply_observation_noise(batch, config, np.random.default_rng(3))
    for name in ("q_star", "force_star", "delta_q"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(targets, name), err_msg=name)
    joint_noise = batch.q_obs - targets.q_obs
    assert 0.009 < joint_noise.std() < 0.011
    dropped = batch.force == 0.0
    assert 0.27 < dropped.mean() < 0.33
    force_noise = (batch.force - targets.force)[~dropped]
    assert 0.09 < force_noise.std() < 0.11


def _force_regulated(record, hand, contact_time_s, gain_rad_per_ns):
    record.params = {"plan": {"motion_mode": "force_regulated", "fingers": [
        {"contact_time_s": contact_time_s[f], "force_gain_rad_per_ns": gain_rad_per_ns[f]}
        for f in range(hand.n_fingers)]}}
    return record


def test_force_response_labels_move_flexion_labels_against_the_force_noise(hand_spec):
    record = synthetic_episode(hand_spec, 5, n_steps=60)
    record.force[:] = 0.0                        # no early contact: engagement is the planned time alone
    dt = 1.0 / record.control_rate_hz
    contact_time = [0.2 + 0.1 * f for f in range(hand_spec.n_fingers)]
    gain = [0.1 * (f + 1) for f in range(hand_spec.n_fingers)]
    _force_regulated(record, hand_spec, contact_time, gain)
    config = SampleConfig(force_noise_std_n=0.1, joint_noise_std_rad=0.0, force_dropout_prob=0.0,
                          force_response_labels=True)
    targets = episode_targets(record, hand_spec, config)
    times = np.arange(len(targets)) * dt
    for f in range(hand_spec.n_fingers):
        expected = np.where(times >= contact_time[f], gain[f] * dt, 0.0)
        np.testing.assert_allclose(targets.force_gain_step[:, f], expected)
    batch = base_batch(targets)
    apply_observation_noise(batch, config, np.random.default_rng(0), hand_spec, targets.force_gain_step)
    noise = batch.force - targets.force
    shift = batch.delta_q - targets.delta_q
    for j in range(hand_spec.n_joints):
        f = hand_spec.joint_finger[j]
        expected = -targets.force_gain_step[:, f] * noise[:, f] if hand_spec.flexion_mask[j] else 0.0
        np.testing.assert_allclose(shift[:, j], expected, atol=1e-15)
    assert np.abs(shift).max() > 0


def test_force_response_labels_engage_early_on_measured_contact_and_refuse_other_demos(hand_spec):
    record = synthetic_episode(hand_spec, 6, n_steps=30)
    record.force[:] = 0.0
    record.force[10, 0] = 0.5                    # thumb touches before its planned time
    _force_regulated(record, hand_spec, [10.0] * hand_spec.n_fingers, [0.3] * hand_spec.n_fingers)
    config = SampleConfig(force_response_labels=True)
    gain_step = episode_targets(record, hand_spec, config).force_gain_step
    assert np.all(gain_step[:10, 0] == 0) and np.all(gain_step[10:, 0] > 0)
    assert np.all(gain_step[:, 1:] == 0)
    record.params = {"plan": {"motion_mode": "squeeze_depth"}}
    with pytest.raises(ValueError, match="force-regulated"):
        episode_targets(record, hand_spec, config)


def test_force_offsets_give_the_force_laws_bounded_answer_on_engaged_fingers_only(hand_spec):
    from reforce_core.data.demonstrator import MAX_REGULATION_STEP_RAD
    from reforce_core.tracker.samples import apply_force_offsets

    record = synthetic_episode(hand_spec, 7, n_steps=400)
    gain = [0.2, 0.4, 0.6, 2.0, 0.3][:hand_spec.n_fingers]
    _force_regulated(record, hand_spec, [2.0] * hand_spec.n_fingers, gain)
    config = SampleConfig(force_offset_prob=0.5, force_offset_max_n=5.0)
    targets = episode_targets(record, hand_spec, config)
    batch = base_batch(targets)
    apply_force_offsets(batch, config, np.random.default_rng(1), hand_spec, targets.force_gain_step)
    offset = batch.force - targets.force
    engaged = targets.force_gain_step > 0
    assert np.all(offset[~engaged] == 0)
    assert 0.4 < (offset[engaged] != 0).mean() < 0.6
    assert np.all(batch.force >= -1e-12) and offset.max() > 4.0      # never a negative reading
    expected = np.clip(-targets.force_gain_step * offset, -MAX_REGULATION_STEP_RAD, MAX_REGULATION_STEP_RAD)
    shift = batch.delta_q - targets.delta_q
    for j in range(hand_spec.n_joints):
        want = expected[:, hand_spec.joint_finger[j]] if hand_spec.flexion_mask[j] else 0.0
        np.testing.assert_allclose(shift[:, j], want, atol=1e-15)
    assert np.isclose(np.abs(shift).max(), MAX_REGULATION_STEP_RAD)   # the large-gain finger hits the bound


def test_held_demos_only_skips_demonstrations_that_dropped_the_object(hand_spec):
    held, dropped, unknown = (synthetic_episode(hand_spec, i, n_steps=20) for i in range(3))
    held.params = {"hold_result": {"held": True}}
    dropped.params = {"hold_result": {"held": False}}
    strict = SampleBuilder(hand_spec, SampleConfig(held_demos_only=True, **QUIET))
    assert strict.build(dropped, np.random.default_rng(0)) is None
    assert len(strict.build(held, np.random.default_rng(0))) == 19
    assert len(strict.build(unknown, np.random.default_rng(0))) == 19      # no hold result: kept
    assert len(SampleBuilder(hand_spec, SampleConfig(**QUIET)).build(dropped, np.random.default_rng(0))) == 19


def test_builder_mixture_and_fallback_to_base(hand_spec):
    record = synthetic_episode(hand_spec, 7, n_steps=2000)
    builder = SampleBuilder(hand_spec, SampleConfig(mixture=(0.7, 0.2, 0.1)))
    batch = builder.build(record, np.random.default_rng(4))
    fractions = np.bincount(batch.kind, minlength=3) / len(batch)
    np.testing.assert_allclose(fractions, [0.7, 0.2, 0.1], atol=0.03)
    # No finger is ever in contact → no stall-eligible state → stall samples fall back to Base.
    record.force[:] = 0.0
    only_stall = SampleBuilder(hand_spec, SampleConfig(mixture=(0.0, 1.0, 0.0), **QUIET))
    batch = only_stall.build(record, np.random.default_rng(5))
    assert np.all(batch.kind == KIND_BASE)
    clean = only_stall.build(record, None, augment=False)
    for name in ("q_obs", "force", "q_star", "force_star", "delta_q"):
        np.testing.assert_array_equal(getattr(batch, name), getattr(clean, name))
    # Every state force-active → no drift-eligible state → drift falls back to Base.
    record.force[:] = 5.0
    only_drift = SampleBuilder(hand_spec, SampleConfig(mixture=(0.0, 0.0, 1.0), **QUIET))
    assert np.all(only_drift.build(record, np.random.default_rng(6)).kind == KIND_BASE)
    record.force[:, 0] = 0.0
    assert np.all(only_drift.build(record, np.random.default_rng(6)).kind == KIND_DRIFT)
    assert np.all(SampleBuilder(hand_spec, SampleConfig(mixture=(0, 1, 0))).build(
        record, np.random.default_rng(6)).kind == KIND_STALL)


def test_builder_is_reproducible(hand_spec):
    record = synthetic_episode(hand_spec, 8, n_steps=80)
    builder = SampleBuilder(hand_spec, SampleConfig())
    a, b = builder.build(record, np.random.default_rng(9)), builder.build(record, np.random.default_rng(9))
    for name in ("q_obs", "force", "q_star", "force_star", "delta_q", "kind", "frame"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_stream_buffer_is_bounded_cycles_and_skips_failed(hand_spec):
    records = [synthetic_episode(hand_spec, i, n_steps=21) for i in range(6)]
    records[2].failed = True
    records[2].q_obs[:] = np.nan  # would raise if it were read
    passes = []

    def factory(pass_index):
        passes.append(pass_index)
        return iter(records)

    stream = SampleStream(factory, SampleBuilder(hand_spec, SampleConfig(**QUIET, mixture=(1, 0, 0))),
                          capacity=50, rng=np.random.default_rng(0))
    assert stream.buffered_samples == 50
    seen = []
    for _ in range(20):
        batch = stream.next_batch(16)
        assert batch["q_obs"].shape == (16, hand_spec.n_joints) and batch["q_obs"].dtype == np.float32
        seen.append(batch["delta_q"])
    assert len(passes) > 1, "the stream should cycle over the episodes"
    assert stream.buffered_samples == 50
    # Every drawn row is a real sample of a non-failed episode.
    labels = np.concatenate([r.q_cmd[1:] - r.q_cmd[:-1] for i, r in enumerate(records) if i != 2]).astype(np.float32)
    for row in np.concatenate(seen):
        assert np.any(np.all(np.abs(labels - row) < 1e-7, axis=1))


def test_small_split_fills_one_pass_and_batches_larger_than_it_still_work(hand_spec):
    records = [synthetic_episode(hand_spec, i, n_steps=6) for i in range(2)]
    stream = SampleStream(lambda p: iter(records), SampleBuilder(hand_spec, SampleConfig()), capacity=1000,
                          rng=np.random.default_rng(0))
    assert stream.buffered_samples == 10
    assert stream.next_batch(32)["force"].shape == (32, hand_spec.n_fingers)


def test_stream_refuses_a_source_without_samples(hand_spec):
    records = [synthetic_episode(hand_spec, 0, n_steps=1)]
    with pytest.raises(ValueError, match="no usable samples"):
        SampleStream(lambda p: iter(records), SampleBuilder(hand_spec, SampleConfig()), capacity=10,
                     rng=np.random.default_rng(0))


@pytest.mark.parametrize("kwargs, field", [
    (dict(mixture=(0.5, 0.2, 0.1)), "mixture"),
    (dict(label_joints="measured"), "label_joints"),
    (dict(force_dropout_prob=1.5), "force_dropout_prob"),
    (dict(future_horizon_frames=0), "future_horizon_frames"),
    (dict(force_offset_prob=-0.1), "force_offset_prob"),
    (dict(force_offset_max_n=float("nan")), "force_offset_max_n"),
])
def test_sample_config_errors_name_the_field(kwargs, field):
    with pytest.raises(TrackerConfigError, match=field):
        SampleConfig(**kwargs)
