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
  - either waits, on sim time, for the first /clock message and, with ``min_subscribers``, until
    each reference topic has that many matched subscriptions.
  - service ``~/stop``  (std_srvs/Trigger): stop publishing; the controller then holds.
  - ``loop``: start over after the last message (one median interval later).
A bag message that breaks the wire contract is skipped at load time and counted.
"""
from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger

from reforce_core.paths import default_bag
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg
from reforce_msgs_py.playback import JOINTS, Playback, load_playback
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import declare, declare_hand, main_guard, report_logger, run_nodes

NODE_NAME = "reference_player"
MIN_WAIT_NS = 100_000  # never schedule a timer shorter than 0.1 ms


class ReferencePlayerNode(Node):
    """Publishes a bag's reference messages with their recorded timing (``reforce_msgs_py.playback``)."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        bag = declare(self, "bag", "", "reference bag directory (rosbag2, mcap or sqlite3); empty: the shipped "
                      "default bag", read_only=True)
        self.start_delay_s = float(declare(self, "start_delay_s", 1.0, "delay before an autostarted playback "
                                           "begins (s), e.g. for discovery"))
        loop = bool(declare(self, "loop", False, "start over after the last message"))
        autostart = declare(self, "autostart", True, "start playing start_delay_s after start-up "
                            "(otherwise call ~/start)", read_only=True)
        self.min_subscribers = int(declare(self, "min_subscribers", 0, "a playback (autostart or ~/start) begins "
                                           "only once each reference topic has this many matched subscriptions, "
                                           "so no listener misses the start (0: at once)"))
        self.bag = str(bag) if bag else str(default_bag())
        items, drops = load_playback(self.bag, self.spec)
        if drops.total:
            self.get_logger().warning(f"bag {self.bag}: skipped invalid messages: {drops.summary()}")
        self.playback = Playback(items, loop=loop)

        topics = DEFAULT_TOPICS
        self.joint_pub = self.create_publisher(JointState, topics.reference_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.reference_fingertip_force, sensor_qos())
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.timer = self.create_timer(1.0, self._tick, autostart=False)
        self.get_logger().info(f"loaded {len(items)} messages ({self.playback.duration_ns * 1e-9:.2f} s) from "
                               f"{self.bag}")
        self._pending_start = None
        self._pending_delay_s = 0.0
        if autostart:
            self._start_when_clock_runs(self.start_delay_s)

    @property
    def finished_at_s(self) -> float | None:
        """Node-clock time the last playback ended (s); None while playing or before the first."""
        ended = self.playback.finished_at_ns
        return None if ended is None else ended * 1e-9

    def _ready(self) -> bool:
        """The clock runs (on sim time: a /clock message came) and enough subscriptions are matched."""
        return self._now_ns() != 0 and all(pub.get_subscription_count() >= self.min_subscribers
                                           for pub in (self.joint_pub, self.force_pub))

    def _start_when_clock_runs(self, delay_s: float) -> None:
        """Start ``delay_s`` after now, or after ``_ready`` turns true (checked on a steady timer)."""
        if self._ready():
            self._start(self._now_ns() + int(round(delay_s * 1e9)))
            return
        self._pending_delay_s = delay_s
        if self._pending_start is None:
            self.get_logger().info(f"waiting for /clock and {self.min_subscribers} matched subscription(s) "
                                   "per reference topic before playing")
            self._pending_start = self.create_timer(0.02, self._try_pending_start,
                                                    clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _try_pending_start(self) -> None:
        if not self._ready():
            return
        self.destroy_timer(self._pending_start)
        self._pending_start = None
        self._start(self._now_ns() + int(round(self._pending_delay_s * 1e9)))

    # ------------------------------------------------------------- control
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _start(self, t0_ns: int) -> None:
        self.playback.start(t0_ns)
        self._schedule()

    def _schedule(self) -> None:
        due = self.playback.next_due_ns()
        if due is None:
            self.timer.cancel()
            return
        self.timer.timer_period_ns = max(due - self._now_ns(), MIN_WAIT_NS)
        self.timer.reset()

    def _on_start(self, request, response):
        waiting = not self._ready()
        self._start_when_clock_runs(0.0)
        response.success = True
        response.message = f"playing {self.bag} from the start" + (
            " once /clock runs and the subscriptions are matched" if waiting else "")
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request, response):
        was = self.playback.stop()
        self.timer.cancel()
        if self._pending_start is not None:
            self.destroy_timer(self._pending_start)
            self._pending_start = None
        response.success = True
        response.message = (f"stopped at message {self.playback.index} of {len(self.playback.items)}" if was
                            else "was not playing")
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ tick
    def _tick(self) -> None:
        now = self._now_ns()
        tick = self.playback.due(now)
        stamp = self.get_clock().now()
        for item in tick.items:
            if item.kind == JOINTS:
                self.joint_pub.publish(array_to_joint_state(item.value, self.spec, stamp=stamp))
            else:
                self.force_pub.publish(force_array_to_msg(item.value, self.spec))
        if tick.finished:
            self.get_logger().info(f"finished: {len(self.playback.items)} messages in "
                                   f"{(now - self.playback.t0_ns) * 1e-9:.2f} s")
        self._schedule()

    def on_shutdown(self) -> None:
        log = report_logger(self)
        log.info(f"published {self.playback.published} reference messages ({self.playback.plays} plays)")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the reference player (``reference_player_node --ros-args -p bag:=bags/NAME``)."""
    return run_nodes(lambda: [ReferencePlayerNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
