"""Robot bags for the bag tests (a module name unique across tests/)."""
from __future__ import annotations

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from reforce_msgs_py.bags import TYPESTORE, write_robot_bag

START_NS = 1_765_886_400_000_000_000   # 2025-12-16 12:00 UTC


def bag_of_episode(path, record, spec, storage="mcap", start_ns=START_NS, **kwargs):
    """A robot bag of a generated episode: q_obs, force at t_k, q_cmd 2 ms later."""
    times = np.arange(record.n_steps) / record.control_rate_hz
    return write_robot_bag(path, times, record.q_obs, record.q_cmd, record.force, spec, storage=storage,
                           start_ns=start_ns, **kwargs)


def write_raw_bag(path, records, storage=StoragePlugin.MCAP, typestore=TYPESTORE):
    """records: (topic, msgtype, log time ns, rosbags message), written as given."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connections = {}
        for topic, msgtype, _, _ in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
        for topic, msgtype, ns, msg in records:
            writer.write(connections[topic], ns, typestore.serialize_cdr(msg, msgtype))
    return path
