"""human_bag_player_node: plays a human bag as the glove and the FSR board would produce it.

- ``/manus/skeleton`` (geometry_msgs/PoseArray, 25 nodes, sensor QoS), stamped with the node-clock
  time the sample is due (its record time on this clock, plus the bag's stamp-to-record offset);
- the FSR counts as the serial line protocol (``reforce_core.human.fsr_protocol``) written into a
  pseudo-terminal (``reforce_core.human.pty_serial.PtySerialDevice``), whose device path fsr_node
  opens like any serial port. Parameter ``fsr_device_link``: a symlink created to that device
  (e.g. ``/tmp/reforce_fsr``) so another process can find it; the path is logged either way.

Messages keep the bag's order and recorded spacing (record timestamps) on the node clock
(``use_sim_time:=true`` plays on /clock). ``autostart``, ``start_delay_s``, ``loop`` and the
``~/start`` / ``~/stop`` services work as for reference_player_node; with ``min_subscribers`` an
autostarted playback waits until /manus/skeleton has that many matched subscriptions. A ``~/start``
begins the playback at the node clock's next tick, not at the time of the call: on /clock the node's
time may still be stale then (before its first /clock messages arrive), and every sample "due" in
between would go out in one burst that keep-last subscribers mostly drop.
"""
from __future__ import annotations

from geometry_msgs.msg import PoseArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import Trigger

from reforce_core.human.pty_serial import PtySerialDevice
from reforce_msgs_py.conversions import ns_to_time
from reforce_msgs_py.human import GLOVE_FRAME_ID, skeleton_to_pose_array
from reforce_msgs_py.human_bags import FSR, SKELETON, HumanBagSchedule, read_human_bag
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import declare, declare_hand, main_guard, report_logger, run_nodes

NODE_NAME = "human_bag_player"
DEFAULT_HUMAN_BAG = "cylinder_human"
MIN_WAIT_NS = 100_000


def default_human_bag() -> str:
    from reforce_core.paths import bags_dir

    return str(bags_dir() / DEFAULT_HUMAN_BAG)


class HumanBagPlayerNode(Node):
    """Publishes a human bag's skeleton and feeds its FSR counts through a pty."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        bag = declare(self, "bag", "", f"human bag directory; empty: bags/{DEFAULT_HUMAN_BAG}", read_only=True)
        self.start_delay_s = float(declare(self, "start_delay_s", 1.0, "delay before an autostarted playback (s)"))
        loop = bool(declare(self, "loop", False, "start over after the last message"))
        autostart = declare(self, "autostart", True, "start start_delay_s after start-up (else call ~/start)",
                            read_only=True)
        self.min_subscribers = int(declare(self, "min_subscribers", 0, "a playback (autostart) begins only once "
                                           "/manus/skeleton has this many matched subscriptions (0: at once)"))
        link = declare(self, "fsr_device_link", "", "symlink to create to the FSR pty device (empty: none; "
                       "the device path is logged)", read_only=True)
        self.bag_path = str(bag) if bag else default_human_bag()
        self.bag = read_human_bag(self.bag_path, self.spec)
        self.schedule = HumanBagSchedule(self.bag, loop=loop)
        self.fsr_device = PtySerialDevice(link_path=link or None)
        self.frame_id = GLOVE_FRAME_ID
        # The bag's stamp - record time per skeleton (0 for bags written by make-human-bag), kept on replay.
        self.stamp_offsets_ns = self.bag.skeleton_stamp_ns - self.bag.skeleton_ns
        # Built once: a PoseArray of 25 poses costs ~0.3 ms of Python to construct, and only the stamp changes.
        self.messages = [skeleton_to_pose_array(p, None, self.frame_id) for p in self.bag.skeleton_m]
        self.skeleton_pub = self.create_publisher(PoseArray, DEFAULT_TOPICS.glove_skeleton, sensor_qos())
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.published = {"skeleton": 0, "fsr_lines": 0}
        self.finished_at_s: float | None = None
        self.timer = self.create_timer(1.0, self._tick, autostart=False)
        self.get_logger().info(
            f"loaded {self.bag.skeleton_ns.size} skeletons and {self.bag.fsr_ns.size} FSR samples "
            f"({self.bag.duration_s:.2f} s) from {self.bag_path}; FSR serial device {self.fsr_device.device_path}"
            + (f" (link {link})" if link else ""))
        self._pending = None
        self._start_on_tick = False   # ~/start was called: the next timer tick starts the playback
        if autostart:
            self._pending = self.create_timer(0.02, self._try_autostart, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def fsr_device_path(self) -> str:
        """The pty device fsr_node should open."""
        return str(self.fsr_device.link_path or self.fsr_device.device_path)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _try_autostart(self) -> None:
        now = self._now_ns()
        if now == 0:   # sim time before the first /clock
            return
        if self.skeleton_pub.get_subscription_count() < self.min_subscribers:
            return
        self.destroy_timer(self._pending)
        self._pending = None
        self._start(now + int(round(self.start_delay_s * 1e9)))

    def _start(self, t0_ns: int) -> None:
        self.schedule.start(t0_ns)
        self.finished_at_s = None
        self._reschedule()

    def _reschedule(self) -> None:
        due = self.schedule.next_due_ns()
        if due is None:
            self.timer.cancel()
            return
        self.timer.timer_period_ns = max(due - self._now_ns(), MIN_WAIT_NS)
        self.timer.reset()

    def _on_start(self, request, response):
        self.schedule.t0_ns = None
        self._start_on_tick = True
        self.timer.timer_period_ns = MIN_WAIT_NS
        self.timer.reset()
        response.success, response.message = True, f"playing {self.bag_path} from the start (next clock tick)"
        return response

    def _on_stop(self, request, response):
        was = self.schedule.playing or self._start_on_tick
        self._start_on_tick = False
        self.schedule.t0_ns = None
        self.timer.cancel()
        response.success, response.message = True, "stopped" if was else "was not playing"
        return response

    def _tick(self) -> None:
        now = self._now_ns()
        if self._start_on_tick:
            self._start_on_tick = False
            self._start(now)
            return
        for kind, index, due_ns in self.schedule.due(now):
            if kind == SKELETON:
                msg = self.messages[index]
                # The sample's own time on this clock (as recorded), even when a late tick sends several.
                msg.header.stamp = ns_to_time(max(0, due_ns + int(self.stamp_offsets_ns[index])))
                self.skeleton_pub.publish(msg)
                self.published["skeleton"] += 1
            elif kind == FSR:
                self.fsr_device.write_counts(self.bag.fsr_counts[index])
                self.published["fsr_lines"] += 1
        if not self.schedule.playing and self.finished_at_s is None and self.schedule.t0_ns is not None:
            self.finished_at_s = now * 1e-9
            self.get_logger().info(f"finished: {self.published['skeleton']} skeletons, "
                                   f"{self.published['fsr_lines']} FSR lines")
        self._reschedule()

    def on_shutdown(self) -> None:
        report_logger(self).info(f"published {self.published}; FSR lines dropped (no reader): "
                                 f"{self.fsr_device.dropped}")
        self.fsr_device.close()


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the player (``human_bag_player_node --ros-args -p bag:=bags/NAME -p fsr_device_link:=/tmp/fsr``)."""
    return run_nodes(lambda: [HumanBagPlayerNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
