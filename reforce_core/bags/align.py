"""As-of alignment of multi-rate streams onto the control clock, and per-stream timing reports.

A stream is one topic's samples: times (ns since the epoch: the header stamp where the message has
one, the bag's log/receive time where it has not, e.g. Float32MultiArray) and values [N, D].
Sampling at an instant s takes the newest sample with time <= s (as-of, zero-order hold): never a
value from the future. A sample older than the stream's maximum age at s is no value at all, and
aligning a stream that has none at some clock instant is an error naming the stream: a gap longer
than the maximum age cannot be bridged silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NS_PER_S = 1_000_000_000
GAP_FACTOR = 1.5
"""An interval longer than this many median periods counts as a gap in the report."""


class AlignmentError(ValueError):
    """A stream cannot be aligned (no value within its maximum age, empty, unordered); names bag and topic."""


@dataclass
class TopicStream:
    """One topic's samples: ``times_ns`` [N] int64 (ns since the epoch, non-decreasing after ``sorted``),
    ``values`` [N, D] float64; ``time_source`` "header" or "log"; ``dropped`` {reason: count} of
    messages rejected while reading."""

    topic: str
    times_ns: np.ndarray
    values: np.ndarray
    time_source: str = "header"
    dropped: dict = field(default_factory=dict)
    messages: int = 0

    def __post_init__(self):
        self.times_ns = np.asarray(self.times_ns, dtype=np.int64).reshape(-1)
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.values.ndim == 1:
            self.values = self.values.reshape(len(self.times_ns), -1)
        if self.values.shape[0] != self.times_ns.shape[0]:
            raise ValueError(f"{self.topic}: {self.times_ns.shape[0]} times for {self.values.shape[0]} values")

    def __len__(self) -> int:
        return int(self.times_ns.shape[0])

    def sorted(self) -> "TopicStream":
        """The stream in time order (stable, so equal stamps keep their bag order)."""
        order = np.argsort(self.times_ns, kind="stable")
        if np.all(order == np.arange(len(order))):
            return self
        return TopicStream(self.topic, self.times_ns[order], self.values[order], self.time_source,
                           dict(self.dropped), self.messages)

    def window(self, start_ns: int, end_ns: int) -> "TopicStream":
        """The samples with start_ns <= time < end_ns."""
        lo, hi = np.searchsorted(self.times_ns, [start_ns, end_ns], side="left")
        return TopicStream(self.topic, self.times_ns[lo:hi], self.values[lo:hi], self.time_source,
                           dict(self.dropped), int(hi - lo))


def asof_indices(stream_times_ns: np.ndarray, sample_times_ns: np.ndarray, max_age_ns: int) -> np.ndarray:
    """[T] index of the newest stream sample with time <= each sample time and age <= ``max_age_ns``; -1: none.

    ``stream_times_ns`` must be non-decreasing. Ties go to the last sample at that time."""
    stream_times_ns = np.asarray(stream_times_ns, dtype=np.int64)
    sample_times_ns = np.asarray(sample_times_ns, dtype=np.int64)
    index = np.searchsorted(stream_times_ns, sample_times_ns, side="right") - 1
    valid = index >= 0
    age = np.where(valid, sample_times_ns - stream_times_ns[np.maximum(index, 0)], np.iinfo(np.int64).max)
    return np.where(valid & (age <= int(max_age_ns)), index, -1)


def align_stream(stream: TopicStream, sample_times_ns: np.ndarray, max_age_s: float, where: str = "") -> np.ndarray:
    """[T, D]: the stream's as-of value at each sample time; ``AlignmentError`` when one has no value
    within ``max_age_s`` (the message names ``where`` (the bag), the topic, the instant and the gap)."""
    if len(stream) == 0:
        raise AlignmentError(f"{where}{stream.topic}: no messages to align")
    if np.any(np.diff(stream.times_ns) < 0):
        raise AlignmentError(f"{where}{stream.topic}: times are not in order (sort the stream first)")
    max_age_ns = int(round(max_age_s * NS_PER_S))
    index = asof_indices(stream.times_ns, sample_times_ns, max_age_ns)
    missing = np.flatnonzero(index < 0)
    if missing.size:
        at = int(np.asarray(sample_times_ns)[missing[0]])
        before = np.searchsorted(stream.times_ns, at, side="right") - 1
        after = np.searchsorted(stream.times_ns, at, side="right")
        origin = int(np.asarray(sample_times_ns)[0])
        last = f"{(at - int(stream.times_ns[before])) / NS_PER_S:.3f} s old" if before >= 0 else "none yet"
        span = ""
        if before >= 0 and after < len(stream):
            span = f"; a gap of {(int(stream.times_ns[after]) - int(stream.times_ns[before])) / NS_PER_S:.3f} s"
        raise AlignmentError(f"{where}{stream.topic}: no value within the maximum age {max_age_s:.3f} s at "
                             f"{(at - origin) / NS_PER_S:.3f} s on the control clock (newest: {last}{span})")
    return stream.values[index]


def control_clock(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    """[T] int64 instants start_ns + round(k * 1e9 / rate_hz) up to and including end_ns."""
    if rate_hz <= 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if end_ns < start_ns:
        return np.zeros(0, dtype=np.int64)
    period = NS_PER_S / float(rate_hz)
    n = int(np.floor((end_ns - start_ns) / period + 1e-9)) + 1
    return int(start_ns) + np.round(np.arange(n) * period).astype(np.int64)


class AsOfClock:
    """As-of sampling of one stream onto a control clock while its samples arrive: what ``align_stream``
    gives on ``control_clock(first, last, rate_hz)`` (the first to the last sample's time) without holding
    the stream. ``push`` each sample (time ns, any value) in time order; it returns the ticks it settles,
    as (tick ns, value) pairs: every tick before the new sample takes the newest earlier one, and a tick
    whose newest sample is older than ``max_age_s`` is an ``AlignmentError``. ``finish`` settles the rest."""

    def __init__(self, topic: str, rate_hz: float, max_age_s: float, where: str = ""):
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.topic, self.where, self.max_age_s = topic, where, float(max_age_s)
        self._period = NS_PER_S / float(rate_hz)
        self._max_age_ns = int(round(max_age_s * NS_PER_S))
        self._start: int | None = None
        self._next = 0                     # index of the first tick not settled
        self._newest: tuple[int, object] | None = None

    def _tick(self, k: int) -> int:
        return self._start + int(np.round(k * self._period))

    def _settle(self, before_ns: int | None, end_ns: int | None = None) -> list:
        settled = []
        newest_ns, value = self._newest
        while True:
            tick = self._tick(self._next)
            if (before_ns is not None and tick >= before_ns) or (end_ns is not None and not self._in_clock(end_ns)):
                return settled
            if tick - newest_ns > self._max_age_ns:
                gap = f"; a gap of {(before_ns - newest_ns) / NS_PER_S:.3f} s" if before_ns is not None else ""
                raise AlignmentError(f"{self.where}{self.topic}: no value within the maximum age {self.max_age_s:.3f} s "
                                     f"at {(tick - self._start) / NS_PER_S:.3f} s on the control clock (newest: "
                                     f"{(tick - newest_ns) / NS_PER_S:.3f} s old{gap})")
            settled.append((tick, value))
            self._next += 1

    def _in_clock(self, end_ns: int) -> bool:
        """Is tick ``self._next`` on ``control_clock(start, end_ns)``? (its count formula)."""
        return self._next < int(np.floor((end_ns - self._start) / self._period + 1e-9)) + 1

    def push(self, time_ns: int, value) -> list:
        time_ns = int(time_ns)
        if self._newest is not None and time_ns < self._newest[0]:
            raise AlignmentError(f"{self.where}{self.topic}: times are not in order ({time_ns} ns after "
                                 f"{self._newest[0]} ns)")
        settled = [] if self._newest is None else self._settle(time_ns)
        if self._start is None:
            self._start = time_ns
        self._newest = (time_ns, value)
        return settled

    def finish(self) -> list:
        """The ticks up to and including the last sample's time."""
        if self._newest is None:
            return []
        return self._settle(None, end_ns=self._newest[0])


def stream_report(stream: TopicStream) -> dict:
    """Timing of one stream: messages, median rate (Hz), gaps (intervals > 1.5 median periods), the
    longest interval (s), the time source and what was dropped while reading."""
    times = stream.times_ns
    row = {"messages": int(stream.messages or len(stream)), "samples": len(stream), "time_source": stream.time_source,
           "dropped": int(sum(stream.dropped.values())), "dropped_by_reason": dict(stream.dropped)}
    if len(times) >= 2:
        intervals = np.diff(times)
        positive = intervals[intervals > 0]
        median = float(np.median(positive)) if positive.size else 0.0
        row.update(rate_hz=NS_PER_S / median if median > 0 else None,
                   duration_s=float(times[-1] - times[0]) / NS_PER_S,
                   gaps=int(np.sum(intervals > GAP_FACTOR * median)) if median > 0 else 0,
                   max_interval_s=float(intervals.max()) / NS_PER_S)
    else:
        row.update(rate_hz=None, duration_s=0.0, gaps=0, max_interval_s=0.0)
    return row
