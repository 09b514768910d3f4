"""TeleopReference: resampling, force mapping, stale hold (said once), limits."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.human.teleop_reference import TeleopReference, TeleopReferenceConfig


class FakeRetargeter:
    """q = a constant per frame taken from keypoint 0's x (a stand-in with a known output)."""

    def __init__(self, spec):
        self.spec = spec

    def __call__(self, keypoints):
        return np.full(self.spec.n_joints, float(np.asarray(keypoints)[1, 0]))


def frame(value: float) -> np.ndarray:
    kp = np.zeros((21, 3))
    kp[1, 0] = value
    return kp


def test_nothing_before_both_inputs_then_latest_sample(hand_spec):
    ref = TeleopReference(FakeRetargeter(hand_spec), hand_spec)
    assert ref.tick(0.0).q_ref is None
    ref.add_keypoints(frame(0.5), 0.0)
    tick = ref.tick(0.005)
    assert tick.q_ref is None and tick.holding and "human fingertip force" in tick.reason
    ref.add_force(np.ones(hand_spec.n_fingers), 0.006)
    tick = ref.tick(0.01)
    assert not tick.holding and tick.changed
    assert np.allclose(tick.q_ref, hand_spec.clip(np.full(hand_spec.n_joints, 0.5)))
    ref.add_keypoints(frame(0.7), 0.011)
    assert np.allclose(ref.tick(0.02).q_ref, hand_spec.clip(np.full(hand_spec.n_joints, 0.7)))
    assert not ref.tick(0.03).changed


def test_interpolation_lags_one_glove_period_and_is_between_frames(hand_spec):
    ref = TeleopReference(FakeRetargeter(hand_spec), hand_spec, TeleopReferenceConfig(resample="interpolate"))
    ref.add_force(np.zeros(hand_spec.n_fingers), 0.0)
    for k in range(5):
        ref.add_keypoints(frame(0.1 * k), 0.01 * k)
    q = ref.tick(0.045).q_ref    # query 0.035 s: between frames 3 (0.3) and 4 (0.4)
    joint = int(np.argmax(hand_spec.upper - hand_spec.lower))
    assert q[joint] == pytest.approx(0.35, abs=1e-6)


def test_per_finger_gain_and_cap(hand_spec):
    gains = tuple(float(g) for g in np.linspace(0.5, 2.5, hand_spec.n_fingers))
    ref = TeleopReference(FakeRetargeter(hand_spec), hand_spec,
                          TeleopReferenceConfig(force_gain=gains, max_force_n=3.0))
    ref.add_keypoints(frame(0.2), 0.0)
    ref.add_force(np.full(hand_spec.n_fingers, 2.0), 0.0)
    force = ref.tick(0.0).force_ref
    assert np.allclose(force, np.minimum(2.0 * np.array(gains), 3.0))
    ref.add_force(np.full(hand_spec.n_fingers, -1.0), 0.001)    # noise below tare: no pulling reference
    assert np.all(ref.tick(0.002).force_ref == 0.0)


def test_stale_input_holds_once_and_resumes(hand_spec):
    ref = TeleopReference(FakeRetargeter(hand_spec), hand_spec, TeleopReferenceConfig(staleness_timeout_s=0.1))
    ref.add_keypoints(frame(0.3), 0.0)
    ref.add_force(np.ones(hand_spec.n_fingers), 0.0)
    live = ref.tick(0.01)
    ticks = [ref.tick(0.01 * k) for k in range(2, 40)]
    held = [t for t in ticks if t.holding]
    assert held and sum(t.changed for t in ticks) == 1          # said once
    assert "stale" in held[0].reason
    assert all(np.array_equal(t.q_ref, live.q_ref) and np.array_equal(t.force_ref, live.force_ref) for t in held)
    ref.add_keypoints(frame(0.6), 0.5)
    ref.add_force(np.ones(hand_spec.n_fingers), 0.5)
    resumed = ref.tick(0.51)
    assert not resumed.holding and resumed.changed


def test_never_outside_the_limits_and_refuses_bad_retargeter_output(hand_spec):
    ref = TeleopReference(lambda kp: np.full(hand_spec.n_joints, 50.0), hand_spec)
    q = ref.add_keypoints(frame(0.0), 0.0)
    assert np.all(q <= hand_spec.upper) and np.all(q >= hand_spec.lower)
    bad = TeleopReference(lambda kp: np.full(hand_spec.n_joints, np.nan), hand_spec)
    with pytest.raises(ValueError, match="non-finite"):
        bad.add_keypoints(frame(0.0), 0.0)
    short = TeleopReference(lambda kp: np.zeros(3), hand_spec)
    with pytest.raises(ValueError):
        short.add_keypoints(frame(0.0), 0.0)
    with pytest.raises(ValueError):
        ref.add_force(np.full(hand_spec.n_fingers, np.nan), 0.0)


def test_config_validation():
    with pytest.raises(ValueError):
        TeleopReferenceConfig(resample="cubic")
    with pytest.raises(ValueError):
        TeleopReferenceConfig(force_gain=-1.0)
    with pytest.raises(ValueError):
        TeleopReferenceConfig(staleness_timeout_s=0.0)
    with pytest.raises(ValueError, match="1 or 5"):
        TeleopReferenceConfig(force_gain=(1.0, 2.0)).gains(5)
