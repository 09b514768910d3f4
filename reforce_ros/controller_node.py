"""ControllerNode: one node class for every controller of the registry (reforce, admittance, replay).

Subscribes (sensor QoS)
  /xhand/joint_states                 sensor_msgs/JointState, observed q (rad), any name order
  /xhand/fingertip_force              std_msgs/Float32MultiArray, measured F (N), finger order
  /reforce/reference/joint_states     sensor_msgs/JointState, reference q* (rad)
  /reforce/reference/fingertip_force  std_msgs/Float32MultiArray, reference F* (N)
Publishes (command QoS), once per period of a ``rate_hz`` timer on the node clock
  /xhand/joint_command                sensor_msgs/JointState, q_cmd (rad)

Each tick goes through ``reforce_core.live_loop.LiveLoop``: with an input older than
``staleness_timeout_s`` (or never received) it holds the last command (logged once when it
starts holding and once when it resumes); ``force_cap_n`` backs off fingers above their cap (the
``cap_*`` parameters: look-ahead, hold band, back-off, lead limit; see ``LiveLoopConfig``);
every command is inside the joint limits and within ``max_step_rad`` of the previous one.
Malformed messages (non-finite, wrong size, unknown / missing / duplicate joint names) are
dropped, counted per reason and warned about at most every few seconds per reason.
Arrival times come from the node clock, so ``use_sim_time:=true`` runs the loop on /clock.

Callback structure. Timer mode (default): one step per ``rate_hz`` tick. ``tick_on_force:=true``
(event-driven): the driver paces the loop, one step as soon as a driver sample is complete (joint
states and fingertip forces both new since the last step), and the command is stamped with that
sample's joint-state stamp (the measurement it answers; a lockstep sim_driver_node waits for it);
the timer then only steps when no step came for 1.5 periods (node clock), so the hold logic still
runs when the driver goes quiet. ``revise_on_reference:=true``: a new reference (q* and F*) that
arrives after this period's step redoes that step from the controller state before it
(``LiveLoop.revise``) and publishes the revised command, same stamp: still one controller step per
period, and the command the driver applies next carries the newest reference. A step that held for want
of the reference (the first period: the player's first reference comes after the driver's sample of the
same instant) is taken when that reference arrives, answering the same sample, so the graph starts on
the reference's first tick as the offline rollout does, not one period later. ``reference_wait_s`` > 0
(wall clock, for a reference player on the driver's clock): a complete driver sample waits for a
reference stamped at or after it before it is stepped (a steady-clock timer ends the wait and steps with
the newest), and a reference of a later instant than the last command's sample revises nothing.
"""
from __future__ import annotations

import json
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.controllers.registry import CONTROLLER_NAMES, check_controller_name, make_controller
from reforce_core.force_cap_presets import live_loop_cap_settings
from reforce_core.live_loop import DEFAULT_MAX_STEP_RAD, LiveLoop, LiveLoopConfig
from reforce_msgs_py.conversions import array_to_joint_state, force_msg_to_array, joint_state_to_array, stamp_to_ns
from reforce_msgs_py.qos import command_publisher_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (
    CHAIN_EXECUTOR,
    InputGate,
    TickStats,
    declare,
    declare_hand,
    drop_summary,
    executor_choice,
    main_guard,
    now_s,
    report_logger,
    resolved,
    run_nodes,
    timer_due_in_s,
)

NODE_NAMES = {"reforce": "tracker", "admittance": "admittance", "replay": "replay_controller"}
"""Default node name per controller (the key of its section in a parameter YAML)."""


