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


def expand_bags(paths) -> list:
    """Bag directories named, or found one level inside a named folder that is not a bag itself."""
    from pathlib import Path

    bags = []
    for path in map(Path, paths):
        if path.is_dir() and not (path / "metadata.yaml").exists():
            inner = sorted(p for p in path.iterdir() if (p / "metadata.yaml").exists())
            if not inner:
                raise ValueError(f"{path} is neither a bag nor a folder of bags (no metadata.yaml)")
            bags.extend(inner)
        else:
            bags.append(path)
    return bags


def parse_max_ages(items) -> dict:
    """["q_obs=0.05", "force=0.1"] -> {role: s}."""
    ages = {}
    for item in items or ():
        role, _, value = item.partition("=")
        try:
            ages[role.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--max-age wants ROLE=SECONDS (roles q_obs, force, q_cmd), got {item!r}") from None
    return ages


def format_report(report: dict) -> str:
    lines = []
    for bag, row in report.items():
        short = f", {row['short_pieces_left_out']} piece(s) between gaps too short" if row.get("short_pieces_left_out") else ""
        lines.append(f"{bag}: {row['episodes']} episode(s), {row['steps']} control steps{short}")
        for topic, t in row["topics"].items():
            rate = f"{t['rate_hz']:.1f} Hz" if t["rate_hz"] else "-"
            lines.append(f"  {topic:<28s} {t['messages']:>7d} msgs  {rate:>9s}  gaps {t['gaps']:>3d} "
                         f"(longest {t['max_interval_s'] * 1e3:.1f} ms)  dropped {t['dropped']}  [{t['time_source']}]")
    return "\n".join(lines)


def _bag2dataset_command(args) -> int:
    from reforce_core.bags.dataset import BagDatasetConfig
    from reforce_ros.bag_pipeline import bags_to_dataset

    config = BagDatasetConfig(control_rate_hz=args.rate, max_age_s=parse_max_ages(args.max_age),
                              marker_topic=args.marker_topic, on_gap=args.on_gap, split_seed=args.split_seed)
    reader, report = bags_to_dataset(expand_bags(args.bags), args.out, config, progress=not args.quiet)
    print(format_report(report))
    summary = reader.summary()
    splits = ", ".join(f"{s} {v['episodes']}" for s, v in summary["splits"].items())
    print(f"wrote {args.out}: {summary['episodes']} episodes, {summary['frames']} frames ({splits}) at "
          f"{config.control_rate_hz:g} Hz")
    return 0


def _translate_command(args) -> int:
    from pathlib import Path

    from reforce_core.controllers.registry import check_controller_name
    from reforce_core.parallel import parallel_config_from_args
    from reforce_ros.bag_pipeline import translate_bag, translate_bags

    check_controller_name(args.controller)
    options = dict(scene=args.scene, checkpoint=args.checkpoint, admittance_gains=args.admittance_gains,
                   metric_force=args.metric_force, storage=args.storage, retarget_config=args.retarget_config,
                   fsr_calibration=args.fsr_calibration, command_delay_steps=args.command_delay_steps)
    single = len(args.bags) == 1 and (Path(args.bags[0]) / "metadata.yaml").exists()
    if single:
        result = translate_bag(args.bags[0], args.out, args.controller, **options)
        rows = [result]
    else:
        summary = translate_bags(expand_bags(args.bags), args.out, args.controller, parallel_config_from_args(args),
                                 progress=not args.quiet, **options)
        rows = summary["bags"]
    for r in rows:
        m = r["metrics"]
        state = f"sim failed at step {m['failed_at_step']}: {m['failure_reason']}" if m["failed"] else \
            f"E_F {m['e_f']:.4f} N, max F {m['max_force_n']:.2f} N, held {m['held']}, success {m['success']}"
        print(f"{r['source_bag']} -> {r['robot_bag']} ({args.controller}, {r['steps']} steps): {state}")
    if not single:
        print(f"mean E_F over {len(rows)} bags: {summary['e_f_n']:.4f} N; wrote {Path(args.out) / 'translation_summary.json'}")
    return 0


def _translate_live_command(args) -> int:
    from pathlib import Path

    from reforce_core.controllers.registry import check_controller_name
    from reforce_ros.translate_live import LIVE_FILE, translate_live

    check_controller_name(args.controller)
    result = translate_live(args.bag, args.out, args.controller, domain_id=args.domain_id, checkpoint=args.checkpoint,
                            real_time_factor=args.real_time_factor, timeout_s=args.timeout,
                            lockstep=not args.no_lockstep)
    print(f"{args.bag} with {args.controller} ({result['steps']} steps): E_F live {result['e_f_live_n']:.4f} N, "
          f"offline {result['e_f_offline_n']:.4f} N (difference {result['difference_n']:+.4f} N); "
          f"wrote {Path(args.out) / LIVE_FILE}")
    return 0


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

    b = sub.add_parser("bag2dataset", help="robot bags -> a dataset that reforce train reads (gen-data format)",
                       description="Align /xhand/joint_states (q), /xhand/fingertip_force (F) and "
                                   "/xhand/joint_command (q_cmd) onto the control clock by as-of sampling (a "
                                   "maximum age per stream, never a future value), one bag per episode or cut "
                                   "by a marker topic, splits fixed by seed; prints per-topic rate, gaps and "
                                   "drops. The output is written atomically and replaces a dataset there.")
    b.add_argument("bags", nargs="+", help="bag directories, or folders holding bag directories")
    b.add_argument("--out", required=True, help="dataset folder to write")
    b.add_argument("--rate", type=float, default=100.0, help="control clock rate, Hz (default 100)")
    b.add_argument("--max-age", nargs="*", default=None, metavar="ROLE=S",
                   help="maximum age of an aligned value per stream, s (roles q_obs, force, q_cmd; default 0.05)")
    b.add_argument("--marker-topic", default=None,
                   help="cut bags into episodes at each message of this topic (default: one bag, one episode)")
    b.add_argument("--on-gap", choices=("error", "split"), default="error",
                   help="a gap longer than a stream's maximum age: stop with an error (default) or end the "
                        "episode there and start a new one after it")
    b.add_argument("--split-seed", type=int, default=0, help="seed of the train/val/test split (default 0)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=_bag2dataset_command)

    from reforce_core.controllers.registry import CONTROLLER_NAMES
    from reforce_core.parallel import add_parallel_arguments

    t = sub.add_parser("translate", help="offline translation: a reference or human bag executed closed loop in MuJoCo",
                       description="Run the reference (q*, F*) of a bag (a human bag - glove skeleton and FSR counts - is "
                                   "retargeted first, as the live graph does) closed loop in MuJoCo with the chosen "
                                   "controller against the scene stored with the bag; write a robot bag (q, F, "
                                   "q_cmd, the reference, real stamps) and print E_F and the paper's metrics. "
                                   "A folder of bags runs one bag per task (--backend process|ray).")
    t.add_argument("bags", nargs="+", help="a reference bag, several, or folders of bags")
    t.add_argument("--out", required=True, help="robot bag (one input bag) or folder of robot bags")
    t.add_argument("--controller", required=True, help=f"one of {', '.join(CONTROLLER_NAMES)}")
    t.add_argument("--scene", default=None, help="scene file (default: the bag's scene.json)")
    t.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    t.add_argument("--admittance-gains", default=None, help="admittance gains JSON (default: shipped gains)")
    t.add_argument("--metric-force", choices=("true", "measured"), default="true",
                   help="forces E_F compares: contact solver (default, as reforce eval) or sensor readings")
    t.add_argument("--storage", choices=tuple(STORAGES), default="mcap", help="robot bag storage (default mcap)")
    t.add_argument("--retarget-config", default=None,
                   help="human bags: retargeting config YAML (default: retarget.yaml beside the bag, else the shipped one)")
    t.add_argument("--fsr-calibration", default=None,
                   help="human bags: FSR calibration YAML (default: fsr_calibration.yaml beside the bag)")
    t.add_argument("--command-delay-steps", type=int, default=0,
                   help="control steps a command lands late: 0 = reforce eval's timing (default), 1 = the ROS "
                        "graph's (driver applies a command one period after the reading it answers)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(t)
    t.set_defaults(func=_translate_command)

    import os

    live = sub.add_parser("translate-live", help="a bag translated offline and live through the ROS graph, compared",
                          description="Translate a reference or human bag offline (E_F on the measured force), "
                                      "then play the reference it tracked through the ROS graph "
                                      "(reference_player_node -> controller node -> sim_driver_node on simulation "
                                      "time) with recorder_node recording, and print both E_F.")
    live.add_argument("bag", help="a reference bag or a human bag (glove skeleton + FSR counts)")
    live.add_argument("--out", required=True, help="new folder: offline/ (robot bag), live/ (recorded bag), "
                                                   "translate_live.json, logs")
    live.add_argument("--controller", required=True, help=f"one of {', '.join(CONTROLLER_NAMES)}")
    live.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    live.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                      help="DDS domain of the graph (default $ROS_DOMAIN_ID or 0)")
    live.add_argument("--real-time-factor", type=float, default=1.0,
                      help="the driver's simulated s per wall s (< 1 on a loaded machine keeps the 100 Hz periods)")
    live.add_argument("--no-lockstep", action="store_true",
                      help="the driver steps on its timer (a real hand's timing; figures then vary with DDS "
                           "timing) and the offline run takes one period of command latency; default: driver "
                           "lockstep, event-driven controller (repeatable), against the offline run's own timing")
    live.add_argument("--timeout", type=float, default=600.0, help="wall-clock cap of the graph run (s)")
    live.set_defaults(func=_translate_live_command)
