"""recorder_node records a live graph run over real DDS: every reference message the player published,
the robot's streams with their header stamps, a metadata.yaml of rosbag2 version 9, a clean SIGINT.
"""
from __future__ import annotations

import re
import threading

import numpy as np
import yaml
from ros_helpers import NodeProcess, Probe, wait_until
from sensor_msgs.msg import JointState

from reforce_msgs_py.bags import RECORD_TOPICS, iter_bag_messages, read_reference_bag
from reforce_msgs_py.qos import recording_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_msgs_py.validation import stamp_to_ns
from reforce_ros.demo import default_bag

DOMAIN = 155
JOINT_TOPICS = (DEFAULT_TOPICS.reference_joint_states, DEFAULT_TOPICS.xhand_joint_states,
                DEFAULT_TOPICS.xhand_joint_command)


def test_recorder_records_a_live_graph_run(log_dir, tmp_path):
    from reforce_core.hand import load_hand_spec

    spec = load_hand_spec()
    bag = default_bag()
    published_reference = len(read_reference_bag(bag, spec).times_s)   # the player publishes each once
    out = tmp_path / "session"
    probe = Probe(DOMAIN)
    seen: dict[str, list[int]] = {topic: [] for topic in JOINT_TOPICS}
    lock = threading.Lock()

    def on_joint_state(topic, msg):
        with lock:
            seen[topic].append(stamp_to_ns(msg.header.stamp))

    for topic in JOINT_TOPICS:
        probe.node.create_subscription(JointState, topic, lambda m, t=topic: on_joint_state(t, m), recording_qos())
    recorder = NodeProcess("recorder_node", DOMAIN, log_dir, {"out": str(out)})
    graph = None
    try:
        recorder.wait_for_log("recording")
        graph = NodeProcess("graph_runner", DOMAIN, log_dir, {},
                            args=["--controller", "replay", "--bag", str(bag), "--start-delay", "3.0",
                                  "--min-subscribers", "2",
                                  "--until-bag-end", "0.5", "--duration", "120"])
        graph.proc.wait(timeout=180)
        assert graph.proc.returncode == 0, graph.output()[-3000:]
        wait_until(lambda: len(seen[DEFAULT_TOPICS.reference_joint_states]) >= published_reference, 10,
                   "the probe's copy of the reference")
        assert recorder.interrupt() == 0
    finally:
        if graph is not None:
            graph.kill()
        recorder.kill()
        probe.close()
    err = recorder.stderr()
    assert "Traceback" not in err, err[-3000:]
    assert f"closed bag {out}" in err

    messages = list(iter_bag_messages(out))
    counts = {topic: sum(m.topic == topic for m in messages) for topic in RECORD_TOPICS}
    # Everything the player published, once each, on both reference topics: recorded, or (the reference
    # topics are best effort by the contract, and a loaded machine can lose a sample in the middleware)
    # counted as lost in the recorder's summary. Nothing may go missing silently. The floor only catches a
    # recorder that loses most of a stream: on CI's 2 loaded cores one run recorded 197 of 227 (13 % lost).
    with lock:
        probe_reference = sorted(set(seen[DEFAULT_TOPICS.reference_joint_states]))
    recorded_reference = {stamp_to_ns(m.msg.header.stamp) for m in messages
                          if m.topic == DEFAULT_TOPICS.reference_joint_states}
    missing = [i for i, stamp in enumerate(probe_reference) if stamp not in recorded_reference]
    for topic in (DEFAULT_TOPICS.reference_joint_states, DEFAULT_TOPICS.reference_fingertip_force):
        summary = re.search(rf"recorded {re.escape(topic)}: (\d+) messages, (\d+) dropped", err)
        assert summary, f"no summary line for {topic}:\n{err[-2000:]}"
        logged, dropped = int(summary.group(1)), int(summary.group(2))
        assert logged == counts[topic], f"{topic}: the summary says {logged} messages, the bag has {counts[topic]}"
        assert counts[topic] + dropped == published_reference and counts[topic] >= 0.8 * published_reference, (
            f"{topic}: {counts[topic]} of {published_reference} published messages recorded and {dropped} counted "
            f"lost; missing joint states, by index among the probe's {len(probe_reference)}: {missing}; "
            f"recorder log:\n{err[-2000:]}")
    for topic in (DEFAULT_TOPICS.xhand_joint_states, DEFAULT_TOPICS.xhand_fingertip_force,
                  DEFAULT_TOPICS.xhand_joint_command):
        assert counts[topic] > 100, f"{topic}: {counts[topic]} messages"
    for topic in JOINT_TOPICS:
        recorded = [m for m in messages if m.topic == topic]
        stamps = np.array([stamp_to_ns(m.msg.header.stamp) for m in recorded])
        log_times = np.array([m.timestamp_ns for m in recorded])
        assert np.all(log_times >= stamps), f"{topic}: a message logged before it was stamped"
        assert np.all(np.diff(stamps) >= 0), f"{topic}: header stamps go backwards"
        # The stamps are the ones that were published: the probe, another subscriber, saw the same
        # (over the span both were matched with the publisher: discovery ends at different times).
        with lock:
            probe_stamps = {s for s in seen[topic] if stamps[0] <= s <= stamps[-1]}
        common = probe_stamps & set(stamps.tolist())
        assert len(common) >= 0.95 * len(probe_stamps), f"{topic}: {len(common)} of {len(probe_stamps)} stamps"
    assert "recorded /reforce/reference/joint_states" in err and "dropped" in err

    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == len(messages)
    by_topic = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(by_topic) == set(RECORD_TOPICS)
    command_qos = by_topic[DEFAULT_TOPICS.xhand_joint_command]["topic_metadata"]["offered_qos_profiles"][0]
    assert command_qos["reliability"] == "reliable" and command_qos["depth"] == 1
    sensor = by_topic[DEFAULT_TOPICS.xhand_joint_states]["topic_metadata"]["offered_qos_profiles"][0]
    assert sensor["reliability"] == "best_effort"
