"""Bags -> datasets and bags -> translated robot bags: the wire contract's bag reader and writer
(``reforce_msgs_py.bags``) around the ROS-free core (``reforce_core.bags``).

It lives in reforce_ros, as ``reforce make-bag`` does, because it joins the message layer and the
core; it imports no rclpy.
"""
from __future__ import annotations

from pathlib import Path

from reforce_core.bags.align import AlignmentError, stream_report
from reforce_core.bags.dataset import ROLES, BagDatasetConfig, align_episode, segment_bounds, write_bag_dataset
from reforce_core.hand.spec import HandSpec, load_hand_spec
from reforce_msgs_py.bags import read_robot_streams
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics


def bag_episodes(bag, spec: HandSpec, config: BagDatasetConfig, topics: Topics = DEFAULT_TOPICS):
    """(aligned episodes, per-topic report) of one robot bag; ``BagError`` naming bag and topic on bad input."""
    bag = Path(bag)
    streams, markers = read_robot_streams(bag, spec, topics=topics, roles=ROLES, required=ROLES,
                                          marker_topic=config.marker_topic)
    report = {stream.topic: stream_report(stream) for stream in streams.values()}
    start = min(int(s.times_ns.min()) for s in streams.values())
    end = max(int(s.times_ns.max()) for s in streams.values())
    if markers is not None and markers.size == 0:
        raise BagError(f"bag {bag}: the marker topic {config.marker_topic} has no messages")
    episodes = []
    for segment, (lo, hi) in enumerate(segment_bounds(markers, start, end)):
        window = {role: stream.window(lo, hi) for role, stream in streams.items()}
        where = f"bag {bag}: " if markers is None else f"bag {bag}: episode {segment} (marker at {lo} ns): "
        try:
            episodes.append(align_episode(window, config, where, source=str(bag), segment=segment))
        except AlignmentError as err:
            raise BagError(str(err)) from None
    return episodes, report


def bags_to_dataset(bags, out, config: BagDatasetConfig | None = None, spec: HandSpec | None = None,
                    topics: Topics = DEFAULT_TOPICS, progress: bool = False):
    """Convert robot bags to a dataset at ``out`` (atomic; replaces a dataset there); (reader, report)."""
    from tqdm import tqdm

    config = config or BagDatasetConfig()
    spec = spec or load_hand_spec()
    bags = [Path(b) for b in bags]
    if not bags:
        raise ValueError("name at least one bag")
    episodes, report = [], {}
    for bag in tqdm(bags, unit="bag", desc="bag2dataset", disable=not progress):
        found, rows = bag_episodes(bag, spec, config, topics)
        episodes.extend(found)
        report[str(bag)] = {"episodes": len(found), "steps": sum(e.n_steps for e in found), "topics": rows}
    reader = write_bag_dataset(out, episodes, spec, config, report)
    return reader, report