class ControllerNode(Node):
    """Closes the loop for the controller ``controller`` ("reforce", "admittance" or "replay")."""

    def __init__(self, controller: str, **kwargs):
        check_controller_name(controller)
        super().__init__(kwargs.pop("node_name", NODE_NAMES[controller]), **kwargs)
        self.controller_name = controller
        self.spec = declare_hand(self)
        rate_hz = declare(self, "rate_hz", 100.0, "control rate (Hz): one joint command per period", read_only=True)
        staleness = declare(self, "staleness_timeout_s", 0.25, "hold the last command when any input is older "
                            "than this (s)", read_only=True)
        max_step = declare(self, "max_step_rad", DEFAULT_MAX_STEP_RAD, "largest change of any joint command "
                           "between two ticks (rad)", read_only=True)
        caps = declare(self, "force_cap_n", None, "fingertip force cap (N): unset for none, one value for every "
                       "finger or one per finger in finger order", dynamic_typing=True, read_only=True)
        backoff = declare(self, "cap_backoff_rad", 0.01, "flexion back-off per tick of a finger above its cap (rad)",
                          read_only=True)
        backoff_gain = declare(self, "cap_backoff_gain_rad_per_n", 0.0, "extra flexion back-off per tick per Newton "
                               "of predicted force over the cap (rad/N)", read_only=True)
        hold_fraction = declare(self, "cap_hold_fraction", 1.0, "above this fraction of its cap a finger's flexion "
                                "joints may not close further (1.0: no hold band)", read_only=True)
        from_observed = declare(self, "cap_backoff_from_observed", False, "back a capped finger off from the lower "
                                "of its last command and its observed joints (false: from the last command)",
                                read_only=True)
        max_lag = declare(self, "cap_backoff_max_lag_rad", 0.0, "with a force cap: a finger over its cap has no "
                          "flexion command more than this below its observed joint (rad; 0: no limit)", read_only=True)
        lookahead = declare(self, "cap_lookahead_steps", 0.0, "the cap acts on the measured force plus this many "
                            "ticks of its rise since the last tick (ticks; 0: the measured force)", read_only=True)
        lookahead_from = declare(self, "cap_lookahead_from_n", 0.0, "with cap_lookahead_steps: count the rise "
                                 "only of a finger whose last reading was above this, one already in contact (N; 0: "
                                 "every rise)", read_only=True)
        max_lead = declare(self, "cap_max_lead_rad", 0.0, "with a force cap: no flexion command may exceed its "
                           "observed joint by more than this (rad; 0: no limit)", read_only=True)
        lead_above = declare(self, "cap_lead_above_n", -1.0, "with cap_max_lead_rad: limit the lead only of fingers "
                             "whose measured force or force reference is above this (N; negative: every finger "
                             "always)", read_only=True)
        contact_step = declare(self, "cap_contact_step_rad", 0.0, "with a force cap: the largest closing step per "
                               "tick of a finger under the lead gate (rad; 0: max_step_rad)", read_only=True)
        lead_hold = declare(self, "cap_lead_hold_s", 0.0, "a finger stays under the lead gate this long after its "
                            "force or force reference was last above cap_lead_above_n (s)", read_only=True)
        lead_whole_hand = declare(self, "cap_lead_whole_hand", False, "one finger under the lead gate puts every "
                                  "finger under it", read_only=True)
        anti_windup = declare(self, "cap_anti_windup", False, "with a force cap: the controller continues from the "
                              "command the cap let through instead of its own (anti-windup)", read_only=True)
        stall_lead = declare(self, "cap_stall_lead_rad", 0.0, "with a force cap: a stalled finger (flexion joints "
                             "still, fingertip and force reference low) may lead its observed joints by at most "
                             "this (rad; 0: off)", read_only=True)
        stall_speed = declare(self, "cap_stall_speed_rad", 0.005, "with cap_stall_lead_rad: a finger whose flexion "
                              "joints moved at most this since the last tick is still (rad per tick)", read_only=True)
        stall_below = declare(self, "cap_stall_below_n", 0.1, "with cap_stall_lead_rad: a stalled finger's "
                              "fingertip reads under this (N)", read_only=True)
        stall_ref_below = declare(self, "cap_stall_ref_below_n", 0.0, "with cap_stall_lead_rad: a stalled "
                                  "finger's force reference is under this (N; 0: any)", read_only=True)
        self.tick_on_force = bool(declare(self, "tick_on_force", False, "event-driven: step once per driver sample, "
                                          "as soon as its joint states and fingertip forces have both arrived "
                                          "(command stamped with the sample's stamp); the rate_hz timer then only "
                                          "steps when none came for 1.5 periods (hold logic keeps working)",
                                          read_only=True))
        self.revise_on_reference = bool(declare(self, "revise_on_reference", False, "when a new reference (q* "
                                                "and F*) arrives after this period's step, redo that step with it "
                                                "from the state before it and publish the revised command",
                                                read_only=True))
        self.reference_wait_s = float(declare(self, "reference_wait_s", 0.0, "with tick_on_force: a driver sample "
                                              "waits up to this long (wall clock, s) for a reference stamped at or "
                                              "after it (the reference of its own instant, from a player on the "
                                              "driver's clock) before it is stepped with the newest one; 0: no wait",
                                              read_only=True))
        if not (self.reference_wait_s >= 0 and self.reference_wait_s < float("inf")):
            raise ValueError(f"reference_wait_s must be a finite number of seconds >= 0, got {self.reference_wait_s}")
        options = self._controller_options(controller, float(rate_hz), float(max_step))
        self.controller = make_controller(controller, self.spec, **options)
        cap_parameters = {"force_cap_n": caps, "cap_backoff_rad": backoff, "cap_backoff_gain_rad_per_n": backoff_gain,
                          "cap_hold_fraction": hold_fraction, "cap_backoff_from_observed": from_observed,
                          "cap_backoff_max_lag_rad": max_lag,
                          "cap_lookahead_steps": lookahead, "cap_lookahead_from_n": lookahead_from,
                          "cap_max_lead_rad": max_lead,
                          "cap_lead_above_n": lead_above, "cap_contact_step_rad": contact_step,
                          "cap_lead_hold_s": lead_hold, "cap_lead_whole_hand": lead_whole_hand,
                          "cap_anti_windup": anti_windup, "cap_stall_lead_rad": stall_lead,
                          "cap_stall_speed_rad": stall_speed, "cap_stall_below_n": stall_below,
                          "cap_stall_ref_below_n": stall_ref_below}
        self.loop = LiveLoop(self.controller, self.spec, LiveLoopConfig(
            staleness_timeout_s=float(staleness), max_step_rad=float(max_step),
            **live_loop_cap_settings(cap_parameters, self.spec.n_fingers, tuple(self.spec.finger_names)),
            revisable=self.revise_on_reference))

        topics = DEFAULT_TOPICS
        inputs = (("joint_states", JointState, topics.xhand_joint_states, joint_state_to_array),
                  ("fingertip_force", Float32MultiArray, topics.xhand_fingertip_force, force_msg_to_array),
                  ("reference_joints", JointState, topics.reference_joint_states, joint_state_to_array),
                  ("reference_force", Float32MultiArray, topics.reference_fingertip_force, force_msg_to_array))
        self.gates: dict[str, InputGate] = {}
        for which, msg_type, topic, converter in inputs:
            self.gates[which] = InputGate(self, resolved(self, topic), converter, self.spec)
            self.create_subscription(msg_type, topic, lambda msg, w=which: self._on_input(w, msg), sensor_qos())
        self.command_pub = self.create_publisher(JointState, topics.xhand_joint_command, command_publisher_qos())
        self.published = 0
        self._capped: tuple[str, ...] = ()
        self._step_errors = 0
        self._started = False
        self._last_step_node_s = -float("inf")   # node-clock time of the last step (s)
        self._new_since_step: set[str] = set()   # inputs that arrived since the last step or revision
        self._joint_stamp = None                 # header stamp of the newest joint states
        self._command_stamp = None               # stamp of the last command (a revision keeps it)
        self._held_sample_stamp = None           # stamp of a driver sample whose step held (inputs missing)
        self._reference_stamp_ns = None          # header stamp of the newest complete reference (q* and F*), ns
        self._reference_parts: set[str] = set()  # parts of the next reference that have arrived
        self._reference_joints_stamp_ns = None   # header stamp of the newest reference joints, ns
        self._awaiting_sample = None             # (stamp, steady s) of a sample waiting for its instant's reference
        self.revisions = 0
        self.unanswered_samples = 0              # tick_on_force: driver samples superseded before a step
        self._sample_pending = False
        self.stats = TickStats(1.0 / float(rate_hz))
        self.timer = self.create_timer(1.0 / float(rate_hz), self._tick)
        self.reference_waits = 0                 # samples that waited for their reference; timeouts among them
        self.reference_wait_timeouts = 0
        if self.reference_wait_s > 0:
            # A wall-clock timer: in lockstep the simulation clock stands still while the sample waits.
            self.wait_timer = self.create_timer(min(0.01, self.reference_wait_s), self._check_reference_wait,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"{controller} controller at {rate_hz:g} Hz ({self._describe(options)}; "
                               f"max step {float(max_step):g} rad, staleness {float(staleness):g} s, "
                               f"force cap {self.loop.config.describe_cap()}); "
                               f"waiting for joint states, forces and the reference")

    # ------------------------------------------------------------- set-up
    def _controller_options(self, controller: str, rate_hz: float, max_step_rad: float) -> dict:
        if controller == "reforce":
            checkpoint = declare(self, "checkpoint", "", "ReForce checkpoint (.pt); empty: the shipped "
                                 "models/reforce_default.pt", read_only=True)
            return {"checkpoint": checkpoint} if checkpoint else {}
        if controller == "admittance":
            gains = declare(self, "gains_file", "", "admittance gains JSON; empty: the shipped "
                            "models/admittance_gains.json (or the built-in defaults)", read_only=True)
            options = {"control_rate_hz": rate_hz, "max_step_rad": max_step_rad}
            if gains:
                options["gains_path"] = gains
            return options
        return {}

    @staticmethod
    def _describe(options: dict) -> str:
        return ", ".join(f"{k}={v}" for k, v in options.items()) or "defaults"

    # ------------------------------------------------------------- callbacks
    DRIVER_SAMPLE = frozenset({"joint_states", "fingertip_force"})
    REFERENCE = frozenset({"reference_joints", "reference_force"})

    def _on_input(self, which: str, msg) -> None:
        value = self.gates[which].parse(msg)
        if value is None:
            return
        self.loop.update(which, value, now_s(self))
        if which == "joint_states":
            self._joint_stamp = msg.header.stamp
            self.unanswered_samples += int(self.tick_on_force and self._sample_pending)
            self._sample_pending = True
        self._new_since_step.add(which)
        if which in self.REFERENCE:
            if which == "reference_joints":
                self._reference_joints_stamp_ns = stamp_to_ns(msg.header.stamp)
            self._reference_parts.add(which)
            if self.REFERENCE <= self._reference_parts:       # q* and F* of one reference, in either order
                self._reference_parts.clear()
                self._reference_stamp_ns = self._reference_joints_stamp_ns
        if self.tick_on_force and self.DRIVER_SAMPLE <= self._new_since_step:
            if self._reference_is_behind(self._joint_stamp):
                self._awaiting_sample = (self._joint_stamp, time.monotonic())
                self.reference_waits += 1
                self._new_since_step -= self.DRIVER_SAMPLE
            else:
                self._step(self._joint_stamp)
        elif self._awaiting_sample is not None and which in self.REFERENCE \
                and not self._reference_is_behind(self._awaiting_sample[0]):
            self._step_awaiting()   # the awaited sample's own reference came
        elif (self.revise_on_reference and self.REFERENCE <= self._new_since_step
              and self._held_sample_stamp is not None and self._held_sample_stamp == self._joint_stamp):
            self._step(self._joint_stamp)   # the sample's step held for want of this reference: take it now
        elif (self.revise_on_reference and self.REFERENCE <= self._new_since_step and self._command_stamp is not None
              and not self._reference_of_a_later_sample()):
            self._new_since_step -= self.REFERENCE
            self._revise()

    def _reference_is_behind(self, sample_stamp) -> bool:
        """With ``reference_wait_s``: the newest complete reference is stamped before the sample (its own
        instant's reference is still to come)."""
        if self.reference_wait_s <= 0 or sample_stamp is None:
            return False
        return self._reference_stamp_ns is None or self._reference_stamp_ns < stamp_to_ns(sample_stamp)

    def _reference_of_a_later_sample(self) -> bool:
        """With ``reference_wait_s``: the newest reference belongs to an instant after the last command's
        sample, so it is the next sample's, not a late one for this step (no revision)."""
        return (self.reference_wait_s > 0 and self._reference_stamp_ns is not None
                and self._reference_stamp_ns > stamp_to_ns(self._command_stamp))

    def _step_awaiting(self) -> None:
        sample_stamp, _ = self._awaiting_sample
        self._awaiting_sample = None
        self._step(sample_stamp)

    def _check_reference_wait(self) -> None:
        """Steady timer: a sample that waited ``reference_wait_s`` for its reference is stepped with the newest
        (the reference stream ended or lags; the loop's staleness rules still apply)."""
        if self._awaiting_sample is not None and time.monotonic() - self._awaiting_sample[1] >= self.reference_wait_s:
            self.reference_wait_timeouts += 1
            self._step_awaiting()

    def _tick(self) -> None:
        if self.tick_on_force and now_s(self) - self._last_step_node_s < 1.5 * self.stats.period_s:
            return
        if self._awaiting_sample is not None:
            return   # the wait timer steps it
        self._step(None, timer_due_in_s(self.timer))

    def _revise(self) -> None:
        try:
            result = self.loop.revise(now_s(self))
        except ValueError as err:
            self._count_step_error(err)
            return
        if result is not None:
            self.revisions += 1
            self.command_pub.publish(array_to_joint_state(result.q_cmd, self.spec, stamp=self._command_stamp))

    def _count_step_error(self, err: ValueError) -> None:
        self._step_errors += 1
        if self._step_errors == 1 or self._step_errors % 500 == 0:
            self.get_logger().error(f"{self.controller_name} step failed ({self._step_errors} so far): {err}")

    def _step(self, sample_stamp, next_due_in_s: float | None = None) -> None:
        """One control step; the command is stamped ``sample_stamp`` (the driver sample it answers) or now.
        ``next_due_in_s``: the timer's, on a timer step (for the deadline statistics)."""
        self.stats.tick(time.monotonic(), None if self.tick_on_force else next_due_in_s)
        if sample_stamp is not None:
            self._sample_pending = False
        now = now_s(self)
        self._last_step_node_s = now
        # A timer step (no driver sample came) leaves a half-arrived sample pending, so the next
        # event step still pairs joint states and forces of one driver period.
        self._new_since_step -= self.REFERENCE if sample_stamp is None else self._new_since_step.copy()
        try:
            result = self.loop.tick(now)
        except ValueError as err:  # a controller refusing its input; hold the last command
            self._count_step_error(err)
            result = None
        if result is not None and result.changed:
            if result.holding:
                self.get_logger().warning(f"holding the last command: {result.reason}")
            elif self._started:
                self.get_logger().info("inputs fresh again: resumed control")
            else:
                self.stats = TickStats(self.stats.period_s)   # deadlines count from the start of control
                self.unanswered_samples = 0
                self.get_logger().info("all inputs received: control started")
            self._started = self._started or not result.holding
        if result is not None and result.capped != self._capped:
            self._capped = result.capped
            if result.capped:
                self.get_logger().warning(f"force cap: backing off {', '.join(result.capped)}")
            else:
                self.get_logger().info("force cap: every finger below its cap")
        held = result is None or result.holding
        self._held_sample_stamp = sample_stamp if sample_stamp is not None and held else None
        q_cmd = self.loop.last_command if result is None else result.q_cmd
        if q_cmd is None:
            return
        self._command_stamp = sample_stamp if sample_stamp is not None else self.get_clock().now().to_msg()
        self.command_pub.publish(array_to_joint_state(q_cmd, self.spec, stamp=self._command_stamp))
        self.published += 1

    def on_shutdown(self) -> None:
        log = report_logger(self)
        report = {"node": self.get_name(), "controller": self.controller_name, "commands": self.published,
                  "counted_from": "control start",
                  "revisions": self.revisions,
                  **({"reference_waits": self.reference_waits, "reference_wait_timeouts": self.reference_wait_timeouts}
                     if self.reference_wait_s > 0 else {}),
                  **({"unanswered_driver_samples": self.unanswered_samples} if self.tick_on_force else {}),
                  **self.stats.summary(), "drops": {g.topic: g.drops.counts for g in self.gates.values()}}
        log.info(f"inputs: {drop_summary(self.gates.values())}")
        log.info(f"tick stats: {json.dumps(report)}")


__all__ = ["CONTROLLER_NAMES", "ControllerNode", "NODE_NAMES"]


def controller_main(controller: str):
    """The console-script ``main`` of a node running ``ControllerNode(controller)`` until Ctrl-C."""
    check_controller_name(controller)

    @main_guard
    def main(args: list[str] | None = None) -> int:
        return run_nodes(lambda: [ControllerNode(controller)], args,
                     executor_factory=executor_choice(sys.argv if args is None else args, CHAIN_EXECUTOR))

    main.__doc__ = f"Run the {controller} controller node until Ctrl-C."
    return main
