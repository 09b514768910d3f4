"""BagRecorder: a bag written message by message, in mcap and sqlite3, with the contract's QoS."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from msgs_helpers import random_force, random_q
from rosbags.rosbag2 import Reader

from reforce_msgs_py import qos
from reforce_msgs_py.bags import (
    COMMAND_OFFERED_QOS,
    RECORD_TOPICS,
    TOPIC_TYPES,
    BagRecorder,
    force_message,
    iter_bag_messages,
    joint_state_message,
    parse_topic_spec,
)
from reforce_msgs_py.topics import DEFAULT_TOPICS

START = 1_765_886_400_000_000_000


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recorder_writes_messages_at_their_log_times(tmp_path, spec, rng, storage):
    joints, force = DEFAULT_TOPICS.xhand_joint_states, DEFAULT_TOPICS.xhand_fingertip_force
    topics = {joints: TOPIC_TYPES[joints], force: TOPIC_TYPES[force]}
    qs = [random_q(spec, rng) for _ in range(20)]
    fs = [random_force(spec, rng) for _ in range(20)]
    with BagRecorder(tmp_path / "bag", topics, storage=storage) as bag:
        for k, (q, f) in enumerate(zip(qs, fs)):
            bag.write_message(joints, START + k * 10_000_000 + 7, joint_state_message(q, spec, START + k * 10_000_000))
            bag.write_message(force, START + k * 10_000_000 + 9, force_message(f, spec))
    assert bag.counts == {joints: 20, force: 20}
    messages = list(iter_bag_messages(tmp_path / "bag"))
    got = [m for m in messages if m.topic == joints]
    assert [m.timestamp_ns for m in got] == [START + k * 10_000_000 + 7 for k in range(20)]
    np.testing.assert_array_equal(np.stack([m.msg.position for m in got]), np.stack(qs))
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["message_count"] == 40
    assert meta["storage_identifier"] == storage


def test_recorded_qos_mirrors_the_contract(tmp_path):
    profile = qos.command_publisher_qos()
    assert COMMAND_OFFERED_QOS.depth == profile.depth == 1
    assert COMMAND_OFFERED_QOS.reliability.name == profile.reliability.name == "RELIABLE"
    topics = dict(parse_topic_spec(t) for t in RECORD_TOPICS)
    BagRecorder(tmp_path / "bag", topics).close()
    with Reader(tmp_path / "bag") as reader:
        offered = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert offered[DEFAULT_TOPICS.xhand_joint_command].reliability.name == "RELIABLE"
    assert offered[DEFAULT_TOPICS.xhand_joint_states].reliability.name == "BEST_EFFORT"


def test_topic_specs_and_refusals(tmp_path):
    assert parse_topic_spec("/xhand/joint_states") == ("/xhand/joint_states", "sensor_msgs/msg/JointState")
    assert parse_topic_spec("/my/pose:geometry_msgs/msg/PoseStamped")[1] == "geometry_msgs/msg/PoseStamped"
    with pytest.raises(ValueError, match="not in the wire contract"):
        parse_topic_spec("/my/topic")
    with pytest.raises(ValueError, match="unknown message type"):
        parse_topic_spec("/my/topic:nope/msg/Nothing")
    (tmp_path / "exists").mkdir()
    with pytest.raises(FileExistsError):
        BagRecorder(tmp_path / "exists", {"/a": "std_msgs/msg/String"})
