"""sim_driver_node's support release as a process: ``support_release_s`` softens the support over that many
control periods before switching it off, as eval-learned's in-process loop does (the graph's trial scenes
carry the duration); the startup log says how the support goes."""
from __future__ import annotations

import time

import numpy as np
from ros_helpers import NodeProcess, Probe, wait_matched, wait_until
from sensor_msgs.msg import JointState

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.conversions import array_to_joint_state
from reforce_msgs_py.qos import command_publisher_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 171


def test_the_driver_softens_the_support_over_its_parameter_then_releases_it(log_dir):
    spec = load_hand_spec()
    scene = load_scene(default_bag())
    probe = Probe(DOMAIN)
    pub_cmd = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_command, command_publisher_qos())
    driver = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()),
                                                              "release_support_after_s": 0.2,
                                                              "support_release_s": 0.05})
    try:
        driver.wait_for_log("simulating")
        assert "softened over 5 control periods (0.050 s) first" in driver.output()
        wait_matched(pub_cmd, what="the driver's command subscription")
        command = array_to_joint_state(scene.initial_q(spec) + 0.05 * spec.flexion_mask, spec)
        deadline = time.monotonic() + 60
        while "object support released" not in driver.output() and time.monotonic() < deadline:
            pub_cmd.publish(command)
            time.sleep(0.05)
        log = driver.output()
        assert "object support softening over 5 control periods before its release" in log, log[-3000:]
        assert "object support released" in log, log[-3000:]
        # Both events are stamped in seconds after the first command: softening at 0.2 s, off 5 periods later.
        times = [float(line.split(" at ")[1].split(" s ")[0]) for line in log.splitlines()
                 if "object support" in line and " at " in line]
        assert np.allclose(np.diff(times), 0.05, atol=1e-6) and abs(times[0] - 0.2) <= 0.0100001, times
        assert driver.interrupt() == 0
    finally:
        driver.kill()
        probe.close()
    assert "Traceback" not in driver.stderr()


def test_a_negative_or_zero_support_release_goes_at_once_and_nan_is_refused(log_dir):
    at_once = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()),
                                                               "release_support_after_s": 0.2})
    try:
        at_once.wait_for_log("simulating")
        assert "after the first command, at once" in at_once.output()   # the scene file's value: 0
        assert at_once.interrupt() == 0
    finally:
        at_once.kill()
    refused = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()),
                                                               "support_release_s": ".nan"})
    try:
        wait_until(lambda: refused.proc.poll() is not None, 60, "the driver to exit on a NaN support release")
        assert "support release duration must be a finite number of seconds >= 0" in refused.output()
    finally:
        refused.kill()
