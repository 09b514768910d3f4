"""Standardisation, the per-finger model, its output bound, the loss and the numpy forward pass."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.config import INPUT_VARIANTS, NormalizationConfig, PolicyConfig, SampleConfig, TrackerConfigError
from reforce_core.tracker.layout import FingerLayout, input_dim
from reforce_core.tracker.model import ReForcePolicy, finger_balanced_mse, finger_joint_weights
from reforce_core.tracker.normalization import InputNormalizer, RunningMoments, compute_normalizer, log_force
from reforce_core.tracker.numpy_policy import NumpyPolicy
from reforce_core.tracker.samples import SampleBuilder
from tracker_synthetic import synthetic_episode

torch.set_num_threads(1)


def normalizer_of(hand, n=6):
    records = [synthetic_episode(hand, i, n_steps=30) for i in range(n)]
    builder = SampleBuilder(hand, SampleConfig())
    normalizer, frames = compute_normalizer(iter(records), builder.targets, NormalizationConfig(),
                                            hand.n_joints, hand.n_fingers)
    return normalizer, records, frames


def policy_for(hand, variant="error_features", seed=0, **config):
    torch.manual_seed(seed)
    cfg = PolicyConfig(input_variant=variant, **config)
    layout = FingerLayout.from_hand(hand, cfg)
    return ReForcePolicy(layout, input_dim(variant, hand), cfg.trunk_widths, cfg.head_widths,
                         cfg.max_joint_update_rad), layout


def test_streaming_statistics_equal_whole_data_statistics(hand_spec):
    normalizer, records, frames = normalizer_of(hand_spec)
    q = np.concatenate([r.q_obs for r in records])
    logf = log_force(np.concatenate([r.force for r in records]), 1.0)
    assert frames == len(q)
    np.testing.assert_allclose(normalizer.stats["q"][0], q.mean(0), rtol=1e-10)
    np.testing.assert_allclose(normalizer.stats["q"][1], q.std(0), rtol=1e-10)
    np.testing.assert_allclose(normalizer.stats["F"][0], logf.mean(0), rtol=1e-10)
    np.testing.assert_allclose(normalizer.stats["F"][1], logf.std(0), rtol=1e-10)
    moments = RunningMoments(3)
    data = np.random.default_rng(0).normal(5, 2, size=(1000, 3))
    for chunk in np.array_split(data, 7):
        moments.update(chunk)
    np.testing.assert_allclose(moments.std, data.std(0), rtol=1e-12)


def test_standardisation_round_trips_and_constant_columns_stay_finite(hand_spec):
    normalizer, records, _ = normalizer_of(hand_spec)
    q = records[0].q_obs
    np.testing.assert_allclose(normalizer.unstandardize_joints(normalizer.standardize_joints(q)), q, atol=1e-12)
    force = np.abs(records[0].force) + np.linspace(0, 20, len(records[0].force))[:, None]
    np.testing.assert_allclose(normalizer.unstandardize_forces(normalizer.standardize_forces(force)), force,
                               rtol=1e-10, atol=1e-12)
    # Negative readings count as 0 N (max(F, 0)).
    np.testing.assert_allclose(normalizer.standardize_forces(-np.ones(hand_spec.n_fingers)),
                               normalizer.standardize_forces(np.zeros(hand_spec.n_fingers)))
    # The dict form (what a checkpoint holds) gives the same transform.
    again = InputNormalizer.from_dict(normalizer.to_dict())
    np.testing.assert_array_equal(again.standardize_forces(force), normalizer.standardize_forces(force))
    # A joint that never moved (std 0) is centred, not divided by zero.
    for r in records:
        r.q_obs[:, 0] = 0.3
    constant, _ = compute_normalizer(iter(records), SampleBuilder(hand_spec, SampleConfig()).targets,
                                     NormalizationConfig(), hand_spec.n_joints, hand_spec.n_fingers)
    stat_mean, stat_std = constant.stats["q"]
    assert stat_std[0] == 1.0 and np.isfinite(constant.standardize_joints(records[0].q_obs)).all()


def test_standardised_features_of_the_training_data_are_unit_scale(hand_spec):
    normalizer, records, _ = normalizer_of(hand_spec, n=10)
    builder = SampleBuilder(hand_spec, SampleConfig())
    t = [builder.targets(r) for r in records]
    cat = lambda name: np.concatenate([getattr(x, name) for x in t])  # noqa: E731
    x = normalizer.features("error_features", cat("q_obs"), cat("force"), cat("q_star"), cat("force_star"))
    j, f = hand_spec.n_joints, hand_spec.n_fingers
    errors = x[:, 2 * j + 2 * f:]
    np.testing.assert_allclose(errors.mean(0), 0, atol=1e-9)
    np.testing.assert_allclose(errors.std(0), 1, atol=1e-6)


@pytest.mark.parametrize("variant", list(INPUT_VARIANTS))
def test_input_variants_have_the_documented_width(hand_spec, variant):
    normalizer, records, _ = normalizer_of(hand_spec, n=2)
    r = records[0]
    x = normalizer.features(variant, r.q_obs, r.force, r.q_cmd, r.force)
    j, f = hand_spec.n_joints, hand_spec.n_fingers
    expected = {"state_force_target": j + 2 * f, "pose_reference": 2 * j + 2 * f,
                "error_features": 3 * j + 3 * f}[variant]
    assert x.shape == (r.n_steps, expected) == (r.n_steps, input_dim(variant, hand_spec))


def test_statistics_of_removed_inputs_in_an_old_checkpoint_are_kept_and_unused(hand_spec):
    normalizer, records, _ = normalizer_of(hand_spec, n=2)
    r = records[0]
    assert set(normalizer.stats) == {"q", "F", "q_err", "F_err"}
    before = normalizer.features("error_features", r.q_obs, r.force, r.q_cmd, r.force)
    old = normalizer.to_dict()
    old["stats"]["q_lead"] = {"mean": [0.0] * hand_spec.n_joints, "std": [1.0] * hand_spec.n_joints}
    np.testing.assert_array_equal(InputNormalizer.from_dict(old).features("error_features", r.q_obs, r.force,
                                                                          r.q_cmd, r.force), before)


def test_output_is_bounded_for_extreme_inputs(hand_spec):
    policy, _ = policy_for(hand_spec)
    with torch.no_grad():
        for layer in policy.modules():
            if isinstance(layer, torch.nn.Linear):
                layer.weight.mul_(50.0)
        x = torch.tensor(np.random.default_rng(0).choice([-1e6, 1e6], size=(256, policy.input_dim)),
                         dtype=torch.float32)
        dq = policy(x)
    assert torch.isfinite(dq).all()
    assert float(dq.abs().max()) <= 0.088
    assert float(dq.abs().max()) > 0.08, "extreme inputs should saturate some joint"


def test_heads_follow_the_hand_spec_not_a_hard_coded_hand(hand_spec):
    policy, layout = policy_for(hand_spec)
    assert set(policy.trunks) == {"thumb", "shared"}
    assert [policy.heads[f][-1].out_features for f in hand_spec.finger_names] == [
        len(j) for j in hand_spec.finger_joint_indices]
    # A three-finger hand with 4 + 1 + 2 joints and no thumb trunk asked for.
    data = hand_spec.to_dict()
    names = data["joint_names"][:7]
    data.update(joint_names=names, finger_names=["thumb", "index", "middle"],
                finger_joint_names=[names[:4], names[4:5], names[5:7]],
                lower=data["lower"][:7], upper=data["upper"][:7], effort=data["effort"][:7],
                velocity=data["velocity"][:7], tip_frames=data["tip_frames"][:3],
                touch_sensors=data["touch_sensors"][:3], joint_roles=data["joint_roles"][:7])
    small = HandSpec.from_dict(data)
    policy, layout = policy_for(small)
    assert policy.input_dim == 3 * 7 + 3 * 3
    assert policy(torch.zeros(2, policy.input_dim)).shape == (2, 7)
    assert [policy.heads[f][-1].out_features for f in small.finger_names] == [4, 1, 2]
    with pytest.raises(TrackerConfigError, match="own_trunk_fingers"):
        FingerLayout.from_hand(small, PolicyConfig(own_trunk_fingers=("pinky",)))


def test_loss_weights_fingers_equally_whatever_their_joint_count(hand_spec):
    layout = FingerLayout.from_hand(hand_spec, PolicyConfig())
    weights = finger_joint_weights(layout)
    n_fingers = hand_spec.n_fingers
    for joints in hand_spec.finger_joint_indices:
        assert float(weights[list(joints)].sum()) == pytest.approx(1.0 / n_fingers)
    target = torch.zeros(1, hand_spec.n_joints)
    losses = []
    for joints in hand_spec.finger_joint_indices:  # the whole finger off by 0.1 rad
        predicted = torch.zeros(1, hand_spec.n_joints)
        predicted[0, list(joints)] = 0.1
        losses.append(float(finger_balanced_mse(predicted, target, weights)))
    np.testing.assert_allclose(losses, 0.01 / n_fingers, rtol=1e-6)
    # Explicitly: mean over each finger's joints, then over fingers.
    rng = np.random.default_rng(0)
    p, y = rng.normal(size=(8, hand_spec.n_joints)), rng.normal(size=(8, hand_spec.n_joints))
    expected = np.mean([np.mean([np.mean((p[b, list(j)] - y[b, list(j)]) ** 2)
                                 for j in hand_spec.finger_joint_indices]) for b in range(8)])
    got = float(finger_balanced_mse(torch.tensor(p), torch.tensor(y), finger_joint_weights(layout, torch.float64)))
    assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("variant", list(INPUT_VARIANTS))
def test_numpy_forward_equals_torch(hand_spec, variant):
    policy, layout = policy_for(hand_spec, variant, seed=3)
    state = {k: v.numpy() for k, v in policy.state_dict().items()}
    numpy_policy = NumpyPolicy.from_state_dict(state, layout, 0.088)
    x = np.random.default_rng(1).normal(0, 3, size=(64, policy.input_dim))
    with torch.no_grad():
        expected = policy(torch.tensor(x, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(numpy_policy(x), expected, atol=1e-5, rtol=0)
    np.testing.assert_allclose(numpy_policy(x[0]), expected[0], atol=1e-5, rtol=0)
    mean, std = np.linspace(-1, 1, policy.input_dim), np.linspace(0.5, 2, policy.input_dim)
    folded = numpy_policy.with_input_standardization(mean, std)
    np.testing.assert_allclose(folded(x * std + mean), numpy_policy(x), atol=1e-5)


@pytest.mark.parametrize("shape", [
    dict(own_trunk_fingers=("middle",)),
    dict(own_trunk_fingers=("index", "ring"), trunk_widths=(32,), head_widths=(16, 8)),
    dict(own_trunk_fingers=(), head_widths=()),
])
def test_numpy_forward_equals_torch_for_other_groupings(hand_spec, shape):
    policy, layout = policy_for(hand_spec, seed=5, **shape)
    numpy_policy = NumpyPolicy.from_state_dict({k: v.numpy() for k, v in policy.state_dict().items()}, layout, 0.088)
    x = np.random.default_rng(2).normal(0, 3, size=(16, policy.input_dim))
    with torch.no_grad():
        expected = policy(torch.tensor(x, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(numpy_policy(x), expected, atol=1e-5, rtol=0)
    for row in range(3):
        np.testing.assert_allclose(numpy_policy(x[row]), expected[row], atol=1e-5, rtol=0)
