"""The controller node event-driven over DDS (``tick_on_force`` + ``revise_on_reference``), with the replay
controller (q_cmd = q*, so each command says which reference it used):

- one step per complete driver sample (joint states AND forces), stamped with its joint-state stamp;
- a reference that arrives after that step redoes it: a second command with the same stamp and the new q*;
- with ``reference_wait_s``, a sample waits for the reference stamped at its own instant.

``rate_hz`` is 1 Hz, so the timer (which steps only when no driver sample came for 1.5 periods) does
not step between the probe's messages.
"""
from __future__ import annotations

import time

import numpy as np
from builtin_interfaces.msg import Time
from ros_helpers import NodeProcess, Probe, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.hand import load_hand_spec
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, joint_state_to_array
from reforce_msgs_py.qos import recording_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

DOMAIN = 221   # Fast DDS refuses domain ids above 232
WAIT_DOMAIN = 222


class ReplayControllerRig:
    """A replay controller node (graph_runner, no driver, no player) with ``parameters``, and a probe that plays
    the driver and the reference player: samples and references stamped 1000 + k s, the commands it got."""

    def __init__(self, domain: int, log_dir, parameters: dict):
        self.spec = spec = load_hand_spec()
        self.probe = Probe(domain)
        self.commands: list[JointState] = []
        self.probe.node.create_subscription(JointState, DEFAULT_TOPICS.xhand_joint_command,
                                            lambda m: self.commands.append(m), recording_qos())
        self.pubs = {topic: self.probe.node.create_publisher(msg_type, topic, sensor_qos()) for topic, msg_type in (
            (DEFAULT_TOPICS.xhand_joint_states, JointState), (DEFAULT_TOPICS.xhand_fingertip_force, Float32MultiArray),
            (DEFAULT_TOPICS.reference_joint_states, JointState),
            (DEFAULT_TOPICS.reference_fingertip_force, Float32MultiArray))}
        self.node = NodeProcess("graph_runner", domain, log_dir, parameters,
                                args=["--controller", "replay", "--no-driver", "--no-player"])
        self.mid = 0.5 * (spec.lower + spec.upper)
        self.force = np.full(spec.n_fingers, 0.2)

    def wait_ready(self) -> None:
        self.node.wait_for_log("replay controller at")
        wait_until(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()), 60,
                   "the controller's inputs")
        wait_until(lambda: self.probe.node.count_publishers(DEFAULT_TOPICS.xhand_joint_command) > 0, 60,
                   "its commands")

    def send_reference(self, q, k: int | None = None) -> None:
        """q* (stamped at instant k; unstamped when None) and F*."""
        stamp = None if k is None else Time(sec=1000 + k)
        self.pubs[DEFAULT_TOPICS.reference_joint_states].publish(array_to_joint_state(q, self.spec, stamp=stamp))
        self.pubs[DEFAULT_TOPICS.reference_fingertip_force].publish(force_array_to_msg(self.force, self.spec))

    def send_joints(self, k: int) -> None:
        self.pubs[DEFAULT_TOPICS.xhand_joint_states].publish(
            array_to_joint_state(self.mid, self.spec, stamp=Time(sec=1000 + k)))

    def send_force(self) -> None:
        self.pubs[DEFAULT_TOPICS.xhand_fingertip_force].publish(force_array_to_msg(self.force, self.spec))

    def stamped(self, k: int) -> list[np.ndarray]:
        """The commands stamped with sample k's stamp, in arrival order."""
        with self.probe.lock:
            return [joint_state_to_array(m, self.spec) for m in list(self.commands) if m.header.stamp.sec == 1000 + k]

    def close(self) -> None:
        self.node.kill()
        self.probe.close()


