"""The tracker holds its last command when the fingertip forces stop and resumes when they return.

The test process plays the hand: it publishes joint states, forces and a moving reference at
100 Hz, stops the force stream (a dead tactile sensor) until the node held for a number of
commands, and starts it again. Phases end on message counts, and the hold is judged by the
commands' stamps against the node's own log times of holding and resuming.
"""
from __future__ import annotations

import threading

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess, Probe, wait_matched, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.hand import load_hand_spec
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, joint_state_to_array
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 104
RATE_HZ = 100.0
STALENESS_S = 0.2
PHASE_COMMANDS = 60   # commands recorded in each phase (fresh, holding, resumed)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_tracker_holds_when_forces_stop_and_resumes(tracker_checkpoint, log_dir):
    spec = load_hand_spec()
    probe = Probe(DOMAIN)
    commands: list[tuple[float, np.ndarray]] = []   # (header stamp s, q_cmd rad)
    lock = threading.Lock()

    def on_command(msg):
        with lock:
            commands.append((stamp_s(msg), joint_state_to_array(msg, spec)))

    sub = probe.node.create_subscription(JointState, DEFAULT_TOPICS.xhand_joint_command, on_command,
                                         QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    pub_q = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_states, sensor_qos())
    pub_f = probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.xhand_fingertip_force, sensor_qos())
    pub_rq = probe.node.create_publisher(JointState, DEFAULT_TOPICS.reference_joint_states, sensor_qos())
    pub_rf = probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force, sensor_qos())
    state = {"k": 0, "forces": True}
    mid = 0.5 * (spec.lower + spec.upper)

    def tick():
        k = state["k"]
        state["k"] += 1
        q_ref = mid + 0.3 * (spec.upper - spec.lower) * np.sin(0.03 * k + np.arange(spec.n_joints))
        pub_q.publish(array_to_joint_state(mid, spec))
        pub_rq.publish(array_to_joint_state(q_ref, spec))
        pub_rf.publish(force_array_to_msg(np.full(spec.n_fingers, 0.5), spec))
        if state["forces"]:
            pub_f.publish(force_array_to_msg(np.full(spec.n_fingers, 0.2), spec))

    def stamped_after(t_s: float) -> int:
        with lock:
            return sum(1 for stamp, _ in commands if stamp > t_s)

    node = NodeProcess("tracker_node", DOMAIN, log_dir,
                       {"checkpoint": str(tracker_checkpoint), "staleness_timeout_s": STALENESS_S})
    try:
        node.wait_for_log("controller at")
        for publisher in (pub_q, pub_f, pub_rq, pub_rf):
            wait_matched(publisher, what=f"the tracker's subscription to {publisher.topic_name}")
        wait_matched(sub, what="the tracker's command publisher")
        probe.node.create_timer(1.0 / RATE_HZ, tick)
        wait_until(lambda: len(commands) > PHASE_COMMANDS, 60, "commands while every input is fresh")
        state["forces"] = False
        node.wait_for_log("holding the last command", timeout_s=30)
        t_hold = node.log_times("holding the last command")[0]
        wait_until(lambda: stamped_after(t_hold) > PHASE_COMMANDS, 60, "commands while holding")
        state["forces"] = True
        node.wait_for_log("resumed control", timeout_s=30)
        t_resume = node.log_times("resumed control")[0]
        wait_until(lambda: stamped_after(t_resume) > PHASE_COMMANDS, 60, "commands after resuming")
        assert node.interrupt() == 0
    finally:
        node.kill()
        probe.close()

    # Judged by the commands' stamps against the times the node logged holding and resuming (one clock).
    t = np.array([c[0] for c in commands])
    q = np.array([c[1] for c in commands])

    def moves(inside):
        assert inside.sum() > 5, f"too few commands in the window ({inside.sum()})"
        return float(np.abs(np.diff(q[inside], axis=0)).max())

    assert moves(t < t_hold) > 1e-4, "commands should follow the moving reference"
    assert moves((t >= t_hold) & (t < t_resume)) == 0.0, "the tracker did not hold its last command"
    assert moves(t > t_resume) > 1e-4, "the tracker did not resume"
    log = node.stderr()
    assert log.count("holding the last command") == 1, "hold must be logged once, not every tick"
    assert "stale fingertip_force" in log
    assert log.count("resumed control") == 1
    assert "Traceback" not in log
