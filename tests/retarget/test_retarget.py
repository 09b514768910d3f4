"""Retargeter behaviour: round trip, limits under hostile input, warm start, filter, calibration, batch."""
from __future__ import annotations

import math

import numpy as np
import pytest

import reforce_core.retarget.retargeter as retargeter_module
from reforce_core.retarget.config import RetargetConfig
from reforce_core.retarget.keypoints import FINGER_KEYPOINTS, FINGER_ORDER, FINGERTIPS, N_KEYPOINTS, WRIST
from reforce_core.retarget.robot_keypoints import robot_keypoints

TIPS = list(FINGERTIPS)


def _smooth_trajectory(spec, frames=120, seed=1):
    """Joint angles ``[frames, n_joints]`` (rad) of a slow random motion inside the limits, 100 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 100.0
    frequency = rng.uniform(0.2, 0.8, spec.n_joints)
    phase = rng.uniform(0, 2 * np.pi, spec.n_joints)
    middle, half_span = 0.5 * (spec.upper + spec.lower), 0.5 * (spec.upper - spec.lower)
    return middle + 0.8 * half_span * np.sin(2 * np.pi * frequency * t[:, None] + phase)


def _in_limits(spec, q):
    return bool(np.all(np.isfinite(q)) and np.all(q >= spec.lower) and np.all(q <= spec.upper))


def test_round_trip_random_feasible_poses_fingertips_within_half_a_millimetre(hand_spec):
    """Random q -> FK -> the robot's own keypoints -> retarget (vector objective, scale 1, cold start)."""
    retargeter = RetargetConfig(objective="vector").build(hand_spec)
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(60):
        q_true = rng.uniform(hand_spec.lower, hand_spec.upper)
        keypoints = robot_keypoints(hand_spec, q_true)
        retargeter.reset()
        q = retargeter.retarget(keypoints)
        assert _in_limits(hand_spec, q)
        errors.append(np.linalg.norm(robot_keypoints(hand_spec, q)[TIPS] - keypoints[TIPS], axis=1))
    assert np.mean(errors) < 0.5e-3, f"mean fingertip error {np.mean(errors) * 1e3:.3f} mm"


def test_round_trip_along_a_smooth_trajectory_warm_started(hand_spec):
    retargeter = RetargetConfig().build(hand_spec)
    q_true = _smooth_trajectory(hand_spec)
    keypoints = robot_keypoints(hand_spec, q_true)
    q = retargeter.retarget_batch(keypoints)
    errors = np.linalg.norm(robot_keypoints(hand_spec, q)[:, TIPS] - keypoints[:, TIPS], axis=-1)
    assert errors.mean() < 0.5e-3 and errors[10:].max() < 2e-3


@pytest.mark.parametrize("objective", ["vector", "finger", "dexpilot"])
def test_joint_limits_hold_for_random_and_huge_keypoints(hand_spec, objective):
    retargeter = RetargetConfig(objective=objective).build(hand_spec)
    rng = np.random.default_rng(5)
    frames = [rng.uniform(-0.3, 0.3, (N_KEYPOINTS, 3)) for _ in range(20)]
    frames += [np.full((N_KEYPOINTS, 3), value) for value in (1e6, -1e6, 1e300, -1e300, 0.0)]
    frames += [rng.normal(0, 1e150, (N_KEYPOINTS, 3)), rng.uniform(-5, 5, (N_KEYPOINTS, 3))]
    for keypoints in frames:
        q = retargeter.retarget(keypoints)
        assert _in_limits(hand_spec, q), keypoints[0]
    # After the hostile frames it still retargets an ordinary hand (not the cold-start pose).
    q_true = hand_spec.lower + 0.3 * (hand_spec.upper - hand_spec.lower)
    keypoints = robot_keypoints(hand_spec, q_true)
    for _ in range(3):
        q = retargeter.retarget(keypoints)
    assert np.linalg.norm(robot_keypoints(hand_spec, q)[TIPS] - keypoints[TIPS], axis=1).mean() < 0.5e-3


def test_nan_and_wrong_shape_raise_a_clear_error_and_lose_nothing(hand_spec):
    q_true = _smooth_trajectory(hand_spec, frames=3)
    keypoints = robot_keypoints(hand_spec, q_true)
    clean = RetargetConfig().build(hand_spec)
    expected = [clean.retarget(k) for k in keypoints]
    retargeter = RetargetConfig().build(hand_spec)
    bad = keypoints[0].copy()
    bad[7, 1] = np.nan
    got = [retargeter.retarget(keypoints[0])]
    with pytest.raises(ValueError, match="NaN"):
        retargeter.retarget(bad)
    with pytest.raises(ValueError, match=r"shape \[21, 3\]"):
        retargeter.retarget(keypoints[0][:20])
    with pytest.raises(ValueError, match="NaN or infinite"):
        retargeter.retarget_batch(np.stack([keypoints[1], np.full((N_KEYPOINTS, 3), np.inf)]))
    got += [retargeter.retarget(k) for k in keypoints[1:]]
    assert np.array_equal(np.array(got), np.array(expected))


