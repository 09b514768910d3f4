"""recorder_node: records topics of the live graph into a rosbag2 bag (mcap or sqlite3), no ros2cli needed.

    recorder_node --ros-args -p out:=bags/session_01 [-p storage:=sqlite3] [-p topics:="['/xhand/joint_states']"]
    reforce record --out bags/session_01 [--storage sqlite3] [--topics /a /b:pkg/msg/Type ...]

Subscribes (``qos.recording_qos()``: best effort, keep last 1000, so it matches every publisher of
the contract and keeps up when it falls behind) to ``topics`` (default
``reforce_msgs_py.bags.RECORD_TOPICS``: the human, reference, robot and command topics), takes
each message as its CDR bytes (no deserialisation) and writes it with its receive time (node
clock, ns; simulation time with ``use_sim_time:=true``) as the log time through
``reforce_msgs_py.bags.BagRecorder``. The recorded QoS of each topic is the contract's publisher
profile, so ``ros2 bag play`` republishes as the graph did. Messages the middleware reports lost
(the subscription's message-lost event) and writes that failed are counted per topic as drops.
SIGINT / SIGTERM close the bag (footer, metadata.yaml) and log one summary line per topic.
"""
from __future__ import annotations

import importlib

from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.node import Node

from reforce_msgs_py.bags import RECORD_TOPICS, STORAGES, BagRecorder, parse_topic_spec
from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.qos import recording_qos
from reforce_ros.common import declare, main_guard, report_logger, run_nodes

NODE_NAME = "recorder"
MESSAGE_LOST = "message_lost"
WRITE_FAILED = "write_failed"


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecorderNode(Node):
    """Writes every message of its topics to a bag, with receive times; counts what it lost."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        out = declare(self, "out", "", "new bag directory to write (required; refused if it exists)",
                      read_only=True)
        storage = declare(self, "storage", "mcap", f"rosbag2 storage: {' or '.join(STORAGES)}", read_only=True)
        topics = declare(self, "topics", list(RECORD_TOPICS), "topics to record: '/name' for a topic of the "
                         "wire contract, '/name:pkg/msg/Type' for any other", read_only=True)
        if not out:
            raise ValueError("recorder_node needs the parameter out (a new bag directory)")
        specs = dict(parse_topic_spec(t) for t in topics)
        self.bag = BagRecorder(out, specs, storage=str(storage))
        self.drops = {topic: DropCounter() for topic in specs}
        for topic, msgtype in specs.items():
            self._subscribe(topic, msgtype)
        self.get_logger().info(f"recording {len(specs)} topics to {out} ({storage})")

    def _subscribe(self, topic: str, msgtype: str) -> None:
        callbacks = SubscriptionEventCallbacks(message_lost=lambda info, t=topic: self._lost(t, info))
        kwargs = dict(raw=True, event_callbacks=callbacks)
        try:
            self.create_subscription(message_class(msgtype), topic, lambda data, t=topic: self._on(t, data),
                                     recording_qos(), **kwargs)
        except UnsupportedEventTypeError:   # a middleware without the message-lost event
            self.create_subscription(message_class(msgtype), topic, lambda data, t=topic: self._on(t, data),
                                     recording_qos(), raw=True)

    def _on(self, topic: str, data: bytes) -> None:
        if self.bag.closed:
            return
        try:
            self.bag.write_raw(topic, self.get_clock().now().nanoseconds, data)
        except Exception as err:   # a failed write is a drop, never a crash of the recording
            warning = self.drops[topic].record(WRITE_FAILED, f"{type(err).__name__}: {err}")
            if warning:
                self.get_logger().warning(f"{topic}: {warning}")

    def _lost(self, topic: str, info) -> None:
        for _ in range(int(info.total_count_change)):
            warning = self.drops[topic].record(MESSAGE_LOST, "the middleware lost a message")
            if warning:
                self.get_logger().warning(f"{topic}: {warning}")

    def summary(self) -> dict:
        """Per topic: messages written and dropped."""
        return {topic: {"messages": self.bag.counts[topic], "dropped": self.drops[topic].total}
                for topic in self.bag.topics}

    def on_shutdown(self) -> None:
        self.bag.close()
        log = report_logger(self)
        for topic, row in self.summary().items():
            log.info(f"recorded {topic}: {row['messages']} messages, {row['dropped']} dropped")
        log.info(f"closed bag {self.bag.path} ({self.bag.total} messages)")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the recorder (``recorder_node --ros-args -p out:=bags/NAME``)."""
    return run_nodes(lambda: [RecorderNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
