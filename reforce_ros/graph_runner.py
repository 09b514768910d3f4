"""graph_runner: the ReForce graph in one process with one executor (no launch system needed).

    graph_runner --bag bags/cylinder_grasp --controller reforce --duration 5

starts sim_driver (the scene from the bag's scene.json), reference_player (the bag) and the
controller node (tracker / admittance / replay_controller) in this process on one
SingleThreadedExecutor. ``--record FILE.npz`` also records what a user would plot: measured
forces and joints, commands and reference arrivals, with node-clock times (s; simulation time
with ``--sim-time``), and
``reference_start_s`` (arrival of the first reference message, i.e. bag time 0).
``--no-driver`` / ``--no-player`` leave those nodes out (e.g. for a real hand or a live
reference).

Teleoperation: ``--human-bag bags/cylinder_human`` replaces the reference player with the human
side of the graph: human_bag_player (the glove skeleton on /manus/skeleton, the FSR counts as
serial lines into a pseudo-terminal), glove_node, fsr_node (reading that pty as its serial
device, with the bag's fsr_calibration.yaml) and retarget_node (with the bag's retarget.yaml),
which publishes the reference the controller tracks; the driver's scene is the human bag's.
``--executor events`` spins the nodes on rclpy's EventsExecutor instead of the
SingleThreadedExecutor. Standard ``--ros-args`` (``--params-file``, remaps, ``-p``) apply to every node;
command-line options here win over them for the parameters they set.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray

from reforce_core.controllers.registry import CONTROLLER_NAMES
from reforce_core.paths import default_bag
from reforce_core.sim.scene_file import SCENE_FILE
from reforce_msgs_py.conversions import force_msg_to_array, joint_state_to_array
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.qos import command_subscription_qos, sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import declare_hand, main_guard, now_s, run_nodes
from reforce_ros.controller_node import ControllerNode
from reforce_ros.fsr_node import FsrNode
from reforce_ros.glove_node import GloveNode
from reforce_ros.human_bag_player_node import HumanBagPlayerNode
from reforce_ros.reference_player_node import ReferencePlayerNode
from reforce_ros.retarget_node import RetargetNode
from reforce_ros.sim_driver_node import SimDriverNode

RECORDER_NAME = "graph_recorder"
HUMAN_CALIBRATION_FILE = "fsr_calibration.yaml"   # beside a human bag (make-human-bag)
HUMAN_RETARGET_FILE = "retarget.yaml"


EXECUTORS = {"single": SingleThreadedExecutor, "events": EventsExecutor}
"""Executors ``--executor`` chooses from (rclpy's EventsExecutor is experimental in Jazzy)."""


class GraphRecorder(Node):
    """Records measured forces and joints, commands and reference arrivals with node-clock times (s)."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", RECORDER_NAME), **kwargs)
        self.spec = declare_hand(self)
        self.rows: dict[str, list] = {"force": [], "joints": [], "command": [], "reference": [], "reference_force": []}
        topics = DEFAULT_TOPICS
        for key, msg_type, topic, reader, qos in (
                ("force", Float32MultiArray, topics.xhand_fingertip_force, force_msg_to_array, sensor_qos()),
                ("joints", JointState, topics.xhand_joint_states, joint_state_to_array, sensor_qos()),
                ("command", JointState, topics.xhand_joint_command, joint_state_to_array, command_subscription_qos()),
                ("reference", JointState, topics.reference_joint_states, joint_state_to_array, sensor_qos()),
                ("reference_force", Float32MultiArray, topics.reference_fingertip_force, force_msg_to_array,
                 sensor_qos())):
            self.create_subscription(msg_type, topic, lambda msg, k=key, r=reader: self._on(k, r, msg), qos)

    def _on(self, key: str, reader, msg) -> None:
        try:
            value = reader(msg, self.spec)
        except MessageRejected:
            return
        self.rows[key].append((now_s(self), value))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        widths = {"force": self.spec.n_fingers, "joints": self.spec.n_joints, "command": self.spec.n_joints,
                  "reference": self.spec.n_joints, "reference_force": self.spec.n_fingers}
        names = {"force": "force_n", "joints": "q_rad", "command": "command_rad", "reference": "reference_rad",
                 "reference_force": "reference_force_n"}
        for key, rows in self.rows.items():
            out[f"{key}_t_s"] = np.array([t for t, _ in rows], dtype=float)
            out[names[key]] = np.array([v for _, v in rows], dtype=float).reshape(len(rows), widths[key])
        reference_t = out["reference_t_s"]
        out["reference_start_s"] = np.array(reference_t[0] if reference_t.size else np.nan)
        out["finger_names"] = np.array(self.spec.finger_names)
        out["joint_names"] = np.array(self.spec.joint_names)
        return out


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="graph_runner", description=__doc__.split("\n\n")[0],
                                epilog="ROS arguments go after --ros-args, as for any node.")
    p.add_argument("--bag", default="", help="reference bag (with scene.json for the driver); default: shipped bag")
    p.add_argument("--scene", default="", help="scene file for the driver (default: the bag's scene.json)")
    p.add_argument("--controller", default="reforce", choices=CONTROLLER_NAMES, help="controller node to run")
    p.add_argument("--checkpoint", default="", help="ReForce checkpoint (default: models/reforce_default.pt)")
    p.add_argument("--gains-file", default="", help="admittance gains JSON")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: until Ctrl-C)")
    p.add_argument("--start-delay", type=float, default=None, help="reference player start delay (s)")
    p.add_argument("--min-subscribers", type=_positive_int, default=None, metavar="N",
                   help="the reference player waits for N matched subscriptions per reference topic before "
                        "playing, and the driver for N per measurement topic before its first step (default: the "
                        "player 1, the controller; the driver none). 2 when a recorder or a monitor outside this "
                        "process must see the run from its start")
    p.add_argument("--loop", action="store_true", help="loop the bag")
    p.add_argument("--until-bag-end", type=float, default=None, metavar="TAIL_S",
                   help="stop TAIL_S seconds (node clock) after the bag has been played once")
    p.add_argument("--record", default="", help="write a recording (.npz) of forces, joints and commands")
    p.add_argument("--sim-time", action="store_true",
                   help="run on simulation time: the driver publishes /clock and every other node sets "
                        "use_sim_time, so a CPU-starved machine slows the whole graph down instead of "
                        "desynchronising it (the driver still paces itself to real time)")
    p.add_argument("--real-time-factor", type=float, default=1.0,
                   help="the driver's simulated s per wall s (< 1: slower than real time, for a loaded machine)")
    p.add_argument("--no-driver", action="store_true", help="leave out sim_driver (a real hand drives the topics)")
    p.add_argument("--no-player", action="store_true", help="leave out reference_player (a live reference)")
    p.add_argument("--human-bag", default="", help="teleoperation: drive the graph from this human bag through "
                   "human_bag_player, glove_node, fsr_node (pty) and retarget_node instead of reference_player")
    p.add_argument("--no-controller", action="store_true",
                   help="leave out the controller node (e.g. the human side of a teleoperation graph alone)")
    p.add_argument("--executor", default="single", choices=tuple(EXECUTORS),
                   help="rclpy executor for every node in this process (default single)")
    return p


def make_graph(opts) -> list[Node]:
    """The nodes for ``opts`` (parsed ``build_parser`` options), with their parameter overrides."""
    bag = Path(opts.bag) if opts.bag else default_bag()
    human_bag = Path(opts.human_bag) if opts.human_bag else None
    nodes: list[Node] = []
    sim_time = [Parameter("use_sim_time", value=True)] if opts.sim_time else []
    if not opts.no_driver:
        scene = opts.scene or str((human_bag or bag) / SCENE_FILE)
        nodes.append(SimDriverNode(parameter_overrides=[Parameter("scene_file", value=scene),
                                                        Parameter("publish_clock", value=bool(opts.sim_time)),
                                                        Parameter("real_time_factor",
                                                                  value=float(opts.real_time_factor)),
                                                        Parameter("min_subscribers",
                                                                  value=int(opts.min_subscribers or 0))]))
    controller_params = list(sim_time)
    if opts.controller == "reforce" and opts.checkpoint:
        controller_params.append(Parameter("checkpoint", value=opts.checkpoint))
    if opts.controller == "admittance" and opts.gains_file:
        controller_params.append(Parameter("gains_file", value=opts.gains_file))
    if not opts.no_controller:
        nodes.append(ControllerNode(opts.controller, parameter_overrides=controller_params))
    if human_bag is not None:
        nodes.extend(human_side(human_bag, opts, sim_time))
    elif not opts.no_player:
        # The controller subscribes to both reference topics: the playback waits until it is matched.
        player_params = [Parameter("bag", value=str(bag)),
                         Parameter("min_subscribers", value=int(opts.min_subscribers or 1)), *sim_time]
        if opts.start_delay is not None:
            player_params.append(Parameter("start_delay_s", value=float(opts.start_delay)))
        if opts.loop:
            player_params.append(Parameter("loop", value=True))
        nodes.append(ReferencePlayerNode(parameter_overrides=player_params))
    if opts.record:
        nodes.append(GraphRecorder(parameter_overrides=sim_time))
    return nodes


def human_side(human_bag: Path, opts, sim_time: list) -> list[Node]:
    """human_bag_player, glove_node, fsr_node (on the player's pty) and retarget_node for ``human_bag``."""
    # glove_node subscribes to the skeleton: the playback waits until it is matched.
    player_params = [Parameter("bag", value=str(human_bag)), Parameter("min_subscribers", value=1), *sim_time]
    if opts.start_delay is not None:
        player_params.append(Parameter("start_delay_s", value=float(opts.start_delay)))
    if opts.loop:
        player_params.append(Parameter("loop", value=True))
    player = HumanBagPlayerNode(parameter_overrides=player_params)
    fsr_params = [Parameter("port", value=player.fsr_device_path), *sim_time]
    if (human_bag / HUMAN_CALIBRATION_FILE).exists():
        fsr_params.append(Parameter("calibration_file", value=str(human_bag / HUMAN_CALIBRATION_FILE)))
    retarget_params = list(sim_time)
    if (human_bag / HUMAN_RETARGET_FILE).exists():
        retarget_params.append(Parameter("retarget_config", value=str(human_bag / HUMAN_RETARGET_FILE)))
    return [player, GloveNode(parameter_overrides=list(sim_time)), FsrNode(parameter_overrides=fsr_params),
            RetargetNode(parameter_overrides=retarget_params)]


def finished_player(nodes: list[Node]):
    """The reference or human bag player among ``nodes`` (None without one)."""
    return next((n for n in nodes if isinstance(n, (ReferencePlayerNode, HumanBagPlayerNode))), None)


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the graph; returns 0 on a clean stop (duration over or Ctrl-C)."""
    argv = sys.argv if args is None else args
    ros_args = rclpy.utilities.remove_ros_args(argv)
    opts = build_parser().parse_args(ros_args[1:])
    nodes: list[Node] = []
    deadline = [None]

    def build():
        nodes.extend(make_graph(opts))
        if opts.duration > 0:
            deadline[0] = time.monotonic() + opts.duration
        return nodes

    def should_stop() -> bool:
        if deadline[0] is not None and time.monotonic() >= deadline[0]:
            return True
        player = finished_player(nodes)
        return (opts.until_bag_end is not None and player is not None and player.finished_at_s is not None
                and now_s(player) - player.finished_at_s >= opts.until_bag_end)

    status = run_nodes(build, argv, executor_factory=EXECUTORS[opts.executor], should_stop=should_stop,
                       spin_period_s=0.05)
    recorder = next((n for n in nodes if isinstance(n, GraphRecorder)), None)
    if recorder is not None and opts.record and status == 0:
        np.savez_compressed(opts.record, **recorder.arrays())
        print(f"graph_runner: wrote {opts.record}", file=sys.stderr)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
