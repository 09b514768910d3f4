"""Glove skeleton (Manus 25 nodes) <-> 21 hand keypoints: mapping, frame change, validation, left-hand refusal."""
import numpy as np
import pytest
from human_helpers import mirrored, right_hand_keypoints

from reforce_core.human.glove_skeleton import (
    DEFAULT_MANUS_TO_KEYPOINTS,
    MANUS_NODE_NAMES,
    N_MANUS_NODES,
    GloveSkeletonConfig,
    GloveSkeletonError,
    keypoints_to_skeleton,
    palm_chirality,
    skeleton_to_keypoints,
)
from reforce_core.retarget.keypoints import KEYPOINT_NAMES


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_node_names_and_default_mapping_agree():
    assert len(MANUS_NODE_NAMES) == N_MANUS_NODES == 25
    # every mapped node is the same finger as its keypoint; the dropped ones are the metacarpals of index..pinky
    for keypoint, node in zip(KEYPOINT_NAMES, DEFAULT_MANUS_TO_KEYPOINTS):
        assert keypoint.split("_")[0] == MANUS_NODE_NAMES[node].split("_")[0]
    dropped = sorted(set(range(25)) - set(DEFAULT_MANUS_TO_KEYPOINTS))
    assert [MANUS_NODE_NAMES[i] for i in dropped] == [f"{f}_metacarpal" for f in ("index", "middle", "ring", "pinky")]


def test_round_trip_is_exact_and_metacarpals_lie_between_wrist_and_mcp():
    config = GloveSkeletonConfig()
    rng = np.random.default_rng(3)
    for curl in (0.0, 0.4, 0.9):
        keypoints = right_hand_keypoints(curl, rng, noise_m=0.002)
        skeleton = keypoints_to_skeleton(keypoints, config)
        assert skeleton.shape == (25, 3) and np.all(np.isfinite(skeleton))
        np.testing.assert_allclose(skeleton_to_keypoints(skeleton, config), keypoints - keypoints[0], atol=1e-12)
        index_metacarpal = skeleton[MANUS_NODE_NAMES.index("index_metacarpal")]
        np.testing.assert_allclose(index_metacarpal, 0.5 * skeleton[MANUS_NODE_NAMES.index("index_proximal")])


def test_the_default_frame_change_is_left_to_right_handed():
    config = GloveSkeletonConfig()
    assert np.linalg.det(config.frame_change_matrix) == pytest.approx(-1.0)
    assert np.linalg.det(config.operator_to_hand_matrix) == pytest.approx(1.0)
    # a glove point along the Unity forward axis (+z), i.e. along the fingers, lands distal (-z) in the hand frame
    skeleton = keypoints_to_skeleton(right_hand_keypoints(), config)
    tip = skeleton[MANUS_NODE_NAMES.index("middle_tip")]
    assert tip[2] > 0.1 and abs(tip[0]) < 0.03


def test_a_translated_skeleton_and_a_world_frame_skeleton_give_the_same_keypoints():
    config = GloveSkeletonConfig()
    keypoints = right_hand_keypoints(0.5)
    local = keypoints_to_skeleton(keypoints, config)
    np.testing.assert_allclose(skeleton_to_keypoints(local + [0.3, -1.0, 2.0], config), keypoints, atol=1e-12)
    wrist_rotation = _rotation([0.3, 1.0, -0.2], 1.1)
    world = local @ wrist_rotation.T + [0.5, 0.2, 1.0]
    np.testing.assert_allclose(skeleton_to_keypoints(world, config, wrist_rotation=wrist_rotation), keypoints,
                               atol=1e-12)


def test_a_left_hand_is_refused_by_a_right_hand_config_and_accepted_by_a_left_one():
    right, left = GloveSkeletonConfig(), GloveSkeletonConfig(expected_hand="left")
    keypoints = right_hand_keypoints(0.4)
    assert palm_chirality(keypoints) > 0.9 and palm_chirality(mirrored(keypoints)) < -0.9
    # the left glove's skeleton: the mirror image of a right hand, in the same glove frame
    left_skeleton = keypoints_to_skeleton(mirrored(keypoints), right)
    with pytest.raises(GloveSkeletonError, match="left hand") as err:
        skeleton_to_keypoints(left_skeleton, right)
    assert err.value.reason == "wrong_hand"
    np.testing.assert_allclose(skeleton_to_keypoints(left_skeleton, left), mirrored(keypoints), atol=1e-12)
    with pytest.raises(GloveSkeletonError, match="right hand") as err:
        skeleton_to_keypoints(keypoints_to_skeleton(keypoints, right), left)
    assert err.value.reason == "wrong_hand"


def test_a_left_hand_is_refused_in_any_wrist_pose():
    config = GloveSkeletonConfig()
    left_local = keypoints_to_skeleton(mirrored(right_hand_keypoints(0.2)), config)
    rng = np.random.default_rng(0)
    for _ in range(20):
        rotation = _rotation(rng.normal(size=3), rng.uniform(0, np.pi))
        with pytest.raises(GloveSkeletonError) as err:
            skeleton_to_keypoints(left_local @ rotation.T, config, wrist_rotation=rotation)
        assert err.value.reason == "wrong_hand"


