"""Topic names and QoS profiles of the contract (no DDS traffic here; see test_msgs_dds.py)."""
import dataclasses

import pytest
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
    qos_profile_sensor_data,
)

from reforce_msgs_py import qos, topics
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics


def test_default_topic_names():
    assert dataclasses.asdict(DEFAULT_TOPICS) == {
        "glove_skeleton": "/manus/skeleton",
        "human_hand_keypoints": "/human/hand_keypoints",
        "human_wrist_pose": "/human/wrist_pose",
        "human_fsr_counts": "/human/fsr_counts",
        "human_fingertip_force": "/human/fingertip_force",
        "reference_joint_states": "/reforce/reference/joint_states",
        "reference_fingertip_force": "/reforce/reference/fingertip_force",
        "xhand_joint_states": "/xhand/joint_states",
        "xhand_fingertip_force": "/xhand/fingertip_force",
        "xhand_joint_command": "/xhand/joint_command",
        "xarm_wrist_target": "/xarm/wrist_target",
        "clock": "/clock",
    }
    assert DEFAULT_TOPICS.xhand_joint_command == topics.XHAND_JOINT_COMMAND
    assert len(set(dataclasses.asdict(DEFAULT_TOPICS).values())) == len(dataclasses.fields(Topics))


def test_topics_are_frozen_and_validated():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_TOPICS.clock = "/other"  # type: ignore[misc]
    assert Topics(xhand_joint_states="joint_states").xhand_joint_states == "joint_states"  # relative is allowed
    for bad in ("", "/a//b", "/trailing/", "/9starts_with_digit", "/has space"):
        with pytest.raises(ValueError):
            Topics(xhand_joint_states=bad)


def test_sensor_qos_matches_ros_sensor_data():
    profile = qos.sensor_qos()
    assert profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == qos.SENSOR_DEPTH == 5
    assert profile.durability == DurabilityPolicy.VOLATILE
    for field in ("reliability", "history", "depth", "durability"):
        assert getattr(profile, field) == getattr(qos_profile_sensor_data, field)


def test_command_profiles():
    pub, sub = qos.command_publisher_qos(), qos.command_subscription_qos()
    assert (pub.reliability, pub.depth, pub.history) == (ReliabilityPolicy.RELIABLE, 1, HistoryPolicy.KEEP_LAST)
    assert (sub.reliability, sub.depth, sub.history) == (ReliabilityPolicy.BEST_EFFORT, 1, HistoryPolicy.KEEP_LAST)
    assert pub.durability == sub.durability == DurabilityPolicy.VOLATILE


def test_recording_profile_matches_every_publisher_and_keeps_a_deep_history():
    rec = qos.recording_qos()
    assert (rec.reliability, rec.history, rec.depth) == (ReliabilityPolicy.BEST_EFFORT, HistoryPolicy.KEEP_LAST,
                                                         qos.RECORDING_DEPTH)
    assert rec.depth >= 100 * qos.command_subscription_qos().depth
    for publisher in (qos.sensor_qos(), qos.command_publisher_qos(), qos.clock_publisher_qos()):
        assert qos_check_compatible(publisher, rec)[0] == QoSCompatibility.OK


def test_profiles_are_fresh_objects():
    a = qos.sensor_qos()
    a.depth = 50
    assert qos.sensor_qos().depth == 5


def test_compatibility_rules_as_rmw_sees_them():
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, liveliness=LivelinessPolicy.AUTOMATIC)
    ok, incompatible = QoSCompatibility.OK, QoSCompatibility.ERROR
    assert qos_check_compatible(qos.sensor_qos(), qos.sensor_qos())[0] == ok
    assert qos_check_compatible(qos.sensor_qos(), reliable)[0] == incompatible
    assert qos_check_compatible(qos.command_publisher_qos(), qos.command_subscription_qos())[0] == ok
    assert qos_check_compatible(qos.command_publisher_qos(), reliable)[0] == ok
    assert qos_check_compatible(qos.clock_publisher_qos(),
                                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                           liveliness=LivelinessPolicy.AUTOMATIC))[0] == ok
