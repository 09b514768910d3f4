"""numpy <-> rclpy message conversion for the ReForce topics.

Readers (``joint_state_to_array``, ``joint_state_to_arrays``,
``force_msg_to_array``, ``pose_stamped_to_arrays``) live in ``reforce_msgs_py.validation`` and are
re-exported here; they accept rclpy and rosbags messages alike. Builders here
make rclpy messages and validate their input the same way, raising
``MessageRejected`` rather than publishing a malformed message.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from reforce_core.hand.spec import HandSpec
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.validation import (
    FORCE_DIM_LABEL,
    JointArrays,
    PoseArrays,
    check_force_vector,
    check_joint_vector,
    force_layout,
    force_msg_to_array,
    joint_state_to_array,
    joint_state_to_arrays,
    ns_to_sec_nanosec,
    pose_stamped_to_arrays,
    stamp_to_ns,
)

__all__ = [
    "FORCE_DIM_LABEL", "JointArrays", "MessageRejected", "PoseArrays",
    "array_to_joint_state", "force_array_to_msg", "force_msg_to_array",
    "joint_state_to_array", "joint_state_to_arrays", "ns_to_time", "pose_stamped_to_arrays", "stamp_to_ns",
]


def ns_to_time(ns: int) -> Time:
    """A ``builtin_interfaces/Time`` message for non-negative integer nanoseconds."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return Time(sec=sec, nanosec=nanosec)


def _as_time(stamp) -> Time:
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return Time(sec=stamp.sec, nanosec=stamp.nanosec)
    if hasattr(stamp, "to_msg"):  # rclpy.time.Time, e.g. node.get_clock().now()
        return stamp.to_msg()
    raise TypeError(f"stamp must be builtin_interfaces.msg.Time, rclpy.time.Time or None, not {type(stamp).__name__}")


def array_to_joint_state(q, spec: HandSpec, stamp=None, velocity=None, effort=None) -> JointState:
    """A JointState with ``spec.joint_names`` and ``q`` ([J] rad) in that order.

    ``stamp``: ``builtin_interfaces.msg.Time`` or ``rclpy.time.Time`` (None: zero).
    ``velocity`` [J] rad/s and ``effort`` [J] N·m are optional (None: empty
    arrays, the ROS way of saying "not provided"). Raises ``MessageRejected``
    (``wrong_size``, ``non_finite``) for a bad input; inputs are not modified.
    """
    msg = JointState()
    msg.header.stamp = _as_time(stamp)
    msg.name = list(spec.joint_names)
    msg.position = check_joint_vector(q, spec, "position").tolist()
    if velocity is not None:
        msg.velocity = check_joint_vector(velocity, spec, "velocity").tolist()
    if effort is not None:
        msg.effort = check_joint_vector(effort, spec, "effort").tolist()
    return msg


def force_array_to_msg(f, spec: HandSpec) -> Float32MultiArray:
    """A Float32MultiArray of fingertip normal forces ``f`` ([F] N, finger order).

    Layout: one dimension labelled ``FORCE_DIM_LABEL``, size = stride =
    ``spec.n_fingers``, data_offset 0. Raises ``MessageRejected``
    (``wrong_size``, ``non_finite``) for a bad input.
    """
    values = check_force_vector(f, spec)
    label, size, stride = force_layout(spec)
    msg = Float32MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)]
    msg.layout.data_offset = 0
    msg.data = values.tolist()
    return msg
