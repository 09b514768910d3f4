"""The controller nodes' force-cap parameters reach the live loop: admittance_node with a lead limit and a stall limit.

The test process plays the hand: joint states held at mid-range, no contact force, and a reference
that asks every joint to close fully, with F* 0.5 N on the thumb and none elsewhere. With ``cap_max_lead_rad``
0.03 (no gate) no flexion command may lead the observed joints by more than 0.03 rad, so the thumb's commands stop
at mid + 0.03 rad. The other fingers are stalled (still, no fingertip force, F* under ``cap_stall_ref_below_n``
0.3 N), so ``cap_stall_lead_rad`` 0.02 stops them at mid + 0.02 rad. ``cap_anti_windup`` reaches the loop too
(its description in the log).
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

DOMAIN = 197   # Fast DDS refuses domain ids above 232
RATE_HZ = 100.0
LEAD_RAD = 0.03
STALL_LEAD_RAD = 0.02
COMMANDS = 40


def test_admittance_node_bounds_the_flexion_lead_it_is_given(log_dir):
    spec = load_hand_spec()
    probe = Probe(DOMAIN)
    commands: list[np.ndarray] = []
    lock = threading.Lock()

    def on_command(msg):
        with lock:
            commands.append(joint_state_to_array(msg, spec))

    sub = probe.node.create_subscription(JointState, DEFAULT_TOPICS.xhand_joint_command, on_command,
                                         QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    pub_q = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_states, sensor_qos())
    pub_f = probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.xhand_fingertip_force, sensor_qos())
    pub_rq = probe.node.create_publisher(JointState, DEFAULT_TOPICS.reference_joint_states, sensor_qos())
    pub_rf = probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force, sensor_qos())
    mid = 0.5 * (spec.lower + spec.upper)
    zero = np.zeros(spec.n_fingers)
    thumb = spec.finger_names.index("thumb")
    force_ref = zero.copy()
    force_ref[thumb] = 0.5

    def tick():
        pub_q.publish(array_to_joint_state(mid, spec))
        pub_f.publish(force_array_to_msg(zero, spec))
        pub_rq.publish(array_to_joint_state(spec.upper, spec))
        pub_rf.publish(force_array_to_msg(force_ref, spec))

    node = NodeProcess("admittance_node", DOMAIN, log_dir,
                       {"force_cap_n": 5.0, "cap_max_lead_rad": LEAD_RAD, "cap_lookahead_steps": 2.0,
                        "cap_anti_windup": True, "cap_stall_lead_rad": STALL_LEAD_RAD, "cap_stall_ref_below_n": 0.3})
    try:
        node.wait_for_log("controller at")
        for publisher in (pub_q, pub_f, pub_rq, pub_rf):
            wait_matched(publisher, what=f"the admittance node's subscription to {publisher.topic_name}")
        wait_matched(sub, what="the admittance node's command publisher")
        probe.node.create_timer(1.0 / RATE_HZ, tick)
        wait_until(lambda: len(commands) > COMMANDS, 60, "commands")
        assert node.interrupt() == 0
    finally:
        node.kill()
        probe.close()

    flex = spec.flexion_mask
    thumb_flex = flex & (spec.joint_finger == thumb)
    stalled_flex = flex & (spec.joint_finger != thumb)
    q = np.array(commands)
    assert np.all(q[:, flex] <= mid[flex] + LEAD_RAD + 1e-9), "a flexion command led the joints by more than the limit"
    np.testing.assert_allclose(q[-1, thumb_flex], mid[thumb_flex] + LEAD_RAD, atol=1e-9)   # closed up to the limit
    assert np.all(q[1:, stalled_flex] <= mid[stalled_flex] + STALL_LEAD_RAD + 1e-9), "a stalled finger led by more"
    np.testing.assert_allclose(q[-1, stalled_flex], mid[stalled_flex] + STALL_LEAD_RAD, atol=1e-9)
    assert np.all(q <= spec.upper) and np.all(q >= spec.lower)
    log = node.stderr()
    assert "lead limit 0.03 rad" in log and "look-ahead 2 ticks" in log and "anti-windup" in log
    assert "stall lead limit 0.02 rad" in log
    assert "Traceback" not in log
