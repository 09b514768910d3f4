"""sim_driver_node with ``lockstep:=true`` as a process: the scene is held (no physics step) until the
first command, then each simulation step waits for the command that answers the last measurement
(stamped at or after it), goes ahead with a warning after ``lockstep_timeout_s``, and drops commands
stamped before the newest one applied."""
from __future__ import annotations

import time

import numpy as np
from ros_helpers import NodeProcess, Probe, Recorder, wait_until
from sensor_msgs.msg import JointState

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.conversions import array_to_joint_state
from reforce_msgs_py.qos import command_publisher_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 220   # Fast DDS refuses domain ids above 232 (port number too high)
ANSWERS = 15
ANSWER_DELAY_S = 0.03   # three control periods: a driver on its timer alone would step about 3x per answer


def test_lockstep_driver_waits_for_each_answer_then_times_out_and_drops_stale_commands(log_dir):
    spec = load_hand_spec()
    scene = load_scene(default_bag())
    period_s = 1.0 / scene.control_rate_hz
    probe = Probe(DOMAIN)
    recorder = Recorder(probe, spec)
    pub_cmd = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_command, command_publisher_qos())
    driver = NodeProcess("sim_driver_node", DOMAIN, log_dir, {"scene_file": str(default_bag()), "publish_clock": True,
                                                              "lockstep": True, "lockstep_timeout_s": 0.5})
    q0 = scene.initial_q(spec)

    def measurements() -> list[tuple[float, JointState]]:
        with probe.lock:
            return list(recorder.raw["joints"])

    def stamp_s(msg) -> float:
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    try:
        driver.wait_for_log("simulating")
        recorder.wait_matched("joints")
        wait_until(lambda: pub_cmd.get_subscription_count() > 0, 60, "the driver's command subscription")
        wait_until(lambda: recorder.count("joints") > 20, 60, "joint states before the first command (free-running)")
        # Before the first command the scene is held: the same measurement every period, the clock running.
        _, held_q = recorder.arrays("joints")
        _, held_f = recorder.arrays("force")
        assert np.all(held_q == held_q[0]) and np.all(held_f == held_f[0]), "the scene moved before the first command"
        held_stamps = [stamp_s(m) for _, m in measurements()]
        assert np.all(np.diff(held_stamps) > 0), "the clock must run while the scene is held"
        pub_cmd.publish(array_to_joint_state(q0, spec, stamp=measurements()[-1][1].header.stamp))
        driver.wait_for_log("first joint command")

        # The first command answered a held measurement: the driver steps once, then waits for an answer. (Held
        # measurements sent before it took the command may still be in flight: let them land first.)
        time.sleep(0.3)
        first_answered_index = len(measurements())
        pending = measurements()[-1][1].header.stamp
        # Answer each new measurement, late, with a command carrying its stamp.
        for _ in range(ANSWERS):
            time.sleep(ANSWER_DELAY_S)
            pub_cmd.publish(array_to_joint_state(q0, spec, stamp=pending))
            wait_until(lambda: stamp_s(measurements()[-1][1]) > stamp_s_of(pending), 30, "the next measurement")
            pending = measurements()[-1][1].header.stamp
        time.sleep(5 * ANSWER_DELAY_S)   # anything a free-running driver would publish meanwhile
        during = [stamp_s(m) for _, m in measurements()[first_answered_index:]]
        # One step per answer: consecutive control periods, and no more measurements than answers.
        assert len(during) <= ANSWERS, f"{len(during)} measurements for {ANSWERS} answers: the driver did not wait"
        assert np.allclose(np.diff(during), period_s, atol=1e-6), np.diff(during)

        # No answer: the driver goes ahead after the timeout, with a warning, and keeps stepping.
        count = recorder.count("joints")
        driver.wait_for_log("lockstep: no command", timeout_s=30)
        wait_until(lambda: recorder.count("joints") > count + 1, 30, "steps after lockstep timeouts")

        # A command stamped before the newest one applied is dropped.
        pub_cmd.publish(array_to_joint_state(q0, spec, stamp=measurements()[0][1].header.stamp))
        driver.wait_for_log("stale_command", timeout_s=30)
        code = driver.interrupt()
    finally:
        driver.kill()
        probe.close()
    output = driver.output()
    assert code == 0, output[-2000:]
    assert '"lockstep_timeouts": ' in output and '"lockstep_timeouts": 0' not in output, output[-2000:]


def stamp_s_of(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec
