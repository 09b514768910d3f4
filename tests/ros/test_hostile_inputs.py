"""The tracker node under a stream of hostile messages: every command stays inside the joint
limits and within the per-step bound, bad messages are dropped and counted, and joint states
in any name order are used.

The test process publishes valid observations (names shuffled on every message), a reference
that jumps between the joint limits (so the per-step bound is what limits the commands),
interleaved with NaN / inf values, wrong sizes, unknown and missing joint names, bad force
layouts; it records every command the node publishes.
"""
from __future__ import annotations

import re
import time

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess, Probe, wait_matched, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from reforce_core.hand import load_hand_spec
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, joint_state_to_array
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import DROP_WARN_PERIOD_S

DOMAIN = 103
MAX_STEP_RAD = 0.005    # tighter than the tracker's own bound, so the loop's clip is what holds it
STREAM_COMMANDS = 300   # commands recorded under the hostile stream
RATE_HZ = 100.0
DROP_REASONS = ("non_finite", "wrong_size", "unknown_joint", "missing_joint", "duplicate_joint", "bad_layout")


def hostile_joint_states(spec, rng, q):
    """A cycle of malformed JointStates (each one must be dropped)."""
    names = list(spec.joint_names)
    bad = []
    m = JointState(name=names, position=list(q))
    m.position[3] = float("nan")
    bad.append(m)
    bad.append(JointState(name=names, position=[float("inf")] * len(names)))
    bad.append(JointState(name=names[:-1], position=list(q[:-1])))                        # missing joint
    bad.append(JointState(name=names + ["elbow_joint"], position=list(q) + [0.0]))         # unknown joint
    bad.append(JointState(name=names, position=list(q[:-2])))                              # wrong size
    bad.append(JointState(name=[names[0]] + names[:-1], position=list(q)))                 # duplicate
    bad.append(JointState(name=["arm_%d" % i for i in range(len(names))], position=list(q)))
    return bad


def hostile_forces(spec):
    n = spec.n_fingers
    bad = [force_array_to_msg(np.zeros(n), spec) for _ in range(4)]
    bad[0].data = [float("nan")] * n
    bad[1].data = [0.1] * (n + 2)
    bad[1].layout.dim[0].size = bad[1].layout.dim[0].stride = n + 2
    bad[2].layout.dim = [MultiArrayDimension(label="wrong_label", size=n, stride=n)]
    bad[3].data = [float("inf")] + [0.0] * (n - 1)
    empty = Float32MultiArray()
    return bad + [empty]


def shuffled(spec, q, rng, stamp):
    order = rng.permutation(spec.n_joints)
    return JointState(header=array_to_joint_state(q, spec, stamp=stamp).header,
                      name=[spec.joint_names[i] for i in order], position=[float(q[i]) for i in order])


