"""act_node: the ACT reference server. A learned policy as the source of (q*, F*).

Subscribes (sensor QoS)
  /xhand/joint_states                 sensor_msgs/JointState: the first one starts the episode (history
                                      and phase clock); with history_source "observed", the history
  /xhand/joint_command                sensor_msgs/JointState: the history with history_source "commanded"
Publishes (sensor QoS), once per period of a ``rate_hz`` timer on the node clock
  /reforce/reference/joint_states     sensor_msgs/JointState, q* (rad, inside the joint limits)
  /reforce/reference/fingertip_force  std_msgs/Float32MultiArray, F* (N, ≥ 0)

The runtime is ``reforce_core.act.runtime.ACTRuntime``: a query every ``rate_hz / query_rate_hz``
ticks on the history (H frames), temporal ensembling of every active chunk (weights
exp(−recency · age): the newest query weighs most for recency > 0), the phase clock over
``nominal_duration_s`` (0: the checkpoint's mean demonstration length) saturating at 1. With
``approach_rate_rad`` > 0, q*'s flexion joints of a finger whose F* forecast expects contact (or whose
closure in the history's latest joints reaches its ``approach_contact_closure_rad``) close no
faster than that rate (``reforce_core.act.approach``; off by default). Until a
command arrives the commanded history holds the first observed joints. A skipped query slot or a
query still running when the next one comes due (``background_query``, the default: each query
runs on a worker thread, so the publish timer never waits for the network) or, in the timer's thread,
one that took longer than its period, is a missed deadline: counted, warned about (throttled),
reported at shutdown. Invalid messages are dropped and counted (``InputGate``). Service ``~/restart``
(std_srvs/Trigger) starts a new episode at the next joint state (history and phase clock reset).
With ``phase_from_first_command`` the phase clock restarts at the first /xhand/joint_command (a lockstep
sim_driver_node holds the scene until then), counted from that command's stamp: the driver sample it answers,
not its arrival, which DDS timing moves by a period or two.
"""
from __future__ import annotations

import json
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray
from std_srvs.srv import Trigger

from reforce_core.act.approach import ApproachLimitConfig
from reforce_core.act.ensembling import DEFAULT_RECENCY
from reforce_core.act.runtime import DEFAULT_QUERY_RATE_HZ, HISTORY_SOURCES, ACTReferencePolicy, ACTRuntime
from reforce_core.evaluation.tasks import TASK_NAMES, task_spec
from reforce_core.paths import models_dir
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, joint_state_to_array, ns_to_time
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_msgs_py.validation import stamp_to_ns
from reforce_ros.common import (
    InputGate,
    TickStats,
    declare,
    declare_hand,
    drop_summary,
    main_guard,
    now_s,
    report_logger,
    resolved,
    run_nodes,
)

NODE_NAME = "act_server"
MISSED_WARN_PERIOD_S = 5.0