def test_event_driven_controller_steps_per_driver_sample_and_revises_on_a_late_reference(log_dir):
    rig = ReplayControllerRig(DOMAIN, log_dir, {"tick_on_force": True, "revise_on_reference": True,
                                                "rate_hz": 1.0, "staleness_timeout_s": 30.0})
    node, stamped = rig.node, rig.stamped
    q_a, q_b = rig.mid, rig.spec.clip(rig.mid + 0.03)
    try:
        rig.wait_ready()
        # Reference A, then driver samples until the loop runs (the first may race discovery).
        k = 0
        while not stamped(k):
            k += 1
            rig.send_reference(q_a)
            rig.send_joints(k)
            rig.send_force()
            try:
                wait_until(lambda: stamped(k), 1.0, "a command for the sample")
            except AssertionError:
                assert k < 60, node.output()[-3000:]
        np.testing.assert_allclose(stamped(k)[-1], q_a, atol=1e-6)
        # (Messages that arrive together are taken in subscription order, so each step below waits for its effect.)

        # A new reference after the step of sample k redoes that step with it, under the same stamp.
        n_k = len(stamped(k))
        rig.send_reference(q_b)
        wait_until(lambda: len(stamped(k)) == n_k + 1, 30, "the revised command for sample k")
        np.testing.assert_allclose(stamped(k)[-1], q_b, atol=1e-6)

        # Half a driver sample is not a step: after joint states alone, a reference still revises sample k.
        rig.send_joints(k + 1)
        rig.send_reference(q_a)
        wait_until(lambda: len(stamped(k)) == n_k + 2, 30, "a second revision for sample k")
        np.testing.assert_allclose(stamped(k)[-1], q_a, atol=1e-6)
        assert not stamped(k + 1), "the controller stepped on joint states without their forces"
        rig.send_force()         # ... completes sample k + 1: one step, with the newest reference
        wait_until(lambda: stamped(k + 1), 30, "the command for sample k + 1")
        assert len(stamped(k + 1)) == 1
        np.testing.assert_allclose(stamped(k + 1)[0], q_a, atol=1e-6)
        code = node.interrupt()
    finally:
        rig.close()
    assert code == 0, node.output()[-3000:]
    assert '"revisions": ' in node.output() and '"revisions": 0' not in node.output()


def test_a_sample_waits_for_the_reference_of_its_own_instant(log_dir):
    """``reference_wait_s``: a driver sample is stepped only with a reference stamped at or after it (one command,
    no revision); a reference of a later instant does not revise the last step; with none coming the sample is
    stepped with the newest reference once the wait (wall clock) is over."""
    rig = ReplayControllerRig(WAIT_DOMAIN, log_dir, {"tick_on_force": True, "revise_on_reference": True,
                                                     "reference_wait_s": 2.0, "rate_hz": 1.0,
                                                     "staleness_timeout_s": 60.0})
    node, stamped = rig.node, rig.stamped
    q_of = {k: rig.spec.clip(rig.mid + 0.01 * k) for k in range(200)}    # the reference of instant k says which it is

    def send_reference(k: int) -> None:
        rig.send_reference(q_of[k], k)

    def send_sample(k: int) -> None:
        rig.send_joints(k)
        rig.send_force()

    try:
        rig.wait_ready()
        k = 0
        while not stamped(k):    # the sample first, then its own reference (the first rounds may race discovery)
            k += 1
            send_sample(k)
            time.sleep(0.2)
            assert not stamped(k), "the sample was stepped before its reference came"
            send_reference(k)
            try:
                wait_until(lambda: stamped(k), 1.0, "a command for the sample")
            except AssertionError:
                assert k < 60, node.output()[-3000:]
        np.testing.assert_allclose(stamped(k)[-1], q_of[k], atol=1e-6)
        # The next instant's reference comes before its sample: it does not revise sample k; the sample then
        # finds its reference waiting and is stepped at once with it.
        send_reference(k + 1)
        time.sleep(0.5)
        assert len(stamped(k)) == 1, "a later instant's reference revised the last step"
        send_sample(k + 1)
        wait_until(lambda: stamped(k + 1), 30, "the command for sample k + 1")
        np.testing.assert_allclose(stamped(k + 1)[0], q_of[k + 1], atol=1e-6)
        # No reference for sample k + 2: after the wait it is stepped with the newest one (k + 1's).
        started = time.monotonic()
        send_sample(k + 2)
        wait_until(lambda: stamped(k + 2), 30, "the command for sample k + 2 after the wait")
        assert time.monotonic() - started >= 1.5
        np.testing.assert_allclose(stamped(k + 2)[0], q_of[k + 1], atol=1e-6)
        assert len(stamped(k + 1)) == 1 and len(stamped(k + 2)) == 1
        code = node.interrupt()
    finally:
        rig.close()
    assert code == 0, node.output()[-3000:]
    assert '"reference_wait_timeouts": 1' in node.output(), node.output()[-2000:]
