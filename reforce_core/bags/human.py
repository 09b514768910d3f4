"""A human demonstration (glove skeleton + FSR counts) -> the reference (q*, F*) on the control clock,
offline, the way the live graph makes it.

The live chain is glove_node (skeleton -> 21 hand keypoints, ``human.glove_skeleton``), fsr_node
(counts -> N, ``human.fsr_calibration``) and retarget_node (``human.teleop_reference.TeleopReference``:
retarget each keypoint frame when it arrives, hold the newest force, publish at the control rate,
hold on stale input). Here the same functions run on the recorded streams: every skeleton is fed at
its header stamp and every FSR sample at its record time, in time order, and the reference is read
at each tick of the control clock (100 Hz) from the first tick at which both have arrived. So a
translated human bag sees the reference retarget_node would have published at those instants.
Times ns since the epoch; q* rad, F* N.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from reforce_core.bags.align import NS_PER_S, control_clock
from reforce_core.hand.spec import HandSpec
from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.human.glove_skeleton import GloveSkeletonConfig, GloveSkeletonError, glove_sample_to_hand
from reforce_core.human.teleop_reference import TeleopReference, TeleopReferenceConfig
from reforce_core.retarget.config import RetargetConfig

IDENTITY_QUATERNION_XYZW = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class HumanReference:
    """``clock_ns`` [T] ticks (ns), ``q_ref`` [T, J] rad, ``force_ref`` [T, F] N; ``dropped_skeletons`` frames the
    glove conversion or the retargeter refused; ``held_ticks`` ticks that held the last reference (stale input)."""

    clock_ns: np.ndarray
    q_ref: np.ndarray
    force_ref: np.ndarray
    dropped_skeletons: int
    held_ticks: int


def human_reference(skeleton_ns: np.ndarray, skeleton_m: np.ndarray, fsr_ns: np.ndarray, fsr_counts: np.ndarray,
                    spec: HandSpec, retarget_config: RetargetConfig, calibration: FsrCalibration, *,
                    control_rate_hz: float = 100.0, glove_config: GloveSkeletonConfig | None = None,
                    teleop_config: TeleopReferenceConfig | None = None) -> HumanReference:
    """(q*, F*) at the control rate from skeletons [N, 25, 3] m at ``skeleton_ns`` and FSR counts [M, F] at
    ``fsr_ns`` (see the module docstring). Raises ValueError when no tick has both inputs."""
    calibration.check_fingers(spec.finger_names)
    glove_config = glove_config or GloveSkeletonConfig()
    retargeter = retarget_config.build(spec)
    reference = TeleopReference(retargeter.retarget, spec, teleop_config or TeleopReferenceConfig())
    skeleton_ns = np.asarray(skeleton_ns, dtype=np.int64)
    fsr_ns = np.asarray(fsr_ns, dtype=np.int64)
    forces = calibration.counts_to_newtons(np.asarray(fsr_counts, dtype=np.float64))
    if skeleton_ns.size == 0 or fsr_ns.size == 0:
        raise ValueError("a human demonstration needs glove skeletons and FSR samples")
    origin = int(min(skeleton_ns[0], fsr_ns[0]))
    start = int(max(skeleton_ns[0], fsr_ns[0]))
    clock = control_clock(start, int(max(skeleton_ns[-1], fsr_ns[-1])), control_rate_hz)
    # Events in time order; at equal times the skeleton goes first (index 0 before 1).
    times = np.concatenate([skeleton_ns, fsr_ns])
    kinds = np.concatenate([np.zeros(skeleton_ns.size, dtype=np.int8), np.ones(fsr_ns.size, dtype=np.int8)])
    indices = np.concatenate([np.arange(skeleton_ns.size), np.arange(fsr_ns.size)])
    order = np.lexsort((kinds, times))
    q_rows, f_rows, ticks = [], [], []
    dropped = held = 0
    event = 0
    for tick_ns in clock.tolist():
        while event < order.size and times[order[event]] <= tick_ns:
            k = order[event]
            at_s = (int(times[k]) - origin) / NS_PER_S
            if kinds[k] == 0:
                try:
                    sample = glove_sample_to_hand(skeleton_m[indices[k]], IDENTITY_QUATERNION_XYZW, glove_config)
                    reference.add_keypoints(sample.keypoints, at_s)
                except (GloveSkeletonError, ValueError):
                    dropped += 1
            else:
                reference.add_force(forces[indices[k]], at_s)
            event += 1
        result = reference.tick((tick_ns - origin) / NS_PER_S)
        if result.q_ref is None:
            continue
        held += int(result.holding)
        ticks.append(tick_ns)
        q_rows.append(spec.clip(result.q_ref))
        f_rows.append(result.force_ref)
    if not ticks:
        raise ValueError("no control tick has both a retargeted glove frame and an FSR force")
    return HumanReference(np.asarray(ticks, dtype=np.int64), np.stack(q_rows), np.stack(f_rows), dropped, held)


SKELETON_EVENT, FSR_EVENT = 0, 1
"""Event kinds of ``HumanReferenceStream.push`` (at equal times a skeleton goes first, as in ``human_reference``)."""
REORDER_WINDOW_S = 1.0
"""How far (s) a skeleton's header stamp may trail its record time for the stream to stay exact."""


