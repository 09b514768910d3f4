"""The simulation driver as a process: publishes q and F stamped with the simulation time (/clock),
follows joint commands by name, holds the last one, drops malformed commands and wrist targets in
a foreign frame."""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess, Probe, Recorder, wait_matched, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import load_scene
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
    clock_sub = probe.node.create_subscription(Clock, DEFAULT_TOPICS.clock, lambda m: clocks.append(m),
                                               QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    pub_cmd = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_command, command_publisher_qos())
    pub_wrist = probe.node.create_publisher(PoseStamped, DEFAULT_TOPICS.xarm_wrist_target, command_publisher_qos())
    driver = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()),
                                                              "publish_clock": True})
    try:
        driver.wait_for_log("simulating")
        wait_until(lambda: probe.node.count_publishers(DEFAULT_TOPICS.xhand_joint_states) > 0, 60,
                   "the driver's joint state publisher")
        recorder.wait_matched("joints", "force")
        wait_matched(clock_sub, what="/clock")
        wait_until(lambda: recorder.count("joints") > 20 and recorder.count("force") > 20 and len(clocks) > 20, 60,
                   "joint states, forces and /clock")
        # Stamps are simulation time: the /clock value, from 0 at start-up, one control period apart.
        with probe.lock:
            stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                               for _, m in recorder.raw["joints"]])
        assert stamps[-1] < 60
        steps = np.round(np.diff(stamps) * scene.control_rate_hz)
        assert np.all(steps >= 1) and np.allclose(np.diff(stamps) * scene.control_rate_hz, steps, atol=1e-6), \
            "joint states must be stamped with the simulation time, a whole number of control periods apart"

        # A command by name (shuffled order) that bends every flexion joint a little, between two bad ones.
        q0 = scene.initial_q(spec)
        target = spec.clip(q0 + 0.15 * spec.flexion_mask)
        order = np.random.default_rng(0).permutation(spec.n_joints)
        shuffled = JointState(name=[spec.joint_names[i] for i in order], position=[float(target[i]) for i in order])
        bad = array_to_joint_state(target, spec)
        bad.position = list(bad.position)
        bad.position[0] = float("nan")
        unknown = JointState(name=list(spec.joint_names[:-1]) + ["elbow"], position=list(target))
        wait_matched(pub_cmd, what="the driver's command subscription")

        def seen_commands():
            log = driver.output()
            return all(t in log for t in ("first joint command", "dropped message (non_finite)",
                                          "dropped message (unknown_joint)"))

        # The driver keeps only the newest command (depth 1): send the cycle until it saw each kind.
        deadline = time.monotonic() + 60
        while not seen_commands() and time.monotonic() < deadline:
            for msg in (shuffled, bad, unknown, shuffled):
                pub_cmd.publish(msg)
                time.sleep(0.01)
        assert seen_commands(), driver.output()[-3000:]
        # Commands stopped: the driver holds the last valid one for 1.5 s of simulation.
        held_from = recorder.count("joints")
        wait_until(lambda: recorder.count("joints") > held_from + 150, 60, "joint states while holding")
        _, q = recorder.arrays("joints")
        flex = spec.flexion_mask
        free = np.abs(target - q0) > 1e-6
        moved = np.abs(q[-1] - q0)[flex & free]
        assert np.median(moved) > 0.05, f"the hand did not follow the command: {moved}"
        assert np.max(np.abs(q[-1] - q[-30])) < 0.01, "the hand should rest at the held command"

        wrong = PoseStamped()
        wrong.header.frame_id = "camera"
        wrong.pose.orientation.w = 1.0
        good = PoseStamped()
        good.header.frame_id = "world"
        good.pose.position.x, good.pose.position.y, good.pose.position.z = scene.palm_position_m
        good.pose.orientation.w = 1.0
        wait_matched(pub_wrist, what="the driver's wrist target subscription")
        # Depth 1 again: a foreign frame until it was dropped, then the good target until it was taken.
        for msg, log_text in ((wrong, "dropped message (wrong_frame)"), (good, "wrist target received")):
            deadline = time.monotonic() + 30
            while log_text not in driver.output() and time.monotonic() < deadline:
                pub_wrist.publish(msg)
                time.sleep(0.05)
            assert log_text in driver.output(), driver.output()[-3000:]
        assert driver.interrupt() == 0
    finally:
        driver.kill()
        probe.close()
    log = driver.stderr()
    assert "Traceback" not in log
