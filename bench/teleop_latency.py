"""Teleoperation graph latency at 100 Hz, per hop, against a raw DDS hop measured in the same run.

    .venv/bin/python bench/teleop_latency.py                  # 60 s per executor (about 2.5 min in all)
    .venv/bin/python bench/teleop_latency.py --duration 600   # the 10-minute soak

The full teleoperation graph, one process per node: sim_driver (the human bag's scene),
human_bag_player (bags/cylinder_human, looping; FSR lines into a pty), glove_node, fsr_node (on
the pty), retarget_node and tracker_node. Alongside it, the raw hop: a plain rclpy relay process
(PoseArray in -> PoseArray out, no ReForce code, ``rclpy.spin``) fed by a plain rclpy publisher at
the glove rate.

A probe process (this one) records the arrival of every message on the chain's topics and measures,
per glove sample (matched by its header stamp):

- ``glove``    /manus/skeleton -> /human/hand_keypoints (glove_node);
- ``retarget`` /human/hand_keypoints -> /reforce/reference/joint_states (retarget_node; q* carries
  the glove sample's stamp);
- ``tracker``  that reference -> the next /xhand/joint_command (tracker_node);
- ``glove_to_command``: the whole chain, skeleton -> command;
- ``raw_hop``  the raw relay's input -> output, measured the same way (arrival at the probe).

Both configurations the chain can take are measured by running the graph once each:
rclpy's SingleThreadedExecutor and its EventsExecutor (``rclpy.experimental``), with the
event-driven callback structure (retarget_node ``publish_on_keypoints`` (its default), tracker
``tick_on_force`` and ``revise_on_reference``; their 100 Hz timers then only fill in). Per run: hop
p50/p99 (ms) and p99 / raw p99, control deadlines missed (from the nodes' own tick statistics,
printed at Ctrl-C: a sim_driver or retarget_node timer period that passed without its tick, a driver
sample the tracker never stepped on; and, stricter, every tick more than half a period late), each
node's CPU use (percent of one core over the run) and resident memory (MiB) at the start and end.
Start-up is not measured: the bag starts (``~/start``) once every node is up, the nodes count
deadlines from the start of control, and the window opens WARMUP_S after commands flow. Prints figures, never passes or fails; ends with one JSON line.
Each run's arrivals (time s, stamp ns per topic) are kept in the logs folder as ``EXECUTOR_arrivals.npz``.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from node_latency import stop, tick_stats  # bench/: the process helpers of the node-latency bench

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DOMAINS = {"single": 231, "events": 232}
RAW_IN, RAW_OUT = "/bench/raw_in", "/bench/raw_out"
GLOVE_RATE_HZ = 90.0
WARMUP_S = 5.0
STARTUP_TIMEOUT_S = 180.0
NODE_CLASSES = {
    "sim_driver": "reforce_ros.sim_driver_node:SimDriverNode",
    "human_bag_player": "reforce_ros.human_bag_player_node:HumanBagPlayerNode",
    "glove_node": "reforce_ros.glove_node:GloveNode",
    "fsr_node": "reforce_ros.fsr_node:FsrNode",
    "retarget": "reforce_ros.retarget_node:RetargetNode",
    "tracker": "reforce_ros.controller_node:ControllerNode",
}


def ros_env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", RCUTILS_COLORIZED_OUTPUT="0",
               PYTHONPATH=f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def executor_factory(name: str):
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor


# ------------------------------------------------------------------ child roles
def node_main(target: str, executor: str, argv: list[str]) -> int:
    """One node of the graph on the chosen executor (``--node sim_driver`` etc.)."""
    from reforce_ros.common import run_nodes

    module, cls = NODE_CLASSES[target].split(":")
    node_cls = getattr(importlib.import_module(module), cls)
    build = (lambda: [node_cls("reforce")]) if target == "tracker" else (lambda: [node_cls()])
    # spin_once in a loop (should_stop given): rclpy's EventsExecutor.spin() here neither runs this
    # process's timers nor returns on shutdown; spin_once(timeout) does both, for either executor.
    return run_nodes(build, [sys.argv[0], *argv], executor_factory=executor_factory(executor),
                     should_stop=lambda: False, spin_period_s=0.1)


def relay_main() -> int:
    """The raw hop: PoseArray in, the same PoseArray out, plain rclpy (``rclpy.spin``)."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import ExternalShutdownException

    from reforce_msgs_py.qos import sensor_qos

    rclpy.init()
    node = rclpy.create_node("bench_raw_relay")
    pub = node.create_publisher(PoseArray, RAW_OUT, sensor_qos())
    node.create_subscription(PoseArray, RAW_IN, pub.publish, sensor_qos())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def source_main() -> int:
    """The raw hop's input: a 25-pose PoseArray at the glove rate, stamped with its send time."""
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import ExternalShutdownException

    from reforce_msgs_py.human import skeleton_to_pose_array
    from reforce_msgs_py.qos import sensor_qos

    rclpy.init()
    node = rclpy.create_node("bench_raw_source")
    pub = node.create_publisher(PoseArray, RAW_IN, sensor_qos())
    positions = np.random.default_rng(0).uniform(-0.1, 0.1, (25, 3))
    node.create_timer(1.0 / GLOVE_RATE_HZ, lambda: pub.publish(skeleton_to_pose_array(
        positions, node.get_clock().now())))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ------------------------------------------------------------------ probe
