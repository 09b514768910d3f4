"""Plumbing every ReForce node shares: parameters, input validation with drop counting, clean shutdown.

Nothing here holds an algorithm: nodes parse messages with ``reforce_msgs_py``,
hand arrays to ``reforce_core`` and publish what comes back.
"""
from __future__ import annotations

import gc
import signal
import sys
import time
from typing import Callable, Iterable, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from reforce_core.hand.spec import DEFAULT_HAND, HandSpec, load_hand_spec
from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.errors import MessageRejected

EXECUTORS = {"single": SingleThreadedExecutor, "events": EventsExecutor}
"""The executors a node process can spin on (``--executor NAME`` before ``--ros-args``)."""
CHAIN_EXECUTOR = "events"
"""The teleoperation chain's nodes (glove, fsr, retarget, controller, sim_driver) spin on rclpy's EventsExecutor:
measured by bench/teleop_latency.py (both executors, one run each), it halves their CPU use and cuts every
hop's p99 several-fold against the SingleThreadedExecutor on the same graph."""

DROP_WARN_PERIOD_S = 5.0
"""At most one warning per drop reason and topic in this many seconds."""


# ------------------------------------------------------------------ parameters
def declare(node: Node, name: str, default, description: str, *, dynamic_typing: bool = False,
            read_only: bool = False):
    """Declare parameter ``name`` with a description and return its value (YAML / --ros-args override it)."""
    descriptor = ParameterDescriptor(description=description, dynamic_typing=dynamic_typing, read_only=read_only)
    return node.declare_parameter(name, default, descriptor).value


def declare_hand(node: Node) -> HandSpec:
    """The ``hand`` parameter (a hand description in models/) as a HandSpec."""
    name = declare(node, "hand", DEFAULT_HAND, "hand description to load from models/ (HandSpec name)",
                   read_only=True)
    return load_hand_spec(name)


def report_logger(node: Node):
    """A logger for shutdown reports: not bound to /rosout, whose publisher is gone after Ctrl-C."""
    return rclpy.logging.get_logger(f"reforce_ros.{node.get_name()}")


def now_s(node: Node) -> float:
    """The node's clock (ROS time, or /clock with use_sim_time) in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


# ------------------------------------------------------------------ inputs
class InputGate:
    """Parses messages of one input topic; a rejected message is dropped, counted and warned about (throttled).

    ``parse(msg)`` returns the converter's array or None when the message was dropped.
    """

    def __init__(self, node: Node, topic: str, converter: Callable, spec: HandSpec,
                 warn_period_s: float = DROP_WARN_PERIOD_S):
        self.node = node
        self.topic = topic
        self.converter = converter
        self.spec = spec
        self.drops = DropCounter(warn_period_s)
        self.accepted = 0

    def parse(self, msg):
        try:
            value = self.converter(msg, self.spec)
        except MessageRejected as err:
            self.reject(err)
            return None
        self.accepted += 1
        return value

    def reject(self, reason: MessageRejected | str, detail: str = "") -> None:
        """Count a drop (a contract rejection or a node reason such as "wrong_frame") and warn if due."""
        warning = self.drops.record(reason, detail)
        if warning:
            self.node.get_logger().warning(f"{self.topic}: {warning}")


def resolved(node: Node, topic: str) -> str:
    """The topic name after remapping (for log lines)."""
    try:
        return node.resolve_topic_name(topic)
    except Exception:  # older rclpy without resolve_topic_name
        return topic


def drop_summary(gates: Iterable[InputGate]) -> str:
    """One line per input, e.g. "/xhand/joint_states: 3 dropped (non_finite=3)"."""
    return "; ".join(f"{g.topic}: {g.accepted} accepted, {g.drops.summary()}" for g in gates)


# ------------------------------------------------------------------ lifecycle
def _context_shutting_down(grace_s: float = 0.5) -> bool:
    """Whether rclpy's context is (or within ``grace_s`` becomes) shut down."""
    deadline = time.monotonic() + grace_s
    while rclpy.ok():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


class _StopRequest:
    """Set by the SIGINT / SIGTERM handler, read by ``run_nodes``'s spin loop.

    The handler only sets this flag. It must not call into rclpy: Python runs a signal handler
    in the main thread between two bytecodes, possibly while the spin loop is inside
    ``Context.ok()`` holding the context's (non-reentrant) lock, and ``rclpy.ok()`` or
    ``rclpy.try_shutdown()`` from the handler would then wait on that lock forever (a node that
    ignores Ctrl-C, seen about once in 20 graph shutdowns). rclpy's own C signal handler still
    wakes the executor, so the loop sees the flag at once.
    """

    requested = False
    spinning = False


def _stop_on_signal(signum, frame) -> None:
    """Python-level SIGINT / SIGTERM handler: ask the spin loop to stop; before it runs, stop the
    way Ctrl-C always does."""
    _StopRequest.requested = True
    if not _StopRequest.spinning:
        raise KeyboardInterrupt


def executor_choice(args: Sequence[str], default: str = "single") -> Callable:
    """The executor class named by ``--executor NAME`` among the non-ROS ``args`` (else ``default``)."""
    user = list(args[:list(args).index("--ros-args")] if "--ros-args" in args else args)
    name = default
    if "--executor" in user:
        at = user.index("--executor")
        name = user[at + 1] if at + 1 < len(user) else ""
    if name not in EXECUTORS:
        print(f"error: --executor must be one of {', '.join(EXECUTORS)}, got {name!r}", file=sys.stderr)
        raise SystemExit(2)
    return EXECUTORS[name]


