"""sim_driver_node: the MuJoCo hand-and-object scene as a ROS 2 hand driver.

Subscribes
  /xhand/joint_command   sensor_msgs/JointState (by name), the position set-points q_cmd (rad)
  /xarm/wrist_target     geometry_msgs/PoseStamped, the palm (hand base frame) pose in the
                         simulation's world frame (parameter ``world_frame``, default "world":
                         z up, metres, unit quaternion x y z w). It moves the mocap palm directly
                         (no arm dynamics); once a target arrived the scripted palm lift stops.
Publishes, every control period (``control_rate_hz``, paced to real time by a steady-clock timer)
  /xhand/joint_states    sensor_msgs/JointState: q (rad), stamped with the measurement time
  /xhand/fingertip_force std_msgs/Float32MultiArray: normal force per fingertip (N) through the
                         sensor model (noise, bias, latency of the scene's SimConfig)
  /clock                 rosgraph_msgs/Clock with the simulation time, when ``publish_clock``

The scene comes from ``scene_file`` (the scene.json next to a reference bag, or a bag directory)
or else a drawn object of ``object_family``. Before the first command the fingers hold the scene's
initial joints; afterwards the last valid command is held until a new one arrives. The object's
support is released ``release_support_after_s`` after the first command (default: the scene
file's value) and the scene's palm lift starts then (``apply_palm_lift``).
"""
from __future__ import annotations

import json
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.data.scenes import scene_for_family
from reforce_core.sim.scene_file import SceneDescription, load_scene
from reforce_core.sim.hand_sim import SimulationUnstable
from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg, joint_state_to_array, ns_to_time
from reforce_msgs_py.qos import clock_publisher_qos, command_subscription_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (InputGate, TickStats, declare, declare_hand, main_guard, report_logger, resolved,
                                run_nodes)

NODE_NAME = "sim_driver"
WRONG_FRAME = "wrong_frame"
NON_FINITE_POSE = "non_finite_pose"


def _pose_arrays(msg: PoseStamped, spec) -> tuple[np.ndarray, np.ndarray]:
    """(position [3] m, quaternion wxyz [4]) of a PoseStamped; ValueError when not finite or not a rotation."""
    p, o = msg.pose.position, msg.pose.orientation
    position = np.array([p.x, p.y, p.z], dtype=float)
    quat = np.array([o.w, o.x, o.y, o.z], dtype=float)
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quat))):
        raise ValueError("pose is not finite")
    norm = float(np.linalg.norm(quat))
    if norm < 1e-6:
        raise ValueError("orientation quaternion has zero length")
    return position, quat / norm


