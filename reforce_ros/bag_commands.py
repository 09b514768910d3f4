"""``reforce record``, ``reforce bag2dataset`` and ``reforce translate``: bags as the data plane.

``record`` runs the recorder node (``reforce_ros.recorder_node``) in this process. The other two
read bags through the wire contract (``reforce_msgs_py.bags``) and hand arrays to the ROS-free
core (``reforce_core.bags``); this module imports no rclpy at load time.
"""
from __future__ import annotations


def _param(value) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(f"'{v}'" for v in value) + "]"
    return str(value)


def _record_command(args) -> int:
    from reforce_ros.recorder_node import main as recorder_main

    ros_args = ["--ros-args", "-p", f"out:={args.out}", "-p", f"storage:={args.storage}"]
    if args.topics:
        ros_args += ["-p", f"topics:={_param(args.topics)}"]
    if args.use_sim_time:
        ros_args += ["-p", "use_sim_time:=true"]
    return recorder_main(["reforce-record", *ros_args])


def register(sub) -> None:
    from reforce_msgs_py.bags import RECORD_TOPICS, STORAGES

    r = sub.add_parser("record", help="record topics of the live graph into a rosbag2 bag (no ros2cli needed)",
                       description="Subscribe to topics (default: the human, reference, robot and command topics) "
                                   "with the recording QoS and write a rosbag2 bag (mcap default) that ros2 bag "
                                   "info/play on Jazzy read; Ctrl-C closes it and prints per-topic counts and drops.")
    r.add_argument("--out", required=True, help="new bag directory")
    r.add_argument("--storage", choices=tuple(STORAGES), default="mcap", help="rosbag2 storage (default mcap)")
    r.add_argument("--topics", nargs="+", default=None,
                   help="topics ('/name' of the wire contract, or '/name:pkg/msg/Type'); default: "
                        + " ".join(RECORD_TOPICS))
    r.add_argument("--use-sim-time", action="store_true", help="log times from /clock (simulation time)")
    r.set_defaults(func=_record_command)