def run_nodes(make_nodes: Callable[[], Sequence[Node]], args: list[str] | None = None,
              executor_factory: Callable = SingleThreadedExecutor,
              should_stop: Callable[[], bool] | None = None, spin_period_s: float = 0.1) -> int:
    """Init rclpy, build the nodes, spin them on one executor until Ctrl-C (or ``should_stop()``), clean up.

    A node's console script passes ``executor_choice(args, default)`` as ``executor_factory``, so
    ``--executor single|events`` (before ``--ros-args``) picks the executor of that process.

    SIGINT / SIGTERM and an external ``rclpy.shutdown`` end the spin without a
    traceback; nodes are destroyed and the context shut down. Returns the exit
    status: 0 on a clean stop, 1 when building a node failed (the error is
    printed as one line).
    """
    args = sys.argv if args is None else args
    # Ctrl-C / SIGTERM end the spin loop instead of raising KeyboardInterrupt, which could land
    # anywhere (inside a garbage-collected rclpy Future, say) and print a traceback.
    _StopRequest.requested = _StopRequest.spinning = False
    signal.signal(signal.SIGINT, _stop_on_signal)
    signal.signal(signal.SIGTERM, _stop_on_signal)
    try:
        rclpy.init(args=args)
    except KeyboardInterrupt:
        return 0
    nodes: list[Node] = []
    executor = None
    status = 0
    try:
        _StopRequest.spinning = True
        nodes = list(make_nodes())
        # Everything built so far (modules, models, the nodes) lives as long as the process: move it out
        # of the cyclic collector's reach, so a full collection while spinning scans only what the
        # callbacks made (a full collection over a tracker process with torch loaded takes ~70 ms, seven
        # control periods).
        gc.collect()
        gc.freeze()
        executor = executor_factory()
        for node in nodes:
            executor.add_node(node)
        while not _StopRequest.requested and rclpy.ok() and not (should_stop is not None and should_stop()):
            executor.spin_once(timeout_sec=spin_period_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGINT shuts the context down from rclpy's signal handler; a message take already in
        # flight then fails with a RuntimeError, sometimes a moment before rclpy.ok() turns False.
        # That is the stop we were asked for, not a fault.
        if not _context_shutting_down():
            raise
    except (ValueError, FileNotFoundError, OSError) as err:
        print(f"error: {err} (node parameters: --ros-args -p NAME:=VALUE or --params-file FILE)", file=sys.stderr)
        status = 1
    finally:
        _StopRequest.spinning = False
        for node in nodes:
            try:
                closing = getattr(node, "on_shutdown", None)
                if closing is not None:
                    closing()
            except Exception as err:  # a report must not turn a clean stop into a traceback
                print(f"{node.get_name()}: shutdown report failed: {err}", file=sys.stderr)
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=1.0)
            except Exception:
                pass
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:
                pass
        rclpy.try_shutdown()
    return status


def main_guard(main: Callable[[], int]) -> Callable[[], int]:
    """Wrap a node's ``main`` so a Ctrl-C that lands outside the spin (during start-up) exits quietly."""
    def wrapped(args: list[str] | None = None) -> int:
        try:
            return main(args)
        except KeyboardInterrupt:
            return 0
    wrapped.__doc__ = main.__doc__
    wrapped.__name__ = main.__name__
    return wrapped


class TickStats:
    """Timing of a periodic callback: control periods that passed without a tick.

    ``tick(t, next_due_in_s)`` with a monotonic time in s at the start of each callback and, for a
    timer's callback, ``timer.time_until_next_call()`` in s. Two counts:

    - ``periods_without_tick`` (timer callbacks; None otherwise): the definition, exactly. rcl keeps
      a timer on its absolute schedule (a late call does not shift the next ones; a call more than a
      period late skips the calls it missed), so the due times passed between two callbacks are
      known, and every one beyond the first got no tick of its own. A tick up to a period late still
      made its period.
    - ``missed_deadlines``: the older, stricter approximation from intervals alone: an interval
      longer than 1.5 periods counts round(interval / period) - 1, so one tick more than half a
      period late counts once.
    """

    def __init__(self, period_s: float):
        self.period_s = float(period_s)
        self.ticks = 0
        self.missed = 0
        self.periods_without_tick: int | None = None
        self.max_interval_s = 0.0
        self._last: float | None = None
        self._next_due: float | None = None

    def tick(self, t_s: float, next_due_in_s: float | None = None) -> None:
        self.ticks += 1
        if self._last is not None:
            interval = t_s - self._last
            self.max_interval_s = max(self.max_interval_s, interval)
            if interval > 1.5 * self.period_s:
                self.missed += int(round(interval / self.period_s)) - 1
        self._last = t_s
        if next_due_in_s is not None:
            due = t_s + float(next_due_in_s)
            if self._next_due is None:
                self.periods_without_tick = 0
            else:
                self.periods_without_tick += max(0, int(round((due - self._next_due) / self.period_s)) - 1)
            self._next_due = due

    def summary(self) -> dict:
        deadlines = self.ticks + self.missed
        out = {"period_s": self.period_s, "ticks": self.ticks, "missed_deadlines": self.missed,
               "missed_deadline_fraction": self.missed / deadlines if deadlines else 0.0,
               "max_interval_s": self.max_interval_s}
        if self.periods_without_tick is not None:
            periods = self.ticks + self.periods_without_tick
            out.update(periods_without_tick=self.periods_without_tick,
                       periods_without_tick_fraction=self.periods_without_tick / periods if periods else 0.0)
        return out


def timer_due_in_s(timer) -> float | None:
    """Seconds until ``timer``'s next call (rcl's schedule, wall clock); None when it is cancelled or runs on
    simulation time (/clock), whose seconds are not the monotonic ones ``TickStats`` counts in."""
    clock = timer.clock
    if getattr(clock, "ros_time_is_active", False):
        return None
    remaining = timer.time_until_next_call()
    return None if remaining is None else remaining * 1e-9
