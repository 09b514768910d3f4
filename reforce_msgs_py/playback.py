"""Playing a reference bag's messages with their recorded timing (no ROS import).

``load_playback`` reads the reference messages of a bag in record order (each
validated by the wire contract; a bad one is skipped and counted) and
``Playback`` says which of them are due at a clock time (ns), so a player node
only publishes what ``Playback.due`` returns and sleeps until
``Playback.next_due_ns``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_msgs_py.bags import iter_bag_messages
from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics
from reforce_msgs_py.validation import force_msg_to_array, joint_state_to_array

JOINTS, FORCE = 0, 1
"""Kinds of playback item: a reference JointState (q*, [J] rad) or a reference force (F*, [F] N)."""
DEFAULT_LOOP_GAP_NS = 10_000_000
"""Gap before a looped playback starts over when the bag has a single timestamp (ns)."""


@dataclass(frozen=True)
class PlaybackItem:
    """One reference message: ``kind`` (JOINTS or FORCE), ``value`` (q* rad or F* N), ``offset_ns`` from the first."""

    kind: int
    value: np.ndarray
    offset_ns: int


@dataclass(frozen=True)
class PlaybackTick:
    """The items due now, in record order, and whether this tick ended a (non-looping) playback."""

    items: tuple[PlaybackItem, ...]
    finished: bool = False


def load_playback(path, spec: HandSpec, topics: Topics = DEFAULT_TOPICS) -> tuple[list[PlaybackItem], DropCounter]:
    """The reference messages of the bag at ``path`` in record order, and the drops of invalid ones.

    Raises ``BagError`` for an unreadable bag and ValueError when no message is valid.
    """
    drops = DropCounter()
    readers = {topics.reference_joint_states: (JOINTS, joint_state_to_array),
               topics.reference_fingertip_force: (FORCE, force_msg_to_array)}
    stamps, values = [], []
    for message in iter_bag_messages(path, tuple(readers)):
        kind, reader = readers[message.topic]
        try:
            value = reader(message.msg, spec)
        except MessageRejected as err:
            drops.record(err)
            continue
        stamps.append(message.timestamp_ns)
        values.append((kind, value))
    if not values:
        raise ValueError(f"bag {path} holds no valid reference messages")
    first = stamps[0]
    return [PlaybackItem(kind, value, int(ns - first)) for ns, (kind, value) in zip(stamps, values)], drops


class Playback:
    """Items played from a start time ``t0_ns``: item i is due at ``t0_ns + offset_ns[i]`` on the player's clock.

    With ``loop`` the playback starts over one median message interval after the last
    item; otherwise it stops there (``finished_at_ns`` holds when).
    """

    def __init__(self, items: list[PlaybackItem], loop: bool = False):
        if not items:
            raise ValueError("a playback needs at least one item")
        offsets = np.array([item.offset_ns for item in items], dtype=np.int64)
        if np.any(np.diff(offsets) < 0):
            raise ValueError("playback items must be in record order (non-decreasing offsets)")
        self.items = list(items)
        self.offsets_ns = offsets
        self.loop = bool(loop)
        gaps = np.diff(offsets)
        positive = gaps[gaps > 0]
        self.loop_gap_ns = int(np.median(positive)) if positive.size else DEFAULT_LOOP_GAP_NS
        self.playing = False
        self.index = 0
        self.t0_ns = 0
        self.plays = 0
        self.published = 0
        self.finished_at_ns: int | None = None

    @property
    def duration_ns(self) -> int:
        """From the first item to the last (ns)."""
        return int(self.offsets_ns[-1])

    def start(self, t0_ns: int) -> None:
        """(Re)start from the first item, which is due at ``t0_ns``."""
        self.t0_ns, self.index, self.playing, self.finished_at_ns = int(t0_ns), 0, True, None
        self.plays += 1

    def stop(self) -> bool:
        """Stop playing; True when it was playing."""
        was = self.playing
        self.playing = False
        return was

    def next_due_ns(self) -> int | None:
        """Clock time (ns) the next item is due; None when not playing."""
        if not self.playing:
            return None
        return self.t0_ns + int(self.offsets_ns[self.index])

    def due(self, now_ns: int) -> PlaybackTick:
        """Every item due at ``now_ns`` (ns) not yet returned; advances the playback past them."""
        if not self.playing:
            return PlaybackTick(())
        out = []
        while self.index < len(self.items) and self.t0_ns + int(self.offsets_ns[self.index]) <= now_ns:
            out.append(self.items[self.index])
            self.index += 1
        self.published += len(out)
        finished = False
        if self.index >= len(self.items):
            if self.loop:
                self.t0_ns += self.duration_ns + self.loop_gap_ns
                self.index = 0
            else:
                self.playing = False
                self.finished_at_ns = int(now_ns)
                finished = True
        return PlaybackTick(tuple(out), finished)
