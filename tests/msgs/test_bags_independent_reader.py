"""Bags decode with the independent mcap reader (mcap + mcap-ros2-support), and their stamps are real.

A tool outside rosbags (Foxglove, the mcap CLI) aligns by header stamp or log time: both must agree and
start at a real epoch time, not 1970.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from msgs_helpers import random_force, random_q

from reforce_core.paths import bags_dir
from reforce_msgs_py.bags import write_reference_bag
from reforce_msgs_py.topics import DEFAULT_TOPICS

YEAR_2020_NS = 1_577_836_800 * 10**9


class DecodedMessage(NamedTuple):
    topic: str
    log_time_ns: int
    ros_msg: object


def mcap_messages(bag_dir):
    (mcap_file,) = bag_dir.glob("*.mcap")
    with open(mcap_file, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [DecodedMessage(channel.topic, message.log_time, ros_msg)
                for _, channel, message, ros_msg in reader.iter_decoded_messages()]


def check_real_stamps(bag_dir):
    """Every message with a header is stamped at its log time, and the bag starts after 2020."""
    messages = mcap_messages(bag_dir)
    assert messages
    for m in messages:
        if hasattr(m.ros_msg, "header"):
            stamp = m.ros_msg.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == m.log_time_ns, f"{bag_dir}: {m.topic}"
    assert min(m.log_time_ns for m in messages) > YEAR_2020_NS
    joint_states = [m for m in messages if m.topic == DEFAULT_TOPICS.reference_joint_states]
    forces = [m for m in messages if m.topic == DEFAULT_TOPICS.reference_fingertip_force]
    return joint_states, forces


def test_written_bag_has_header_stamps_equal_to_log_time(tmp_path, spec, rng):
    times = 0.01 * np.arange(30)
    q = np.stack([random_q(spec, rng) for _ in times])
    f = np.stack([random_force(spec, rng) for _ in times])
    start = 1_765_886_400_000_000_000
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec, start_ns=start)
    joint_states, forces = check_real_stamps(path)
    assert joint_states and forces
    assert [m.log_time_ns for m in joint_states] == [start + round(t * 1e9) for t in times]
    np.testing.assert_array_equal(np.array([m.ros_msg.position for m in joint_states]), q)
    np.testing.assert_allclose(np.array([m.ros_msg.data for m in forces]), f, atol=1e-6)


@pytest.mark.parametrize("bag", [p for p in sorted(bags_dir().iterdir()) if list(p.glob("*.mcap"))],
                         ids=lambda p: p.name)
def test_shipped_mcap_bags_carry_real_stamps(bag):
    joint_states, _ = check_real_stamps(bag)
    if joint_states:   # a reference bag: 100 Hz, exactly
        assert np.all(np.diff([m.log_time_ns for m in joint_states]) == 10_000_000)