def test_warm_start_takes_fewer_iterations_than_cold_start(hand_spec):
    keypoints = robot_keypoints(hand_spec, _smooth_trajectory(hand_spec, frames=60))
    keypoints[:, 1:] += np.random.default_rng(2).normal(0, 0.5e-3, keypoints[:, 1:].shape)
    retargeter = RetargetConfig().build(hand_spec)
    warm, cold = [], []
    for frame in keypoints:
        retargeter.retarget(frame)
        warm.append(retargeter.last_iterations)
    for frame in keypoints:
        retargeter.reset()
        retargeter.retarget(frame)
        cold.append(retargeter.last_iterations)
    assert np.mean(warm[1:]) < 0.6 * np.mean(cold[1:]), (np.mean(warm), np.mean(cold))


def test_low_pass_filter_follows_the_first_order_step_response(hand_spec):
    cutoff_hz, rate_hz = 4.0, 100.0
    unfiltered = RetargetConfig().build(hand_spec)
    filtered = RetargetConfig(filter_cutoff_hz=cutoff_hz, filter_rate_hz=rate_hz).build(hand_spec)
    q_open = hand_spec.lower + 0.2 * (hand_spec.upper - hand_spec.lower)
    q_closed = hand_spec.lower + 0.7 * (hand_spec.upper - hand_spec.lower)
    frames = [robot_keypoints(hand_spec, q_open)] * 5 + [robot_keypoints(hand_spec, q_closed)] * 40
    raw = np.array([unfiltered.retarget(f) for f in frames])
    smooth = np.array([filtered.retarget(f) for f in frames])
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / rate_hz)
    expected = [raw[0]]
    for value in raw[1:]:
        expected.append(expected[-1] + alpha * (value - expected[-1]))
    assert np.allclose(smooth, np.array(expected), atol=1e-12)
    # The step itself: once the raw output has settled on the new pose, the filtered one closes the gap
    # by a factor (1 - alpha) per frame.
    settled = raw[-1]
    assert np.allclose(raw[8:], settled, atol=1e-9)
    start = smooth[7]
    for n in range(8, len(frames)):
        assert np.allclose(smooth[n] - settled, (1 - alpha) ** (n - 7) * (start - settled), atol=1e-8)
    assert all(_in_limits(hand_spec, q) for q in smooth)
    # Two frames into the step the 4 Hz filter has covered 1 - (1 - alpha)^2 = 40 % of it: it lags.
    assert np.all(np.abs(smooth[6] - raw[6]) > 0.5 * np.abs(raw[6] - raw[4]) - 1e-9)


def test_flat_hand_calibration_recovers_a_known_per_finger_scale(hand_spec):
    retargeter = RetargetConfig().build(hand_spec)
    scale = np.array([1.15, 1.3, 1.25, 1.2, 1.4])
    robot_flat = robot_keypoints(hand_spec, retargeter.flat_q)
    human_flat = robot_flat.copy()
    for finger, name in enumerate(FINGER_ORDER):
        human_flat[list(FINGER_KEYPOINTS[name])] = robot_flat[list(FINGER_KEYPOINTS[name])] / scale[finger]
    recovered = retargeter.calibrate_hand_scale(human_flat)
    assert np.allclose(recovered, scale, rtol=1e-9)
    assert np.allclose(retargeter.finger_scaling, scale)
    # The human hand, moved the way the robot moves and shrunk by the scale, maps back onto the robot.
    q_true = 0.5 * (hand_spec.lower + hand_spec.upper)
    robot = robot_keypoints(hand_spec, q_true)
    human = robot.copy()
    for finger, name in enumerate(FINGER_ORDER):
        human[list(FINGER_KEYPOINTS[name])] = robot[list(FINGER_KEYPOINTS[name])] / scale[finger]
    for _ in range(3):
        q = retargeter.retarget(human)
    assert np.linalg.norm(robot_keypoints(hand_spec, q)[TIPS] - robot[TIPS], axis=1).mean() < 0.5e-3
    # A reset keeps the calibration, and the calibrated config carries it.
    retargeter.reset()
    assert np.allclose(retargeter.finger_scaling, scale)
    assert np.allclose(retargeter.calibrated_config().finger_scaling, scale)
    assert retargeter.calibrated_config().objective == retargeter.config.objective
    with pytest.raises(ValueError, match="tip on the wrist"):
        retargeter.calibrate_hand_scale(np.zeros((N_KEYPOINTS, 3)))


