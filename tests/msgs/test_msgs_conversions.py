"""numpy <-> message conversion: mapping by name, and every rejection with its reason."""
import array

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.time import Time as RclpyTime
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from msgs_helpers import random_force, random_q
from reforce_msgs_py.bags import TYPESTORE
from reforce_msgs_py.conversions import (
    FORCE_DIM_LABEL,
    array_to_joint_state,
    force_array_to_msg,
    force_msg_to_array,
    joint_state_to_array,
    joint_state_to_arrays,
    ns_to_time,
    stamp_to_ns,
)
from reforce_msgs_py.errors import REJECT_REASONS, MessageRejected


def shuffled_joint_state(spec, q, rng, velocity=None, effort=None) -> JointState:
    """A JointState listing the hand's joints in a random order (values follow their names)."""
    order = rng.permutation(spec.n_joints)
    assert not np.array_equal(order, np.arange(spec.n_joints))
    msg = JointState()
    msg.name = [spec.joint_names[i] for i in order]
    msg.position = [float(q[i]) for i in order]
    if velocity is not None:
        msg.velocity = [float(velocity[i]) for i in order]
    if effort is not None:
        msg.effort = [float(effort[i]) for i in order]
    return msg


# ------------------------------------------------------------ joint states
def test_shuffled_names_map_back_to_spec_order(spec, rng):
    q = random_q(spec, rng)
    msg = shuffled_joint_state(spec, q, rng)
    assert list(msg.name) != list(spec.joint_names)
    np.testing.assert_array_equal(joint_state_to_array(msg, spec), q)


def test_round_trip_through_builder_and_shuffle(spec, rng):
    q, v, e = random_q(spec, rng), rng.normal(size=spec.n_joints), rng.normal(size=spec.n_joints)
    built = array_to_joint_state(q, spec, stamp=ns_to_time(3_250_000_001), velocity=v, effort=e)
    assert list(built.name) == list(spec.joint_names)
    back = joint_state_to_arrays(built, spec)
    np.testing.assert_array_equal(back.position, q)
    np.testing.assert_array_equal(back.velocity, v)
    np.testing.assert_array_equal(back.effort, e)
    assert back.stamp_ns == 3_250_000_001

    reshuffled = shuffled_joint_state(spec, back.position, rng, back.velocity, back.effort)
    again = joint_state_to_arrays(reshuffled, spec)
    np.testing.assert_array_equal(again.position, q)
    np.testing.assert_array_equal(again.velocity, v)
    np.testing.assert_array_equal(again.effort, e)


def test_rosbags_message_maps_by_name_too(spec, rng):
    q = random_q(spec, rng)
    order = rng.permutation(spec.n_joints)
    types = TYPESTORE.types
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=2, nanosec=5), frame_id="")
    msg = types["sensor_msgs/msg/JointState"](
        header=header, name=[spec.joint_names[i] for i in order], position=q[order],
        velocity=np.zeros(0), effort=np.zeros(0))
    np.testing.assert_array_equal(joint_state_to_array(msg, spec), q)
    arrays = joint_state_to_arrays(msg, spec)
    assert arrays.velocity is None and arrays.effort is None and arrays.stamp_ns == 2_000_000_005


def test_reading_does_not_modify_the_message_nor_alias_it(spec, rng):
    q = random_q(spec, rng)
    msg = shuffled_joint_state(spec, q, rng)
    names_before, positions_before = list(msg.name), array.array("d", msg.position)
    out = joint_state_to_array(msg, spec)
    out[:] = -1.0
    assert list(msg.name) == names_before
    assert msg.position == positions_before


def test_builder_does_not_modify_its_input(spec, rng):
    q = random_q(spec, rng)
    q_before = q.copy()
    msg = array_to_joint_state(q, spec)
    msg.position[0] = 99.0
    np.testing.assert_array_equal(q, q_before)


def test_builder_accepts_rclpy_time(spec, rng):
    msg = array_to_joint_state(random_q(spec, rng), spec, stamp=RclpyTime(nanoseconds=1_500_000_000))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    assert stamp_to_ns(array_to_joint_state(random_q(spec, rng), spec).header.stamp) == 0


def _with(msg: JointState, **fields) -> JointState:
    for key, value in fields.items():
        setattr(msg, key, value)
    return msg


