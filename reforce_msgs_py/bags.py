"""rosbag2 helpers for reference tracks (q*, F*), pure Python via ``rosbags``.

No ROS install is needed: messages are built and read with the
``Stores.ROS2_JAZZY`` typestore and checked by ``reforce_msgs_py.validation``,
so joint states are mapped by name exactly as on a live topic.

Time: Float32MultiArray has no header, so both topics are timed by their
record (log) timestamps (ns). ``write_reference_bag`` records sample t at
``start_ns + round(t * 1e9)`` and stamps the JointState header with the same
time, so a tool that aligns by header and one that aligns by log time agree.
``start_ns`` defaults to the wall clock when the bag is written (a real
epoch time, as a live recording has), never 1970.
"""
from __future__ import annotations

import shutil
import time
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from reforce_core.bags.align import TopicStream
from reforce_core.hand.spec import HandSpec
from reforce_msgs_py import topics as topic_names
from reforce_msgs_py.cdr_fast import ForceArrayReader, ForceArrayWriter, JointStateReader, JointStateWriter
from reforce_msgs_py.errors import NON_FINITE, WRONG_SIZE, BagError, MessageRejected
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics
from reforce_msgs_py.validation import (
    FORCE_ARRAY_TYPE,
    JOINT_STATE_TYPE,
    NS_PER_S,
    check_force_vector,
    check_joint_vector,
    force_layout,
    force_msg_to_array,
    joint_state_to_array,
    ns_to_sec_nanosec,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""The message definitions bags are written and read with (ROS 2 Jazzy)."""

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
"""Storage names accepted by ``write_reference_bag`` (mcap is Jazzy's default)."""

BAG_VERSION = 9
"""rosbag2 metadata version written (Jazzy's)."""

_ZERO = QosTime(sec=0, nsec=0)
# Mirrors qos.sensor_qos() (depth qos.SENSOR_DEPTH) without importing rclpy; a test checks they agree.
SENSOR_OFFERED_QOS = Qos(
    history=QosHistory.KEEP_LAST, depth=5, reliability=QosReliability.BEST_EFFORT,
    durability=QosDurability.VOLATILE, deadline=_ZERO, lifespan=_ZERO,
    liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_ZERO,
    avoid_ros_namespace_conventions=False,
)
"""QoS recorded for reference topics, so ``ros2 bag play`` replays them as ``qos.sensor_qos()`` publishes."""
# Mirrors qos.command_publisher_qos(): reliable, keep last 1 (a test checks they agree).
COMMAND_OFFERED_QOS = Qos(
    history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
    durability=QosDurability.VOLATILE, deadline=_ZERO, lifespan=_ZERO,
    liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_ZERO,
    avoid_ros_namespace_conventions=False,
)
"""QoS recorded for command topics, so ``ros2 bag play`` replays them as ``qos.command_publisher_qos()``."""

POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
INT_ARRAY_TYPE = "std_msgs/msg/Int32MultiArray"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"

TOPIC_TYPES: dict[str, str] = {
    topic_names.GLOVE_SKELETON: POSE_ARRAY_TYPE,
    topic_names.HUMAN_HAND_KEYPOINTS: POSE_ARRAY_TYPE,
    topic_names.HUMAN_WRIST_POSE: POSE_STAMPED_TYPE,
    topic_names.HUMAN_FSR_COUNTS: INT_ARRAY_TYPE,
    topic_names.HUMAN_FINGERTIP_FORCE: FORCE_ARRAY_TYPE,
    topic_names.REFERENCE_JOINT_STATES: JOINT_STATE_TYPE,
    topic_names.REFERENCE_FINGERTIP_FORCE: FORCE_ARRAY_TYPE,
    topic_names.XHAND_JOINT_STATES: JOINT_STATE_TYPE,
    topic_names.XHAND_FINGERTIP_FORCE: FORCE_ARRAY_TYPE,
    topic_names.XHAND_JOINT_COMMAND: JOINT_STATE_TYPE,
    topic_names.XARM_WRIST_TARGET: POSE_STAMPED_TYPE,
    topic_names.CLOCK: CLOCK_TYPE,
}
"""Message type of every default topic of the wire contract."""

COMMAND_TOPICS = (topic_names.XHAND_JOINT_COMMAND, topic_names.XARM_WRIST_TARGET)
"""Topics published with the command profile (reliable, keep last 1); every other one is a sensor stream."""

RECORD_TOPICS: tuple[str, ...] = (
    topic_names.GLOVE_SKELETON, topic_names.HUMAN_HAND_KEYPOINTS, topic_names.HUMAN_WRIST_POSE,
    topic_names.HUMAN_FSR_COUNTS, topic_names.HUMAN_FINGERTIP_FORCE,
    topic_names.REFERENCE_JOINT_STATES, topic_names.REFERENCE_FINGERTIP_FORCE,
    topic_names.XHAND_JOINT_STATES, topic_names.XHAND_FINGERTIP_FORCE, topic_names.XHAND_JOINT_COMMAND,
    topic_names.XARM_WRIST_TARGET,
)
"""What ``reforce record`` records by default: the human, reference, robot and command topics."""


class BagMessage(NamedTuple):
    """One deserialized bag message (a rosbags message object, not an rclpy one)."""

    topic: str
    msgtype: str
    timestamp_ns: int
    msg: object


@dataclass(frozen=True)
class ReferenceTrack:
    """A reference sampled at the joint-state times.

    ``times_s`` [T] s since ``start_ns`` (the record time of the bag's first
    message, ns since the epoch), ``q_ref`` [T, J] rad in HandSpec joint
    order, ``force_ref`` [T, F] N in finger order.
    """

    times_s: np.ndarray
    q_ref: np.ndarray
    force_ref: np.ndarray
    start_ns: int = 0

    def __post_init__(self):
        t = self.times_s
        if t.ndim != 1 or len(t) == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise ValueError("times_s must be a non-empty, finite, non-decreasing 1-D array (s)")
        for label in ("q_ref", "force_ref"):
            arr = getattr(self, label)
            if arr.ndim != 2 or arr.shape[0] != len(t):
                raise ValueError(f"{label} must be [T, n] with T = {len(t)}, got shape {arr.shape}")

    @property
    def times_ns(self) -> np.ndarray:
        """Record times as int64 nanoseconds since the epoch (exact for bags read by ``read_reference_bag``)."""
        return int(self.start_ns) + np.round(self.times_s * NS_PER_S).astype(np.int64)


# ---------------------------------------------------------------- writing
def _joint_state(q: np.ndarray, spec: HandSpec, ns: int):
    types = TYPESTORE.types
    sec, nanosec = ns_to_sec_nanosec(ns)
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="")
    empty = np.zeros(0, dtype=np.float64)
    return types[JOINT_STATE_TYPE](header=header, name=list(spec.joint_names), position=q, velocity=empty, effort=empty)


def _force_array(f: np.ndarray, spec: HandSpec):
    types = TYPESTORE.types
    label, size, stride = force_layout(spec)
    layout = types["std_msgs/msg/MultiArrayLayout"](
        dim=[types["std_msgs/msg/MultiArrayDimension"](label=label, size=size, stride=stride)], data_offset=0)
    return types[FORCE_ARRAY_TYPE](layout=layout, data=f.astype(np.float32))


def seconds_to_ns(times_s) -> np.ndarray:
    """Times in s as int64 ns, rounded to the nearest nanosecond."""
    return np.round(np.asarray(times_s, dtype=np.float64) * NS_PER_S).astype(np.int64)


def default_start_ns() -> int:
    """The start time of a bag written now: the wall clock, ns since the epoch."""
    return time.time_ns()


def write_reference_bag(path, times_s, q_ref, force_ref, spec: HandSpec, *, storage: str = "mcap",
                        topics: Topics = DEFAULT_TOPICS, start_ns: int | None = None) -> Path:
    """Write a reference track as a new rosbag2 directory at ``path``; return the path.

    ``times_s`` [T] s since ``start_ns``, >= 0 and strictly increasing at ns
    resolution; ``q_ref`` [T, J] rad in ``spec.joint_names`` order;
    ``force_ref`` [T, F] N in finger order. Writes a JointState on
    ``topics.reference_joint_states`` and a Float32MultiArray on
    ``topics.reference_fingertip_force`` per sample, both recorded at
    ``start_ns + round(t * 1e9)`` ns, the JointState's header stamped with
    that time. ``start_ns``: ns since the epoch (default: now, the wall
    clock). ``storage``: "mcap" or "sqlite3".
    Raises ``FileExistsError`` if ``path`` exists, ``MessageRejected`` for a
    non-finite or wrongly sized sample, ``ValueError`` for bad times. Nothing
    is written unless every sample is valid.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if path.exists():
        raise FileExistsError(f"{path} exists; rosbag2 bags are written to a new directory")
    if topics.reference_joint_states == topics.reference_fingertip_force:
        raise ValueError("reference joint and force topics must differ")
    times = np.asarray(times_s, dtype=np.float64)
    if times.ndim != 1 or len(times) == 0 or not np.all(np.isfinite(times)) or np.any(times < 0):
        raise ValueError("times_s must be a non-empty 1-D array of finite times >= 0 s")
    start_ns = default_start_ns() if start_ns is None else int(start_ns)
    if start_ns < 0:
        raise ValueError(f"start_ns must be >= 0 ns since the epoch, got {start_ns}")
    stamps_ns = start_ns + seconds_to_ns(times)
    if np.any(np.diff(stamps_ns) <= 0):
        raise ValueError("times_s must be strictly increasing (at nanosecond resolution)")
    q_ref = np.asarray(q_ref, dtype=np.float64)
    force_ref = np.asarray(force_ref, dtype=np.float64)
    for label, arr in (("q_ref", q_ref), ("force_ref", force_ref)):
        if arr.ndim != 2 or arr.shape[0] != len(times):
            raise ValueError(f"{label} must be [T, n] with T = {len(times)} samples, got shape {arr.shape}")

    records = []
    for k, ns in enumerate(stamps_ns.tolist()):
        q = check_joint_vector(q_ref[k], spec, f"q_ref[{k}]")
        f = check_force_vector(force_ref[k], spec)
        records.append((ns, _joint_state(q, spec, ns), _force_array(f, spec)))

    with Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage]) as writer:
        joints = writer.add_connection(topics.reference_joint_states, JOINT_STATE_TYPE, typestore=TYPESTORE,
                                       offered_qos_profiles=[SENSOR_OFFERED_QOS])
        forces = writer.add_connection(topics.reference_fingertip_force, FORCE_ARRAY_TYPE, typestore=TYPESTORE,
                                       offered_qos_profiles=[SENSOR_OFFERED_QOS])
        for ns, joint_msg, force_msg in records:
            writer.write(joints, ns, TYPESTORE.serialize_cdr(joint_msg, JOINT_STATE_TYPE))
            writer.write(forces, ns, TYPESTORE.serialize_cdr(force_msg, FORCE_ARRAY_TYPE))
    return path


# ------------------------------------------------------- streaming writer
def offered_qos_for(topic: str) -> Qos:
    """The QoS the contract's publisher of ``topic`` offers (command profile or sensor profile)."""
    return COMMAND_OFFERED_QOS if topic in COMMAND_TOPICS else SENSOR_OFFERED_QOS


def parse_topic_spec(text: str) -> tuple[str, str]:
    """``"/name"`` (a contract topic: its type is known) or ``"/name:pkg/msg/Type"`` -> (topic, msgtype)."""
    name, _, msgtype = text.partition(":")
    name = name.strip()
    msgtype = msgtype.strip() or TOPIC_TYPES.get(name, "")
    if not msgtype:
        raise ValueError(f"topic {name!r} is not in the wire contract; give its type as {name}:pkg/msg/Type")
    if msgtype not in TYPESTORE.types:
        raise ValueError(f"topic {name}: unknown message type {msgtype!r} (not a ROS 2 Jazzy type)")
    return name, msgtype


class BagRecorder:
    """A rosbag2 bag written message by message (``reforce record``, offline translation).

    ``topics``: {topic: message type}. Each message is written at its log
    time (ns since the epoch) as CDR bytes (``write_raw``, e.g. from an rclpy
    raw subscription) or as a rosbags message (``write_message``). The bag is
    a rosbag2 version 9 directory (Jazzy's ``ros2 bag info`` / ``play`` read
    it; metadata.yaml is written on ``close``). Per topic it counts messages
    and keeps the first and last log time. Refuses an existing ``path``.
    """

    def __init__(self, path, topics: dict[str, str], *, storage: str = "mcap",
                 offered_qos: dict[str, Qos] | None = None):
        self.path = Path(path)
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists; rosbag2 bags are written to a new directory")
        if not topics:
            raise ValueError("a bag needs at least one topic")
        for topic, msgtype in topics.items():
            if msgtype not in TYPESTORE.types:
                raise ValueError(f"topic {topic}: unknown message type {msgtype!r}")
        self.storage = storage
        self.topics = dict(topics)
        self.counts = {topic: 0 for topic in topics}
        self.first_ns: dict[str, int] = {}
        self.last_ns: dict[str, int] = {}
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self._writer.open()
        qos = offered_qos or {}
        self._connections = {
            topic: self._writer.add_connection(topic, msgtype, typestore=TYPESTORE,
                                               offered_qos_profiles=[qos.get(topic, offered_qos_for(topic))])
            for topic, msgtype in topics.items()}
        self.closed = False

    def write_raw(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write CDR-serialized ``data`` on ``topic`` at ``timestamp_ns`` (ns since the epoch)."""
        if self.closed:
            raise ValueError(f"bag {self.path} is closed")
        timestamp_ns = int(timestamp_ns)
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1
        self.first_ns.setdefault(topic, timestamp_ns)
        self.last_ns[topic] = timestamp_ns

    def write_message(self, topic: str, timestamp_ns: int, msg) -> None:
        """Serialize a rosbags message of the topic's type and write it."""
        self.write_raw(topic, timestamp_ns, TYPESTORE.serialize_cdr(msg, self.topics[topic]))

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def close(self) -> None:
        """Finish the bag (mcap footer or sqlite3 commit, then metadata.yaml); idempotent."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self) -> "BagRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def joint_state_message(q: np.ndarray, spec: HandSpec, stamp_ns: int):
    """A rosbags JointState of ``q`` [J] rad in ``spec.joint_names`` order, header stamped ``stamp_ns``."""
    return _joint_state(check_joint_vector(q, spec, "position"), spec, stamp_ns)


def force_message(f: np.ndarray, spec: HandSpec):
    """A rosbags Float32MultiArray of fingertip forces ``f`` [F] N in finger order."""
    return _force_array(check_force_vector(f, spec), spec)


# ---------------------------------------------------------------- reading
def _check_path(path: Path) -> None:
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if not path.is_dir():
        raise BagError(f"{path} is not a rosbag2 directory (expected a folder with metadata.yaml)")


def bag_topics(path) -> dict[str, str]:
    """Topic name -> message type of every connection in the bag at ``path``."""
    path = Path(path)
    _check_path(path)
    try:
        with Reader(path) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except Exception as err:  # rosbags raises several types for unreadable bags
        raise BagError(f"cannot open bag {path}: {type(err).__name__}: {err}") from err


def iter_bag_messages(path, topics: Iterable[str] | None = None, raw: bool = False) -> Iterator[BagMessage]:
    """Deserialized messages on ``topics`` (None: all) in record order (``raw``: their CDR bytes instead).

    Raises ``BagError`` for a missing or unreadable bag, a requested topic the
    bag lacks, or data that fails to decode.
    """
    path = Path(path)
    _check_path(path)
    if isinstance(topics, str):
        topics = [topics]
    wanted = None if topics is None else set(topics)
    try:
        with Reader(path) as reader:
            available = {c.topic for c in reader.connections}
            if wanted is not None and not wanted <= available:
                missing = ", ".join(sorted(wanted - available))
                raise BagError(f"bag {path} lacks topics {missing}; it has: {', '.join(sorted(available)) or 'none'}")
            connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for connection, timestamp, data in reader.messages(connections=connections):
                msg = data if raw else TYPESTORE.deserialize_cdr(data, connection.msgtype)
                yield BagMessage(connection.topic, connection.msgtype, int(timestamp), msg)
    except BagError:
        raise
    except Exception as err:  # corrupt storage surfaces as ReaderError, sqlite3, struct or decode errors
        raise BagError(f"cannot read bag {path}: {type(err).__name__}: {err}") from err


class _GrowingRows:
    """[N, width] float64 rows appended one by one into a buffer that doubles (no per-row objects kept)."""

    def __init__(self, width: int, capacity: int = 1024):
        self._data = np.empty((capacity, width))
        self._n = 0

    def append(self, row) -> None:
        if self._n == len(self._data):
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
        self._data[self._n] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __bool__(self) -> bool:
        return self._n > 0

    def array(self) -> np.ndarray:
        return self._data[:self._n].copy()


def _rejected(path: Path, topic: str, index: int, ns: int, err: MessageRejected) -> BagError:
    return BagError(f"bag {path}: message {index} on {topic} at {ns} ns rejected: {err}", reason=err.reason)


def _check_reference_topics(path: Path, joint_topic: str, force_topic: str) -> None:
    found = bag_topics(path)
    for topic, msgtype in ((joint_topic, JOINT_STATE_TYPE), (force_topic, FORCE_ARRAY_TYPE)):
        if topic not in found:
            raise BagError(f"bag {path} lacks topic {topic}; it has: {', '.join(sorted(found)) or 'none'}")
        if found[topic] != msgtype:
            raise BagError(f"bag {path}: {topic} holds {found[topic]}, expected {msgtype}")


class _ReferenceParser:
    """Reference messages (raw CDR) -> q [J] rad or F [F] N, through the fast CDR readers once their layout is learnt."""

    def __init__(self, path: Path, spec: HandSpec, joint_topic: str):
        self.path, self.joint_topic = path, joint_topic
        self.joints_fast, self.forces_fast = JointStateReader(spec), ForceArrayReader(spec)
        self.spec = spec

    def parse(self, item: BagMessage, index: int) -> tuple[bool, np.ndarray]:
        """(is a joint state, its value); ``index``: the message's place on its topic (for the error)."""
        is_joint = item.topic == self.joint_topic
        fast = self.joints_fast if is_joint else self.forces_fast
        parsed = fast.parse(item.msg)   # the CDR bytes: their name list / layout validated before
        if parsed is not None:
            return is_joint, parsed[1] if is_joint else parsed
        try:
            msg = TYPESTORE.deserialize_cdr(item.msg, item.msgtype)
        except Exception as err:   # CDR that does not decode
            raise BagError(f"cannot read bag {self.path}: {item.topic} message at {item.timestamp_ns} ns does not "
                           f"decode: {type(err).__name__}: {err}") from err
        try:
            value = joint_state_to_array(msg, self.spec) if is_joint else force_msg_to_array(msg, self.spec)
        except MessageRejected as err:
            raise _rejected(self.path, item.topic, index, item.timestamp_ns, err) from err
        fast.learn(item.msg, msg)
        return is_joint, value


def read_reference_bag(path, spec: HandSpec, *, topics: Topics = DEFAULT_TOPICS) -> ReferenceTrack:
    """Read the reference track written by ``write_reference_bag`` (or recorded live).

    Joint states (mapped by name) define the time base. Each sample's force is
    the latest force message recorded at or before it (zero-order hold, as a
    live subscriber would have it); joint states recorded before the first
    force message are left out. Raises ``BagError`` (with ``reason`` set for a
    rejected message) for a missing path, a corrupt bag, a missing topic or
    wrong message type, an empty topic, wrong sizes or unknown joint names.
    ``iter_reference_samples`` gives the same samples one by one.
    """
    path = Path(path)
    joint_topic, force_topic = topics.reference_joint_states, topics.reference_fingertip_force
    _check_reference_topics(path, joint_topic, force_topic)
    q_times, f_times = array("q"), array("q")
    q_rows, f_rows = _GrowingRows(spec.n_joints), _GrowingRows(spec.n_fingers)
    parser = _ReferenceParser(path, spec, joint_topic)
    for item in iter_bag_messages(path, (joint_topic, force_topic), raw=True):
        is_joint, value = parser.parse(item, len(q_rows) if item.topic == joint_topic else len(f_rows))
        (q_rows if is_joint else f_rows).append(value)
        (q_times if is_joint else f_times).append(item.timestamp_ns)
    for topic, rows in ((joint_topic, q_rows), (force_topic, f_rows)):
        if not rows:
            raise BagError(f"bag {path} has no messages on {topic}")

    q_times, f_times = np.frombuffer(q_times, dtype=np.int64), np.frombuffer(f_times, dtype=np.int64)
    q_order = np.argsort(q_times, kind="stable")
    f_order = np.argsort(f_times, kind="stable")
    q_ns, f_ns = q_times[q_order], f_times[f_order]
    q, f = q_rows.array()[q_order], f_rows.array()[f_order]

    held = np.searchsorted(f_ns, q_ns, side="right") - 1  # latest force at or before each joint state
    keep = held >= 0
    if not np.any(keep):
        raise BagError(f"bag {path}: every joint state on {joint_topic} precedes the first force on {force_topic}")
    start_ns = int(min(q_ns[0], f_ns[0]))
    return ReferenceTrack(times_s=(q_ns[keep] - start_ns) / NS_PER_S, q_ref=q[keep], force_ref=f[held[keep]],
                          start_ns=start_ns)


def iter_reference_samples(path, spec: HandSpec, *, topics: Topics = DEFAULT_TOPICS) \
        -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """``read_reference_bag``'s samples one at a time, reading the bag as they are asked for (memory: one
    message, not the bag): (log time ns since the epoch, q* [J] rad, F* [F] N, the latest force at or
    before that time). The bag's messages must come in time order (rosbags reads both storages so);
    the same errors as ``read_reference_bag``, plus one for a message out of time order."""
    path = Path(path)
    joint_topic, force_topic = topics.reference_joint_states, topics.reference_fingertip_force
    _check_reference_topics(path, joint_topic, force_topic)
    parser = _ReferenceParser(path, spec, joint_topic)
    counts = {joint_topic: 0, force_topic: 0}
    force: np.ndarray | None = None
    pending: list[np.ndarray] = []   # joint states at time pending_ns (a force at the same time counts before them)
    pending_ns = None
    kept = 0
    for item in iter_bag_messages(path, (joint_topic, force_topic), raw=True):
        ns = item.timestamp_ns
        if pending_ns is not None and ns < pending_ns:
            raise BagError(f"bag {path}: {item.topic} message at {ns} ns comes after one at {pending_ns} ns "
                           f"(not in time order)")
        if pending and ns > pending_ns:
            if force is not None:
                for q in pending:
                    kept += 1
                    yield pending_ns, q, force
            pending = []
        pending_ns = ns
        is_joint, value = parser.parse(item, counts[item.topic])
        counts[item.topic] += 1
        if is_joint:
            pending.append(value)
        else:
            force = value
    if force is not None:
        for q in pending:
            kept += 1
            yield pending_ns, q, force
    for topic, count in counts.items():
        if not count:
            raise BagError(f"bag {path} has no messages on {topic}")
    if not kept:
        raise BagError(f"bag {path}: every joint state on {joint_topic} precedes the first force on {force_topic}")


# ------------------------------------------------------- robot bags (q, F, q_cmd, reference)
ROBOT_ROLES: dict[str, tuple[str, str]] = {
    "q_obs": ("xhand_joint_states", JOINT_STATE_TYPE),
    "force": ("xhand_fingertip_force", FORCE_ARRAY_TYPE),
    "q_cmd": ("xhand_joint_command", JOINT_STATE_TYPE),
    "q_ref": ("reference_joint_states", JOINT_STATE_TYPE),
    "force_ref": ("reference_fingertip_force", FORCE_ARRAY_TYPE),
}
"""Role -> (``Topics`` field, message type) of the streams a robot bag holds."""
REQUIRED_ROBOT_ROLES = ("q_obs", "force", "q_cmd")
HAND_MISMATCH_REASONS = frozenset({"unknown_joint", "missing_joint", "duplicate_joint", "wrong_size"})
"""Rejections that mean another hand (joint names, finger count): fatal for a whole bag, not a drop."""


def write_robot_bag(path, times_s, q_obs, q_cmd, force, spec: HandSpec, *, q_ref=None, force_ref=None,
                    storage: str = "mcap", topics: Topics = DEFAULT_TOPICS, start_ns: int | None = None,
                    command_delay_s: float = 0.002) -> Path:
    """Write a robot run as a new rosbag2 bag: per step k at ``start_ns + round(t_k * 1e9)`` the measured
    joints ``q_obs`` [T, J] rad (JointState stamped t_k), forces ``force`` [T, F] N and, when given, the
    reference ``q_ref`` / ``force_ref``; the command ``q_cmd`` [T, J] rad ``command_delay_s`` later
    (the controller's answer to that reading, stamped with its own time). Header stamps equal log times.
    ``RobotBagWriter`` writes the same bag chunk by chunk.
    """
    path = Path(path)
    roles = [role for role, arr in (("q_ref", q_ref), ("force_ref", force_ref)) if arr is not None]
    writer = RobotBagWriter(path, spec, reference_roles=roles, storage=storage, topics=topics, start_ns=start_ns,
                            command_delay_s=command_delay_s)
    try:
        writer.write(times_s, q_obs, q_cmd, force, q_ref=q_ref, force_ref=force_ref)
    except BaseException:
        writer.close()
        shutil.rmtree(path, ignore_errors=True)   # checked before writing: the bag is empty, nothing is lost
        raise
    writer.close()
    return path


class RobotBagWriter:
    """A robot bag (``write_robot_bag``'s layout) written chunk by chunk: memory is one chunk, not the run.

    ``reference_roles``: which of "q_ref", "force_ref" every chunk carries. ``write`` takes each chunk's
    times (s since ``start_ns``, increasing across chunks by more than ``command_delay_s``) and arrays;
    the bag is finished on ``close`` (or leaving the ``with`` block). Refuses an existing ``path``.
    """

    def __init__(self, path, spec: HandSpec, *, reference_roles=("q_ref", "force_ref"), storage: str = "mcap",
                 topics: Topics = DEFAULT_TOPICS, start_ns: int | None = None, command_delay_s: float = 0.002):
        self.path, self.spec = Path(path), spec
        unknown = set(reference_roles) - {"q_ref", "force_ref"}
        if unknown:
            raise ValueError(f"reference_roles are q_ref and force_ref, got {sorted(unknown)}")
        self.roles = ("q_obs", "q_cmd", "force", *[r for r in ("q_ref", "force_ref") if r in reference_roles])
        self.start_ns = default_start_ns() if start_ns is None else int(start_ns)
        if self.start_ns < 0:
            raise ValueError(f"start_ns must be >= 0 ns since the epoch, got {self.start_ns}")
        self.delay_ns = int(round(command_delay_s * NS_PER_S))
        if self.delay_ns < 0:
            raise ValueError("command_delay_s must be >= 0 s")
        self.names = {role: getattr(topics, ROBOT_ROLES[role][0]) for role in self.roles}
        self._order = [role for role in ("q_obs", "force", "q_ref", "force_ref") if role in self.roles]
        self._writers: dict | None = None
        self._last_ns: int | None = None
        self.steps = 0
        self._bag = BagRecorder(self.path, {self.names[role]: ROBOT_ROLES[role][1] for role in self.roles},
                                storage=storage)

    def _serializers(self, arrays: dict, first_ns: int) -> dict:
        writers = {}
        for role, arr in arrays.items():
            if ROBOT_ROLES[role][1] == JOINT_STATE_TYPE:
                template = joint_state_message(arr[0], self.spec, first_ns)
                writers[role] = JointStateWriter(TYPESTORE.serialize_cdr(template, JOINT_STATE_TYPE)).serialize
            else:
                template = force_message(arr[0], self.spec)
                force_writer = ForceArrayWriter(TYPESTORE.serialize_cdr(template, FORCE_ARRAY_TYPE)).serialize
                writers[role] = lambda ns, f, w=force_writer: w(f)
        return writers

    def write(self, times_s, q_obs, q_cmd, force, *, q_ref=None, force_ref=None) -> None:
        """Write k steps: times_s [k] s since ``start_ns``; q_obs, q_cmd [k, J] rad; force [k, F] N; the
        reference roles named at construction ([k, J] rad / [k, F] N). Checked whole before any is written."""
        spec = self.spec
        times = np.asarray(times_s, dtype=np.float64)
        if times.ndim != 1 or len(times) == 0 or not np.all(np.isfinite(times)) or np.any(times < 0):
            raise ValueError("times_s must be a non-empty 1-D array of finite times >= 0 s")
        stamps = self.start_ns + seconds_to_ns(times)
        steps = stamps if self._last_ns is None else np.concatenate([[self._last_ns], stamps])
        if np.any(np.diff(steps) <= self.delay_ns):
            raise ValueError("times_s must increase by more than command_delay_s at every step")
        given = {"q_obs": q_obs, "q_cmd": q_cmd, "force": force, "q_ref": q_ref, "force_ref": force_ref}
        for role in ("q_ref", "force_ref"):
            if (given[role] is not None) != (role in self.roles):
                raise ValueError(f"{role} must be given exactly when it is one of the bag's reference roles")
        arrays = {role: np.asarray(given[role], dtype=np.float64) for role in self.roles}
        for label, arr in arrays.items():
            if arr.ndim != 2 or arr.shape[0] != len(times):
                raise ValueError(f"{label} must be [T, n] with T = {len(times)} samples, got shape {arr.shape}")
        for role, arr in arrays.items():   # the contract's checks, on whole arrays at once
            width = spec.n_joints if ROBOT_ROLES[role][1] == JOINT_STATE_TYPE else spec.n_fingers
            if arr.shape[1] != width:
                raise MessageRejected(WRONG_SIZE, f"{role} has {arr.shape[1]} columns, hand {spec.name} needs {width}")
            with np.errstate(over="ignore"):
                finite = np.isfinite(arr if width == spec.n_joints else arr.astype(np.float32))
            if not finite.all():
                row = int(np.flatnonzero(~finite.all(axis=1))[0])
                raise MessageRejected(NON_FINITE, f"{role}[{self.steps + row}] is not finite")
        if self._writers is None:
            self._writers = self._serializers(arrays, int(stamps[0]))
        writers, names, bag = self._writers, self.names, self._bag
        for k, ns in enumerate(stamps.tolist()):
            for role in self._order:
                bag.write_raw(names[role], ns, writers[role](ns, arrays[role][k]))
            command_ns = ns + self.delay_ns
            bag.write_raw(names["q_cmd"], command_ns, writers["q_cmd"](command_ns, arrays["q_cmd"][k]))
        self._last_ns = int(stamps[-1])
        self.steps += len(times)

    def close(self) -> None:
        """Finish the bag (idempotent)."""
        self._bag.close()

    def __enter__(self) -> "RobotBagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_robot_streams(path, spec: HandSpec, *, topics: Topics = DEFAULT_TOPICS,
                       roles: Iterable[str] = tuple(ROBOT_ROLES), required: Iterable[str] = REQUIRED_ROBOT_ROLES,
                       marker_topic: str | None = None) -> tuple[dict[str, TopicStream], np.ndarray | None]:
    """Read a robot bag's streams (role -> ``reforce_core.bags.align.TopicStream``) and, with ``marker_topic``, its markers' log times.

    Joint states are mapped by name and timed by their header stamps (log time when a bag's stamps
    are zero); forces by log time (Float32MultiArray has no header). A message that breaks the
    contract is dropped and counted, except one of another hand (joint names, finger count).
    Raises ``BagError`` with one line naming the bag and topic for: a missing or unreadable
    (truncated, corrupt) bag, an empty bag, a required topic that is missing or empty, a topic of
    the wrong or an unknown message type, joint names or sizes of another hand.
    """
    path = Path(path)
    _check_path(path)
    roles = tuple(roles)
    required = tuple(required)
    wanted = {getattr(topics, ROBOT_ROLES[role][0]): role for role in roles}
    try:
        reader = Reader(path)
        reader.open()
    except Exception as err:
        raise BagError(f"cannot open bag {path} (corrupt or truncated?): {type(err).__name__}: {err}") from err
    widths = {role: spec.n_joints if ROBOT_ROLES[role][1] == JOINT_STATE_TYPE else spec.n_fingers
              for role in wanted.values()}
    rows = {role: _GrowingRows(widths[role]) for role in wanted.values()}
    stamps = {role: array("q") for role in wanted.values()}
    logs = {role: array("q") for role in wanted.values()}
    dropped: dict[str, dict] = {role: {} for role in wanted.values()}
    markers: list[int] = []
    current = "the bag"
    try:
        if reader.message_count == 0:
            raise BagError(f"bag {path} is empty (no messages)")
        found = {c.topic: c.msgtype for c in reader.connections}
        for topic, role in wanted.items():
            expected = ROBOT_ROLES[role][1]
            if topic not in found:
                if role in required:
                    raise BagError(f"bag {path} lacks the required topic {topic} ({role}); it has: "
                                   f"{', '.join(sorted(found)) or 'none'}")
                continue
            if found[topic] not in TYPESTORE.types:
                raise BagError(f"bag {path}: {topic} has the unknown message type {found[topic]}")
            if found[topic] != expected:
                raise BagError(f"bag {path}: {topic} holds {found[topic]}, expected {expected}")
        if marker_topic is not None and marker_topic not in found:
            raise BagError(f"bag {path} lacks the marker topic {marker_topic}; it has: {', '.join(sorted(found))}")
        connections = [c for c in reader.connections if c.topic in wanted or c.topic == marker_topic]
        deserialize = TYPESTORE.deserialize_cdr
        fast = {role: (JointStateReader(spec) if ROBOT_ROLES[role][1] == JOINT_STATE_TYPE else ForceArrayReader(spec))
                for role in wanted.values()}
        for connection, timestamp, raw in reader.messages(connections=connections):
            topic = connection.topic
            current = topic
            if topic == marker_topic:
                markers.append(int(timestamp))
                if topic not in wanted:
                    continue
            role = wanted[topic]
            joint_state = connection.msgtype == JOINT_STATE_TYPE
            parsed = fast[role].parse(raw)
            if parsed is not None:   # the bytes' name list / layout was validated before; values are fine
                if joint_state:
                    stamps[role].append(parsed[0])
                    rows[role].append(parsed[1])
                else:
                    rows[role].append(parsed)
                logs[role].append(int(timestamp))
                continue
            msg = deserialize(raw, connection.msgtype)
            try:
                value = joint_state_to_array(msg, spec) if joint_state else force_msg_to_array(msg, spec)
            except MessageRejected as err:
                if err.reason in HAND_MISMATCH_REASONS:
                    raise BagError(f"bag {path}: {topic} message {len(rows[role])}: another hand than "
                                   f"{spec.name}: {err}", reason=err.reason) from err
                dropped[role][err.reason] = dropped[role].get(err.reason, 0) + 1
                continue
            fast[role].learn(raw, msg)
            if joint_state:
                stamps[role].append(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)
            rows[role].append(value)
            logs[role].append(int(timestamp))
    except BagError:
        raise
    except Exception as err:   # truncated chunks, sqlite3 errors, CDR that does not decode
        raise BagError(f"bag {path}: cannot read {current} (corrupt or truncated?): {type(err).__name__}: "
                       f"{err}") from err
    finally:
        try:
            reader.close()
        except Exception:
            pass
    out: dict[str, TopicStream] = {}
    topic_of = {role: topic for topic, role in wanted.items()}
    for role in wanted.values():
        topic = topic_of[role]
        if not rows[role] and topic not in found:
            continue
        count = len(rows[role]) + sum(dropped[role].values())
        if not rows[role] and role in required:
            raise BagError(f"bag {path} has no usable messages on {topic} ({count} messages, "
                           f"{sum(dropped[role].values())} dropped)")
        values = rows[role].array()
        log_ns = np.frombuffer(logs[role], dtype=np.int64).copy() if len(logs[role]) else np.zeros(0, np.int64)
        source = "log"
        times = log_ns
        if ROBOT_ROLES[role][1] == JOINT_STATE_TYPE:
            header = np.frombuffer(stamps[role], dtype=np.int64).copy() if len(stamps[role]) else np.zeros(0, np.int64)
            if header.size and np.all(header > 0):
                times, source = header, "header"
            else:
                source = "log (header stamps are zero)"
        out[role] = TopicStream(topic, times, values, source, dropped[role], count)
    return out, (np.asarray(markers, dtype=np.int64) if marker_topic is not None else None)
