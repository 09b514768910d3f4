"""The retargeting API others code against: robot keypoints and a built retargeter."""
from __future__ import annotations

import numpy as np

from reforce_core.retarget.config import RetargetConfig
from reforce_core.retarget.keypoints import FINGER_KEYPOINTS, FINGERTIPS, N_KEYPOINTS, WRIST
from reforce_core.retarget.robot_keypoints import keypoint_model, robot_keypoints


def test_robot_keypoints_layout_in_the_palm_frame(hand_spec):
    keypoints = robot_keypoints(hand_spec, np.zeros(hand_spec.n_joints))
    assert keypoints.shape == (N_KEYPOINTS, 3)
    assert np.allclose(keypoints[WRIST], 0.0)
    # Hand frame: the extended fingers point along -z, the thumb/index side is +x.
    for finger in ("index", "middle", "ring", "pinky"):
        base, *_, tip = FINGER_KEYPOINTS[finger]
        assert keypoints[tip, 2] < keypoints[base, 2] - 0.05
    assert keypoints[FINGER_KEYPOINTS["index"][0], 0] > keypoints[FINGER_KEYPOINTS["pinky"][0], 0]
    # The fingertips are the HandSpec tip frames.
    model = keypoint_model(hand_spec)
    tip_base = model.kinematics.fingertip_positions(np.zeros(hand_spec.n_joints))
    assert np.allclose(keypoints[list(FINGERTIPS)], model.to_hand_frame(tip_base))


def test_robot_keypoints_batched_and_jacobians_match_finite_differences(hand_spec):
    rng = np.random.default_rng(3)
    q = rng.uniform(hand_spec.lower, hand_spec.upper, size=(4, hand_spec.n_joints))
    batch = robot_keypoints(hand_spec, q)
    assert batch.shape == (4, N_KEYPOINTS, 3)
    assert np.allclose(batch[2], robot_keypoints(hand_spec, q[2]))
    model = keypoint_model(hand_spec)
    positions, jacobians = model.positions_and_jacobians(q[0], range(N_KEYPOINTS))
    assert np.allclose(positions, batch[0])
    eps = 1e-6
    numeric = np.stack([(robot_keypoints(hand_spec, q[0] + eps * e) - robot_keypoints(hand_spec, q[0] - eps * e))
                        / (2 * eps) for e in np.eye(hand_spec.n_joints)], axis=-1)
    assert np.allclose(jacobians, numeric, atol=1e-8)


def test_minimal_build_and_retarget_stays_in_limits(hand_spec):
    retargeter = RetargetConfig().build(hand_spec)
    q_true = 0.5 * (hand_spec.lower + hand_spec.upper)
    q = retargeter.retarget(robot_keypoints(hand_spec, q_true))
    assert q.shape == (hand_spec.n_joints,)
    assert np.all(q >= hand_spec.lower) and np.all(q <= hand_spec.upper)
