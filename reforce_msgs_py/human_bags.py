"""Human bags: what a glove and its fingertip FSRs recorded, as rosbag2 (mcap) via ``rosbags``.

Topics (names from ``reforce_msgs_py.topics``):

- ``/manus/skeleton`` (geometry_msgs/PoseArray): the glove's 25 skeleton nodes (m, glove frame,
  identity orientations), ``header.stamp`` = the glove's sample time = the record time;
- ``/human/fsr_counts`` (std_msgs/Int32MultiArray): raw ADC counts per fingertip, finger order,
  one dimension labelled ``FSR_COUNTS_DIM_LABEL``; it has no header, so it is timed by its record
  time. Its order is the order the serial line protocol sends the samples in.

``write_human_bag`` / ``read_human_bag`` write and read them with rosbags; the layout constants
(``FSR_COUNTS_DIM_LABEL``, ``GLOVE_FRAME_ID``) are the live contract's, from ``reforce_msgs_py.human``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer

from reforce_core.hand.spec import HandSpec
from reforce_msgs_py.bags import BAG_VERSION, SENSOR_OFFERED_QOS, STORAGES, TYPESTORE, bag_topics, iter_bag_messages
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.human import FSR_COUNTS_DIM_LABEL, GLOVE_FRAME_ID
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics
from reforce_msgs_py.validation import NS_PER_S, ns_to_sec_nanosec, stamp_to_ns

POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
INT32_ARRAY_TYPE = "std_msgs/msg/Int32MultiArray"
N_SKELETON_NODES = 25
"""Nodes of the Manus skeleton (glove_skeleton.MANUS_NODE_NAMES)."""


@dataclass(frozen=True)
class HumanBag:
    """The streams of a human bag: ``skeleton_ns`` [N] record times (ns), ``skeleton_stamp_ns`` [N] header
    stamps (ns), ``skeleton_m`` [N, 25, 3] m; ``fsr_ns`` [M] record times (ns), ``fsr_counts`` [M, F] int."""

    skeleton_ns: np.ndarray
    skeleton_stamp_ns: np.ndarray
    skeleton_m: np.ndarray
    fsr_ns: np.ndarray
    fsr_counts: np.ndarray

    @property
    def start_ns(self) -> int:
        """Record time of the bag's first message (ns)."""
        return int(min(self.skeleton_ns[0], self.fsr_ns[0]))

    @property
    def duration_s(self) -> float:
        return (max(self.skeleton_ns[-1], self.fsr_ns[-1]) - self.start_ns) / NS_PER_S


def _pose_array(positions: np.ndarray, ns: int, frame_id: str):
    types = TYPESTORE.types
    sec, nanosec = ns_to_sec_nanosec(ns)
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                          frame_id=frame_id)
    poses = [types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)) for p in positions]
    return types[POSE_ARRAY_TYPE](header=header, poses=poses)


def _counts_array(counts: np.ndarray):
    types = TYPESTORE.types
    n = int(counts.size)
    layout = types["std_msgs/msg/MultiArrayLayout"](
        dim=[types["std_msgs/msg/MultiArrayDimension"](label=FSR_COUNTS_DIM_LABEL, size=n, stride=n)], data_offset=0)
    return types[INT32_ARRAY_TYPE](layout=layout, data=np.asarray(counts, dtype=np.int32))


def _check_times(name: str, ns: np.ndarray, n: int) -> np.ndarray:
    ns = np.asarray(ns, dtype=np.int64)
    if ns.shape != (n,) or n == 0:
        raise ValueError(f"{name} must be [{n}] ns with at least one sample, got shape {list(ns.shape)}")
    if np.any(ns < 0) or np.any(np.diff(ns) <= 0):
        raise ValueError(f"{name} must be non-negative and strictly increasing (ns)")
    return ns


