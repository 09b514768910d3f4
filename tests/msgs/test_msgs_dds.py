"""Real Fast DDS traffic in one process, each test on its own rclpy.Context and domain.

Deadlines below only bound how long a failing test waits; nothing asserts a latency.
"""
import os
import time
import uuid

import numpy as np
import pytest
import rclpy
from msgs_helpers import random_q
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import LivelinessPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from reforce_msgs_py import qos
from reforce_msgs_py.conversions import array_to_joint_state, joint_state_to_array

GIVE_UP_S = 30.0
# Domains far from 0 and from each other; the topic also carries a random suffix.
DOMAIN_BASE = 170


@pytest.fixture
def ros(request):
    """(context, executor, make_node) on a private domain; everything is torn down after the test."""
    domain = DOMAIN_BASE + request.node.get_closest_marker("domain").args[0]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    nodes = []

    def make_node(name):
        node = rclpy.create_node(f"{name}_{os.getpid()}", context=context)
        executor.add_node(node)
        nodes.append(node)
        return node

    yield context, executor, make_node
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def unique_topic(stem: str) -> str:
    return f"/test_msgs/{stem}_{uuid.uuid4().hex[:8]}"


def spin_until(executor, condition, tick=None) -> bool:
    """Spin (calling ``tick`` between spins) until ``condition()`` or the give-up deadline."""
    give_up = time.monotonic() + GIVE_UP_S
    while time.monotonic() < give_up:
        if tick:
            tick()
        executor.spin_once(timeout_sec=0.02)
        if condition():
            return True
    return False


@pytest.mark.domain(1)
@pytest.mark.timeout(90)
def test_joint_state_over_dds_with_sensor_qos(ros, spec, rng):
    _, executor, make_node = ros
    topic = unique_topic("joint_states")
    q = random_q(spec, rng)
    received = []
    publisher = make_node("talker").create_publisher(JointState, topic, qos.sensor_qos())
    make_node("listener").create_subscription(JointState, topic, received.append, qos.sensor_qos())

    assert spin_until(executor, lambda: received, tick=lambda: publisher.publish(array_to_joint_state(q, spec)))
    np.testing.assert_array_equal(joint_state_to_array(received[0], spec), q)


@pytest.mark.domain(2)
@pytest.mark.timeout(90)
def test_reliable_subscriber_gets_nothing_from_sensor_publisher(ros, spec, rng):
    _, executor, make_node = ros
    topic = unique_topic("sensor_stream")
    msg = array_to_joint_state(random_q(spec, rng), spec)
    best_effort_got, reliable_got, incompatible = [], [], []

    publisher = make_node("sensor").create_publisher(JointState, topic, qos.sensor_qos())
    listener = make_node("listener")
    listener.create_subscription(JointState, topic, best_effort_got.append, qos.sensor_qos())
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, liveliness=LivelinessPolicy.AUTOMATIC)
    listener.create_subscription(
        JointState, topic, reliable_got.append, reliable,
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=incompatible.append))

    # Positive control: the best-effort listener hears many messages, and DDS reports
    # the reliable one as incompatible; only then is "nothing received" meaningful.
    assert spin_until(executor, lambda: len(best_effort_got) >= 20 and incompatible,
                      tick=lambda: publisher.publish(msg))
    assert reliable_got == []
    assert incompatible[0].total_count >= 1


@pytest.mark.domain(3)
@pytest.mark.timeout(90)
def test_command_publisher_reaches_best_effort_and_reliable_subscribers(ros, spec, rng):
    _, executor, make_node = ros
    topic = unique_topic("joint_command")
    q = random_q(spec, rng)
    driver_got, reliable_tool_got = [], []
    publisher = make_node("tracker").create_publisher(JointState, topic, qos.command_publisher_qos())
    make_node("driver").create_subscription(JointState, topic, driver_got.append, qos.command_subscription_qos())
    make_node("tool").create_subscription(
        JointState, topic, reliable_tool_got.append,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, liveliness=LivelinessPolicy.AUTOMATIC))

    assert spin_until(executor, lambda: driver_got and reliable_tool_got,
                      tick=lambda: publisher.publish(array_to_joint_state(q, spec)))
    for got in (driver_got, reliable_tool_got):
        np.testing.assert_array_equal(joint_state_to_array(got[-1], spec), q)
