"""retarget_node: the operator's hand and fingertip forces in, the reference (q*, F*) out at the control rate.

Subscribes (sensor QoS)
  /human/hand_keypoints     geometry_msgs/PoseArray, 21 keypoints (m, hand frame), from glove_node
  /human/fingertip_force    std_msgs/Float32MultiArray, the operator's fingertip forces (N), from fsr_node
Publishes (sensor QoS), at least once every 1/rate_hz s
  /reforce/reference/joint_states     sensor_msgs/JointState, q* (rad), always inside the joint limits;
                                      stamped with the glove sample time of the keypoints it came from
  /reforce/reference/fingertip_force  std_msgs/Float32MultiArray, F* = clip(gain * F_human, 0, max_force_n) N

Each keypoint frame is retargeted when it arrives (``reforce_core.retarget``, config
``retarget_config``); a ``rate_hz`` timer resamples the glove stream onto the control rate
(``resample``: ``latest`` = the newest frame, ``interpolate`` = joint-space interpolation one glove
period back). With ``publish_on_keypoints`` (default, ``latest`` only) each frame's reference is
published the moment it is retargeted, and the timer publishes only in a control period that had
no frame: every period still gets a reference (a 90 Hz glove gives 100 references a second), with
no wait for a tick. Without it (or with ``interpolate``) the timer publishes every period. When an
input is older than ``staleness_timeout_s`` the last reference is held (published unchanged) and
the node warns once; it resumes when both inputs are fresh. Bad keypoints (NaN, wrong size) and
bad forces are dropped, counted and warned about (throttled). The logic is
``reforce_core.human.teleop_reference``.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.human.teleop_reference import RESAMPLE_MODES, TeleopReference, TeleopReferenceConfig
from reforce_core.retarget.config import RetargetConfig
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, force_msg_to_array, ns_to_time
from reforce_msgs_py.human import pose_array_to_keypoints
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (
    CHAIN_EXECUTOR,
    InputGate,
    TickStats,
    declare,
    declare_hand,
    drop_summary,
    executor_choice,
    main_guard,
    now_s,
    report_logger,
    resolved,
    run_nodes,
    timer_due_in_s,
)

NODE_NAME = "retarget"
RETARGET_FAILED = "retarget_failed"
DEFAULT_RETARGET_CONFIG = "retarget/xhand_right.yaml"


def default_retarget_config() -> str:
    from reforce_core.paths import shipped_dir

    return str(shipped_dir("config") / DEFAULT_RETARGET_CONFIG)


class RetargetNode(Node):
    """Keypoints + human forces -> (q*, F*) at ``rate_hz``."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        config_path = declare(self, "retarget_config", "", "retargeting config YAML (reforce_core.retarget); empty: "
                              f"config/{DEFAULT_RETARGET_CONFIG}", read_only=True)
        rate_hz = float(declare(self, "rate_hz", 100.0, "control rate (Hz): one q*, F* pair per period",
                                read_only=True))
        staleness = float(declare(self, "staleness_timeout_s", 0.25, "hold the last reference when the keypoints "
                                  "or the forces are older than this (s)", read_only=True))
        gain = declare(self, "force_gain", [1.0], "robot F* per operator N: one value for every finger or one per "
                       "finger in finger order", dynamic_typing=True, read_only=True)
        max_force = float(declare(self, "max_force_n", 10.0, "cap of F* (N)", read_only=True))
        resample = str(declare(self, "resample", "latest", f"glove -> control rate resampling: "
                               f"{' or '.join(RESAMPLE_MODES)}", read_only=True))
        self.publish_on_keypoints = bool(declare(
            self, "publish_on_keypoints", True, "publish each frame's reference as soon as it is retargeted (least "
            "latency; resample latest only); the rate_hz timer then fills in the control periods without a frame",
            read_only=True)) and resample == "latest"
        gains = tuple(float(g) for g in np.atleast_1d(np.asarray(gain, dtype=float)))
        self.config_path = config_path or default_retarget_config()
        retargeter = RetargetConfig.from_yaml(self.config_path).build(self.spec)
        self.reference = TeleopReference(retargeter.retarget, self.spec, TeleopReferenceConfig(
            force_gain=gains if len(gains) > 1 else gains[0], max_force_n=max_force,
            staleness_timeout_s=staleness, resample=resample))
        self.reference.config.gains(self.spec.n_fingers)   # refuse a gain list of the wrong length now

        topics = DEFAULT_TOPICS
        self.keypoint_gate = InputGate(self, resolved(self, topics.human_hand_keypoints),
                                       lambda msg, spec: pose_array_to_keypoints(msg), self.spec)
        self.force_gate = InputGate(self, resolved(self, topics.human_fingertip_force), force_msg_to_array, self.spec)
        self.create_subscription(PoseArray, topics.human_hand_keypoints, self._on_keypoints, sensor_qos())
        self.create_subscription(Float32MultiArray, topics.human_fingertip_force, self._on_force, sensor_qos())
        self.joint_pub = self.create_publisher(JointState, topics.reference_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.reference_fingertip_force, sensor_qos())
        self._stamp_ns = 0          # glove sample time of the newest retargeted frame (ns)
        self._published_this_period = False   # a frame's reference went out since the last timer tick
        self.published = 0
        self.stats = TickStats(1.0 / rate_hz)
        self.timer = self.create_timer(1.0 / rate_hz, self._tick)
        self.get_logger().info(
            f"retargeting at {rate_hz:g} Hz ({self.config_path}, resample {resample}, "
            f"{'publishing on each keypoint frame' if self.publish_on_keypoints else 'publishing on the timer'}, "
            "force gain "
            f"{[float(g) for g in self.reference.config.gains(self.spec.n_fingers)]}, staleness {staleness:g} s); "
            "waiting for hand keypoints and fingertip forces")

    # ------------------------------------------------------------ callbacks
    def _on_keypoints(self, msg) -> None:
        sample = self.keypoint_gate.parse(msg)
        if sample is None:
            return
        try:
            self.reference.add_keypoints(sample.keypoints, now_s(self))
        except ValueError as err:
            self.keypoint_gate.reject(RETARGET_FAILED, str(err))
            return
        self._stamp_ns = sample.stamp_ns
        if self.publish_on_keypoints:
            self._publish()
            self._published_this_period = True

    def _on_force(self, msg) -> None:
        force = self.force_gate.parse(msg)
        if force is not None:
            self.reference.add_force(force, now_s(self))

    def _tick(self) -> None:
        """The control-rate clock: a period without a frame's reference gets the resampled one now."""
        self.stats.tick(time.monotonic(), timer_due_in_s(self.timer))
        if self._published_this_period:
            self._published_this_period = False
            return
        self._publish()

    def _publish(self) -> None:
        tick = self.reference.tick(now_s(self))
        if tick.changed:
            if tick.holding:
                self.get_logger().warning(f"holding the last reference: {tick.reason}")
            else:
                if self.published == 0:
                    self.stats = TickStats(self.stats.period_s)   # deadlines count from the first reference
                self.get_logger().info("hand keypoints and fingertip forces fresh: publishing the reference"
                                       if self.published == 0 else "inputs fresh again: resumed")
        if tick.q_ref is None:
            return
        q = self.spec.clip(tick.q_ref)
        self.joint_pub.publish(array_to_joint_state(q, self.spec, stamp=ns_to_time(self._stamp_ns)))
        self.force_pub.publish(force_array_to_msg(tick.force_ref, self.spec))
        self.published += 1

    def on_shutdown(self) -> None:
        log = report_logger(self)
        log.info(f"inputs: {drop_summary([self.keypoint_gate, self.force_gate])}")
        report = {"node": self.get_name(), "references": self.published, "counted_from": "the first reference",
                  **self.stats.summary(),
                  "drops": {g.topic: g.drops.counts for g in (self.keypoint_gate, self.force_gate)}}
        log.info(f"tick stats: {json.dumps(report)}")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run retarget_node (``retarget_node --ros-args --params-file config/retarget_node.yaml``)."""
    return run_nodes(lambda: [RetargetNode()], args,
                     executor_factory=executor_choice(sys.argv if args is None else args, CHAIN_EXECUTOR))


if __name__ == "__main__":
    raise SystemExit(main())
