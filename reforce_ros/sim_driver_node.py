"""sim_driver_node: the MuJoCo hand-and-object scene as a ROS 2 hand driver.

Subscribes
  /xhand/joint_command   sensor_msgs/JointState (by name), the position set-points q_cmd (rad)
  /xarm/wrist_target     geometry_msgs/PoseStamped, the palm (hand base frame) pose in the
                         simulation's world frame (parameter ``world_frame``, default "world":
                         z up, metres, unit quaternion x y z w). It moves the mocap palm directly
                         (no arm dynamics); once a target arrived the scripted palm lift stops.
Publishes, every control period (``control_rate_hz``, paced to real time by a steady-clock timer,
or ``real_time_factor`` times real time)
  /xhand/joint_states    sensor_msgs/JointState: q (rad), stamped with the measurement time
  /xhand/fingertip_force std_msgs/Float32MultiArray: normal force per fingertip (N) through the
                         sensor model (noise, bias, latency of the scene's SimConfig)
  /clock                 rosgraph_msgs/Clock with the simulation time, when ``publish_clock``

Lockstep (``lockstep:=true``, for runs that must not depend on the machine's timing): from the
first command on, the simulation advances only once the command answering the last published
measurement has arrived, that is, a joint command stamped at or after that measurement's stamp (an
event-driven controller, ``tick_on_force:=true``, stamps its command with the joint states it
answers; a timer-driven one with its clock). The timer still paces the steps (never faster than
``real_time_factor``); a step waits at most ``lockstep_timeout_s`` (wall clock), then goes ahead
with the held command and a throttled warning, counted in the shutdown report. Commands stamped
before the newest one applied are dropped (``stale_command``). Until the first command the scene is
held in its initial state (published every period with the clock running; no physics step, so no
sensor noise drawn): the episode starts from exactly the state an offline rollout starts from,
however long the driver waited (simulation stamps: the held time plus the simulation time). Off by default: the driver then
steps on its timer whatever the controller does, as a real hand does.

The scene comes from ``scene_file`` (the scene.json next to a reference bag, or a bag directory)
or else a drawn object of ``object_family``. Before the first command the fingers hold the scene's
initial joints; afterwards the last valid command is held until a new one arrives. The object's
support is released ``release_support_after_s`` after the first command (default: the scene
file's value), softened over ``support_release_s`` first (default the scene file's, 0 = at once), and
the scene's palm lift starts then (``apply_palm_lift``). The episode script
and the stepping are ``reforce_core.sim.episode_script.ScriptedHandSim``; wrist targets are read
by ``reforce_msgs_py.validation.pose_stamped_to_arrays``.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.data.scenes import scene_for_family
from reforce_core.sim.episode_script import ScriptedHandSim, release_time_s
from reforce_core.sim.scene_file import load_scene
from reforce_msgs_py.conversions import (
    array_to_joint_state,
    force_array_to_msg,
    joint_state_to_array,
    ns_to_time,
    pose_stamped_to_arrays,
)
from reforce_msgs_py.qos import clock_publisher_qos, command_subscription_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (
    CHAIN_EXECUTOR,
    InputGate,
    TickStats,
    declare,
    declare_hand,
    executor_choice,
    main_guard,
    report_logger,
    resolved,
    run_nodes,
    timer_due_in_s,
)

NODE_NAME = "sim_driver"


class SimDriverNode(Node):
    """Steps a ``ScriptedHandSim`` each control period with the latest joint command and publishes q and F."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        scene_file = declare(self, "scene_file", "", "scene.json (or a bag directory holding one) to simulate; "
                             "empty: draw an object of object_family", read_only=True)
        family = declare(self, "object_family", "cylinder", "object family when no scene_file is given "
                         "(cylinder, box, sphere, capsule, paper_cup)", read_only=True)
        scene_seed = declare(self, "scene_seed", 0, "seed of the drawn object when no scene_file is given",
                             read_only=True)
        rate_hz = declare(self, "control_rate_hz", 100.0, "control rate (Hz): one simulation step and one "
                          "joint_states + fingertip_force message per period", read_only=True)
        release_s = declare(self, "release_support_after_s", -1.0, "s after the first joint command at which "
                            "the object's support is released; negative: the scene file's value (never without one)")
        support_release_s = float(declare(self, "support_release_s", -1.0, "s the object's support takes to go once "
                                          "released: its welds soften over this long, then switch off (0: at once); "
                                          "negative: the scene file's value (0 without one)", read_only=True))
        apply_lift = declare(self, "apply_palm_lift", True, "apply the scene's palm lift (m, from the "
                             "support release) while no wrist target has arrived")
        self.publish_clock = declare(self, "publish_clock", False, "publish /clock with the simulation time and "
                                     "stamp messages with it (run the other nodes with use_sim_time:=true)",
                                     read_only=True)
        self.world_frame = declare(self, "world_frame", "world", "frame_id expected on wrist targets: the "
                                   "simulation world (z up, m); other frames are dropped")
        self.publish_force = declare(self, "publish_force", True, "publish /xhand/fingertip_force (set false "
                                     "at run time to simulate a dead tactile sensor)")
        sensor_seed = declare(self, "sensor_seed", -1, "seed of the force sensor noise; negative: the scene's",
                              read_only=True)
        real_time_factor = float(declare(self, "real_time_factor", 1.0, "simulated seconds per wall-clock second "
                                         "(< 1 slows the simulation, e.g. so that a loaded machine keeps up on sim "
                                         "time; the physics step is unchanged)", read_only=True))
        if not 0.01 <= real_time_factor <= 100.0:
            raise ValueError(f"real_time_factor must be in 0.01..100, got {real_time_factor}")
        self.lockstep = bool(declare(self, "lockstep", False, "advance the simulation only once the command "
                                     "answering the last measurement (stamped at or after it) has arrived, from the "
                                     "first command on; default false: step on the timer whatever comes",
                                     read_only=True))
        self.lockstep_timeout_s = float(declare(self, "lockstep_timeout_s", 1.0, "with lockstep: longest wait "
                                                "(wall-clock s) for that command before stepping anyway with a "
                                                "warning", read_only=True))
        if not self.lockstep_timeout_s > 0:
            raise ValueError(f"lockstep_timeout_s must be positive (s), got {self.lockstep_timeout_s}")
        self.min_subscribers = int(declare(self, "min_subscribers", 0, "hold the first simulation step (and, with "
                                           "publish_clock, the simulation clock) until /xhand/joint_states and "
                                           "/xhand/fingertip_force each have this many matched subscriptions, e.g. "
                                           "2 for a controller and a recorder that must see the run from its start; "
                                           "0: start at once", read_only=True))
        if self.min_subscribers < 0:
            raise ValueError(f"min_subscribers must be >= 0, got {self.min_subscribers}")
        self._subscribers_matched = self.min_subscribers == 0
        self._wait_logged = False

        scene = load_scene(scene_file) if scene_file else scene_for_family(family, int(scene_seed), self.spec)
        self.hand = ScriptedHandSim(scene, self.spec, control_rate_hz=float(rate_hz),
                                    sensor_seed=None if sensor_seed < 0 else int(sensor_seed),
                                    release_support_after_s=release_time_s(scene, float(release_s)),
                                    apply_palm_lift=bool(apply_lift),
                                    support_release_s=None if support_release_s < 0 else support_release_s)

        topics = DEFAULT_TOPICS
        self.command_gate = InputGate(self, resolved(self, topics.xhand_joint_command), joint_state_to_array, self.spec)
        self.wrist_gate = InputGate(self, resolved(self, topics.xarm_wrist_target),
                                    lambda msg, spec: pose_stamped_to_arrays(msg, self.world_frame), self.spec)
        self.create_subscription(JointState, topics.xhand_joint_command, self._on_command, command_subscription_qos())
        self.create_subscription(PoseStamped, topics.xarm_wrist_target, self._on_wrist_target,
                                 command_subscription_qos())
        self.joint_pub = self.create_publisher(JointState, topics.xhand_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.xhand_fingertip_force, sensor_qos())
        self.clock_pub = self.create_publisher(ClockMsg, topics.clock, clock_publisher_qos()) \
            if self.publish_clock else None
        self.add_on_set_parameters_callback(self._on_parameters)
        self._measurement_ns: int | None = None   # stamp of the last published measurement (ns)
        self._newest_command_ns: int | None = None
        self._answered = True                     # the command for the last measurement arrived
        self._waiting_since: float | None = None  # monotonic s at which a step began to wait for it
        self.held_s = 0.0                         # lockstep: simulated s the scene was held before the first command
        self.lockstep_waits = 0                   # timer ticks that found no answer yet
        self.lockstep_timeouts = 0
        period_s = self.hand.control_dt_s / real_time_factor   # wall-clock period of one simulation step
        self.stats = TickStats(period_s)
        self.timer = self.create_timer(period_s, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        release = self.hand.script.release_support_after_s
        self.get_logger().info(
            f"simulating {scene.object['family']} ({scene_file or f'drawn, seed {scene_seed}'}) at "
            f"{rate_hz:g} Hz; support release "
            f"{'never' if release is None else f'{release:.3f} s after the first command'}"
            f"{'' if release is None else self._release_how()}")

    def _release_how(self) -> str:
        steps = self.hand.release.steps
        return ", at once" if steps == 0 else \
            f", softened over {steps} control periods ({steps * self.hand.control_dt_s:.3f} s) first"

    # ------------------------------------------------------------- callbacks
    def _on_parameters(self, params):
        script = self.hand.script
        for p in params:
            if p.name == "publish_force":
                self.publish_force = bool(p.value)
            elif p.name == "apply_palm_lift":
                script.apply_palm_lift = bool(p.value)
            elif p.name == "world_frame":
                self.world_frame = str(p.value)
            elif p.name == "release_support_after_s":
                script.release_support_after_s = release_time_s(self.hand.scene, float(p.value))
        return SetParametersResult(successful=True)

    def _on_command(self, msg: JointState) -> None:
        q = self.command_gate.parse(msg)
        if q is None:
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.lockstep and self._newest_command_ns is not None and stamp_ns < self._newest_command_ns:
            self.command_gate.reject("stale_command", "stamped before the newest command applied")
            return
        self._newest_command_ns = stamp_ns
        if self.hand.command(q):
            self.stats = TickStats(self.stats.period_s)   # deadlines count from the start of control
            self.get_logger().info("first joint command: episode clock started"
                                   + (" (lockstep: each step waits for its command)" if self.lockstep else ""))
            self._answered = True
        elif self._measurement_ns is not None and stamp_ns >= self._measurement_ns:
            self._answered = True
        if self._answered and self._waiting_since is not None:
            self._advance()   # a step that was waiting for this command goes now

    def _on_wrist_target(self, msg: PoseStamped) -> None:
        pose = self.wrist_gate.parse(msg)
        if pose is not None and self.hand.set_wrist_target(pose.position_m, pose.quat_wxyz):
            self.get_logger().info(f"wrist target received: palm at {np.round(pose.position_m, 4).tolist()} m "
                                   f"({self.world_frame}); scripted palm lift off")

    # ------------------------------------------------------------------ tick
    def _tick(self) -> None:
        if not self._subscribers_matched and not self._wait_for_subscribers():
            return
        now = time.monotonic()
        self.stats.tick(now, timer_due_in_s(self.timer))
        if self.lockstep and self.hand.script.first_command_s is not None and not self._answered:
            if self._waiting_since is None:
                self._waiting_since = now
                self.lockstep_waits += 1
            if now - self._waiting_since < self.lockstep_timeout_s:
                return
            self.lockstep_timeouts += 1
            if self.lockstep_timeouts == 1 or self.lockstep_timeouts % 100 == 0:
                self.get_logger().warning(
                    f"lockstep: no command for the measurement at {self._measurement_ns * 1e-9:.3f} s within "
                    f"{self.lockstep_timeout_s:g} s; stepping with the held command ({self.lockstep_timeouts} "
                    "timeouts so far)")
        self._advance()

    def _wait_for_subscribers(self) -> bool:
        """True once both measurement topics have ``min_subscribers`` matched subscriptions (then latched); logs
        the wait once."""
        counts = [pub.get_subscription_count() for pub in (self.joint_pub, self.force_pub)]
        if min(counts) >= self.min_subscribers:
            self._subscribers_matched = True
            self.get_logger().info(f"{self.min_subscribers} matched subscription(s) per measurement topic: "
                                   "simulation started")
            self.stats = TickStats(self.stats.period_s)   # the wait is not a missed deadline
            return True
        if not self._wait_logged:
            self._wait_logged = True
            self.get_logger().info(f"waiting for {self.min_subscribers} matched subscription(s) on "
                                   "/xhand/joint_states and /xhand/fingertip_force before the first step")
        return False

    def _advance(self) -> None:
        """One simulation step with the held command; publish what it measured."""
        self._waiting_since = None
        if self.lockstep and self.hand.script.first_command_s is None:
            self.held_s += self.hand.control_dt_s   # held in the initial state until the first command
            step = self.hand.measure()
        else:
            step = self.hand.step()
        for event in step.events:
            self.get_logger().info(event)
        if step.failure is not None:
            self.get_logger().error(step.failure)
            return
        stamp = ns_to_time(int(round((self.held_s + step.time_s) * 1e9))) if self.publish_clock \
            else self.get_clock().now()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        self._measurement_ns = stamp.nanoseconds if hasattr(stamp, "nanoseconds") else \
            stamp.sec * 1_000_000_000 + stamp.nanosec
        self._answered = False
        self.joint_pub.publish(array_to_joint_state(step.q_obs, self.spec, stamp=stamp))
        if self.publish_force:
            self.force_pub.publish(force_array_to_msg(step.force_n, self.spec))

    def on_shutdown(self) -> None:
        log = report_logger(self)
        report = {"node": self.get_name(), "counted_from": "the first command", **self.stats.summary(),
                  "sim_failures": self.hand.failures,
                  **({"lockstep_waits": self.lockstep_waits, "lockstep_timeouts": self.lockstep_timeouts}
                     if self.lockstep else {}),
                  "drops": {g.topic: g.drops.counts for g in (self.command_gate, self.wrist_gate)}}
        log.info(f"tick stats: {json.dumps(report)}")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the simulation driver (``sim_driver_node --ros-args -p scene_file:=bags/NAME``)."""
    return run_nodes(lambda: [SimDriverNode()], args,
                     executor_factory=executor_choice(sys.argv if args is None else args, CHAIN_EXECUTOR))


if __name__ == "__main__":
    raise SystemExit(main())
