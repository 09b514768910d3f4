"""reforce_msgs_py: the ReForce wire contract in one place.

Modules:

- ``topics``      default topic names (``Topics``, ``DEFAULT_TOPICS``)
- ``qos``         QoS profiles with the reason for each choice (imports rclpy)
- ``validation``  message layouts and ROS-free readers/validators (JointState, forces, PoseStamped)
- ``conversions`` numpy <-> rclpy messages (imports rclpy message types)
- ``bags``        rosbag2 reference tracks via ``rosbags`` (no ROS needed)
- ``playback``    a bag's reference messages replayed with their recorded timing (no ROS needed)
- ``drops``       ``DropCounter``: rejected messages by reason, throttled warnings
- ``errors``      ``MessageRejected`` (with ``reason``) and ``BagError``

Only ROS-free names are imported here, so ``import reforce_msgs_py`` works
without an rclpy install; import ``qos`` and ``conversions`` explicitly.
"""
from reforce_msgs_py.drops import DropCounter, DropWarning
from reforce_msgs_py.errors import REJECT_REASONS, BagError, MessageRejected
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics

__all__ = ["DEFAULT_TOPICS", "REJECT_REASONS", "BagError", "DropCounter", "DropWarning", "MessageRejected", "Topics"]
