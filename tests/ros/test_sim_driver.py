"""The simulation driver as a process: publishes q and F at the control rate, runs on /clock when
asked, follows joint commands by name, holds the last one, drops malformed commands and wrist
targets in a foreign frame."""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from ros_helpers import NodeProcess, Probe, Recorder, wait_until
from sensor_msgs.msg import JointState

from reforce_core.sim.scene_file import load_scene
from reforce_core.paths import default_bag
from reforce_core.hand import load_hand_spec
from reforce_msgs_py.conversions import array_to_joint_state
from reforce_msgs_py.qos import command_publisher_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 107


def test_driver_publishes_follows_holds_and_drops(log_dir):
    spec = load_hand_spec()
    scene = load_scene(default_bag())
    probe = Probe(DOMAIN)
    recorder = Recorder(probe, spec)
    clocks = []
    probe.node.create_subscription(Clock, DEFAULT_TOPICS.clock, lambda m: clocks.append(m),
                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    pub_cmd = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_command, command_publisher_qos())
    pub_wrist = probe.node.create_publisher(PoseStamped, DEFAULT_TOPICS.xarm_wrist_target, command_publisher_qos())
    driver = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()),
                                                              "publish_clock": True})
    try:
        driver.wait_for_log("simulating")
        wait_until(lambda: recorder.count("joints") > 20 and len(clocks) > 20, 60, "joint states and /clock")
        # 1 s of publishing at 100 Hz: generous lower bound on a loaded machine.
        n0, t0 = recorder.count("joints"), time.monotonic()
        time.sleep(1.0)
        rate = (recorder.count("joints") - n0) / (time.monotonic() - t0)
        assert rate > 50, f"joint states at {rate:.0f} Hz"
        assert recorder.count("force") > 50
        # Stamps are simulation time: the /clock value, starting from 0 at start-up.
        last = recorder.raw["joints"][-1][1].header.stamp
        assert last.sec < 60

        # A command by name (shuffled order) that bends every flexion joint a little.
        q0 = scene.initial_q(spec)
        target = spec.clip(q0 + 0.15 * spec.flexion_mask)
        order = np.random.default_rng(0).permutation(spec.n_joints)
        shuffled = JointState(name=[spec.joint_names[i] for i in order], position=[float(target[i]) for i in order])
        bad = array_to_joint_state(target, spec)
        bad.position = list(bad.position)
        bad.position[0] = float("nan")
        unknown = JointState(name=list(spec.joint_names[:-1]) + ["elbow"], position=list(target))
        for _ in range(20):   # the driver keeps only the newest command (depth 1): space them out
            for msg in (shuffled, bad, unknown, shuffled):
                pub_cmd.publish(msg)
                time.sleep(0.01)
        time.sleep(1.5)   # commands stopped: the driver holds the last valid one
        _, q = recorder.arrays("joints")
        flex = spec.flexion_mask
        free = np.abs(target - q0) > 1e-6
        moved = np.abs(q[-1] - q0)[flex & free]
        assert np.median(moved) > 0.05, f"the hand did not follow the command: {moved}"
        assert np.max(np.abs(q[-1] - q[-30])) < 0.01, "the hand should rest at the held command"

        wrong = PoseStamped()
        wrong.header.frame_id = "camera"
        wrong.pose.orientation.w = 1.0
        for _ in range(5):   # the driver keeps only the newest target (depth 1): space them out
            pub_wrist.publish(wrong)
            time.sleep(0.05)
        good = PoseStamped()
        good.header.frame_id = "world"
        good.pose.position.x, good.pose.position.y, good.pose.position.z = scene.palm_position_m
        good.pose.orientation.w = 1.0
        for _ in range(5):
            pub_wrist.publish(good)
            time.sleep(0.05)
        driver.wait_for_log("wrist target received", timeout_s=30)
        assert driver.interrupt() == 0
    finally:
        driver.kill()
        probe.close()
    log = driver.stderr()
    assert "first joint command" in log
    assert "dropped message (non_finite)" in log and "dropped message (unknown_joint)" in log
    assert "dropped message (wrong_frame)" in log
    assert "Traceback" not in log