class StreamOutOfOrder(ValueError):
    """A skeleton stamped at or before a tick the stream already settled: only the whole-bag path is exact."""


class HumanReferenceStream:
    """``human_reference`` on events pushed one at a time in record order, settling control ticks as it goes,
    so a long human bag is turned into (q*, F*) holding a window of events, not the bag.

    ``push(kind, record_ns, time_ns, value)``: a skeleton (``SKELETON_EVENT``, its header stamp as
    ``time_ns``, [25, 3] m) or FSR counts (``FSR_EVENT``, time = record time, [F]). A tick is settled once the
    record times have passed it by ``window_s``: every event up to it has then arrived, unless a skeleton's
    stamp trails its record time by more, which raises ``StreamOutOfOrder`` (the caller falls back to the
    whole bag). ``push`` and ``finish`` return the settled ticks as (tick ns, q* [J] rad, F* [F] N); after
    ``finish``, ``dropped_skeletons`` and ``held_ticks`` are ``human_reference``'s.
    """

    def __init__(self, spec: HandSpec, retarget_config: RetargetConfig, calibration: FsrCalibration, *,
                 control_rate_hz: float = 100.0, glove_config: GloveSkeletonConfig | None = None,
                 teleop_config: TeleopReferenceConfig | None = None, window_s: float = REORDER_WINDOW_S):
        calibration.check_fingers(spec.finger_names)
        if control_rate_hz <= 0:
            raise ValueError(f"control_rate_hz must be > 0, got {control_rate_hz}")
        self.spec, self.calibration = spec, calibration
        self.glove_config = glove_config or GloveSkeletonConfig()
        self.reference = TeleopReference(retarget_config.build(spec).retarget, spec,
                                         teleop_config or TeleopReferenceConfig())
        self.period_ns = NS_PER_S / float(control_rate_hz)
        self.window_ns = int(round(window_s * NS_PER_S))
        self.dropped_skeletons = self.held_ticks = self.ticks = 0
        self._first = {SKELETON_EVENT: None, FSR_EVENT: None}
        self._last = {SKELETON_EVENT: None, FSR_EVENT: None}
        self._events: list = []          # heap of (time ns, kind, sequence, value)
        self._sequence = 0
        self._cursor_ns: int | None = None
        self._next_tick = 0
        self._settled_ns: int | None = None

    @property
    def _started(self) -> bool:
        return None not in self._first.values()

    def _tick_ns(self, k: int) -> int:
        return int(max(self._first.values())) + int(np.round(k * self.period_ns))

    def push(self, kind: int, record_ns: int, time_ns: int, value) -> list:
        time_ns = int(time_ns)
        if self._settled_ns is not None and time_ns <= self._settled_ns:
            raise StreamOutOfOrder(f"an event stamped {time_ns} ns arrived after the tick at {self._settled_ns} ns "
                                   f"was settled (stamp more than {self.window_ns / NS_PER_S:g} s behind its record time)")
        if self._first[kind] is None:
            self._first[kind] = time_ns
        self._last[kind] = time_ns
        heapq.heappush(self._events, (time_ns, kind, self._sequence, value))
        self._sequence += 1
        self._cursor_ns = int(record_ns) if self._cursor_ns is None else max(self._cursor_ns, int(record_ns))
        if not self._started:
            return []
        return self._settle(lambda tick: tick <= self._cursor_ns - self.window_ns)

    def finish(self) -> list:
        """The ticks up to the last event (``control_clock(start, end)`` of ``human_reference``)."""
        if not self._started:
            raise ValueError("a human demonstration needs glove skeletons and FSR samples")
        start, end = max(self._first.values()), max(self._last.values())
        n = int(np.floor((end - start) / self.period_ns + 1e-9)) + 1 if end >= start else 0
        if self._next_tick > n:
            raise StreamOutOfOrder("ticks past the bag's last event were settled (a skeleton stamp far behind "
                                   "its record time)")
        return self._settle(lambda tick: self._next_tick < n)

    def _settle(self, may_settle) -> list:
        settled = []
        origin = min(self._first.values())
        while True:
            tick = self._tick_ns(self._next_tick)
            if not may_settle(tick):
                return settled
            while self._events and self._events[0][0] <= tick:
                time_ns, kind, _, value = heapq.heappop(self._events)
                at_s = (time_ns - origin) / NS_PER_S
                if kind == SKELETON_EVENT:
                    try:
                        sample = glove_sample_to_hand(value, IDENTITY_QUATERNION_XYZW, self.glove_config)
                        self.reference.add_keypoints(sample.keypoints, at_s)
                    except (GloveSkeletonError, ValueError):
                        self.dropped_skeletons += 1
                else:
                    self.reference.add_force(self.calibration.counts_to_newtons(
                        np.asarray(value, dtype=np.float64)[None])[0], at_s)
            self._next_tick += 1
            self._settled_ns = tick
            result = self.reference.tick((tick - origin) / NS_PER_S)
            if result.q_ref is None:
                continue
            self.held_ticks += int(result.holding)
            self.ticks += 1
            settled.append((tick, self.spec.clip(result.q_ref), result.force_ref))
