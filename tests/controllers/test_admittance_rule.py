"""The admittance law on its own: direction of motion, dynamics, damped least squares."""
import numpy as np
import pytest

from reforce_core.controllers.admittance_rule import (
    AdmittanceGains,
    AdmittanceRule,
    damped_least_squares,
    flexion_normal,
    integrate_offset,
)
from reforce_core.kinematics import HandKinematics


@pytest.fixture(scope="module")
def kinematics(hand_spec):
    return HandKinematics(hand_spec)


def _mid_pose(spec):
    q = spec.clip(np.zeros(spec.n_joints))
    q[spec.flexion_mask] = 0.4 * spec.upper[spec.flexion_mask]
    return q


def _run(spec, kinematics, error, steps=30, gains=AdmittanceGains(k_p=1.0, stiffness_n_per_m=100.0)):
    rule = AdmittanceRule(gains, spec.finger_joint_indices, spec.flexion_mask, dt_s=0.01)
    q = _mid_pose(spec)
    jac = kinematics.fingertip_jacobians(q)
    for _ in range(steps):
        dq = rule.step(error, jac)
    return q, dq, rule


@pytest.mark.parametrize("sign", [+1.0, -1.0])
def test_deficit_pushes_fingertip_along_the_normal_and_excess_backs_it_out(hand_spec, kinematics, sign):
    index = hand_spec.finger_names.index("index")
    error = np.zeros(hand_spec.n_fingers)
    error[index] = sign * 0.5          # e = F* − F: + deficit, − excess
    q, dq, rule = _run(hand_spec, kinematics, error)
    normal = rule.normals(kinematics.fingertip_jacobians(q))[index]
    tip_motion = kinematics.fingertip_positions(q + dq)[index] - kinematics.fingertip_positions(q)[index]
    assert sign * float(tip_motion @ normal) > 1e-4               # moved ≥ 0.1 mm the expected way
    flexion = hand_spec.finger_flexion_joints(index)
    assert np.all(sign * dq[flexion] > 0)                          # closing for a deficit, opening for an excess
    others = [j for j in range(hand_spec.n_joints) if hand_spec.joint_finger[j] != index]
    assert np.allclose(dq[others], 0.0)


def test_normal_is_the_flexion_direction_of_the_fingertip(hand_spec, kinematics):
    q = _mid_pose(hand_spec)
    jac = kinematics.fingertip_jacobians(q)
    eps = 1e-6
    for f, joints in enumerate(hand_spec.finger_joint_indices):
        joints = list(joints)
        flex = hand_spec.flexion_mask[joints]
        q2 = q.copy()
        q2[np.array(joints)[flex]] += eps
        numeric = (kinematics.fingertip_positions(q2)[f] - kinematics.fingertip_positions(q)[f]) / eps
        expected = numeric / np.linalg.norm(numeric)
        assert np.allclose(flexion_normal(jac[f][:, joints], flex), expected, atol=1e-4)


def test_offset_settles_at_u_over_k_and_is_stable_for_stiff_settings():
    # M = 0.01 kg, B = 50 N·s/m at dt = 0.01 s: B·dt/M = 50, an explicit Euler step would diverge.
    gains = AdmittanceGains(k_p=1.0, mass_kg=0.01, damping_ns_per_m=50.0, stiffness_n_per_m=200.0, max_offset_m=1.0)
    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    command = np.array([2.0, -1.0])                                # N
    x, v = np.zeros((2, 3)), np.zeros((2, 3))
    for _ in range(2000):
        x, v = integrate_offset(x, v, command, normals, gains, 0.01)
    assert np.allclose(x, command[:, None] * normals / 200.0, atol=1e-9)   # u n̂ / K: 10 mm and −5 mm


def test_offset_is_bounded():
    gains = AdmittanceGains(k_p=1.0, stiffness_n_per_m=1.0, max_offset_m=0.02)
    x, v = np.zeros((1, 3)), np.zeros((1, 3))
    for _ in range(500):
        x, v = integrate_offset(x, v, np.array([50.0]), np.array([[0.0, 1.0, 0.0]]), gains, 0.01)
    assert np.linalg.norm(x) == pytest.approx(0.02)


def test_damped_least_squares_matches_its_closed_form():
    jac = np.array([[0.1, 0.05], [0.0, 0.02], [0.03, 0.0]])
    dx = np.array([0.001, -0.002, 0.0005])
    lam = 0.01
    expected = np.linalg.inv(jac.T @ jac + lam**2 * np.eye(2)) @ jac.T @ dx   # the push-through identity
    assert np.allclose(damped_least_squares(jac, dx, lam), expected)
    assert np.allclose(damped_least_squares(jac, jac @ np.array([0.1, -0.2]), 1e-8), [0.1, -0.2], atol=1e-6)


def test_gains_validate_and_round_trip(tmp_path):
    with pytest.raises(ValueError, match="k_p"):
        AdmittanceGains(k_p=-1.0)
    with pytest.raises(ValueError, match="unknown admittance gain"):
        AdmittanceGains.from_dict({"kp": 1.0})
    gains = AdmittanceGains(k_p=0.7, stiffness_n_per_m=321.0)
    path = tmp_path / "g.json"
    path.write_text(__import__("json").dumps({"gains": gains.to_dict(), "objective": 0.1}))
    assert AdmittanceGains.load(path) == gains


def test_batched_correction_equals_per_finger_damped_least_squares(hand_spec, kinematics):
    gains = AdmittanceGains(damping_lambda_m=0.005)
    rule = AdmittanceRule(gains, hand_spec.finger_joint_indices, hand_spec.flexion_mask, 0.01)
    jac = kinematics.fingertip_jacobians(_mid_pose(hand_spec))
    offsets = np.random.default_rng(0).normal(0, 0.003, (hand_spec.n_fingers, 3))
    expected = np.zeros(hand_spec.n_joints)
    for f, joints in enumerate(hand_spec.finger_joint_indices):
        joints = list(joints)
        expected[joints] = damped_least_squares(jac[f][:, joints], offsets[f], 0.005)
        assert np.allclose(rule.normals(jac)[f], flexion_normal(jac[f][:, joints], hand_spec.flexion_mask[joints]))
    assert np.allclose(rule.joint_correction(jac, offsets), expected)