@pytest.mark.parametrize("shape", [(21, 3), (25, 2), (75,), (0, 3)])
def test_wrong_sized_skeletons_are_refused(shape):
    with pytest.raises(GloveSkeletonError, match=r"expected \[25, 3\]") as err:
        skeleton_to_keypoints(np.zeros(shape), GloveSkeletonConfig())
    assert err.value.reason == "wrong_size"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_nodes_are_named(bad):
    skeleton = keypoints_to_skeleton(right_hand_keypoints(), GloveSkeletonConfig())
    skeleton[MANUS_NODE_NAMES.index("ring_tip"), 1] = bad
    with pytest.raises(GloveSkeletonError, match="ring_tip") as err:
        skeleton_to_keypoints(skeleton, GloveSkeletonConfig())
    assert err.value.reason == "non_finite"


def test_millimetres_degenerate_and_misaligned_palms_are_refused():
    config = GloveSkeletonConfig()
    skeleton = keypoints_to_skeleton(right_hand_keypoints(), config)
    cases = {
        "implausible_size": skeleton * 1000.0,  # millimetres
        "degenerate_palm": np.outer(np.linspace(0, 0.2, 25), [0.0, 0.0, 1.0]) + np.arange(25)[:, None] * 1e-6,
        # the hand turned 90 deg about its finger axis: the palm faces radially, not volar
        "misaligned": skeleton @ _rotation([0.0, 0.0, 1.0], np.pi / 2).T,
    }
    for reason, bad in cases.items():
        with pytest.raises(GloveSkeletonError) as err:
            skeleton_to_keypoints(bad, config)
        assert err.value.reason == reason, (reason, str(err.value))


def test_config_validation():
    with pytest.raises(ValueError, match="21 node indices"):
        GloveSkeletonConfig(manus_to_keypoints=tuple(range(20)))
    with pytest.raises(ValueError, match="distinct"):
        GloveSkeletonConfig(manus_to_keypoints=(0,) * 21)
    with pytest.raises(ValueError, match="0..24"):
        GloveSkeletonConfig(manus_to_keypoints=tuple(range(5, 26)))
    with pytest.raises(ValueError, match="orthonormal"):
        GloveSkeletonConfig(frame_change=[[2, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="proper rotation"):
        GloveSkeletonConfig(operator_to_hand_rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="expected_hand"):
        GloveSkeletonConfig(expected_hand="both")
    flat = GloveSkeletonConfig(frame_change=np.eye(3).ravel().tolist())  # 9 values, row-major
    assert flat.frame_change == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def test_quaternion_helpers_and_the_wrist_pose_frame_change():
    from reforce_core.human.glove_skeleton import (
        matrix_to_quaternion_xyzw,
        quaternion_xyzw_to_matrix,
        wrist_pose_right_handed,
    )

    rng = np.random.default_rng(9)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[3] >= 0 else -q
        r = quaternion_xyzw_to_matrix(q)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(matrix_to_quaternion_xyzw(r), q, atol=1e-9)
    for angle in (np.pi, np.pi - 1e-9):  # the w ~ 0 branch
        r = _rotation([0.0, 1.0, 0.0], angle)
        np.testing.assert_allclose(quaternion_xyzw_to_matrix(matrix_to_quaternion_xyzw(r)), r, atol=1e-8)
    config = GloveSkeletonConfig()
    m = config.frame_change_matrix
    q = matrix_to_quaternion_xyzw(_rotation([1.0, 2.0, 3.0], 0.7))
    position, quaternion = wrist_pose_right_handed([0.1, 0.2, 0.3], q, config)
    np.testing.assert_allclose(position, m @ [0.1, 0.2, 0.3])
    rotation = quaternion_xyzw_to_matrix(quaternion)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(rotation, m @ quaternion_xyzw_to_matrix(q) @ m.T, atol=1e-12)


def test_one_glove_sample_gives_keypoints_and_the_right_handed_wrist_pose():
    from reforce_core.human.glove_skeleton import glove_sample_to_hand, matrix_to_quaternion_xyzw

    config = GloveSkeletonConfig()
    keypoints = right_hand_keypoints(0.3)
    local = keypoints_to_skeleton(keypoints, config)
    rotation = _rotation([0.2, -1.0, 0.4], 0.8)
    world = local @ rotation.T + [0.4, 1.2, -0.3]
    quaternion = matrix_to_quaternion_xyzw(rotation)
    sample = glove_sample_to_hand(world, quaternion, config, skeleton_in_wrist_frame=False)
    np.testing.assert_allclose(sample.keypoints, keypoints, atol=1e-12)
    np.testing.assert_allclose(sample.wrist_position, config.frame_change_matrix @ [0.4, 1.2, -0.3])
    assert np.linalg.norm(sample.wrist_orientation_xyzw) == pytest.approx(1.0)
    local_sample = glove_sample_to_hand(local, [0, 0, 0, 1], config)
    np.testing.assert_allclose(local_sample.keypoints, keypoints, atol=1e-12)
    with pytest.raises(GloveSkeletonError) as err:
        glove_sample_to_hand(local, [0, 0, 0, 0], config)
    assert err.value.reason == "non_finite"