class SimDriverNode(Node):
    """Steps a HandSim each control period with the latest joint command and publishes q and F."""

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
        self.apply_lift = declare(self, "apply_palm_lift", True, "apply the scene's palm lift (m, from the "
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

        self.scene: SceneDescription = load_scene(scene_file) if scene_file else \
            scene_for_family(family, int(scene_seed), self.spec)
        if self.scene.hand != self.spec.name:
            raise ValueError(f"scene {scene_file} is for hand {self.scene.hand}, this driver runs {self.spec.name}")
        self.sim = self.scene.build_sim(self.spec, control_rate_hz=float(rate_hz),
                                        sensor_seed=None if sensor_seed < 0 else int(sensor_seed))
        self.release_after_s = self.scene.release_support_after_s if release_s < 0 else float(release_s)
        self.palm_home = np.asarray(self.scene.palm_position_m, dtype=float)
        self.q_cmd = self.sim.q_cmd()
        self.first_command_sim_s: float | None = None
        self.wrist_target: tuple[np.ndarray, np.ndarray] | None = None
        self.sim_failures = 0

        topics = DEFAULT_TOPICS
        self.command_gate = InputGate(self, resolved(self, topics.xhand_joint_command), joint_state_to_array, self.spec)
        self.wrist_gate = InputGate(self, resolved(self, topics.xarm_wrist_target), _pose_arrays, self.spec)
        self.create_subscription(JointState, topics.xhand_joint_command, self._on_command, command_subscription_qos())
        self.create_subscription(PoseStamped, topics.xarm_wrist_target, self._on_wrist_target,
                                 command_subscription_qos())
        self.joint_pub = self.create_publisher(JointState, topics.xhand_joint_states, sensor_qos())
        self.force_pub = self.create_publisher(Float32MultiArray, topics.xhand_fingertip_force, sensor_qos())
        self.clock_pub = self.create_publisher(ClockMsg, topics.clock, clock_publisher_qos()) \
            if self.publish_clock else None
        self.add_on_set_parameters_callback(self._on_parameters)
        period_s = self.sim.config.control_dt_s
        self.stats = TickStats(period_s)
        self.timer = self.create_timer(period_s, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"simulating {self.scene.object['family']} ({scene_file or f'drawn, seed {scene_seed}'}) at "
            f"{rate_hz:g} Hz; support release "
            f"{'never' if self.release_after_s is None else f'{self.release_after_s:.3f} s after the first command'}")

    # ------------------------------------------------------------- callbacks
    def _on_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name == "publish_force":
                self.publish_force = bool(p.value)
            elif p.name == "apply_palm_lift":
                self.apply_lift = bool(p.value)
            elif p.name == "world_frame":
                self.world_frame = str(p.value)
            elif p.name == "release_support_after_s":
                self.release_after_s = self.scene.release_support_after_s if p.value < 0 else float(p.value)
        return SetParametersResult(successful=True)

    def _on_command(self, msg: JointState) -> None:
        q = self.command_gate.parse(msg)
        if q is None:
            return
        self.q_cmd = self.spec.clip(q)
        if self.first_command_sim_s is None:
            self.first_command_sim_s = self.sim.time_s
            self.get_logger().info("first joint command: episode clock started")

    def _on_wrist_target(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ("", self.world_frame):
            self.wrist_gate.reject(WRONG_FRAME, f"frame_id {msg.header.frame_id!r}, expected {self.world_frame!r}")
            return
        try:
            target = _pose_arrays(msg, self.spec)
        except ValueError as err:
            self.wrist_gate.reject(NON_FINITE_POSE, str(err))
            return
        if self.wrist_target is None:
            self.get_logger().info(f"wrist target received: palm at {np.round(target[0], 4).tolist()} m "
                                   f"({self.world_frame}); scripted palm lift off")
        self.wrist_target = target
        self.wrist_gate.accepted += 1

    # ------------------------------------------------------------------ tick
    def _episode_s(self) -> float | None:
        return None if self.first_command_sim_s is None else self.sim.time_s - self.first_command_sim_s

    def _tick(self) -> None:
        self.stats.tick(time.monotonic())
        elapsed = self._episode_s()
        if elapsed is not None and self.release_after_s is not None and self.sim.object_supported \
                and elapsed >= self.release_after_s:
            self.sim.set_object_supported(False)
            self.get_logger().info(f"object support released at {elapsed:.3f} s after the first command")
        if self.wrist_target is not None:
            self.sim.set_palm_pose(*self.wrist_target)
        elif self.apply_lift and elapsed is not None:
            self.sim.set_palm_pose(self.palm_home + np.array([0.0, 0.0, self.scene.palm_lift_m(elapsed)]))
        try:
            self.sim.step(self.q_cmd)
        except SimulationUnstable as err:
            self.sim_failures += 1
            self.get_logger().error(f"{err}; resetting the scene to its initial state")
            self.sim.reset(self.scene.initial_q(self.spec))
            self.q_cmd, self.first_command_sim_s, self.wrist_target = self.sim.q_cmd(), None, None
            return
        stamp = ns_to_time(int(round(self.sim.time_s * 1e9))) if self.publish_clock else self.get_clock().now()
        if self.clock_pub is not None:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        self.joint_pub.publish(array_to_joint_state(self.sim.q_obs(), self.spec, stamp=stamp))
        if self.publish_force:
            self.force_pub.publish(force_array_to_msg(self.sim.force(), self.spec))

    def on_shutdown(self) -> None:
        log = report_logger(self)
        report = {"node": self.get_name(), **self.stats.summary(), "sim_failures": self.sim_failures,
                  "drops": {g.topic: g.drops.counts for g in (self.command_gate, self.wrist_gate)}}
        log.info(f"tick stats: {json.dumps(report)}")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the simulation driver (``sim_driver_node --ros-args -p scene_file:=bags/NAME``)."""
    return run_nodes(lambda: [SimDriverNode()], args)


if __name__ == "__main__":
    raise SystemExit(main())
