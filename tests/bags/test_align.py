"""As-of alignment: the newest value at or before each instant, within its maximum age, never a future one."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.bags.align import (
    AlignmentError,
    TopicStream,
    align_stream,
    asof_indices,
    control_clock,
    stream_report,
)

MS = 1_000_000


def test_hand_made_case_never_takes_a_future_value():
    stream = TopicStream("/t", np.array([0, 10, 20, 30]) * MS, np.array([[0.0], [1.0], [2.0], [3.0]]))
    samples = np.array([0, 9, 10, 11, 19, 20, 29, 35]) * MS
    got = align_stream(stream, samples, max_age_s=0.05)[:, 0]
    # 9 ms takes the value of 0 ms (the 10 ms one is in its future); an exact stamp is taken.
    np.testing.assert_array_equal(got, [0, 0, 1, 1, 1, 2, 2, 3])


def test_random_streams_only_ever_use_past_values():
    rng = np.random.default_rng(3)
    for _ in range(50):
        times = np.sort(rng.integers(0, 10**9, 200))
        samples = np.sort(rng.integers(times[0], 10**9, 300))
        index = asof_indices(times, samples, 10**9)
        assert np.all(index >= 0)
        assert np.all(times[index] <= samples)
        later = np.minimum(index + 1, len(times) - 1)
        assert np.all((index == len(times) - 1) | (times[later] > samples))   # the newest one before


def test_max_age_and_gaps_are_errors_naming_the_topic():
    stream = TopicStream("/xhand/fingertip_force", np.array([0, 10, 200, 210]) * MS, np.zeros((4, 5)))
    with pytest.raises(AlignmentError, match=r"bag b: /xhand/fingertip_force: no value within the maximum age "
                                             r"0.050 s at 0.070 s .*gap of 0.190 s"):
        align_stream(stream, control_clock(0, 210 * MS, 100.0), 0.05, where="bag b: ")
    with pytest.raises(AlignmentError, match="none yet"):
        align_stream(stream, np.array([-1]), 0.05)
    assert asof_indices(stream.times_ns, np.array([70 * MS]), 60 * MS)[0] == 1
    assert asof_indices(stream.times_ns, np.array([70 * MS]), 59 * MS)[0] == -1


def test_clock_and_report():
    clock = control_clock(5, 5 + 10**9, 100.0)
    assert clock.size == 101 and clock[0] == 5 and clock[-1] == 5 + 10**9
    times = np.concatenate([np.arange(0, 100) * 10 * MS, [1200 * MS]])
    row = stream_report(TopicStream("/t", times, np.zeros((times.size, 1)), "log", {"non_finite": 2}, 103))
    assert row["rate_hz"] == pytest.approx(100.0)
    assert row["gaps"] == 1 and row["max_interval_s"] == pytest.approx(0.21)
    assert row["dropped"] == 2 and row["messages"] == 103