def test_batched_call_equals_sequential_single_calls(hand_spec):
    keypoints = robot_keypoints(hand_spec, _smooth_trajectory(hand_spec, frames=30, seed=4))
    keypoints[:, 1:] += np.random.default_rng(4).normal(0, 1e-3, keypoints[:, 1:].shape)
    for objective in ("vector", "finger", "dexpilot"):
        config = RetargetConfig(objective=objective, filter_cutoff_hz=10.0)
        batch = config.build(hand_spec).retarget_batch(keypoints)
        single = config.build(hand_spec)
        assert np.array_equal(batch, np.array([single.retarget(k) for k in keypoints]))
    with pytest.raises(ValueError, match=r"\[N, 21, 3\]"):
        config.build(hand_spec).retarget_batch(keypoints[0])


def test_operator_rotation_maps_operator_axes_onto_the_hand_frame(hand_spec):
    angle = 0.7
    rotation = np.array([[math.cos(angle), -math.sin(angle), 0.0], [math.sin(angle), math.cos(angle), 0.0],
                         [0.0, 0.0, 1.0]])
    keypoints = robot_keypoints(hand_spec, _smooth_trajectory(hand_spec, frames=5))
    operator = keypoints @ rotation          # p_operator = R^T p_hand, so R @ p_operator = p_hand
    rotated = RetargetConfig(operator_to_hand_rotation=tuple(map(tuple, rotation))).build(hand_spec)
    plain = RetargetConfig().build(hand_spec)
    assert np.allclose(rotated.retarget_batch(operator), plain.retarget_batch(keypoints), atol=1e-9)


def test_dexpilot_closes_a_pinch_the_vector_objective_leaves_open(hand_spec):
    rng = np.random.default_rng(7)
    thumb, index = FINGERTIPS[0], FINGERTIPS[1]
    for _ in range(20000):
        q_true = rng.uniform(hand_spec.lower, hand_spec.upper)
        keypoints = robot_keypoints(hand_spec, q_true)
        if 0.012 < np.linalg.norm(keypoints[thumb] - keypoints[index]) < 0.025:
            break
    else:
        pytest.fail("no pose with the thumb and index tips 12-25 mm apart")
    distances = {}
    for objective in ("vector", "dexpilot"):
        retargeter = RetargetConfig(objective=objective).build(hand_spec)
        for _ in range(10):
            q = retargeter.retarget(keypoints)
        robot = robot_keypoints(hand_spec, q)
        distances[objective] = np.linalg.norm(robot[thumb] - robot[index])
        assert _in_limits(hand_spec, q)
    assert distances["dexpilot"] < distances["vector"] - 0.005, distances
    # The pinch is remembered until the human fingers open past the release distance, and reset forgets it.
    assert retargeter.objective.pinching[0]
    retargeter.reset()
    assert not retargeter.objective.pinching.any()


def test_wrist_keypoint_offset_does_not_change_the_result(hand_spec):
    keypoints = robot_keypoints(hand_spec, _smooth_trajectory(hand_spec, frames=1)[0])
    a = RetargetConfig().build(hand_spec).retarget(keypoints)
    b = RetargetConfig().build(hand_spec).retarget(keypoints + np.array([0.3, -0.1, 0.2]))
    assert np.allclose(a, b, atol=1e-9)
    assert WRIST == 0


def _counting_solves(retargeter) -> list[int]:
    """Wrap the retargeter's solver so that each frame's number of solves is recorded (one list entry per frame)."""
    solve = retargeter.solver.solve
    counts: list[int] = []

    def counted(*args, **kwargs):
        counts[-1] += 1
        return solve(*args, **kwargs)

    retargeter.solver.solve = counted
    return counts


