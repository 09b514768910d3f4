"""reference_player_node: plays a reference (q*, F*) from a rosbag2 bag (mcap or sqlite3) at its recorded rate.

Publishes (sensor QoS)
  /reforce/reference/joint_states     sensor_msgs/JointState, q* (rad), stamped with the time it is sent
  /reforce/reference/fingertip_force  std_msgs/Float32MultiArray, F* (N)
Messages keep the bag's order and its recorded spacing (record timestamps), scheduled
against the node clock (``use_sim_time:=true`` plays on /clock).

Start / stop
  - ``autostart`` (default true): start ``start_delay_s`` after the node comes up (on sim time:
    after the first /clock message).
  - service ``~/start`` (std_srvs/Trigger): (re)start from the bag's first message now.
  - service ``~/stop``  (std_srvs/Trigger): stop publishing; the controller then holds.
  - ``loop``: start over after the last message (one median interval later).
A bag message that breaks the wire contract is skipped at load time and counted.
"""
from __future__ import annotations

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger

from reforce_ros.demo import default_bag
from reforce_msgs_py.bags import iter_bag_messages
from reforce_msgs_py.conversions import (array_to_joint_state, force_array_to_msg, force_msg_to_array,
                                         joint_state_to_array)
from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import declare, declare_hand, main_guard, report_logger, run_nodes

NODE_NAME = "reference_player"
JOINTS, FORCE = 0, 1
MIN_WAIT_NS = 100_000  # never schedule a timer shorter than 0.1 ms


def load_track(path, spec, topics=DEFAULT_TOPICS) -> tuple[np.ndarray, list[tuple[int, np.ndarray]], DropCounter]:
    """(offsets_ns [N] from the first message, [(kind, array)] in record order, drops) of a reference bag."""
    drops = DropCounter()
    stamps, items = [], []
    readers = {topics.reference_joint_states: (JOINTS, joint_state_to_array),
               topics.reference_fingertip_force: (FORCE, force_msg_to_array)}
    for message in iter_bag_messages(path, tuple(readers)):
        kind, reader = readers[message.topic]
        try:
            value = reader(message.msg, spec)
        except MessageRejected as err:
            drops.record(err)
            continue
        stamps.append(message.timestamp_ns)
        items.append((kind, value))
    if not items:
        raise ValueError(f"bag {path} holds no valid reference messages")
    stamps = np.asarray(stamps, dtype=np.int64)
    return stamps - stamps[0], items, drops


class ReferencePlayerNode(Node):
    """Publishes a bag's reference messages with their recorded timing."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        bag = declare(self, "bag", "", "reference bag directory (rosbag2, mcap or sqlite3); empty: the shipped "
                      "default bag", read_only=True)
        self.start_delay_s = float(declare(self, "start_delay_s", 1.0, "delay before an autostarted playback "
                                           "begins (s), e.g. for discovery"))
        self.loop = bool(declare(self, "loop", False, "start over after the last message"))
        autostart = declare(self, "autostart", True, "start playing start_delay_s after start-up "
                            "(otherwise call ~/start)", read_only=True)
        self.bag = str(bag) if bag else str(default_bag())
        self.offsets_ns, self.items, drops = load_track(self.bag, self.spec)
        if drops.total:
            self.get_logger().warning(f"bag {self.bag}: skipped invalid messages: {drops.summary()}")
        gaps = np.diff(self.offsets_ns)
        positive = gaps[gaps > 0]
        self.loop_gap_ns = int(np.median(positive)) if positive.size else 10_000_000

        topics = DEFAULT_TOPICS
        self.joint_pub = self.create_publisher(JointState, topics.reference_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.reference_fingertip_force, sensor_qos())
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.playing = False
        self.index = 0
        self.t0_ns = 0
        self.published = 0
        self.plays = 0
        self.finished_at_s: float | None = None   # node-clock time the last playback ended (s)
        self.timer = self.create_timer(1.0, self._tick, autostart=False)
        self.get_logger().info(f"loaded {len(self.items)} messages ({self.offsets_ns[-1] * 1e-9:.2f} s) from "
                               f"{self.bag}")
        self._pending_start = None
        if autostart:
            # On sim time the clock reads 0 until the first /clock message: wait for it (steady timer).
            self._pending_start = self.create_timer(0.02, self._try_autostart,
                                                    clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _try_autostart(self) -> None:
        now = self._now_ns()
        if now == 0:
            return
        self.destroy_timer(self._pending_start)
        self._pending_start = None
        self._start(now + int(round(self.start_delay_s * 1e9)))

    # ------------------------------------------------------------- control
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _start(self, t0_ns: int) -> None:
        self.t0_ns, self.index, self.playing, self.finished_at_s = t0_ns, 0, True, None
        self.plays += 1
        self._schedule()

    def _schedule(self) -> None:
        if not self.playing:
            self.timer.cancel()
            return
        wait = self.t0_ns + int(self.offsets_ns[self.index]) - self._now_ns()
        self.timer.timer_period_ns = max(wait, MIN_WAIT_NS)
        self.timer.reset()

    def _on_start(self, request, response):
        self._start(self._now_ns())
        response.success, response.message = True, f"playing {self.bag} from the start"
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request, response):
        was = self.playing
        self.playing = False
        self.timer.cancel()
        response.success = True
        response.message = f"stopped at message {self.index} of {len(self.items)}" if was else "was not playing"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ tick
    def _tick(self) -> None:
        if not self.playing:
            self.timer.cancel()
            return
        now = self._now_ns()
        stamp = self.get_clock().now()
        while self.index < len(self.items) and self.t0_ns + int(self.offsets_ns[self.index]) <= now:
            kind, value = self.items[self.index]
            if kind == JOINTS:
                self.joint_pub.publish(array_to_joint_state(value, self.spec, stamp=stamp))
            else:
                self.force_pub.publish(force_array_to_msg(value, self.spec))
            self.index += 1
            self.published += 1
        if self.index >= len(self.items):
            if self.loop:
                self.t0_ns += int(self.offsets_ns[-1]) + self.loop_gap_ns
                self.index = 0
            else:
                self.playing = False
                self.finished_at_s = now * 1e-9
                self.get_logger().info(f"finished: {len(self.items)} messages in "
                                       f"{(now - self.t0_ns) * 1e-9:.2f} s")
        self._schedule()

    def on_shutdown(self) -> None:
        log = report_logger(self)
        log.info(f"published {self.published} reference messages ({self.plays} plays)")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the reference player (``reference_player_node --ros-args -p bag:=bags/NAME``)."""
    return run_nodes(lambda: [ReferencePlayerNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
