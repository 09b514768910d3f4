"""glove_node: a glove's hand skeleton in, the 21 hand keypoints and the wrist pose out.

Subscribes (sensor QoS)
  /manus/skeleton        geometry_msgs/PoseArray, the Manus publisher's 25 nodes (m, glove frame)
Publishes (sensor QoS)
  /human/hand_keypoints  geometry_msgs/PoseArray, 21 keypoints (m, hand frame, frame_id "human_hand"),
                         stamped with the glove sample's own header stamp
  /human/wrist_pose      geometry_msgs/PoseStamped, the skeleton's wrist (root) node pose after the
                         left -> right-handed frame change, same stamp, frame_id = wrist_frame_id
                         (default: the skeleton's frame_id)

A skeleton that is malformed (wrong size, NaN/inf, not a unit wrist quaternion), implausible
(not metres, a degenerate or misaligned palm) or of the other hand than ``expected_hand`` is
dropped, counted by reason and warned about (throttled); nothing is published for it.
The conversion is ``reforce_core.human.glove_skeleton.glove_sample_to_hand``.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseArray, PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node

from reforce_core.human.glove_skeleton import (
    DEFAULT_MANUS_TO_KEYPOINTS,
    DEFAULT_OPERATOR_TO_HAND_ROTATION,
    UNITY_TO_ROS_FRAME_CHANGE,
    GloveSkeletonConfig,
    GloveSkeletonError,
    glove_sample_to_hand,
)
from reforce_msgs_py.conversions import ns_to_time
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.human import keypoints_to_pose_array, pose_array_to_skeleton, wrist_to_pose_stamped
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (
    CHAIN_EXECUTOR,
    InputGate,
    declare,
    declare_hand,
    drop_summary,
    executor_choice,
    main_guard,
    report_logger,
    run_nodes,
)

NODE_NAME = "glove_node"


def _flat(matrix) -> list[float]:
    return [float(v) for row in matrix for v in row]


def _declare_array(node: Node, name: str, default: list, description: str, kind: int):
    descriptor = ParameterDescriptor(description=description, type=kind, read_only=True)
    return list(node.declare_parameter(name, default, descriptor).value)


class GloveNode(Node):
    """Skeleton -> keypoints + wrist pose, one glove sample at a time."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        mapping = _declare_array(
            self, "manus_to_keypoints", list(DEFAULT_MANUS_TO_KEYPOINTS),
            "21 Manus node indices (0..24), one per keypoint in MediaPipe order (wrist, thumb cmc..tip, index "
            "mcp..tip, ..., pinky); default drops the metacarpal nodes 5, 10, 15, 20",
            ParameterType.PARAMETER_INTEGER_ARRAY)
        frame_change = _declare_array(
            self, "frame_change", _flat(UNITY_TO_ROS_FRAME_CHANGE),
            "9 values, row-major 3x3 orthonormal: glove frame -> right-handed frame; default the Unity-style "
            "left-handed (x right, y up, z forward) -> ROS (x forward, y left, z up), det -1; identity if the "
            "publisher is already right-handed", ParameterType.PARAMETER_DOUBLE_ARRAY)
        rotation = _declare_array(
            self, "operator_to_hand_rotation", _flat(DEFAULT_OPERATOR_TO_HAND_ROTATION),
            "9 values, row-major 3x3 rotation (det +1): right-handed glove wrist frame -> hand frame (+x radial, "
            "+y volar, +z proximal); default assumes glove x along the fingers, y to the thumb side, z dorsal",
            ParameterType.PARAMETER_DOUBLE_ARRAY)
        expected_hand = declare(self, "expected_hand", "right",
                                "right or left: a skeleton of the other hand (palm chirality) is dropped",
                                read_only=True)
        self.skeleton_in_wrist_frame = bool(declare(
            self, "skeleton_in_wrist_frame", True,
            "true: node positions are in the wrist node's frame (Manus raw skeleton); false: in a world frame, "
            "expressed in the wrist node's frame with its orientation first", read_only=True))
        self.wrist_frame_id = str(declare(self, "wrist_frame_id", "",
                                          "frame_id of /human/wrist_pose (empty: the skeleton's frame_id)"))
        self.config = GloveSkeletonConfig(manus_to_keypoints=tuple(mapping), frame_change=frame_change,
                                          operator_to_hand_rotation=rotation, expected_hand=str(expected_hand))
        topics = DEFAULT_TOPICS
        self.gate = InputGate(self, topics.glove_skeleton, None, self.spec)  # counts drops; parsing is below
        self.keypoints_pub = self.create_publisher(PoseArray, topics.human_hand_keypoints, sensor_qos())
        self.wrist_pub = self.create_publisher(PoseStamped, topics.human_wrist_pose, sensor_qos())
        self.create_subscription(PoseArray, topics.glove_skeleton, self._on_skeleton, sensor_qos())
        self.published = 0
        self.unstamped = 0
        self.get_logger().info(f"glove_node: {topics.glove_skeleton} -> {topics.human_hand_keypoints}, "
                               f"{topics.human_wrist_pose} ({self.config.expected_hand} hand)")

    def _on_skeleton(self, msg: PoseArray) -> None:
        try:
            skeleton = pose_array_to_skeleton(msg)
            sample = glove_sample_to_hand(skeleton.positions, skeleton.wrist_orientation_xyzw, self.config,
                                          self.skeleton_in_wrist_frame)
        except MessageRejected as err:
            self.gate.reject(err)
            return
        except GloveSkeletonError as err:  # parsed, but not a hand this config can use
            self.gate.reject(err.reason, err.detail)
            return
        self.gate.accepted += 1
        if skeleton.stamp_ns == 0:
            # An unstamped publisher: the arrival time is the best sample time there is.
            self.unstamped += 1
            if self.unstamped == 1:
                self.get_logger().warning(f"{self.gate.topic}: skeletons carry no header stamp; stamping on arrival")
            stamp = self.get_clock().now()
        else:
            stamp = ns_to_time(skeleton.stamp_ns)
        self.keypoints_pub.publish(keypoints_to_pose_array(sample.keypoints, stamp=stamp))
        self.wrist_pub.publish(wrist_to_pose_stamped(sample.wrist_position, sample.wrist_orientation_xyzw,
                                                     stamp=stamp, frame_id=self.wrist_frame_id or skeleton.frame_id))
        self.published += 1

    def on_shutdown(self) -> None:
        report_logger(self).info(f"published {self.published} keypoint sets; {drop_summary([self.gate])}")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the glove node (``glove_node --ros-args --params-file config/glove.yaml``)."""
    return run_nodes(lambda: [GloveNode()], args,
                     executor_factory=executor_choice(sys.argv if args is None else args, CHAIN_EXECUTOR))


if __name__ == "__main__":
    raise SystemExit(main())