def test_commands_stay_bounded_under_hostile_messages(tracker_checkpoint, log_dir):
    spec = load_hand_spec()
    rng = np.random.default_rng(3)
    probe = Probe(DOMAIN)

    commands = []
    sub = probe.node.create_subscription(JointState, DEFAULT_TOPICS.xhand_joint_command,
                                         lambda m: commands.append(m),
                                         QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    pubs = {
        "joints": probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_states, sensor_qos()),
        "force": probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.xhand_fingertip_force, sensor_qos()),
        "ref": probe.node.create_publisher(JointState, DEFAULT_TOPICS.reference_joint_states, sensor_qos()),
        "ref_force": probe.node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force,
                                                 sensor_qos()),
    }
    node = NodeProcess("tracker_node", DOMAIN, log_dir,
                       {"checkpoint": str(tracker_checkpoint), "max_step_rad": MAX_STEP_RAD})
    started = time.monotonic()
    try:
        node.wait_for_log("controller at")
        for publisher in pubs.values():
            wait_matched(publisher, what=f"the tracker's subscription to {publisher.topic_name}")
        wait_matched(sub, what="the tracker's command publisher")
        mid = 0.5 * (spec.lower + spec.upper)
        state = {"k": 0}
        bad_joints = hostile_joint_states(spec, rng, mid)
        bad_forces = hostile_forces(spec)

        def publish_tick():
            k = state["k"]
            state["k"] += 1
            stamp = probe.node.get_clock().now()
            # Observed joints wander beyond the limits too: the command must still be clipped.
            q_obs = mid + 0.6 * (spec.upper - spec.lower) * np.sin(0.05 * k + np.arange(spec.n_joints))
            q_ref = spec.upper if (k // 25) % 2 == 0 else spec.lower
            pubs["joints"].publish(shuffled(spec, q_obs, rng, stamp))
            pubs["force"].publish(force_array_to_msg(np.abs(np.sin(0.1 * k + np.arange(spec.n_fingers))), spec))
            pubs["ref"].publish(shuffled(spec, q_ref, rng, stamp))
            pubs["ref_force"].publish(force_array_to_msg(np.full(spec.n_fingers, 0.5), spec))
            pubs["joints"].publish(bad_joints[k % len(bad_joints)])
            pubs["ref"].publish(bad_joints[(k + 3) % len(bad_joints)])
            pubs["force"].publish(bad_forces[k % len(bad_forces)])
            pubs["ref_force"].publish(bad_forces[(k + 2) % len(bad_forces)])

        timer = probe.node.create_timer(1.0 / RATE_HZ, publish_tick)
        wait_until(lambda: len(commands) > 10, 60, "the first commands")
        start = len(commands)
        # The stream goes on until the node commanded through enough of it and warned about every
        # kind of bad message: the node keeps commanding under bad input.
        wait_until(lambda: len(commands) - start >= STREAM_COMMANDS and all(
            f"dropped message ({reason})" in node.output() for reason in DROP_REASONS), 120,
            f"{STREAM_COMMANDS} commands and a drop warning for each reason")
        timer.cancel()
        assert node.interrupt() == 0
        node_span_s = time.monotonic() - started
    finally:
        node.kill()
        probe.close()

    q = np.array([joint_state_to_array(m, spec) for m in commands])   # every command is a valid JointState
    assert list(commands[0].name) == list(spec.joint_names)
    assert np.all(q >= spec.lower - 1e-9) and np.all(q <= spec.upper + 1e-9), "a command left the joint limits"
    # Per-step bound between consecutive ticks. A command this probe missed (or a tick the node
    # skipped) shows as a longer stamp gap: allow one bound per elapsed control period.
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in commands])
    periods = np.maximum(1, np.round(np.diff(stamps) * RATE_HZ))
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert np.all(steps <= periods * MAX_STEP_RAD + 1e-9), \
        f"a command moved {np.max(steps / periods):.4f} rad per control step (bound {MAX_STEP_RAD})"
    # The bound was checked in its tight form (one period apart) many times, and it was what held them.
    assert np.sum(periods == 1) >= 20, f"only {np.sum(periods == 1)} command pairs one control period apart"
    assert steps.max() > 0.5 * MAX_STEP_RAD, "the commands never moved: the shuffled valid states were not used"

    log = node.stderr()
    assert "Traceback" not in log
    # Warnings are throttled: per topic and reason, one at the first drop and then at most one per
    # DROP_WARN_PERIOD_S of the node's life (a flood of bad messages would otherwise log each one).
    warnings = re.findall(r"\]: (\S+): dropped message \((\w+)\)", log)
    per_kind = {}
    for topic, reason in warnings:
        per_kind[(topic, reason)] = per_kind.get((topic, reason), 0) + 1
    assert max(per_kind.values()) <= 1 + int(node_span_s // DROP_WARN_PERIOD_S), (per_kind, node_span_s)
    summary = re.search(r"inputs: (.*)", log).group(1)
    assert "/xhand/joint_states:" in summary and "dropped (" in summary