@pytest.mark.parametrize("case, reason, named", [
    ("nan_position", "non_finite", True),
    ("inf_position", "non_finite", True),
    ("one_position_short", "mismatched_lengths", False),
    ("velocity_short", "mismatched_lengths", False),
    ("effort_long", "mismatched_lengths", False),
    ("unknown_extra_joint", "unknown_joint", True),
    ("missing_joint", "missing_joint", True),
    ("duplicate_joint", "duplicate_joint", True),
    ("empty", "missing_joint", True),
])
def test_joint_state_rejections(spec, rng, case, reason, named):
    q = random_q(spec, rng)
    msg = array_to_joint_state(q, spec)
    n = spec.n_joints
    victim = spec.joint_names[n // 2]
    positions = list(msg.position)
    if case == "nan_position":
        positions[n // 2] = float("nan")
        _with(msg, position=positions)
    elif case == "inf_position":
        positions[n // 2] = float("-inf")
        _with(msg, position=positions)
    elif case == "one_position_short":
        _with(msg, position=positions[:-1])
    elif case == "velocity_short":
        _with(msg, velocity=[0.0] * (n - 1))
    elif case == "effort_long":
        _with(msg, effort=[0.0] * (n + 1))
    elif case == "unknown_extra_joint":
        victim = "right_arm_joint7"
        _with(msg, name=list(msg.name) + [victim], position=positions + [0.1])
    elif case == "missing_joint":
        keep = [i for i in range(n) if i != n // 2]
        _with(msg, name=[msg.name[i] for i in keep], position=[positions[i] for i in keep])
    elif case == "duplicate_joint":
        names = list(msg.name)
        names[n // 2 + 1] = victim
        _with(msg, name=names)
    elif case == "empty":
        victim = spec.joint_names[0]
        _with(msg, name=[], position=[])
    with pytest.raises(MessageRejected) as info:
        joint_state_to_array(msg, spec)
    assert info.value.reason == reason
    assert isinstance(info.value, ValueError)
    if named:
        assert victim in info.value.detail


def test_non_finite_velocity_only_matters_when_velocity_is_read(spec, rng):
    q = random_q(spec, rng)
    velocity = np.zeros(spec.n_joints)
    velocity[1] = np.nan
    msg = shuffled_joint_state(spec, q, rng, velocity=velocity)
    np.testing.assert_array_equal(joint_state_to_array(msg, spec), q)
    with pytest.raises(MessageRejected) as info:
        joint_state_to_arrays(msg, spec)
    assert info.value.reason == "non_finite" and spec.joint_names[1] in info.value.detail


@pytest.mark.parametrize("bad, reason", [
    ("short", "wrong_size"), ("matrix", "wrong_size"), ("nan", "non_finite"),
])
def test_builder_rejects_bad_arrays(spec, rng, bad, reason):
    q = random_q(spec, rng)
    value = {"short": q[:-1], "matrix": q[None, :], "nan": np.where(np.arange(spec.n_joints) == 0, np.nan, q)}[bad]
    with pytest.raises(MessageRejected) as info:
        array_to_joint_state(value, spec)
    assert info.value.reason == reason
    with pytest.raises(MessageRejected) as info:
        array_to_joint_state(q, spec, velocity=value)
    assert info.value.reason == reason


def test_sizes_come_from_the_hand_spec(tiny_spec, spec, rng):
    q = random_q(tiny_spec, rng)
    msg = array_to_joint_state(q, tiny_spec)
    assert list(msg.name) == ["a_base", "a_tip", "b_base"]
    np.testing.assert_array_equal(joint_state_to_array(msg, tiny_spec), q)
    with pytest.raises(MessageRejected) as info:
        joint_state_to_array(msg, spec)  # a tiny-hand message is not a message for the XHand
    assert info.value.reason == "unknown_joint"
    f = random_force(tiny_spec, rng)
    fmsg = force_array_to_msg(f, tiny_spec)
    assert fmsg.layout.dim[0].size == tiny_spec.n_fingers == 2
    np.testing.assert_array_equal(force_msg_to_array(fmsg, tiny_spec), f)
    with pytest.raises(MessageRejected) as info:
        force_msg_to_array(fmsg, spec)
    assert info.value.reason == "wrong_size"


# ------------------------------------------------------------------ forces
def test_force_round_trip_and_layout(spec, rng):
    f = random_force(spec, rng)
    msg = force_array_to_msg(f, spec)
    assert len(msg.layout.dim) == 1
    dim = msg.layout.dim[0]
    assert (dim.label, dim.size, dim.stride) == (FORCE_DIM_LABEL, spec.n_fingers, spec.n_fingers)
    assert FORCE_DIM_LABEL == "fingertip_normal_force_N"
    assert msg.layout.data_offset == 0
    out = force_msg_to_array(msg, spec)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, f)
    out[:] = 0.0
    np.testing.assert_array_equal(np.array(msg.data, dtype=np.float64), f)


def _force_msg(data, dims, data_offset=0) -> Float32MultiArray:
    msg = Float32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride) for label, size, stride in dims]
    msg.layout.data_offset = data_offset
    msg.data = [float(x) for x in data]
    return msg


@pytest.mark.parametrize("case, reason", [
    ("no_dims_too_few", "wrong_size"),
    ("no_dims_too_many", "wrong_size"),
    ("no_dims_with_offset", "bad_layout"),
    ("no_dims_nan", "non_finite"),
    ("two_dims", "bad_layout"),
    ("wrong_label", "bad_layout"),
    ("wrong_stride", "bad_layout"),
    ("data_offset", "bad_layout"),
    ("size_for_other_hand", "wrong_size"),
    ("data_longer_than_layout", "wrong_size"),
    ("nan", "non_finite"),
    ("inf", "non_finite"),
])
def test_force_rejections(spec, rng, case, reason):
    n = spec.n_fingers
    data = list(random_force(spec, rng))
    good = (FORCE_DIM_LABEL, n, n)
    msg = {
        "no_dims_too_few": lambda: _force_msg(data[:-1], []),
        "no_dims_too_many": lambda: _force_msg(data + [0.0], []),
        "no_dims_with_offset": lambda: _force_msg(data, [], data_offset=1),
        "no_dims_nan": lambda: _force_msg([float("nan")] + data[1:], []),
        "two_dims": lambda: _force_msg(data, [good, ("xyz", 1, 1)]),
        "wrong_label": lambda: _force_msg(data, [("fingertip_force", n, n)]),
        "wrong_stride": lambda: _force_msg(data, [(FORCE_DIM_LABEL, n, n + 1)]),
        "data_offset": lambda: _force_msg(data, [good], data_offset=1),
        "size_for_other_hand": lambda: _force_msg(data[:-1], [(FORCE_DIM_LABEL, n - 1, n - 1)]),
        "data_longer_than_layout": lambda: _force_msg(data + [0.0], [good]),
        "nan": lambda: _force_msg(data[:-1] + [float("nan")], [good]),
        "inf": lambda: _force_msg([float("inf")] + data[1:], [good]),
    }[case]()
    data_before = array.array("f", msg.data)
    with pytest.raises(MessageRejected) as info:
        force_msg_to_array(msg, spec)
    assert info.value.reason == reason
    assert msg.data.tobytes() == data_before.tobytes()


def test_force_with_an_empty_layout_is_read_in_finger_order(spec, tiny_spec, rng):
    """Interop: a plain ``Float32MultiArray(data=[one per finger])`` is accepted, in finger order."""
    for hand in (spec, tiny_spec):
        f = random_force(hand, rng)
        msg = Float32MultiArray(data=[float(x) for x in f])
        assert len(msg.layout.dim) == 0 and msg.layout.data_offset == 0
        np.testing.assert_allclose(force_msg_to_array(msg, hand), f.astype(np.float32))
    with pytest.raises(MessageRejected, match="2 fingers") as info:  # an XHand message for the two-finger hand
        force_msg_to_array(Float32MultiArray(data=[0.1] * spec.n_fingers), tiny_spec)
    assert info.value.reason == "wrong_size"


def test_a_layout_that_contradicts_the_contract_is_still_rejected(spec):
    n = spec.n_fingers
    for dims in ([("newtons", n, n)], [(FORCE_DIM_LABEL, n, 1)], [(FORCE_DIM_LABEL, 1, 1), (FORCE_DIM_LABEL, n, n)]):
        with pytest.raises(MessageRejected) as info:
            force_msg_to_array(_force_msg([0.5] * n, dims), spec)
        assert info.value.reason == "bad_layout", dims


@pytest.mark.parametrize("value, reason", [
    ("short", "wrong_size"), ("nan", "non_finite"), ("beyond_float32", "non_finite"),
])
def test_force_builder_rejections(spec, rng, value, reason):
    f = random_force(spec, rng)
    bad = {"short": f[:-1], "nan": np.where(np.arange(spec.n_fingers) == 2, np.nan, f),
           "beyond_float32": np.where(np.arange(spec.n_fingers) == 2, 1e39, f)}[value]
    with pytest.raises(MessageRejected) as info:
        force_array_to_msg(bad, spec)
    assert info.value.reason == reason


def test_rejection_reasons_are_a_closed_set():
    assert REJECT_REASONS == {"non_finite", "wrong_size", "unknown_joint", "missing_joint", "duplicate_joint",
                              "bad_layout", "mismatched_lengths", "out_of_range", "bad_quaternion", "wrong_frame"}
    with pytest.raises(ValueError):
        MessageRejected("something_else", "not a reason nodes can count")


def test_time_helpers():
    t = ns_to_time(12_000_000_345)
    assert isinstance(t, Time) and (t.sec, t.nanosec) == (12, 345)
    assert stamp_to_ns(t) == 12_000_000_345
    with pytest.raises(ValueError):
        ns_to_time(-1)
