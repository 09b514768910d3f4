"""retarget_node over real DDS: reference at the control rate, force gain, hostile input, stale hold once."""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import Pose, PoseArray
from ros_helpers import NodeProcess, Probe, Recorder, wait_until
from std_msgs.msg import Float32MultiArray

from reforce_core.hand import load_hand_spec
from reforce_core.retarget.robot_keypoints import robot_keypoints
from reforce_msgs_py.conversions import force_array_to_msg
from reforce_msgs_py.human import keypoints_to_pose_array
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 140
GAIN = 2.0


def keypoints_of(spec, fraction: float) -> np.ndarray:
    q = spec.lower + fraction * (spec.upper - spec.lower)
    return robot_keypoints(spec, q)


def test_retarget_node_publishes_holds_once_and_survives_hostile_input(log_dir):
    spec = load_hand_spec()
    probe = Probe(DOMAIN)
    recorder = Recorder(probe, spec)
    kp_pub = probe.node.create_publisher(PoseArray, DEFAULT_TOPICS.human_hand_keypoints, sensor_qos())
    force_pub = probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.human_fingertip_force, sensor_qos())
    node = NodeProcess("retarget_node", DOMAIN, log_dir, {"force_gain": [GAIN], "staleness_timeout_s": 0.3,
                                                         "max_force_n": 5.0})
    human_force = np.linspace(0.2, 1.0, spec.n_fingers)

    def send(fraction: float, n: int, keypoints_msg=None, force_msg=None):
        for _ in range(n):
            kp_pub.publish(keypoints_msg or keypoints_to_pose_array(keypoints_of(spec, fraction)))
            force_pub.publish(force_msg or force_array_to_msg(human_force, spec))
            time.sleep(0.02)

    try:
        node.wait_for_log("waiting for hand keypoints")
        wait_until(lambda: probe.node.count_subscribers(DEFAULT_TOPICS.human_hand_keypoints) > 0, 60,
                   "retarget_node's keypoint subscription")
        wait_until(lambda: probe.node.count_publishers(DEFAULT_TOPICS.reference_joint_states) > 0, 60,
                   "retarget_node's reference publisher")
        deadline = time.monotonic() + 60
        while recorder.count("reference") < 20 and time.monotonic() < deadline:
            send(0.3, 5)
        assert recorder.count("reference") >= 20, node.output()[-2000:]
        node.wait_for_log("publishing the reference")
        _, forces = recorder.arrays("reference_force")
        assert np.allclose(forces[-1], np.minimum(GAIN * human_force, 5.0), atol=1e-5)

        # Hostile: NaN keypoints, 20 keypoints, a NaN force; then valid input again.
        nan_kp = keypoints_to_pose_array(keypoints_of(spec, 0.3))
        nan_kp.poses[8].position.x = float("nan")
        short = PoseArray(poses=[Pose() for _ in range(20)])
        bad_force = Float32MultiArray(data=[float("nan")] * spec.n_fingers)
        send(0.3, 5, keypoints_msg=nan_kp)
        send(0.3, 5, keypoints_msg=short)
        send(0.3, 5, force_msg=bad_force)
        before = recorder.count("reference")
        send(0.7, 10)
        wait_until(lambda: recorder.count("reference") > before + 5, 30, "references after the hostile input")
        assert node.proc.poll() is None, node.output()[-2000:]

        # Stale: inputs stop -> the reference is held (unchanged), and the node says so once.
        node.wait_for_log("holding the last reference", timeout_s=30)
        held_from = recorder.count("reference")
        wait_until(lambda: recorder.count("reference") > held_from + 20, 30, "held references")
        _, refs = recorder.arrays("reference")
        held = refs[held_from:]
        assert np.allclose(held, held[0]), "the held reference moved"
        send(0.5, 10)
        node.wait_for_log("resumed", timeout_s=30)
        code = node.interrupt()
    finally:
        node.kill()
        probe.close()
    output = node.output()
    assert code == 0, output[-2000:]
    assert output.count("holding the last reference") == 1, output[-3000:]
    for reason in ("non_finite", "wrong_size"):
        assert f"dropped message ({reason})" in output, output[-3000:]
    _, refs = recorder.arrays("reference")
    assert np.all(np.isfinite(refs))
    assert np.all(refs >= spec.lower - 1e-9) and np.all(refs <= spec.upper + 1e-9)
