"""rosbag2 reference tracks: round trips in mcap and sqlite3, alignment, and clear errors."""
import os
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from msgs_helpers import random_force, random_q
from reforce_msgs_py import qos
from reforce_msgs_py.bags import (
    SENSOR_OFFERED_QOS,
    TYPESTORE,
    BagMessage,
    bag_topics,
    iter_bag_messages,
    read_reference_bag,
    seconds_to_ns,
    write_reference_bag,
)
from reforce_msgs_py.errors import BagError, MessageRejected
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics
from reforce_msgs_py.validation import FORCE_DIM_LABEL

STORAGES = ["mcap", "sqlite3"]
JOINT_TOPIC = DEFAULT_TOPICS.reference_joint_states
FORCE_TOPIC = DEFAULT_TOPICS.reference_fingertip_force


def sample_track(spec, rng, n=40, t0=2.5, dt=0.01):
    times = t0 + dt * np.arange(n)
    q = np.stack([random_q(spec, rng) for _ in range(n)])
    f = np.stack([random_force(spec, rng) for _ in range(n)])
    return times, q, f


# ----------------------------------------------------- raw bags for tests
def joint_msg(names, positions, ns=0):
    types = TYPESTORE.types
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return types["sensor_msgs/msg/JointState"](
        header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=list(names),
        position=np.asarray(positions, dtype=np.float64), velocity=np.zeros(0), effort=np.zeros(0))


