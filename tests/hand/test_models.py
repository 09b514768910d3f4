"""The XHand models agree with each other and with the hardware facts table."""
import mujoco
import numpy as np
import pytest

from reforce_core.hand import HandSpecMismatch, load_hand_spec
from reforce_core.hand.authoring import model_files
from reforce_core.hand.spec import HandSpec
from reforce_core.kinematics import HandKinematics
from reforce_core.paths import models_dir

# Straight from docs/hardware.md (the test oracle, typed independently of facts.py).
FACTS_LIMITS = {
    "right_hand_thumb_bend_joint": (0, 1.83, 1.1, 8.63),
    "right_hand_thumb_rota_joint1": (-1.05, 1.57, 1.1, 8.63),
    "right_hand_thumb_rota_joint2": (-0.175, 1.83, 0.4, 14.38),
    "right_hand_index_bend_joint": (-0.175, 0.175, 0.4, 14.38),
    "right_hand_index_joint1": (0, 1.92, 1.1, 8.63),
    "right_hand_index_joint2": (0, 1.92, 0.4, 14.38),
    "right_hand_mid_joint1": (0, 1.92, 1.1, 8.63),
    "right_hand_mid_joint2": (0, 1.94, 0.4, 14.38),
    "right_hand_ring_joint1": (0, 1.92, 1.1, 8.63),
    "right_hand_ring_joint2": (0, 1.92, 0.4, 14.38),
    "right_hand_pinky_joint1": (0, 1.92, 1.1, 8.63),
    "right_hand_pinky_joint2": (0, 1.92, 0.4, 14.38),
}


def test_committed_models_match_the_author(hand_spec):
    for name, text in model_files().items():
        assert (models_dir() / name).read_text() == text, f"models/{name} is stale: run `reforce build-models`"


def test_hand_spec_groups(hand_spec):
    assert hand_spec.finger_names == ("thumb", "index", "middle", "ring", "pinky")
    assert [len(g) for g in hand_spec.finger_joint_indices] == [3, 3, 2, 2, 2]
    assert set(hand_spec.joint_names) == set(FACTS_LIMITS)


def test_limits_match_facts_in_urdf_and_mjcf(hand_spec):
    model = mujoco.MjModel.from_xml_path(str(hand_spec.mjcf_path))
    for i, name in enumerate(hand_spec.joint_names):
        lower, upper, effort, velocity = FACTS_LIMITS[name]
        assert (hand_spec.lower[i], hand_spec.upper[i]) == pytest.approx((lower, upper), abs=1e-12)
        assert (hand_spec.effort[i], hand_spec.velocity[i]) == pytest.approx((effort, velocity), abs=1e-12)
        assert tuple(model.jnt_range[model.joint(name).id]) == pytest.approx((lower, upper), abs=1e-12)
        actuator = model.actuator(name)
        assert tuple(model.actuator_forcerange[actuator.id]) == pytest.approx((-effort, effort), abs=1e-12)
        assert tuple(model.actuator_ctrlrange[actuator.id]) == pytest.approx((lower, upper), abs=1e-12)


def test_pinocchio_and_mujoco_agree_on_fingertips(hand_spec):
    kin = HandKinematics(hand_spec)
    model = mujoco.MjModel.from_xml_path(str(hand_spec.mjcf_path))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(hand_spec.lower, hand_spec.upper)
        for i, name in enumerate(hand_spec.joint_names):
            data.qpos[model.joint(name).qposadr[0]] = q[i]
        mujoco.mj_kinematics(model, data)
        mujoco_tips = np.array([data.site(frame).xpos for frame in hand_spec.tip_frames])
        np.testing.assert_allclose(kin.fingertip_positions(q), mujoco_tips, atol=1e-6, rtol=0)


def test_fingertip_jacobian_matches_finite_differences(hand_spec):
    kin = HandKinematics(hand_spec)
    q = np.random.default_rng(1).uniform(hand_spec.lower, hand_spec.upper)
    jac = kin.fingertip_jacobians(q)
    eps = 1e-6
    for j in range(hand_spec.n_joints):
        dq = np.zeros(hand_spec.n_joints)
        dq[j] = eps
        numeric = (kin.fingertip_positions(q + dq) - kin.fingertip_positions(q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac[:, :, j], numeric, atol=1e-6)


def test_spec_hash_detects_another_hand(hand_spec):
    other = hand_spec.to_dict()
    other["name"] = "xhand_left"
    other["upper"][0] += 0.1
    with pytest.raises(HandSpecMismatch, match="xhand_left.*xhand_right"):
        hand_spec.check_same_hand(HandSpec.from_dict(other))
    hand_spec.check_same_hand(load_hand_spec())


def test_unknown_joint_name_is_named(hand_spec):
    with pytest.raises(KeyError, match="no_such_joint"):
        hand_spec.joint_index("no_such_joint")


def test_finger_closure_sums_each_fingers_flexion_joints_only(hand_spec):
    """Hand-computed on the XHand: the thumb's opposition and the index's abduction are not flexion, so
    they add nothing; a batch of poses gives one row each."""
    spec = hand_spec
    q = np.zeros(spec.n_joints)
    q[spec.joint_index("right_hand_thumb_bend_joint")] = 0.7          # opposition
    q[spec.joint_index("right_hand_thumb_rota_joint1")] = 0.2
    q[spec.joint_index("right_hand_thumb_rota_joint2")] = 0.3
    q[spec.joint_index("right_hand_index_bend_joint")] = 0.1          # abduction
    q[spec.joint_index("right_hand_index_joint1")] = 0.4
    q[spec.joint_index("right_hand_ring_joint2")] = 0.9
    closure = spec.finger_closure(q)
    np.testing.assert_allclose(closure, [0.5, 0.4, 0.0, 0.9, 0.0])
    np.testing.assert_allclose(spec.finger_closure(np.stack([q, 2 * q])), [closure, 2 * closure])


def test_finger_flexion_joints_name_each_fingers_flexion_joints_only(hand_spec):
    """Hand-computed on the XHand: the thumb's opposition and the index's abduction are not flexion joints."""
    spec = hand_spec
    names = {finger: [spec.joint_names[j] for j in spec.finger_flexion_joints(spec.finger_names.index(finger))]
             for finger in ("thumb", "index", "ring")}
    assert names == {"thumb": ["right_hand_thumb_rota_joint1", "right_hand_thumb_rota_joint2"],
                     "index": ["right_hand_index_joint1", "right_hand_index_joint2"],
                     "ring": ["right_hand_ring_joint1", "right_hand_ring_joint2"]}
    np.testing.assert_array_equal(spec.flexion_of_finger.sum(axis=0), [2, 2, 2, 2, 2])
