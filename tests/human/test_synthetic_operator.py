"""The synthetic operator's model: human hand size, glove latency and noise, FSR stream timing."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.human.glove_skeleton import GloveSkeletonConfig, keypoints_to_skeleton, skeleton_to_keypoints
from reforce_core.human.synthetic_operator import (
    DEFAULT_FINGER_LENGTH_M,
    DEFAULT_PALM_LENGTH_M,
    GloveModel,
    HumanHandModel,
    SyntheticOperatorConfig,
    correlated_noise,
    synthesise_operator,
)
from reforce_core.retarget.keypoints import FINGER_KEYPOINTS, FINGER_ORDER, WRIST
from reforce_core.retarget.robot_keypoints import robot_keypoints

GLOVE = GloveSkeletonConfig()


def to_skeleton(kp):
    return keypoints_to_skeleton(kp, GLOVE)


def ramp(spec, n=150):
    """A demonstration that closes every joint from its lower limit to mid-range, with a force ramp."""
    s = np.linspace(0, 1, n)[:, None]
    q = spec.lower + 0.5 * s * (spec.upper - spec.lower)
    force = np.repeat(2.0 * s, spec.n_fingers, axis=1)
    return q, force


def test_flat_human_hand_has_the_human_lengths(hand_spec):
    flat = robot_keypoints(hand_spec, hand_spec.clip(np.zeros(hand_spec.n_joints)))
    human = HumanHandModel().human_keypoints(flat, flat)
    palm = np.linalg.norm(human[FINGER_KEYPOINTS["middle"][0]] - human[WRIST])
    assert palm == pytest.approx(DEFAULT_PALM_LENGTH_M, rel=1e-9)
    for finger in FINGER_ORDER:
        chain = human[list(FINGER_KEYPOINTS[finger])]
        length = np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1))
        assert length == pytest.approx(DEFAULT_FINGER_LENGTH_M[finger], rel=1e-9)


def test_glove_lags_by_its_latency_and_round_trips_through_glove_node_mapping(hand_spec):
    q, force = ramp(hand_spec)
    quiet = SyntheticOperatorConfig(glove=GloveModel(noise_m=0.0, latency_s=0.05))
    streams = synthesise_operator(q, force, 100.0, hand_spec, robot_keypoints, to_skeleton, quiet)
    assert np.median(np.diff(streams.skeleton_t_s)) == pytest.approx(1 / 90)
    # glove_node's mapping recovers the (noise-free) human keypoints exactly.
    back = np.stack([skeleton_to_keypoints(s, GLOVE) for s in streams.skeleton_m])
    assert np.allclose(back, streams.keypoints_m, atol=1e-9)
    # Sample k shows the hand as it was 50 ms before its stamp.
    flat = robot_keypoints(hand_spec, hand_spec.clip(np.zeros(hand_spec.n_joints)))
    demo_t = np.arange(q.shape[0]) / 100.0
    for k in (40, 90, 120):
        seen = np.array([np.interp(streams.skeleton_t_s[k] - 0.05, demo_t, q[:, j]) for j in range(q.shape[1])])
        expected = HumanHandModel().human_keypoints(robot_keypoints(hand_spec, hand_spec.clip(seen)), flat)
        assert np.allclose(streams.keypoints_m[k], expected, atol=1e-9)


def test_noise_has_its_size_and_is_seeded(hand_spec):
    q, force = ramp(hand_spec)
    noisy = SyntheticOperatorConfig(glove=GloveModel(noise_m=0.002), seed=3)
    a = synthesise_operator(q, force, 100.0, hand_spec, robot_keypoints, to_skeleton, noisy)
    b = synthesise_operator(q, force, 100.0, hand_spec, robot_keypoints, to_skeleton, noisy)
    assert np.array_equal(a.skeleton_m, b.skeleton_m) and np.array_equal(a.fsr_counts, b.fsr_counts)
    clean = np.stack([to_skeleton(kp) for kp in a.keypoints_m])
    assert 0.7 * 0.002 < np.std(a.skeleton_m - clean) < 1.3 * 0.002
    rng = np.random.default_rng(0)
    series = correlated_noise(rng, (20000, 1), 1.0, 0.01, 0.05)
    lag1 = np.corrcoef(series[1:, 0], series[:-1, 0])[0, 1]
    assert lag1 == pytest.approx(np.exp(-0.01 / 0.05), abs=0.03)


def test_fsr_stream_is_100_hz_and_follows_force(hand_spec):
    q, force = ramp(hand_spec)
    streams = synthesise_operator(q, force, 100.0, hand_spec, robot_keypoints, to_skeleton)
    assert np.median(np.diff(streams.fsr_t_s)) == pytest.approx(0.01)
    assert np.all(np.diff(streams.fsr_counts.astype(int), axis=0)[10:].mean(axis=0) > 0)


def test_bad_demonstrations_are_refused(hand_spec):
    q, force = ramp(hand_spec)
    with pytest.raises(ValueError, match="q_demo"):
        synthesise_operator(q[:, :5], force, 100.0, hand_spec, robot_keypoints, to_skeleton)
    bad = force.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        synthesise_operator(q, bad, 100.0, hand_spec, robot_keypoints, to_skeleton)
    with pytest.raises(ValueError):
        GloveModel(rate_hz=5.0)
    with pytest.raises(ValueError):
        HumanHandModel(palm_length_m=1.0)