class ACTNode(Node):
    """Publishes the ACT policy's ensembled reference at the control rate."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        task = declare(self, "task", "paper_cup", f"task whose policy to serve ({', '.join(TASK_NAMES)}); the "
                       "checkpoint must be for it", read_only=True)
        checkpoint = declare(self, "checkpoint", "", "ACT checkpoint (.pt); empty: the shipped "
                             "models/act_<task>.pt", read_only=True)
        rate_hz = float(declare(self, "rate_hz", 100.0, "publish rate of q* and F* (Hz, the control rate)",
                                read_only=True))
        query_rate = float(declare(self, "query_rate_hz", DEFAULT_QUERY_RATE_HZ, "policy queries per second (Hz)",
                                   read_only=True))
        self.history_source = str(declare(self, "history_source", "commanded", "the policy's history: "
                                          "'commanded' (/xhand/joint_command) or 'observed' (/xhand/joint_states)",
                                          read_only=True))
        if self.history_source not in HISTORY_SOURCES:
            raise ValueError(f"history_source must be one of {', '.join(HISTORY_SOURCES)}, "
                             f"got {self.history_source!r}")
        recency = float(declare(self, "recency", DEFAULT_RECENCY, "temporal-ensembling recency m: a chunk's "
                                "weight is exp(-m * queries since it); > 0 favours recent queries, < 0 the oldest "
                                "(LeRobot's default)", read_only=True))
        duration = float(declare(self, "nominal_duration_s", 0.0, "task duration over which the phase goes "
                                 "from 0 to 1 (s); 0: the checkpoint's mean demonstration length", read_only=True))
        self.phase_from_first_command = bool(declare(
            self, "phase_from_first_command", False, "restart the phase clock (and the history) at the first "
            "/xhand/joint_command instead of keeping it from the first joint state: a lockstep sim_driver_node "
            "holds the scene until its first command, so the phase then counts from the hand's first step (the "
            "command's stamp, the sample it answers; its arrival time when unstamped)",
            read_only=True))
        self.tick_on_sample = bool(declare(
            self, "tick_on_sample", False, "publish one reference per /xhand/joint_states sample, stamped with it, "
            "instead of on the rate_hz timer; with the commanded history, once commands come, a sample first waits "
            "for the command answering the sample before it, so every reference sees the history the in-process "
            "loop sees whatever order DDS delivers them in (a lockstep graph on sim time)", read_only=True))
        self.sample_wait_s = float(declare(
            self, "sample_wait_s", 0.1, "with tick_on_sample: longest wall-clock wait for that command before the "
            "sample is ticked with the newest command there is (s, > 0)", read_only=True))
        if not (self.sample_wait_s > 0 and self.sample_wait_s < float("inf")):
            raise ValueError(f"sample_wait_s must be a positive number of seconds, got {self.sample_wait_s}")
        defaults = ApproachLimitConfig()
        approach = ApproachLimitConfig(
            closing_rate_rad=float(declare(self, "approach_rate_rad", defaults.closing_rate_rad, "slow approach: "
                                           "the fastest q*'s "
                                           "flexion joints of a finger that expects contact may close (rad per "
                                           "control step; 0 = off)", read_only=True)),
            expect_force_n=float(declare(self, "approach_force_n", defaults.expect_force_n, "slow approach: the F* forecast at which "
                                         "a finger expects contact (N)", read_only=True)),
            preview_steps=int(declare(self, "approach_preview_steps", defaults.preview_steps, "slow approach: control steps the F* "
                                      "forecast looks ahead", read_only=True)),
            contact_closure_rad=tuple(declare(
                self, "approach_contact_closure_rad", [0.0] * self.spec.n_fingers,
                "slow approach: per finger (" + ", ".join(self.spec.finger_names) + "), the closure (the sum of "
                "its flexion joints, rad) in the history source's latest joints at which it expects contact "
                "whatever its F* forecast; 0: the forecast alone", read_only=True)))
        background = bool(declare(self, "background_query", True, "run each policy query on a worker thread, "
                                  "so the control-rate publish never waits for the network (its chunk joins the "
                                  "ensemble at the first tick after it finished); false: in the timer callback",
                                  read_only=True))
        path = checkpoint or str(models_dir() / task_spec(str(task)).checkpoint_file)
        self.policy = ACTReferencePolicy.from_checkpoint(path, task=str(task), spec=self.spec)
        self.runtime = ACTRuntime(self.policy, control_rate_hz=rate_hz, query_rate_hz=query_rate, recency=recency,
                                  nominal_duration_s=duration if duration > 0 else None, approach=approach,
                                  background_query=background)
        topics = DEFAULT_TOPICS
        self.gates = {"observed": InputGate(self, resolved(self, topics.xhand_joint_states), joint_state_to_array,
                                            self.spec)}
        self.create_subscription(JointState, topics.xhand_joint_states, self._on_observed, sensor_qos())
        if self.history_source == "commanded" or self.phase_from_first_command:
            self.gates["commanded"] = InputGate(self, resolved(self, topics.xhand_joint_command),
                                                joint_state_to_array, self.spec)
            self.create_subscription(JointState, topics.xhand_joint_command, self._on_commanded, sensor_qos())
        self.joint_pub = self.create_publisher(JointState, topics.reference_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.reference_fingertip_force, sensor_qos())
        self.create_service(Trigger, "~/restart", self._on_restart)
        self._history_q = None
        self._observed_q = None
        self._started = False
        self._commanded = False
        self._reported_missed = 0
        self._last_missed_warn = -1e9
        self.published = 0
        self.holds = 0
        self.stats = TickStats(1.0 / rate_hz)
        self._pending_sample: tuple[int, float] | None = None   # tick_on_sample: (stamp ns, monotonic s) waiting
        self._last_sample_ns: int | None = None                 # tick_on_sample: stamp of the last sample ticked
        self._command_ns: int | None = None                     # stamp of the newest command
        self.sample_waits = 0
        self.sample_wait_timeouts = 0
        self.repeated_samples = 0
        if self.tick_on_sample:
            self.timer = self.create_timer(min(0.01, self.sample_wait_s), self._check_sample_wait,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(1.0 / rate_hz, self._tick)
        self.get_logger().info(
            f"ACT reference server for task {task} ({path}) at {rate_hz:g} Hz, queries at {query_rate:g} Hz, "
            f"history {self.history_source}, recency {recency:g}, "
            f"queries {'on a worker thread' if background else 'in the timer callback'}, "
            f"{'one reference per joint-state sample' if self.tick_on_sample else 'references on the timer'}, "
            f"{approach.describe(self.spec.finger_names)}, nominal duration "
            f"{self.runtime.nominal_duration_s:.2f} s; waiting for joint states")

    # ------------------------------------------------------------- callbacks
    def _on_observed(self, msg) -> None:
        q = self.gates["observed"].parse(msg)
        if q is None:
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if not self._started:   # with tick_on_sample the clock is the samples' stamps
            self.runtime.reset(q, start_s=stamp_ns * 1e-9 if self.tick_on_sample else now_s(self))
            self._started = True
            self.get_logger().info("first joint state: episode started (phase clock running)")
        self._observed_q = q
        if self.history_source == "observed" or self._history_q is None:
            self._history_q = q
        if self.tick_on_sample:
            # A pending sample is always newer than the last one ticked.
            newest = self._pending_sample[0] if self._pending_sample is not None else self._last_sample_ns
            if newest is not None and stamp_ns <= newest:
                self.repeated_samples += 1     # a sample already ticked (or waiting): one reference per instant
                return
            self._pending_sample = (stamp_ns, time.monotonic())
            self.sample_waits += int(self._waiting_for_command())
            self._tick_pending_sample()

    def _on_commanded(self, msg) -> None:
        q = self.gates["commanded"].parse(msg)
        if q is None:
            return
        self._command_ns = stamp_to_ns(msg.header.stamp)
        if self.phase_from_first_command and self._started and not self._commanded:
            # The command's stamp is the driver sample it answers (a lockstep controller stamps it so): the
            # hand's first step, whenever the message arrives; an unstamped command counts from its arrival.
            start_s = self._command_ns * 1e-9 if self._command_ns > 0 else now_s(self)
            self.runtime.reset(self._observed_q, start_s=start_s)
            self.get_logger().info("first command: phase clock restarted at the hand's first step")
        self._commanded = True
        if self.history_source == "commanded":
            self._history_q = q
        if self.tick_on_sample:
            self._tick_pending_sample()

    def _on_restart(self, request, response):
        self._started = False
        self._commanded = False
        self._history_q = None
        self._pending_sample = self._last_sample_ns = self._command_ns = None
        response.success, response.message = True, "the next joint state starts a new episode"
        self.get_logger().info(response.message)
        return response

    def _waiting_for_command(self) -> bool:
        """tick_on_sample: the pending sample's history needs the command answering the last sample ticked, and it
        has not come (before the first command every sample is ticked at once)."""
        if self.history_source != "commanded" or not self._commanded or self._last_sample_ns is None:
            return False
        return self._command_ns is None or self._command_ns < self._last_sample_ns

    def _tick_pending_sample(self) -> None:
        if self._pending_sample is not None and not self._waiting_for_command():
            self._tick_sample()

    def _check_sample_wait(self) -> None:
        """Steady timer (tick_on_sample): a sample that waited sample_wait_s for its command is ticked with the
        newest command there is (the controller stopped or lags)."""
        if self._pending_sample is not None and time.monotonic() - self._pending_sample[1] >= self.sample_wait_s:
            self.sample_wait_timeouts += 1
            self._tick_sample()

    def _tick_sample(self) -> None:
        stamp_ns, _ = self._pending_sample
        self._pending_sample = None
        self._last_sample_ns = stamp_ns
        self._tick(stamp_ns)

    def _tick(self, at_ns: int | None = None) -> None:
        """One reference: at the node clock's now (the rate_hz timer), or at a sample's stamp (ns, tick_on_sample)."""
        self.stats.tick(time.monotonic())
        if not self._started or self._history_q is None:
            return
        self.runtime.observe(self._history_q)
        result = self.runtime.tick(now_s(self) if at_ns is None else at_ns * 1e-9)
        if result.holding:
            self.holds += 1
        missed = self.runtime.missed_deadlines
        if missed > self._reported_missed and time.monotonic() - self._last_missed_warn > MISSED_WARN_PERIOD_S:
            self.get_logger().warning(f"missed ACT query deadlines: {missed} so far "
                                      f"({self.runtime.queries} queries)")
            self._reported_missed, self._last_missed_warn = missed, time.monotonic()
        if result.q_ref is None:
            return
        stamp = self.get_clock().now() if at_ns is None else ns_to_time(at_ns)
        self.joint_pub.publish(array_to_joint_state(result.q_ref, self.spec, stamp=stamp))
        self.force_pub.publish(force_array_to_msg(result.force_ref, self.spec))
        self.published += 1

    def on_shutdown(self) -> None:
        log = report_logger(self)
        report = {"node": self.get_name(), "references": self.published, "holds": self.holds,
                  **self.runtime.stats(), "publish": self.stats.summary()}
        if self.tick_on_sample:
            report.update(sample_waits=self.sample_waits, sample_wait_timeouts=self.sample_wait_timeouts,
                          repeated_samples=self.repeated_samples)
        log.info(f"inputs: {drop_summary(self.gates.values())}")
        log.info(f"act stats: {json.dumps(report)}")
        self.runtime.close()


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the ACT reference server (``act_node --ros-args -p task:=tongs``) until Ctrl-C."""
    return run_nodes(lambda: [ACTNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
