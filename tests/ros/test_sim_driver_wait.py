"""sim_driver_node with ``min_subscribers``: no step and no /clock until each measurement topic has that many matched
subscriptions, then it runs. translate-live and the recorder test rely on it so that a recorder outside the graph's
process sees the run from its first sample."""
from __future__ import annotations

import time

from ros_helpers import NodeProcess, Probe, Recorder, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_msgs_py.qos import recording_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 223   # Fast DDS refuses domain ids above 232


def test_driver_holds_its_first_step_until_enough_subscriptions_match(log_dir):
    spec = load_hand_spec()
    probe = Probe(DOMAIN)
    recorder = Recorder(probe, spec, topics=None)   # one subscription per topic
    clocks: list = []
    probe.node.create_subscription(Clock, DEFAULT_TOPICS.clock, lambda m: clocks.append(m), recording_qos())
    driver = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()), "publish_clock": True,
                                                              "min_subscribers": 2})
    try:
        driver.wait_for_log("waiting for 2 matched subscription(s)")
        recorder.wait_matched("joints", "force")
        time.sleep(1.0)   # a hundred control periods: a driver that did not wait would have published by now
        assert recorder.count("joints") == 0 and recorder.count("force") == 0 and not clocks
        # A second subscription on each measurement topic: now it starts.
        probe.node.create_subscription(JointState, DEFAULT_TOPICS.xhand_joint_states, lambda m: None, recording_qos())
        probe.node.create_subscription(Float32MultiArray, DEFAULT_TOPICS.xhand_fingertip_force, lambda m: None,
                                       recording_qos())
        driver.wait_for_log("simulation started")
        wait_until(lambda: recorder.count("joints") > 10 and recorder.count("force") > 10 and clocks, 60,
                   "measurements and /clock after the wait")
        assert driver.interrupt() == 0
    finally:
        driver.kill()
        probe.close()
    assert "Traceback" not in driver.stderr()
