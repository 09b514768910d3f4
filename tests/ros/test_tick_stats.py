"""TickStats: control periods without a tick (from the timer's schedule) and the stricter late-tick count."""
from __future__ import annotations

import numpy as np

from reforce_ros.common import TickStats

PERIOD_S = 0.01
START_S = 5.0


def ticks(times_s) -> dict:
    """Callbacks of a 100 Hz timer at ``times_s``, each told the timer's next due time as rcl keeps it
    (the next multiple of the period after the call, on the absolute schedule)."""
    stats = TickStats(PERIOD_S)
    for t in times_s:
        due = START_S + (np.floor((t - START_S) / PERIOD_S + 1e-9) + 1) * PERIOD_S
        stats.tick(float(t), float(due - t))
    return stats.summary()


def on_time(n: int, jitter_s: float = 0.0, seed: int = 0) -> np.ndarray:
    """Due times of a 100 Hz timer plus a delay in [0, jitter_s) (a timer never runs early)."""
    return START_S + np.arange(n) * PERIOD_S + np.random.default_rng(seed).uniform(0, jitter_s, n)


def test_on_time_and_jittered_ticks_miss_nothing():
    for jitter in (0.0, 0.004, 0.009):
        summary = ticks(on_time(2000, jitter))
        assert summary["periods_without_tick"] == 0, jitter
    assert ticks(on_time(500, 0.004))["missed_deadlines"] == 0


def test_a_tick_late_within_its_period_made_it_but_counts_as_late():
    times = on_time(100)
    times[50] += 0.007          # 7 ms late: still inside its period
    summary = ticks(times)
    assert summary["periods_without_tick"] == 0
    assert summary["missed_deadlines"] == 1


def test_a_tick_later_than_its_period_or_skipped_misses_it():
    late = np.delete(on_time(100), 51)
    late[50] += 0.012           # 12 ms late: its period went by without it (rcl skips the call it missed)
    assert ticks(late)["periods_without_tick"] == 1
    skipped = np.delete(on_time(100), [30, 31, 32])
    summary = ticks(skipped)
    assert summary["periods_without_tick"] == 3 and summary["missed_deadlines"] == 3


def test_without_the_timer_schedule_only_the_interval_count_is_kept():
    stats = TickStats(PERIOD_S)
    for t in on_time(10):
        stats.tick(float(t))
    assert "periods_without_tick" not in stats.summary()
