"""HandKinematics' frame API (used by the retargeter) agrees with its fingertip API and finite differences."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.kinematics import HandKinematics


def test_frame_positions_and_jacobians_match_the_fingertip_api(hand_spec):
    kinematics = HandKinematics(hand_spec)
    q = np.random.default_rng(1).uniform(hand_spec.lower, hand_spec.upper)
    tips = [kinematics.frame_id(name) for name in hand_spec.tip_frames]
    positions, jacobians = kinematics.frame_positions_and_jacobians(q, tips)
    assert np.allclose(positions, kinematics.fingertip_positions(q))
    assert np.allclose(jacobians, kinematics.fingertip_jacobians(q))
    assert np.allclose(kinematics.frame_positions(q, tips), positions)
    # Pinocchio order: the same numbers with joints and columns permuted.
    q_pin = kinematics.to_pinocchio_order(q)
    positions_pin, jacobians_pin = kinematics.frame_positions_and_jacobians(q_pin, tips, pinocchio_order=True)
    assert np.allclose(positions_pin, positions)
    assert np.allclose(jacobians_pin, jacobians[..., kinematics.joints_in_pinocchio_order])


def test_point_frame_moves_with_its_link(hand_spec):
    kinematics = HandKinematics(hand_spec)
    offset = np.array([0.0, 0.0, 0.01])
    point = kinematics.add_point_frame("test_point", hand_spec.tip_frames[1], offset)
    tip = kinematics.frame_id(hand_spec.tip_frames[1])
    for q in np.random.default_rng(2).uniform(hand_spec.lower, hand_spec.upper, size=(3, hand_spec.n_joints)):
        kinematics.frame_positions(q, [tip])
        expected = kinematics.data.oMf[tip].act(offset)
        assert np.allclose(kinematics.frame_positions(q, [point])[0], expected)
        eps = 1e-6
        numeric = np.stack([(kinematics.frame_positions(q + eps * e, [point])[0]
                             - kinematics.frame_positions(q - eps * e, [point])[0]) / (2 * eps)
                            for e in np.eye(hand_spec.n_joints)], axis=-1)
        assert np.allclose(kinematics.frame_positions_and_jacobians(q, [point])[1][0], numeric, atol=1e-8)
    with pytest.raises(ValueError, match="already has a frame"):
        kinematics.add_point_frame("test_point", hand_spec.tip_frames[1], offset)
    with pytest.raises(ValueError, match="no frame 'nowhere'"):
        kinematics.frame_id("nowhere")


def test_fixed_frame_transform_is_the_palm_mount(hand_spec):
    kinematics = HandKinematics(hand_spec)
    rotation, translation = kinematics.fixed_frame_transform(hand_spec.palm_frame)
    assert np.allclose(rotation @ rotation.T, np.eye(3)) and np.allclose(translation, 0.0)
    # base_link -> right_hand_link is rpy (0, pi, -pi/2): the palm's +z (proximal) is the base's -z.
    assert np.allclose(rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-5)
    with pytest.raises(ValueError, match="not a fixed frame"):
        kinematics.fixed_frame_transform(hand_spec.tip_frames[0])