def test_futile_restarts_are_not_repeated_on_unreachable_poses_but_a_jump_still_restarts(hand_spec):
    """Fingers 30 % longer than the robot's (scale 1): every frame ends above restart_error_m, and restarts
    cannot help. After the first frame's restarts prove futile, most frames that follow are solved once,
    to the same residual as restarting every frame; a frame whose error jumps restarts again."""
    q_true = _smooth_trajectory(hand_spec, frames=60)
    robot = robot_keypoints(hand_spec, q_true)
    wrist = robot[:, [WRIST]]
    keypoints = wrist + 1.3 * (robot - wrist)
    config = RetargetConfig(objective="vector")
    results = {}
    for name, gain in (("memory", None), ("always", -1e9)):
        saved = retargeter_module.FUTILE_RESTART_GAIN
        if gain is not None:
            retargeter_module.FUTILE_RESTART_GAIN = gain   # never futile: restart every frame above the threshold
        try:
            retargeter = config.build(hand_spec)
            counts = _counting_solves(retargeter)
            residuals = []
            for frame in keypoints:
                counts.append(0)
                q = retargeter.retarget(frame)
                residuals.append(retargeter.vector_error(q, frame).mean())
        finally:
            retargeter_module.FUTILE_RESTART_GAIN = saved
        results[name] = (counts, np.array(residuals), retargeter)
    always_counts, always_residual = np.array(results["always"][0]), results["always"][1]
    solves, residual, retargeter = results["memory"]
    counts = np.array(solves)
    assert np.all(always_counts[1:] > 1), "the poses must be unreachable: every frame restarts without the memory"
    # The error drifts as the pose moves: a frame that leaves the floor's band restarts and sets it anew.
    assert counts[0] > 1 and counts[1:].mean() < 1.5 < 3 < always_counts[1:].mean(), (counts, always_counts)
    assert residual.mean() <= 1.02 * always_residual.mean()
    # A jump: a frame of a far-away pose leaves the floor's band and is restarted.
    solves.append(0)
    far = robot_keypoints(hand_spec, hand_spec.lower + 0.1 * (hand_spec.upper - hand_spec.lower))
    retargeter.retarget(wrist[0] + 1.3 * (far - far[[WRIST]]))
    assert solves[-1] > 1


def test_finger_objective_recovers_the_joints_of_a_hand_in_other_proportions(hand_spec):
    """An operator whose palm is scaled otherwise than its fingers (the synthetic operator's adult hand:
    every person's proportions differ from the robot's): the finger objective's base-relative vectors give
    back the robot's joints, the wrist-to-tip vectors cannot (one scale per finger cannot undo two)."""
    from reforce_core.human.synthetic_operator import HumanHandModel

    operator = HumanHandModel()
    robot_flat = robot_keypoints(hand_spec, np.zeros(hand_spec.n_joints))
    palm_scale, finger_scale = operator.scales(robot_flat)
    assert np.abs(palm_scale - finger_scale).max() > 0.15      # the proportions do differ (pinky: 0.88 vs 0.69)
    q_true = _smooth_trajectory(hand_spec, frames=80, seed=7)
    human = operator.human_keypoints(robot_keypoints(hand_spec, q_true), robot_flat)
    errors = {}
    for objective in ("vector", "finger"):
        retargeter = RetargetConfig(objective=objective).build(hand_spec)
        retargeter.calibrate_hand_scale(operator.human_keypoints(robot_flat, robot_flat))
        errors[objective] = np.abs(retargeter.retarget_batch(human) - q_true)[10:].mean(axis=0)   # [J] rad
    thumb = list(hand_spec.finger_joint_indices[0])
    fingers = [j for j in range(hand_spec.n_joints) if j not in thumb]
    assert errors["finger"][fingers].max() < 0.005, errors["finger"]
    assert errors["finger"][thumb].max() < 0.05, errors["finger"]
    assert errors["vector"].mean() > 5 * errors["finger"].mean(), errors


def test_finger_objective_calibrates_on_base_to_tip_lengths(hand_spec):
    retargeter = RetargetConfig(objective="finger").build(hand_spec)
    scale = np.array([1.15, 1.3, 1.25, 1.2, 1.4])
    robot_flat = robot_keypoints(hand_spec, retargeter.flat_q)
    human_flat = robot_flat.copy()
    for finger, name in enumerate(FINGER_ORDER):
        chain = list(FINGER_KEYPOINTS[name])
        # The palm twice as large, the finger shorter by the scale: only the finger's own length counts.
        base = 2.0 * robot_flat[chain[0]]
        human_flat[chain] = base + (robot_flat[chain] - robot_flat[chain[0]]) / scale[finger]
    assert np.allclose(retargeter.calibrate_hand_scale(human_flat), scale, rtol=1e-9)
    assert len(retargeter.vector_error(retargeter.flat_q, human_flat)) == 2 * len(FINGER_ORDER)
    assert retargeter.vector_error(retargeter.flat_q, human_flat).max() < 1e-9
