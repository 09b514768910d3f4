"""Human-side message layouts: keypoints, glove skeleton, wrist pose and FSR counts, with every rejection."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from std_msgs.msg import Int32MultiArray, MultiArrayDimension

from reforce_core.human.glove_skeleton import MANUS_NODE_NAMES
from reforce_msgs_py.bags import TYPESTORE
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.human import (
    FSR_COUNTS_DIM_LABEL,
    KEYPOINTS_FRAME_ID,
    fsr_counts_msg_to_array,
    fsr_counts_to_msg,
    keypoints_to_pose_array,
    pose_array_to_keypoints,
    pose_array_to_skeleton,
    pose_stamped_to_wrist,
    skeleton_to_pose_array,
    wrist_to_pose_stamped,
)
from reforce_msgs_py.validation import stamp_to_ns


def _reason(call) -> str:
    with pytest.raises(MessageRejected) as info:
        call()
    return info.value.reason


def test_keypoints_round_trip_with_stamp(rng):
    keypoints = rng.normal(0.0, 0.05, size=(21, 3))
    msg = keypoints_to_pose_array(keypoints, stamp=None)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    assert msg.header.frame_id == KEYPOINTS_FRAME_ID == "human_hand"
    assert all(p.orientation.w == 1.0 and p.orientation.x == 0.0 for p in msg.poses)
    out = pose_array_to_keypoints(msg)
    np.testing.assert_array_equal(out.keypoints, keypoints)
    assert out.stamp_ns == 12_000_000_345
    out.keypoints[:] = 0.0
    assert msg.poses[3].position.x == keypoints[3, 0]  # results are fresh arrays


def test_keypoint_rejections(rng):
    keypoints = rng.normal(0.0, 0.05, size=(21, 3))
    assert _reason(lambda: keypoints_to_pose_array(keypoints[:20])) == "wrong_size"
    bad = keypoints.copy()
    bad[8, 1] = np.nan
    with pytest.raises(MessageRejected, match="index_tip"):
        keypoints_to_pose_array(bad)
    msg = keypoints_to_pose_array(keypoints)
    msg.poses[8].position.y = float("inf")
    assert _reason(lambda: pose_array_to_keypoints(msg)) == "non_finite"
    short = keypoints_to_pose_array(keypoints)
    short.poses = short.poses[:-1]
    assert _reason(lambda: pose_array_to_keypoints(short)) == "wrong_size"
    other = keypoints_to_pose_array(keypoints, frame_id="camera")
    assert _reason(lambda: pose_array_to_keypoints(other)) == "wrong_frame"
    assert pose_array_to_keypoints(other, frame_id=None).keypoints.shape == (21, 3)
    unframed = keypoints_to_pose_array(keypoints, frame_id="")
    assert pose_array_to_keypoints(unframed).keypoints.shape == (21, 3)


def test_skeleton_round_trip_and_rejections(rng):
    positions = rng.normal(0.0, 0.05, size=(25, 3))
    orientations = rng.normal(size=(25, 4))
    orientations /= np.linalg.norm(orientations, axis=1, keepdims=True)
    msg = skeleton_to_pose_array(positions, orientations_xyzw=orientations)
    sample = pose_array_to_skeleton(msg)
    np.testing.assert_array_equal(sample.positions, positions)
    np.testing.assert_array_equal(sample.orientations_xyzw, orientations)
    np.testing.assert_array_equal(sample.wrist_position, positions[0])
    assert sample.frame_id == "manus_glove"
    twenty_one = PoseArray(poses=msg.poses[:21])
    assert _reason(lambda: pose_array_to_skeleton(twenty_one)) == "wrong_size"
    msg.poses[MANUS_NODE_NAMES.index("pinky_tip")].position.z = float("nan")
    with pytest.raises(MessageRejected, match="pinky_tip") as info:
        pose_array_to_skeleton(msg)
    assert info.value.reason == "non_finite"
    msg = skeleton_to_pose_array(positions)
    msg.poses[0].orientation.w = 0.0  # an unset wrist orientation
    assert _reason(lambda: pose_array_to_skeleton(msg)) == "bad_quaternion"
    msg = skeleton_to_pose_array(positions)
    msg.poses[4].orientation.x = float("nan")
    assert _reason(lambda: pose_array_to_skeleton(msg)) == "non_finite"
    assert _reason(lambda: skeleton_to_pose_array(positions[:24])) == "wrong_size"


def test_skeleton_reader_takes_rosbags_messages(rng):
    positions = rng.normal(0.0, 0.05, size=(25, 3))
    types = TYPESTORE.types
    poses = [types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)) for p in positions]
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id="g")
    sample = pose_array_to_skeleton(types["geometry_msgs/msg/PoseArray"](header=header, poses=poses))
    np.testing.assert_array_equal(sample.positions, positions)
    assert sample.stamp_ns == 3_000_000_004


def test_wrist_pose_round_trip_and_rejections():
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)
    msg = wrist_to_pose_stamped([0.1, 0.2, 0.3], q, frame_id="world")
    wrist = pose_stamped_to_wrist(msg)
    np.testing.assert_allclose(wrist.position, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(wrist.orientation_xyzw, q)
    assert wrist.frame_id == "world" and stamp_to_ns(msg.header.stamp) == wrist.stamp_ns == 0
    assert _reason(lambda: wrist_to_pose_stamped([0, 0, 0], [0, 0, 0, 2])) == "bad_quaternion"
    assert _reason(lambda: wrist_to_pose_stamped([0, np.nan, 0], q)) == "non_finite"
    assert _reason(lambda: wrist_to_pose_stamped([0, 0], q)) == "wrong_size"
    msg.pose.orientation.w = float("nan")
    assert _reason(lambda: pose_stamped_to_wrist(msg)) == "non_finite"


def test_fsr_counts_round_trip_and_layout(spec, tiny_spec):
    counts = np.arange(spec.n_fingers) * 800
    msg = fsr_counts_to_msg(counts, spec)
    (dim,) = msg.layout.dim
    assert (dim.label, dim.size, dim.stride) == (FSR_COUNTS_DIM_LABEL, spec.n_fingers, spec.n_fingers) == \
        ("fsr_counts", 5, 5)
    out = fsr_counts_msg_to_array(msg, spec)
    assert out.dtype == np.int64 and out.tolist() == counts.tolist()
    assert fsr_counts_msg_to_array(Int32MultiArray(data=[1, 2]), tiny_spec).tolist() == [1, 2]  # empty layout
    assert _reason(lambda: fsr_counts_msg_to_array(msg, tiny_spec)) == "wrong_size"


def test_fsr_counts_rejections(spec):
    n = spec.n_fingers
    assert _reason(lambda: fsr_counts_to_msg([0] * (n - 1), spec)) == "wrong_size"
    assert _reason(lambda: fsr_counts_to_msg([4096] + [0] * (n - 1), spec)) == "out_of_range"
    assert _reason(lambda: fsr_counts_to_msg([-1] + [0] * (n - 1), spec)) == "out_of_range"
    assert _reason(lambda: fsr_counts_to_msg([0.5] * n, spec)) == "out_of_range"
    assert _reason(lambda: fsr_counts_to_msg([np.nan] * n, spec)) == "non_finite"
    labelled = fsr_counts_to_msg([0] * n, spec)
    labelled.layout.dim = [MultiArrayDimension(label="counts", size=n, stride=n)]
    assert _reason(lambda: fsr_counts_msg_to_array(labelled, spec)) == "bad_layout"
    labelled.layout.dim = [MultiArrayDimension(label=FSR_COUNTS_DIM_LABEL, size=n, stride=n)]
    labelled.layout.data_offset = 2
    assert _reason(lambda: fsr_counts_msg_to_array(labelled, spec)) == "bad_layout"
    assert _reason(lambda: fsr_counts_msg_to_array(Int32MultiArray(data=[5000] * n), spec)) == "out_of_range"


def test_saturation_flags(spec):
    from reforce_msgs_py.human import FSR_SATURATED_DIM_LABEL, saturation_flags_to_msg

    flags = np.zeros(spec.n_fingers, bool)
    flags[1] = True
    msg = saturation_flags_to_msg(flags, spec)
    assert msg.layout.dim[0].label == FSR_SATURATED_DIM_LABEL and list(msg.data) == [0, 1, 0, 0, 0]
    assert _reason(lambda: saturation_flags_to_msg(flags[:-1], spec)) == "wrong_size"