def force_msg(values, label=FORCE_DIM_LABEL, size=None):
    types = TYPESTORE.types
    size = len(values) if size is None else size
    dim = types["std_msgs/msg/MultiArrayDimension"](label=label, size=size, stride=size)
    return types["std_msgs/msg/Float32MultiArray"](
        layout=types["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0),
        data=np.asarray(values, dtype=np.float32))


def write_raw_bag(path, records, storage=StoragePlugin.MCAP):
    """records: (topic, msgtype, timestamp_ns, rosbags message), written as given."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connections = {}
        for topic, msgtype, _, _ in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        for topic, msgtype, ns, msg in records:
            writer.write(connections[topic], ns, TYPESTORE.serialize_cdr(msg, msgtype))
    return path


JS, FA = "sensor_msgs/msg/JointState", "std_msgs/msg/Float32MultiArray"


# ------------------------------------------------------------ round trips
@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_exact(tmp_path, spec, rng, storage):
    times, q, f = sample_track(spec, rng)
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec, storage=storage)
    track = read_reference_bag(path, spec)
    expected_ns = seconds_to_ns(times)
    np.testing.assert_array_equal(track.times_ns, expected_ns)
    np.testing.assert_array_equal(track.times_s, expected_ns / 1e9)
    np.testing.assert_allclose(track.times_s, times, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(track.q_ref, q)
    np.testing.assert_array_equal(track.force_ref, f)
    assert track.q_ref.shape == (len(times), spec.n_joints)
    assert track.force_ref.shape == (len(times), spec.n_fingers)


@pytest.mark.parametrize("storage", STORAGES)
def test_record_and_header_times_are_exact(tmp_path, spec, rng, storage):
    times = np.array([0.0, 0.001, 1.000000001, 7.25, 3600.5])
    _, q, f = sample_track(spec, rng, n=len(times))
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec, storage=storage)
    expected = [0, 1_000_000, 1_000_000_001, 7_250_000_000, 3_600_500_000_000]
    messages = list(iter_bag_messages(path, [JOINT_TOPIC, FORCE_TOPIC]))
    assert all(isinstance(m, BagMessage) for m in messages)
    for topic in (JOINT_TOPIC, FORCE_TOPIC):
        assert [m.timestamp_ns for m in messages if m.topic == topic] == expected
    headers = [m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec for m in messages if m.topic == JOINT_TOPIC]
    assert headers == expected
    assert bag_topics(path) == {JOINT_TOPIC: JS, FORCE_TOPIC: FA}


def test_custom_topics(tmp_path, spec, rng):
    names = Topics(reference_joint_states="/replay/q_star", reference_fingertip_force="/replay/f_star")
    times, q, f = sample_track(spec, rng, n=5)
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec, topics=names)
    assert set(bag_topics(path)) == {"/replay/q_star", "/replay/f_star"}
    np.testing.assert_array_equal(read_reference_bag(path, spec, topics=names).q_ref, q)
    with pytest.raises(BagError, match="lacks topic"):
        read_reference_bag(path, spec)


def test_offered_qos_recorded_matches_sensor_qos(tmp_path, spec, rng):
    profile = qos.sensor_qos()
    assert SENSOR_OFFERED_QOS.depth == profile.depth
    assert SENSOR_OFFERED_QOS.reliability.name == profile.reliability.name == "BEST_EFFORT"
    assert SENSOR_OFFERED_QOS.durability.name == profile.durability.name == "VOLATILE"
    times, q, f = sample_track(spec, rng, n=3)
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec)
    with Reader(path) as reader:
        for connection in reader.connections:
            assert connection.ext.offered_qos_profiles == [SENSOR_OFFERED_QOS]


def test_reader_maps_bag_joint_states_by_name(tmp_path, spec, rng):
    q = random_q(spec, rng)
    order = rng.permutation(spec.n_joints)
    f = random_force(spec, rng)
    path = write_raw_bag(tmp_path / "shuffled", [
        (FORCE_TOPIC, FA, 10, force_msg(f)),
        (JOINT_TOPIC, JS, 10, joint_msg([spec.joint_names[i] for i in order], q[order], 10)),
    ])
    track = read_reference_bag(path, spec)
    np.testing.assert_array_equal(track.q_ref[0], q)


def test_zero_order_hold_alignment(tmp_path, spec, rng):
    names = spec.joint_names
    qs = [random_q(spec, rng) for _ in range(5)]
    fs = [random_force(spec, rng) for _ in range(2)]
    ms = 1_000_000
    path = write_raw_bag(tmp_path / "zoh", [
        (JOINT_TOPIC, JS, 5 * ms, joint_msg(names, qs[0])),    # before any force: left out
        (FORCE_TOPIC, FA, 10 * ms, force_msg(fs[0])),
        (JOINT_TOPIC, JS, 10 * ms, joint_msg(names, qs[1])),   # same time as a force: that force
        (JOINT_TOPIC, JS, 20 * ms, joint_msg(names, qs[2])),
        (FORCE_TOPIC, FA, 25 * ms, force_msg(fs[1])),
        (JOINT_TOPIC, JS, 30 * ms, joint_msg(names, qs[3])),
        (JOINT_TOPIC, JS, 40 * ms, joint_msg(names, qs[4])),
    ], storage=StoragePlugin.SQLITE3)
    track = read_reference_bag(path, spec)
    np.testing.assert_array_equal(track.times_ns, [10 * ms, 20 * ms, 30 * ms, 40 * ms])
    np.testing.assert_array_equal(track.q_ref, np.stack(qs[1:]))
    np.testing.assert_array_equal(track.force_ref, np.stack([fs[0], fs[0], fs[1], fs[1]]))


# ------------------------------------------------------------------ errors
def test_missing_path_and_non_bags(tmp_path, spec):
    with pytest.raises(BagError, match="no bag at"):
        read_reference_bag(tmp_path / "absent", spec)
    a_file = tmp_path / "file.mcap"
    a_file.write_bytes(b"not a bag")
    with pytest.raises(BagError):
        read_reference_bag(a_file, spec)
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    with pytest.raises(BagError):
        read_reference_bag(empty_dir, spec)
    with pytest.raises(BagError):
        list(iter_bag_messages(tmp_path / "absent", None))


@pytest.mark.parametrize("storage", STORAGES)
def test_truncated_bag_gives_bag_error(tmp_path, spec, rng, storage):
    times, q, f = sample_track(spec, rng, n=200)
    path = write_reference_bag(tmp_path / "ref", times, q, f, spec, storage=storage)
    (data_file,) = [p for p in path.iterdir() if p.name != "metadata.yaml"]
    os.truncate(data_file, data_file.stat().st_size // 2)
    with pytest.raises(BagError, match="cannot"):
        read_reference_bag(path, spec)


def test_bag_without_the_topics(tmp_path, spec, rng):
    path = write_raw_bag(tmp_path / "only_joints", [(JOINT_TOPIC, JS, 1, joint_msg(spec.joint_names, random_q(spec, rng)))])
    with pytest.raises(BagError, match=FORCE_TOPIC):
        read_reference_bag(path, spec)
    with pytest.raises(BagError, match="lacks topics"):
        list(iter_bag_messages(path, [FORCE_TOPIC]))


def test_wrong_message_type_on_topic(tmp_path, spec, rng):
    path = write_raw_bag(tmp_path / "swapped", [
        (JOINT_TOPIC, FA, 1, force_msg(random_force(spec, rng))),
        (FORCE_TOPIC, FA, 1, force_msg(random_force(spec, rng))),
    ])
    with pytest.raises(BagError, match="expected sensor_msgs/msg/JointState"):
        read_reference_bag(path, spec)


def test_unknown_joint_name_in_bag(tmp_path, spec, rng):
    names = list(spec.joint_names)
    names[0] = "left_hand_thumb_bend_joint"
    path = write_raw_bag(tmp_path / "other_hand", [
        (FORCE_TOPIC, FA, 1, force_msg(random_force(spec, rng))),
        (JOINT_TOPIC, JS, 1, joint_msg(names, random_q(spec, rng))),
    ])
    with pytest.raises(BagError) as info:
        read_reference_bag(path, spec)
    assert info.value.reason == "unknown_joint"
    assert "left_hand_thumb_bend_joint" in str(info.value)


@pytest.mark.parametrize("values, size, reason", [
    ("short", None, "wrong_size"), ("ok", "label", "bad_layout"), ("nan", None, "non_finite"),
])
def test_bad_force_in_bag(tmp_path, spec, rng, values, size, reason):
    f = random_force(spec, rng)
    data = {"short": f[:-1], "ok": f, "nan": np.full(spec.n_fingers, np.nan)}[values]
    msg = force_msg(data, label="newtons") if size == "label" else force_msg(data)
    path = write_raw_bag(tmp_path / "bad_force", [
        (FORCE_TOPIC, FA, 1, msg), (JOINT_TOPIC, JS, 1, joint_msg(spec.joint_names, random_q(spec, rng))),
    ])
    with pytest.raises(BagError) as info:
        read_reference_bag(path, spec)
    assert info.value.reason == reason


def test_topic_with_no_usable_samples(tmp_path, spec, rng):
    path = write_raw_bag(tmp_path / "late_force", [
        (JOINT_TOPIC, JS, 1, joint_msg(spec.joint_names, random_q(spec, rng))),
        (FORCE_TOPIC, FA, 2, force_msg(random_force(spec, rng))),
    ])
    with pytest.raises(BagError, match="precedes the first force"):
        read_reference_bag(path, spec)


def test_writer_refusals_leave_nothing_behind(tmp_path, spec, rng):
    times, q, f = sample_track(spec, rng, n=4)
    existing = tmp_path / "exists"
    existing.mkdir()
    with pytest.raises(FileExistsError):
        write_reference_bag(existing, times, q, f, spec)
    target = tmp_path / "new"
    q_nan = q.copy()
    q_nan[2, 3] = np.nan
    with pytest.raises(MessageRejected) as info:
        write_reference_bag(target, times, q_nan, f, spec)
    assert info.value.reason == "non_finite"
    with pytest.raises(MessageRejected) as info:
        write_reference_bag(target, times, q, f[:, :-1], spec)
    assert info.value.reason == "wrong_size"
    for bad_times in (times[::-1], np.array([0.0, 0.0, 1.0, 2.0]), times - 10.0, times[:-1]):
        with pytest.raises(ValueError):
            write_reference_bag(target, bad_times, q, f, spec)
    with pytest.raises(ValueError, match="storage"):
        write_reference_bag(target, times, q, f, spec, storage="bag1")
    assert not target.exists()


def test_bag_helpers_need_no_ros_install():
    code = ("import sys, reforce_msgs_py, reforce_msgs_py.bags, reforce_msgs_py.validation, reforce_msgs_py.drops; "
            "loaded = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'sensor_msgs', 'std_msgs')]; "
            "assert not loaded, loaded")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_bag_force_with_an_empty_layout_is_read_in_finger_order(tmp_path, spec, rng):
    """Interop: a recorded plain ``Float32MultiArray(data=[one per finger])`` is a valid force."""
    types = TYPESTORE.types
    f = random_force(spec, rng).astype(np.float32)
    plain = types["std_msgs/msg/Float32MultiArray"](
        layout=types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0), data=f)
    path = write_raw_bag(tmp_path / "plain_force", [
        (FORCE_TOPIC, FA, 10, plain), (JOINT_TOPIC, JS, 10, joint_msg(spec.joint_names, random_q(spec, rng), 10)),
    ])
    np.testing.assert_array_equal(read_reference_bag(path, spec).force_ref[0], f)
