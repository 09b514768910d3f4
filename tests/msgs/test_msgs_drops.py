"""DropCounter: counts by reason, warns on the first drop and then at most once per period."""
import pytest

from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.errors import MessageRejected


class FakeClock:
    """Seconds that advance only when told to."""

    def __init__(self, now: float = 100.0):
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_first_drop_warns_then_throttles_per_period():
    clock = FakeClock()
    drops = DropCounter(warn_period_s=5.0, clock=clock)
    first = drops.record(MessageRejected("non_finite", "position is not finite for: j1"))
    assert first is not None
    assert (first.reason, first.count, first.suppressed) == ("non_finite", 1, 0)
    assert "j1" in str(first)

    for _ in range(4):  # 4.5 s later in total: still inside the period
        clock.now += 1.125
        assert drops.record(MessageRejected("non_finite", "again")) is None
    clock.now += 0.5  # exactly 5.0 s after the first warning
    second = drops.record(MessageRejected("non_finite", "later"))
    assert second is not None
    assert (second.count, second.suppressed, second.detail) == (6, 4, "later")
    assert "4 more since the last warning" in str(second)
    assert drops.record(MessageRejected("non_finite", "soon after")) is None
    assert drops.count("non_finite") == 7


def test_each_reason_warns_on_its_own_first_drop():
    clock = FakeClock()
    drops = DropCounter(warn_period_s=10.0, clock=clock)
    assert drops.record(MessageRejected("wrong_size", "a")) is not None
    assert drops.record(MessageRejected("wrong_size", "b")) is None
    assert drops.record(MessageRejected("unknown_joint", "c")) is not None
    assert drops.record("stale", "older than 50 ms") is not None  # a node's own reason
    assert drops.counts == {"wrong_size": 2, "unknown_joint": 1, "stale": 1}
    assert drops.total == 4
    assert drops.summary() == "4 dropped (stale=1, unknown_joint=1, wrong_size=2)"


def test_clock_going_backwards_allows_a_warning():
    clock = FakeClock(50.0)
    drops = DropCounter(warn_period_s=5.0, clock=clock)
    assert drops.record("non_finite") is not None
    clock.now = 1.0  # simulation time was reset
    assert drops.record("non_finite") is not None


def test_zero_period_warns_every_time_and_negative_is_refused():
    drops = DropCounter(warn_period_s=0.0, clock=FakeClock())
    assert all(drops.record("bad_layout") is not None for _ in range(3))
    assert DropCounter().summary() == "0 dropped"
    with pytest.raises(ValueError):
        DropCounter(warn_period_s=-1.0)
    with pytest.raises(ValueError):
        DropCounter(warn_period_s=float("nan"))


def test_counts_are_a_copy():
    drops = DropCounter(clock=FakeClock())
    drops.record("wrong_size")
    drops.counts["wrong_size"] = 100
    assert drops.count("wrong_size") == 1
