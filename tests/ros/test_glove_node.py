"""glove_node over real DDS: skeletons in, stamped keypoints and the wrist pose out; hostile skeletons
(NaN, wrong size, a left hand, millimetres, an unset wrist quaternion) are dropped, counted and never published."""
from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from ros_helpers import REPO, NodeProcess, Probe, wait_until

from reforce_core.human.glove_skeleton import GloveSkeletonConfig, keypoints_to_skeleton
from reforce_msgs_py.conversions import ns_to_time
from reforce_msgs_py.human import pose_array_to_keypoints, pose_stamped_to_wrist, skeleton_to_pose_array
from reforce_msgs_py.qos import recording_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "human"))
from human_helpers import mirrored, right_hand_keypoints  # noqa: E402

DOMAIN = 120
WAIT_S = 60.0


class Received:
    def __init__(self, probe: Probe):
        self.lock = threading.Lock()
        self.keypoints: list = []
        self.wrists: list = []
        probe.node.create_subscription(PoseArray, DEFAULT_TOPICS.human_hand_keypoints,
                                       lambda m: self._add(self.keypoints, m), recording_qos())
        probe.node.create_subscription(PoseStamped, DEFAULT_TOPICS.human_wrist_pose,
                                       lambda m: self._add(self.wrists, m), recording_qos())

    def _add(self, rows, msg):
        with self.lock:
            rows.append(msg)

    def keypoint_stamps(self) -> set[int]:
        with self.lock:
            return {pose_array_to_keypoints(m).stamp_ns for m in self.keypoints}

    def wrist_stamps(self) -> set[int]:
        with self.lock:
            return {pose_stamped_to_wrist(m).stamp_ns for m in self.wrists}


def _skeleton_msg(positions, stamp_ns, orientations=None):
    return skeleton_to_pose_array(positions, stamp=ns_to_time(stamp_ns), orientations_xyzw=orientations)


def test_glove_node_publishes_keypoints_and_drops_hostile_skeletons(log_dir):
    config = GloveSkeletonConfig()
    keypoints = right_hand_keypoints(0.4)
    offset = np.array([0.05, -0.02, 0.3])
    skeleton = keypoints_to_skeleton(keypoints, config) + offset
    probe = Probe(DOMAIN)
    received = Received(probe)
    publisher = probe.node.create_publisher(PoseArray, DEFAULT_TOPICS.glove_skeleton, sensor_qos())
    node = NodeProcess("glove_node", DOMAIN, log_dir, ros_args=["--params-file", str(REPO / "config" / "glove.yaml")])
    try:
        node.wait_for_log("glove_node:")
        wait_until(lambda: publisher.get_subscription_count() > 0, WAIT_S, "glove_node's skeleton subscription")

        def deliver(stamp_ns: int) -> None:
            """Publish the good skeleton stamped ``stamp_ns`` until its keypoints and wrist come back."""
            msg = _skeleton_msg(skeleton, stamp_ns)
            deadline = time.monotonic() + WAIT_S
            while time.monotonic() < deadline:
                publisher.publish(msg)
                if stamp_ns in received.keypoint_stamps() and stamp_ns in received.wrist_stamps():
                    return
                time.sleep(0.05)
            raise AssertionError(f"keypoints stamped {stamp_ns} never arrived:\n{node.output()[-2000:]}")

        deliver(1_000_000_001)
        with received.lock:
            first = next(m for m in received.keypoints if pose_array_to_keypoints(m).stamp_ns == 1_000_000_001)
            wrist = next(m for m in received.wrists if pose_stamped_to_wrist(m).stamp_ns == 1_000_000_001)
        assert first.header.frame_id == "human_hand"
        np.testing.assert_allclose(pose_array_to_keypoints(first).keypoints, keypoints, atol=1e-9)
        wrist_pose = pose_stamped_to_wrist(wrist)
        np.testing.assert_allclose(wrist_pose.position, config.frame_change_matrix @ offset, atol=1e-9)
        assert wrist_pose.frame_id == "manus_glove"

        unset = np.tile([0.0, 0.0, 0.0, 1.0], (25, 1))
        unset[0] = 0.0
        nan = skeleton.copy()
        nan[7, 2] = np.nan
        hostile = {
            "wrong_hand": _skeleton_msg(keypoints_to_skeleton(mirrored(keypoints), config), 2_000_000_001),
            "non_finite": _skeleton_msg(skeleton, 2_000_000_002),
            "wrong_size": _skeleton_msg(skeleton, 2_000_000_003),
            "implausible_size": _skeleton_msg(skeleton * 1000.0, 2_000_000_004),
            "bad_quaternion": _skeleton_msg(skeleton, 2_000_000_005, orientations=unset),
        }
        hostile["non_finite"].poses[7].position.z = float("nan")
        hostile["wrong_size"].poses = hostile["wrong_size"].poses[:21]
        for reason, msg in hostile.items():
            deadline = time.monotonic() + WAIT_S
            while f"dropped message ({reason})" not in node.output():
                assert time.monotonic() < deadline, f"no drop warning for {reason}:\n{node.output()[-2000:]}"
                publisher.publish(msg)
                time.sleep(0.1)
        deliver(3_000_000_001)  # still alive and publishing after the hostile stream
        hostile_stamps = {2_000_000_001 + i for i in range(len(hostile))}
        assert not hostile_stamps & received.keypoint_stamps(), "keypoints were published from a bad skeleton"
        assert not hostile_stamps & received.wrist_stamps(), "a wrist pose was published from a bad skeleton"
        assert node.interrupt() == 0
    finally:
        node.kill()
        probe.close()
    log = node.output()
    assert "Traceback" not in log
    assert "skeleton is a left hand" in log  # the clear one-line reason
    assert "accepted" in log and "wrong_hand=" in log  # the shutdown drop summary


def test_bad_parameters_stop_the_node_with_one_clear_line(log_dir):
    bad_matrix = [2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    node = NodeProcess("glove_node", DOMAIN, log_dir, {"frame_change": bad_matrix})
    try:
        assert node.proc.wait(timeout=WAIT_S) == 1
    finally:
        node.kill()
    assert "frame_change must be orthonormal" in node.stderr() and "Traceback" not in node.output()
    node = NodeProcess("fsr_node", DOMAIN, log_dir)  # no port
    try:
        assert node.proc.wait(timeout=WAIT_S) == 1
    finally:
        node.kill()
    assert "needs the serial device" in node.stderr() and "Traceback" not in node.output()