def write_human_bag(path, skeleton_ns, skeleton_m, fsr_ns, fsr_counts, spec: HandSpec, *,
                    storage: str = "mcap", topics: Topics = DEFAULT_TOPICS, frame_id: str = GLOVE_FRAME_ID) -> Path:
    """Write a human bag at the new directory ``path``; return it.

    ``skeleton_ns`` [N] int ns (record time and header stamp of each skeleton), ``skeleton_m``
    [N, 25, 3] m; ``fsr_ns`` [M] int ns, ``fsr_counts`` [M, F] integer counts (0..4095) in finger
    order. Raises FileExistsError for an existing path, ValueError for bad shapes, times or values;
    nothing is written unless every sample is valid.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if path.exists():
        raise FileExistsError(f"{path} exists; rosbag2 bags are written to a new directory")
    skeleton = np.asarray(skeleton_m, dtype=float)
    if skeleton.ndim != 3 or skeleton.shape[1:] != (N_SKELETON_NODES, 3):
        raise ValueError(f"skeleton_m must be [N, {N_SKELETON_NODES}, 3] m, got {list(skeleton.shape)}")
    if not np.all(np.isfinite(skeleton)):
        raise ValueError("skeleton_m holds NaN or infinite positions")
    counts = np.asarray(fsr_counts)
    if counts.ndim != 2 or counts.shape[1] != spec.n_fingers:
        raise ValueError(f"fsr_counts must be [M, {spec.n_fingers}] counts, got {list(counts.shape)}")
    if counts.size and (np.any(counts != np.rint(counts)) or counts.min() < 0 or counts.max() > 4095):
        raise ValueError("fsr_counts must be integer ADC counts in 0..4095")
    skeleton_ns = _check_times("skeleton_ns", skeleton_ns, skeleton.shape[0])
    fsr_ns = _check_times("fsr_ns", fsr_ns, counts.shape[0])

    records = [(int(ns), 0, _pose_array(p, int(ns), frame_id)) for ns, p in zip(skeleton_ns, skeleton)]
    records += [(int(ns), 1, _counts_array(c)) for ns, c in zip(fsr_ns, counts.astype(np.int32))]
    records.sort(key=lambda r: (r[0], r[1]))
    with Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage]) as writer:
        connections = (
            writer.add_connection(topics.glove_skeleton, POSE_ARRAY_TYPE, typestore=TYPESTORE,
                                  offered_qos_profiles=[SENSOR_OFFERED_QOS]),
            writer.add_connection(topics.human_fsr_counts, INT32_ARRAY_TYPE, typestore=TYPESTORE,
                                  offered_qos_profiles=[SENSOR_OFFERED_QOS]),
        )
        types = (POSE_ARRAY_TYPE, INT32_ARRAY_TYPE)
        for ns, kind, msg in records:
            writer.write(connections[kind], ns, TYPESTORE.serialize_cdr(msg, types[kind]))
    return path


def read_human_bag(path, spec: HandSpec, *, topics: Topics = DEFAULT_TOPICS) -> HumanBag:
    """Read a human bag (``write_human_bag``'s or a live recording); raises BagError naming what is wrong
    (missing path or topic, wrong type, a skeleton of other than 25 nodes, counts of the wrong size)."""
    sk_ns, sk_stamp, sk_pos, f_ns, f_counts = [], [], [], [], []
    for kind, log_ns, time_ns, value in iter_human_bag(path, spec, topics=topics):
        if kind == SKELETON:
            sk_ns.append(log_ns)
            sk_stamp.append(time_ns)
            sk_pos.append(value)
        else:
            f_ns.append(log_ns)
            f_counts.append(value)
    return HumanBag(np.array(sk_ns, dtype=np.int64), np.array(sk_stamp, dtype=np.int64),
                    np.stack(sk_pos), np.array(f_ns, dtype=np.int64), np.stack(f_counts))


def iter_human_bag(path, spec: HandSpec, *, topics: Topics = DEFAULT_TOPICS):
    """A human bag's messages one at a time in record order, read as they are asked for: (``SKELETON``,
    record time ns, header stamp ns, [25, 3] m) or (``FSR``, record time ns, record time ns, [F] int counts).
    The same errors as ``read_human_bag`` (a bag without skeletons or FSR counts once it is read through)."""
    path = Path(path)
    found = bag_topics(path)
    wanted = ((topics.glove_skeleton, POSE_ARRAY_TYPE), (topics.human_fsr_counts, INT32_ARRAY_TYPE))
    for topic, msgtype in wanted:
        if topic not in found:
            raise BagError(f"bag {path} lacks topic {topic}; it has: {', '.join(sorted(found)) or 'none'}")
        if found[topic] != msgtype:
            raise BagError(f"bag {path}: {topic} holds {found[topic]}, expected {msgtype}")
    counts = {SKELETON: 0, FSR: 0}
    for item in iter_bag_messages(path, [t for t, _ in wanted]):
        if item.topic == topics.glove_skeleton:
            poses = item.msg.poses
            if len(poses) != N_SKELETON_NODES:
                raise BagError(f"bag {path}: skeleton at {item.timestamp_ns} ns has {len(poses)} poses, "
                               f"expected {N_SKELETON_NODES}")
            counts[SKELETON] += 1
            yield SKELETON, item.timestamp_ns, stamp_to_ns(item.msg.header.stamp), \
                np.array([(p.position.x, p.position.y, p.position.z) for p in poses], dtype=float)
        else:
            data = np.asarray(item.msg.data)
            if data.shape != (spec.n_fingers,):
                raise BagError(f"bag {path}: FSR counts at {item.timestamp_ns} ns have {data.size} values, "
                               f"hand {spec.name} has {spec.n_fingers} fingers")
            counts[FSR] += 1
            yield FSR, item.timestamp_ns, item.timestamp_ns, data.astype(np.int64)
    if not counts[SKELETON] or not counts[FSR]:
        raise BagError(f"bag {path} has no {'skeleton' if not counts[SKELETON] else 'FSR'} messages")


SKELETON, FSR = 0, 1
"""Event kinds of ``HumanBagSchedule``."""


class HumanBagSchedule:
    """Plays a ``HumanBag`` against any clock: which messages are due, in record order.

    ``start(now_ns)`` makes the bag's first message due at ``now_ns``; ``due(now_ns)`` returns the
    events (kind, index into the bag's arrays, the time it was due on the caller's clock, ns)
    whose time has come since the last call, and ``next_due_ns()`` when the next one is (None when
    finished). With ``loop`` the bag starts over one median message gap after its last message.
    """

    def __init__(self, bag: HumanBag, loop: bool = False):
        self.bag = bag
        self.loop = loop
        start = bag.start_ns
        events = [(int(ns) - start, SKELETON, k) for k, ns in enumerate(bag.skeleton_ns)]
        events += [(int(ns) - start, FSR, k) for k, ns in enumerate(bag.fsr_ns)]
        events.sort()
        self.offsets_ns = np.array([e[0] for e in events], dtype=np.int64)
        self.kinds = np.array([e[1] for e in events], dtype=np.int8)
        self.indices = np.array([e[2] for e in events], dtype=np.int64)
        gaps = np.diff(self.offsets_ns)
        positive = gaps[gaps > 0]
        self.loop_gap_ns = int(np.median(positive)) if positive.size else 10_000_000
        self.t0_ns: int | None = None
        self.position = 0
        self.plays = 0

    def __len__(self) -> int:
        return int(self.offsets_ns.size)

    def start(self, now_ns: int) -> None:
        self.t0_ns, self.position = int(now_ns), 0
        self.plays += 1

    @property
    def playing(self) -> bool:
        return self.t0_ns is not None and self.position < len(self)

    def next_due_ns(self) -> int | None:
        if not self.playing:
            return None
        return self.t0_ns + int(self.offsets_ns[self.position])

    def due(self, now_ns: int) -> list[tuple[int, int, int]]:
        out = []
        while self.playing and self.t0_ns + int(self.offsets_ns[self.position]) <= now_ns:
            k = self.position
            out.append((int(self.kinds[k]), int(self.indices[k]), self.t0_ns + int(self.offsets_ns[k])))
            self.position += 1
            if self.position >= len(self) and self.loop:
                self.t0_ns += int(self.offsets_ns[-1]) + self.loop_gap_ns
                self.position = 0
                self.plays += 1
        return out
