"""The fast CDR readers give exactly what deserialising + validating gives, or None (then the full path runs)."""
from __future__ import annotations

import numpy as np
from msgs_helpers import random_force, random_q

from reforce_msgs_py.bags import TYPESTORE, force_message, joint_state_message
from reforce_msgs_py.cdr_fast import ForceArrayReader, JointStateReader
from reforce_msgs_py.validation import force_msg_to_array, joint_state_to_array

JS, FA = "sensor_msgs/msg/JointState", "std_msgs/msg/Float32MultiArray"


def joint_bytes(spec, rng, names=None, velocity=False, stamp_ns=1_765_886_400_123_456_789, frame_id=""):
    msg = joint_state_message(random_q(spec, rng), spec, stamp_ns)
    if names is not None:
        order = [spec.joint_names.index(n) for n in names]
        msg.name, msg.position = list(names), msg.position[order]
    if velocity:
        msg.velocity = rng.random(len(msg.name))
        msg.effort = rng.random(len(msg.name))
    msg.header.frame_id = frame_id
    return msg, TYPESTORE.serialize_cdr(msg, JS)


def test_joint_states_match_the_full_path(spec, rng):
    reader = JointStateReader(spec)
    shuffled = list(np.array(spec.joint_names)[rng.permutation(spec.n_joints)])
    reversed_names = list(spec.joint_names)[::-1]
    for names, velocity, frame in ((None, False, ""), (shuffled, True, "hand_base"), (reversed_names, False, "x" * 7)):
        msg, raw = joint_bytes(spec, rng, names, velocity, frame_id=frame)
        assert reader.parse(raw) is None               # a name list not validated yet
        reader.learn(raw, TYPESTORE.deserialize_cdr(raw, JS))
        for _ in range(5):
            msg, raw = joint_bytes(spec, rng, names, velocity, stamp_ns=int(rng.integers(0, 2**60)), frame_id=frame)
            stamp, q = reader.parse(raw)
            decoded = TYPESTORE.deserialize_cdr(raw, JS)
            np.testing.assert_array_equal(q, joint_state_to_array(decoded, spec))
            assert stamp == decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec


def test_joint_state_cases_left_to_the_full_path(spec, rng):
    reader = JointStateReader(spec)
    msg, raw = joint_bytes(spec, rng)
    reader.learn(raw, msg)
    msg.position[3] = np.nan
    assert reader.parse(TYPESTORE.serialize_cdr(msg, JS)) is None
    assert reader.parse(raw[: len(raw) // 2]) is None
    assert reader.parse(b"\x01\x00" + raw[2:]) is None          # big-endian CDR
    other = list(spec.joint_names)
    other[0] = "left_" + other[0]
    msg.name, msg.position = other, np.zeros(spec.n_joints)
    assert reader.parse(TYPESTORE.serialize_cdr(msg, JS)) is None


def test_forces_match_the_full_path(spec, rng):
    reader = ForceArrayReader(spec)
    raw = TYPESTORE.serialize_cdr(force_message(random_force(spec, rng), spec), FA)
    assert reader.parse(raw) is None
    reader.learn(raw, TYPESTORE.deserialize_cdr(raw, FA))
    for _ in range(5):
        raw = TYPESTORE.serialize_cdr(force_message(random_force(spec, rng), spec), FA)
        np.testing.assert_array_equal(reader.parse(raw), force_msg_to_array(TYPESTORE.deserialize_cdr(raw, FA), spec))
    msg = force_message(random_force(spec, rng), spec)
    msg.data[1] = np.inf
    assert reader.parse(TYPESTORE.serialize_cdr(msg, FA)) is None
    msg.layout.dim[0].label = "newtons"
    assert reader.parse(TYPESTORE.serialize_cdr(msg, FA)) is None


def test_a_known_name_list_under_another_frame_id_is_still_read(spec, rng):
    reader = JointStateReader(spec)
    msg, raw = joint_bytes(spec, rng)
    reader.learn(raw, msg)
    msg, raw = joint_bytes(spec, rng, frame_id="palm")
    np.testing.assert_array_equal(reader.parse(raw)[1], joint_state_to_array(msg, spec))


def test_writers_give_the_bytes_rosbags_gives(spec, rng):
    from reforce_msgs_py.cdr_fast import ForceArrayWriter, JointStateWriter

    template = TYPESTORE.serialize_cdr(joint_state_message(random_q(spec, rng), spec, 5), JS)
    writer = JointStateWriter(template)
    for stamp in (0, 1_765_886_400_123_456_789, 2**60):
        q = random_q(spec, rng)
        assert writer.serialize(stamp, q) == bytes(TYPESTORE.serialize_cdr(joint_state_message(q, spec, stamp), JS))
    forces = ForceArrayWriter(TYPESTORE.serialize_cdr(force_message(random_force(spec, rng), spec), FA))
    f = random_force(spec, rng)
    assert forces.serialize(f) == bytes(TYPESTORE.serialize_cdr(force_message(f, spec), FA))