class Arrivals:
    """Arrival times (s) of each topic's messages, with their header stamps (ns).

    The arrival time is the middleware's reception timestamp of the sample (``received_timestamp``
    of the message info, system clock), taken when DDS received it rather than when this probe's
    Python callback ran: a busy probe then delays its own bookkeeping, not the figures."""

    def __init__(self, node):
        from geometry_msgs.msg import PoseArray
        from sensor_msgs.msg import JointState

        from reforce_msgs_py.qos import recording_qos
        from reforce_msgs_py.topics import DEFAULT_TOPICS

        self.lock = threading.Lock()
        self.rows: dict[str, list[tuple[float, int]]] = {}
        topics = {"skeleton": (PoseArray, DEFAULT_TOPICS.glove_skeleton),
                  "keypoints": (PoseArray, DEFAULT_TOPICS.human_hand_keypoints),
                  "reference": (JointState, DEFAULT_TOPICS.reference_joint_states),
                  "command": (JointState, DEFAULT_TOPICS.xhand_joint_command),
                  "raw_in": (PoseArray, RAW_IN), "raw_out": (PoseArray, RAW_OUT)}
        for key, (msg_type, topic) in topics.items():
            self.rows[key] = []
            node.create_subscription(msg_type, topic, lambda m, info, k=key: self._on(k, m, info), recording_qos())

    def _on(self, key, msg, info) -> None:
        received_ns = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
        t = received_ns * 1e-9 if received_ns else time.time()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.rows[key].append((t, stamp))

    def clear(self) -> None:
        with self.lock:
            for rows in self.rows.values():
                rows.clear()

    def snapshot(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        with self.lock:
            return {k: (np.array([t for t, _ in v]), np.array([s for _, s in v], dtype=np.int64))
                    for k, v in self.rows.items()}


def matched_delays(src: tuple[np.ndarray, np.ndarray], dst: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """For each source message, the delay (s) to the first destination message carrying its stamp."""
    first: dict[int, float] = {}
    for t, s in zip(*dst):
        first.setdefault(int(s), float(t))
    out = [first[int(s)] - t for t, s in zip(*src) if int(s) in first and first[int(s)] >= t]
    return np.array(out)


def next_after(src_t: np.ndarray, dst_t: np.ndarray) -> np.ndarray:
    """Delay (s) from each source time to the first destination time after it."""
    index = np.searchsorted(dst_t, src_t, side="right")
    ok = index < dst_t.size
    return dst_t[index[ok]] - src_t[ok]


def hop_stats(delays: np.ndarray) -> dict:
    if delays.size == 0:
        return {"n": 0, "p50_ms": float("nan"), "p99_ms": float("nan")}
    return {"n": int(delays.size), "p50_ms": float(np.percentile(delays, 50) * 1e3),
            "p99_ms": float(np.percentile(delays, 99) * 1e3)}


def latencies(snap: dict) -> dict:
    glove = matched_delays(snap["skeleton"], snap["keypoints"])
    retarget = matched_delays(snap["keypoints"], snap["reference"])
    # The reference published first for each glove sample, then the next command after it.
    first_ref: dict[int, float] = {}
    for t, s in zip(*snap["reference"]):
        first_ref.setdefault(int(s), float(t))
    ref_t = np.array(sorted(first_ref.values()))
    tracker = next_after(ref_t, snap["command"][0])
    chain = []
    sk_first = {}
    for t, s in zip(*snap["skeleton"]):
        sk_first.setdefault(int(s), float(t))
    cmd_t = snap["command"][0]
    for stamp, t_ref in first_ref.items():
        if stamp in sk_first:
            k = np.searchsorted(cmd_t, t_ref, side="right")
            if k < cmd_t.size:
                chain.append(cmd_t[k] - sk_first[stamp])
    raw = matched_delays(snap["raw_in"], snap["raw_out"])
    return {"glove": hop_stats(glove), "retarget": hop_stats(retarget), "tracker": hop_stats(tracker),
            "glove_to_command": hop_stats(np.array(chain)), "raw_hop": hop_stats(raw)}


# ------------------------------------------------------------------ run
STARTED: list[subprocess.Popen] = []


def start(args: list[str], log: Path, domain: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, __file__, *args], cwd=REPO, env=ros_env(domain),
                            stdout=open(log, "w"), stderr=subprocess.STDOUT)
    STARTED.append(proc)
    return proc


def run_graph(executor: str, duration_s: float, checkpoint: str, bag: Path, work: Path) -> dict:
    import psutil
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    domain = DOMAINS[executor]
    link = work / f"fsr_{executor}"
    params = {
        "sim_driver": ["-p", f"scene_file:={bag}"],
        "human_bag_player": ["-p", f"bag:={bag}", "-p", "loop:=true", "-p", "autostart:=false",
                             "-p", f"fsr_device_link:={link}"],
        "glove_node": [],
        "fsr_node": ["-p", f"port:={link}", "-p", f"calibration_file:={bag / 'fsr_calibration.yaml'}"],
        "retarget": ["-p", f"retarget_config:={bag / 'retarget.yaml'}", "-p", "publish_on_keypoints:=true"],
        "tracker": ["-p", f"checkpoint:={checkpoint}", "-p", "tick_on_force:=true", "-p", "revise_on_reference:=true"],
    }
    logs = {name: work / f"{executor}_{name}.log" for name in list(params) + ["raw_relay", "raw_source"]}
    procs = {}
    for name in params:   # the player first, so its pty link exists when fsr_node opens it
        if name == "fsr_node":
            deadline = time.monotonic() + 30
            while not link.is_symlink() and time.monotonic() < deadline:
                time.sleep(0.1)
        procs[name] = start(["--node", name, "--executor", executor, "--ros-args", *params[name]], logs[name],
                            domain)
    procs["raw_relay"] = start(["--relay"], logs["raw_relay"], domain)
    procs["raw_source"] = start(["--source"], logs["raw_source"], domain)

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node("bench_probe", context=context)
    spinner = SingleThreadedExecutor(context=context)
    spinner.add_node(probe)
    arrivals = Arrivals(probe)
    running = threading.Event()
    running.set()

    def spin() -> None:
        while running.is_set():
            spinner.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        # Start-up (imports, model loading) and discovery are not part of the run: the bag starts once every
        # node is up (the nodes' deadline statistics count from their first input, so none of them counts
        # the start-up of another), and the run once commands have flowed for WARMUP_S.
        from std_srvs.srv import Trigger

        from reforce_msgs_py.topics import DEFAULT_TOPICS

        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        client = probe.create_client(Trigger, "/human_bag_player/start")
        while time.monotonic() < deadline and not (
                probe.count_publishers(DEFAULT_TOPICS.xhand_joint_command) and
                probe.count_publishers(DEFAULT_TOPICS.reference_joint_states) and
                probe.count_publishers(DEFAULT_TOPICS.human_hand_keypoints) and
                probe.count_publishers(DEFAULT_TOPICS.human_fingertip_force) and client.service_is_ready()):
            time.sleep(0.2)
        time.sleep(1.0)   # the last node's first callbacks
        client.call_async(Trigger.Request())
        while time.monotonic() < deadline and not arrivals.snapshot()["command"][0].size:
            time.sleep(0.5)
        time.sleep(WARMUP_S)
        handles = {name: psutil.Process(p.pid) for name, p in procs.items()}
        memory_start = {name: h.memory_info().rss / 2**20 for name, h in handles.items()}
        for h in handles.values():
            h.cpu_percent(None)
        arrivals.clear()
        print(f"[{executor}] running {duration_s:.0f} s ...", flush=True)
        time.sleep(duration_s)
        cpu = {name: float(h.cpu_percent(None)) for name, h in handles.items()}
        memory_end = {name: h.memory_info().rss / 2**20 for name, h in handles.items()}
        snap = arrivals.snapshot()
    finally:
        running.clear()
        thread.join(timeout=2)
        spinner.shutdown(timeout_sec=1)
        probe.destroy_node()
        context.try_shutdown()
    codes = {name: stop(p) for name, p in procs.items()}
    np.savez(work / f"{executor}_arrivals.npz", **{f"{k}_{part}": v[i] for k, v in snap.items()
                                                   for i, part in enumerate(("t_s", "stamp_ns"))})
    ticks = {name: tick_stats(logs[name]) for name in ("sim_driver", "retarget", "tracker")}
    missed, deadlines = control_deadlines(ticks)
    late = sum(t["missed_deadlines"] for t in ticks.values() if t)
    late_of = sum(t["missed_deadlines"] + t["ticks"] for t in ticks.values() if t)
    hops = latencies(snap)
    raw_p99 = hops["raw_hop"]["p99_ms"]
    ratios = {f"{k}_p99_ratio_to_raw_hop": hops[k]["p99_ms"] / raw_p99 for k in ("glove", "retarget", "tracker")}
    return {"executor": executor, "duration_s": duration_s, "hops": hops, **ratios,
            "glove_to_command_p99_ratio_to_raw_hop": hops["glove_to_command"]["p99_ms"] / raw_p99,
            "missed_deadlines": missed, "deadlines": deadlines,
            "missed_deadline_fraction": missed / deadlines if deadlines else float("nan"),
            "late_ticks": late, "late_tick_fraction": late / late_of if late_of else float("nan"),
            "deadlines_per_node": ticks, "cpu_percent_of_one_core": cpu,
            "rss_mib_start": memory_start, "rss_mib_end": memory_end, "exit_codes": codes,
            "messages": {k: int(v[0].size) for k, v in snap.items()}}


def control_deadlines(ticks: dict) -> tuple[int, int]:
    """(missed, all) control deadlines of the run: a timer's period that passed without its tick
    (``periods_without_tick``: sim_driver, retarget_node), and for the event-driven tracker a driver
    sample it never stepped on (``unanswered_driver_samples``; its timer-mode ticks otherwise)."""
    missed = total = 0
    for name, t in ticks.items():
        if not t:
            continue
        if "unanswered_driver_samples" in t:
            missed += t["unanswered_driver_samples"]
            total += t["ticks"] + t["unanswered_driver_samples"]
        elif "periods_without_tick" in t:
            missed += t["periods_without_tick"]
            total += t["ticks"] + t["periods_without_tick"]
    return missed, total


def print_run(r: dict) -> None:
    h = r["hops"]
    print(f"[{r['executor']}] hop latency (ms)      p50      p99   p99/raw")
    for k in ("raw_hop", "glove", "retarget", "tracker", "glove_to_command"):
        ratio = h[k]["p99_ms"] / h["raw_hop"]["p99_ms"]
        print(f"  {k:<20s} {h[k]['p50_ms']:8.3f} {h[k]['p99_ms']:8.3f} {ratio:8.2f}   (n {h[k]['n']})")
    print(f"  missed deadlines {r['missed_deadlines']} of {r['deadlines']} "
          f"({100 * r['missed_deadline_fraction']:.3f} %; periods without a tick, driver samples not answered); "
          f"ticks over half a period late {r['late_ticks']} ({100 * r['late_tick_fraction']:.3f} %)")
    print("  CPU % of one core / RSS MiB start -> end: " + ", ".join(
        f"{n} {r['cpu_percent_of_one_core'][n]:.0f}% {r['rss_mib_start'][n]:.0f}->{r['rss_mib_end'][n]:.0f}"
        for n in r["cpu_percent_of_one_core"]), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="measured run per executor, s (default 60)")
    parser.add_argument("--executors", default="single,events", help="comma-separated: single, events")
    parser.add_argument("--checkpoint", default="", help="ReForce checkpoint (default: the shipped one)")
    parser.add_argument("--bag", default="", help="human bag (default bags/cylinder_human)")
    parser.add_argument("--node", choices=tuple(NODE_CLASSES), help=argparse.SUPPRESS)
    parser.add_argument("--executor", default="single", help=argparse.SUPPRESS)
    parser.add_argument("--relay", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--source", action="store_true", help=argparse.SUPPRESS)
    argv = sys.argv[1:]
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    opts = parser.parse_args(argv[:len(argv) - len(ros_args)])
    if opts.node:
        return node_main(opts.node, opts.executor, ros_args)
    if opts.relay:
        return relay_main()
    if opts.source:
        return source_main()

    import psutil

    from reforce_core.controllers.registry import default_checkpoint_path
    from reforce_ros.human_bag_player_node import default_human_bag

    checkpoint = opts.checkpoint or str(default_checkpoint_path())
    bag = Path(opts.bag or default_human_bag()).resolve()
    work = Path(tempfile.mkdtemp(prefix="reforce_teleop_bench_"))
    result = {"bench": "teleop_latency", "bag": str(bag), "checkpoint": checkpoint, "rate_hz": 100.0,
              "cores": psutil.cpu_count(), "runs": {}}
    try:
        for executor in opts.executors.split(","):
            run = run_graph(executor, opts.duration, checkpoint, bag, work)
            result["runs"][executor] = run
            print_run(run)
    finally:
        for proc in STARTED:
            stop(proc)
    result["load_average_1min"] = os.getloadavg()[0]
    runs = result["runs"]
    if len(runs) == 2:
        # Judged by the ratio to each run's own raw hop: the two runs are minutes apart and a shared
        # machine's load moves the raw hop itself (ratios cancel that; absolute figures are also given).
        key = "glove_to_command_p99_ratio_to_raw_hop"
        best = min(runs, key=lambda k: runs[k][key])
        other = next(k for k in runs if k != best)
        result["better_executor"] = best
        result["better_executor_by"] = key
        result["glove_to_command_p99_ratio_other_to_best"] = runs[other][key] / runs[best][key]
        print(f"better executor by glove->command p99 / raw-hop p99: {best} ({runs[best][key]:.2f} against "
              f"{other}'s {runs[other][key]:.2f}; absolute p99 {runs[best]['hops']['glove_to_command']['p99_ms']:.1f} "
              f"vs {runs[other]['hops']['glove_to_command']['p99_ms']:.1f} ms); logs in {work}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
