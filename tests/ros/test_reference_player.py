"""The reference player reproduces a bag's timing and order (sqlite3 storage, irregular intervals),
and starts and stops on its std_srvs/Trigger services."""
from __future__ import annotations

import re
import time

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess, Probe, wait_matched, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger

from reforce_core.hand import load_hand_spec
from reforce_msgs_py.bags import write_reference_bag
from reforce_msgs_py.conversions import force_msg_to_array, joint_state_to_array
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 105
INTERVALS_S = [0.02, 0.05, 0.01, 0.1, 0.03, 0.2, 0.015, 0.04]
# Times are the JointState header stamps: when the player sent each message (its node clock), so
# the probe's own delivery delays do not count. The player schedules every message at the bag
# start plus its recorded offset; a starved machine can delay a few of them (0.24 s was seen with
# a load average of 28 on 2 cores), and the rest still come on time. So the typical (median) error
# must be within MEDIAN_TOLERANCE_S and nearly all within TOLERANCE_S. A player that ignored the
# recorded times (all at once, or at a fixed rate) would be off by tens of ms on most messages.
MEDIAN_TOLERANCE_S = 0.01
TOLERANCE_S = 0.1
ON_TIME_FRACTION = 0.85


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_player_reproduces_recorded_timing_and_order(log_dir, tmp_path):
    spec = load_hand_spec()
    times = np.concatenate([[0.0], np.cumsum(INTERVALS_S * 4)])
    index = np.arange(times.size)
    # Message k carries k in every joint (scaled into the limits) and in every force: order is visible.
    q_ref = spec.lower + (spec.upper - spec.lower) * (index[:, None] + 1) / (times.size + 1)
    f_ref = np.repeat(index[:, None].astype(float), spec.n_fingers, axis=1)
    bag = write_reference_bag(tmp_path / "timing_bag", times, q_ref, f_ref, spec, storage="sqlite3")

    probe = Probe(DOMAIN)
    got_q, got_f = [], []
    deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    sub_q = probe.node.create_subscription(JointState, DEFAULT_TOPICS.reference_joint_states,
                                           lambda m: got_q.append((stamp_s(m), joint_state_to_array(m, spec))),
                                           deep)
    sub_f = probe.node.create_subscription(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force,
                                           lambda m: got_f.append((time.monotonic(), force_msg_to_array(m, spec))),
                                           deep)
    start = probe.node.create_client(Trigger, "/reference_player/start")
    stop = probe.node.create_client(Trigger, "/reference_player/stop")
    node = NodeProcess("reference_player_node", DOMAIN, log_dir, {"bag": str(bag), "autostart": False})
    try:
        node.wait_for_log("loaded")
        wait_until(lambda: start.service_is_ready() and stop.service_is_ready(), 60, "the player's services")
        # The probe is matched to both publishers: from now on whatever the player sends arrives.
        wait_matched(sub_q, what="reference joint states")
        wait_matched(sub_f, what="reference forces")
        time.sleep(0.5)   # a window in which an autostarting player would have begun
        assert not got_q and not got_f, "autostart is off: nothing may be published before ~/start"
        future = start.call_async(Trigger.Request())
        wait_until(future.done, 30, "~/start")
        assert future.result().success
        node.wait_for_log("finished:", timeout_s=60)
        # The last message of each stream was sent before "finished": wait for it to arrive.
        wait_until(lambda: got_q and got_q[-1][1][0] == q_ref[-1, 0] and got_f and got_f[-1][1][0] == f_ref[-1, 0],
                   30, "the last joint state and force of the first playback")
        # Start again, then stop after a few messages: the stream ends early.
        n_first, n_first_f = len(got_q), len(got_f)
        future = start.call_async(Trigger.Request())
        wait_until(future.done, 30, "~/start again")
        wait_until(lambda: len(got_q) >= n_first + 3, 30, "the second playback")
        future = stop.call_async(Trigger.Request())
        wait_until(future.done, 30, "~/stop")
        reply = future.result()
        assert reply.success and "stopped at message" in reply.message, reply.message
        sent_items = int(re.search(r"stopped at message (\d+)", reply.message).group(1))
        time.sleep(1.0)   # a window in which a player that ignored ~/stop would go on
        # Joint state and force alternate in the bag: the first ``sent_items`` items hold this many joint states.
        sent_joint_states = (sent_items + 1) // 2
        n_second = len(got_q) - n_first
        assert n_second <= sent_joint_states, "the player kept publishing after ~/stop"
        assert node.interrupt() == 0
    finally:
        node.kill()
        probe.close()

    first = got_q[:n_first]
    k = np.array([int(round((v[0] - spec.lower[0]) / (spec.upper[0] - spec.lower[0]) * (times.size + 1) - 1))
                  for _, v in first])
    assert len(k) >= 0.9 * times.size, f"received {len(k)} of {times.size} joint states"
    assert np.all(np.diff(k) > 0), "order not preserved"
    sent = np.array([t for t, _ in first])
    # Send times against the recorded ones (the playback's start taken as the median offset).
    lateness = sent - times[k]
    error = np.abs(lateness - np.median(lateness))
    assert np.median(error) < MEDIAN_TOLERANCE_S, f"send times off the recorded ones: {np.round(error, 3)}"
    assert np.mean(error < TOLERANCE_S) >= ON_TIME_FRACTION, f"send times off the recorded ones: {np.round(error, 3)}"
    # Inter-message intervals match the recorded ones.
    interval_error = np.abs(np.diff(sent) - np.diff(times[k]))
    assert np.median(interval_error) < MEDIAN_TOLERANCE_S, f"intervals off the recorded ones: {interval_error}"
    forces = np.array([v[0] for _, v in got_f[:n_first_f]])
    assert len(forces) >= 0.9 * times.size and np.all(np.diff(forces) > 0), "force messages lost or reordered"
    assert 3 <= n_second < times.size, "~/stop should cut the second playback short"
    assert "Traceback" not in node.stderr()
