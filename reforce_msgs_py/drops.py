"""Counting rejected messages by reason, with throttled warnings (no ROS import).

A node keeps one ``DropCounter`` per input topic::

    try:
        q = joint_state_to_array(msg, spec)
    except MessageRejected as err:
        warning = self.drops.record(err)
        if warning:
            self.get_logger().warning(f"{topic}: {warning}")
        return
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from reforce_msgs_py.errors import MessageRejected


@dataclass(frozen=True)
class DropWarning:
    """What to log now: ``count`` drops so far for ``reason``, ``suppressed`` of them not logged yet."""

    reason: str
    detail: str
    count: int
    suppressed: int

    def __str__(self) -> str:
        text = f"dropped message ({self.reason}): {self.detail} [{self.count} so far"
        if self.suppressed:
            text += f", {self.suppressed} more since the last warning"
        return text + "]"


class DropCounter:
    """Counts dropped messages per reason and says when to warn.

    Per reason: warn on the first drop, then at most once every
    ``warn_period_s`` seconds of ``clock`` (a function returning seconds,
    default ``time.monotonic``). A clock that goes backwards (a simulation
    reset) allows the next warning at once.
    """

    def __init__(self, warn_period_s: float = 5.0, clock: Callable[[], float] = time.monotonic):
        if not warn_period_s >= 0.0:
            raise ValueError(f"warn_period_s must be >= 0 s, got {warn_period_s}")
        self.warn_period_s = float(warn_period_s)
        self._clock = clock
        self._counts: dict[str, int] = {}
        self._last_warn_s: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def record(self, rejection: MessageRejected | str, detail: str = "") -> DropWarning | None:
        """Count one drop; return a ``DropWarning`` when the node should log it, else None.

        ``rejection`` is a ``MessageRejected`` (its reason and detail are used)
        or a reason string of the node's own (e.g. "stale").
        """
        if isinstance(rejection, MessageRejected):
            reason, detail = rejection.reason, detail or rejection.detail
        else:
            reason = str(rejection)
        self._counts[reason] = self._counts.get(reason, 0) + 1
        now = self._clock()
        last = self._last_warn_s.get(reason)
        if last is not None and 0.0 <= now - last < self.warn_period_s:
            self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
            return None
        warning = DropWarning(reason, detail, self._counts[reason], self._suppressed.get(reason, 0))
        self._last_warn_s[reason] = now
        self._suppressed[reason] = 0
        return warning

    def count(self, reason: str) -> int:
        """Drops recorded for ``reason``."""
        return self._counts.get(reason, 0)

    @property
    def counts(self) -> dict[str, int]:
        """A copy of drops per reason."""
        return dict(self._counts)

    @property
    def total(self) -> int:
        """Drops recorded for all reasons."""
        return sum(self._counts.values())

    def summary(self) -> str:
        """One line, e.g. "3 dropped (non_finite=2, wrong_size=1)"; "0 dropped" when none."""
        if not self._counts:
            return "0 dropped"
        parts = ", ".join(f"{reason}={n}" for reason, n in sorted(self._counts.items()))
        return f"{self.total} dropped ({parts})"
