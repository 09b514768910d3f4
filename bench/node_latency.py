"""Node latency and the graph's real-time behaviour, measured against raw rclpy in the same run.

    .venv/bin/python bench/node_latency.py                 # 60 s graph run (about 1.5 min in all)
    .venv/bin/python bench/node_latency.py --duration 600  # the 10-minute soak

1. Raw hop: this process sends a Float32MultiArray (5 forces) to an echo process that answers
   with a 12-joint JointState (pure rclpy, no ReForce code); round trip p50 / p99 (ms).
2. Tracker: the same round trip through tracker_node (a driver sample in: joint states, then the
   force message; the joint command it causes out), with every other input fresh. Event-driven (``tick_on_force:=true``): the
   command comes from the force message itself; ``p99_ratio_to_raw_hop`` = tracker p99 / raw
   p99 (goal <= 2). The default timer mode is also measured: it adds up to one control
   period (10 ms) of waiting for the next tick, reported as ``timer_mode_*``.
3. Graph: sim_driver + reference_player (looping the shipped bag) + tracker_node as separate
   processes at 100 Hz for ``--duration`` s. Each node reports its control deadlines at
   Ctrl-C (a deadline is missed when a period passes without a tick; counted from the node's
   start); CPU use per node process from psutil over the run (percent of one core).

Prints figures, never passes or fails on time; ends with exactly one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DOMAIN = 230
PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"


def ros_env() -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", RCUTILS_COLORIZED_OUTPUT="0")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


# ------------------------------------------------------------------ echo process
def echo_main() -> int:
    """The raw hop's other end: a force message in, a 12-joint JointState out (plain rclpy)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray

    from reforce_core.hand import load_hand_spec
    from reforce_msgs_py.qos import command_publisher_qos, sensor_qos

    spec = load_hand_spec()
    rclpy.init()
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(JointState, PONG_TOPIC, command_publisher_qos())
    names = list(spec.joint_names)

    def on_ping(msg):
        out = JointState(name=names, position=[float(msg.data[0])] * len(names))
        out.header.stamp = node.get_clock().now().to_msg()
        pub.publish(out)

    node.create_subscription(Float32MultiArray, PING_TOPIC, on_ping, sensor_qos())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# ------------------------------------------------------------------ measuring side
class PingPong:
    """Sends a force message and waits for the next reply; round trips in s."""

    def __init__(self, node, spec, force_topic: str, reply_topic: str, inputs: bool):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float32MultiArray

        from reforce_msgs_py.conversions import array_to_joint_state, force_array_to_msg
        from reforce_msgs_py.qos import sensor_qos
        from reforce_msgs_py.topics import DEFAULT_TOPICS

        self.node, self.spec = node, spec
        self.force_msg = force_array_to_msg
        self.reply = threading.Event()
        self.pub = node.create_publisher(Float32MultiArray, force_topic, sensor_qos())
        node.create_subscription(JointState, reply_topic, lambda m: self.reply.set(),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.inputs = []
        self.joint_states = None
        if inputs:  # the tracker's other inputs, kept fresh at 100 Hz
            mid = 0.5 * (spec.lower + spec.upper)
            pubs = [(node.create_publisher(JointState, t, sensor_qos()), array_to_joint_state(mid, spec))
                    for t in (DEFAULT_TOPICS.xhand_joint_states, DEFAULT_TOPICS.reference_joint_states)]
            # Each ping is a driver sample: its joint states go just before its forces (an event-driven
            # tracker steps once both of a sample have arrived).
            self.joint_states = pubs[0]
            pubs.append((node.create_publisher(Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force,
                                               sensor_qos()), force_array_to_msg(np.full(spec.n_fingers, 0.3), spec)))
            self._fresh = node.create_timer(0.01, lambda: [p.publish(m) for p, m in pubs])

    def round_trips(self, n: int, warmup: int = 50, timeout_s: float = 1.0, gap_s: float = 0.002,
                    random_phase_s: float = 0.0) -> np.ndarray:
        """``n`` round trips (s); ``random_phase_s``: a uniform random extra wait before each send, so that
        sends land at random phases of a timer-driven responder."""
        out = []
        rng = np.random.default_rng(0)
        for k in range(n + warmup):
            if random_phase_s:
                time.sleep(rng.uniform(0.0, random_phase_s))
            self.reply.clear()
            msg = self.force_msg(np.full(self.spec.n_fingers, 0.1 + 0.001 * (k % 100)), self.spec)
            t0 = time.perf_counter()
            if self.joint_states is not None:
                self.joint_states[0].publish(self.joint_states[1])
            self.pub.publish(msg)
            if self.reply.wait(timeout_s):
                if k >= warmup:
                    out.append(time.perf_counter() - t0)
            time.sleep(gap_s)
        return np.array(out)


def wait_for_reply(ping: PingPong, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if ping.round_trips(1, warmup=0, timeout_s=0.2).size:
            return
    raise RuntimeError("no reply: discovery failed")


STARTED: list[subprocess.Popen] = []


def start(args: list[str], log: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, *args], cwd=REPO, env=ros_env(), stdout=open(log, "w"),
                            stderr=subprocess.STDOUT)
    STARTED.append(proc)
    return proc


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def stats_ms(rtt: np.ndarray) -> dict:
    return {"n": int(rtt.size), "p50_ms": float(np.percentile(rtt, 50) * 1e3),
            "p99_ms": float(np.percentile(rtt, 99) * 1e3)}


def tick_stats(log: Path) -> dict | None:
    found = re.findall(r"tick stats: (\{.*\})", log.read_text())
    return json.loads(found[-1]) if found else None


def quick_checkpoint(folder: Path) -> str:
    """The shipped checkpoint, else a tiny one (latency does not depend on the weights' quality)."""
    from reforce_core.controllers.registry import default_checkpoint_path

    if default_checkpoint_path().exists():
        return str(default_checkpoint_path())
    import torch

    from reforce_core.data.generator import GeneratorConfig, generate_episode
    from reforce_core.hand import load_hand_spec
    from reforce_core.tracker.config import TrainConfig
    from reforce_core.tracker.samples import InMemoryEpisodeSource
    from reforce_core.tracker.train import train_tracker

    torch.set_num_threads(1)
    spec, config = load_hand_spec(), GeneratorConfig()
    records = [generate_episode(config, f * config.episodes_per_family, 0, spec) for f in range(10)]
    records = [r for r in records if not r.failed and r.split != "test"]
    result = train_tracker(InMemoryEpisodeSource(records, spec), folder / "run",
                           TrainConfig(epochs=1, steps_per_epoch=20, batch_size=128), progress=False)
    return str(result.final_checkpoint)


def main() -> int:
    try:
        return run()
    finally:
        for proc in STARTED:   # never leave a node behind, whatever failed
            stop(proc)


def run() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="graph run length, s (default 60; 600 = soak)")
    parser.add_argument("--round-trips", type=int, default=1000, help="round trips per latency measurement")
    parser.add_argument("--checkpoint", default="", help="ReForce checkpoint (default: shipped, else a tiny one)")
    parser.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    if opts.echo:
        return echo_main()
    os.environ.update(ros_env())

    import psutil
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from reforce_core.hand import load_hand_spec
    from reforce_core.paths import default_bag
    from reforce_msgs_py.topics import DEFAULT_TOPICS

    spec = load_hand_spec()
    work = Path(tempfile.mkdtemp(prefix="reforce_bench_"))
    checkpoint = opts.checkpoint or quick_checkpoint(work)
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinning = threading.Event()
    spinning.set()

    def spin():
        while spinning.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    result: dict = {"bench": "node_latency", "checkpoint": checkpoint}
    try:
        # 1. raw hop
        echo = start([__file__, "--echo"], work / "echo.log")
        raw = PingPong(node, spec, PING_TOPIC, PONG_TOPIC, inputs=False)
        wait_for_reply(raw)
        raw_rtt = raw.round_trips(opts.round_trips)
        stop(echo)
        result["raw_hop_round_trip"] = stats_ms(raw_rtt)
        print(f"raw rclpy round trip      p50 {result['raw_hop_round_trip']['p50_ms']:.3f} ms  "
              f"p99 {result['raw_hop_round_trip']['p99_ms']:.3f} ms", flush=True)

        # 2. tracker, event-driven and timer mode
        tracker_ping = PingPong(node, spec, DEFAULT_TOPICS.xhand_fingertip_force, DEFAULT_TOPICS.xhand_joint_command,
                                inputs=True)
        for mode, tick_on_force in (("event", True), ("timer", False)):
            tracker = start(["-m", "reforce_ros.tracker_node", "--ros-args", "-p", f"checkpoint:={checkpoint}",
                             "-p", f"tick_on_force:={'true' if tick_on_force else 'false'}"],
                            work / f"tracker_{mode}.log")
            time.sleep(0.5)
            wait_for_reply(tracker_ping)
            time.sleep(0.3)
            rtt = tracker_ping.round_trips(opts.round_trips if mode == "event" else max(200, opts.round_trips // 4),
                                           random_phase_s=0.0 if mode == "event" else 0.01)
            stop(tracker)
            result[f"tracker_{mode}_round_trip"] = stats_ms(rtt)
            print(f"tracker ({mode:5s}) round trip p50 {np.percentile(rtt, 50) * 1e3:.3f} ms  "
                  f"p99 {np.percentile(rtt, 99) * 1e3:.3f} ms", flush=True)
        raw_p99 = result["raw_hop_round_trip"]["p99_ms"]
        result["p99_ratio_to_raw_hop"] = result["tracker_event_round_trip"]["p99_ms"] / raw_p99
        result["timer_mode_p99_ratio_to_raw_hop"] = result["tracker_timer_round_trip"]["p99_ms"] / raw_p99
    finally:
        spinning.clear()
        thread.join(timeout=2)
        executor.shutdown(timeout_sec=1)
        node.destroy_node()
        rclpy.try_shutdown()

    # 3. the full graph at 100 Hz
    bag = str(default_bag())
    logs = {name: work / f"graph_{name}.log" for name in ("sim_driver", "tracker", "reference_player")}
    procs = {
        "sim_driver": start(["-m", "reforce_ros.sim_driver_node", "--ros-args", "-p", f"scene_file:={bag}"],
                            logs["sim_driver"]),
        "tracker": start(["-m", "reforce_ros.tracker_node", "--ros-args", "-p", f"checkpoint:={checkpoint}"],
                         logs["tracker"]),
        "reference_player": start(["-m", "reforce_ros.reference_player_node", "--ros-args", "-p", f"bag:={bag}",
                                   "-p", "loop:=true", "-p", "start_delay_s:=3.0"], logs["reference_player"]),
    }
    time.sleep(6.0)   # start-up and discovery are not part of the run
    handles = {name: psutil.Process(p.pid) for name, p in procs.items()}
    for h in handles.values():
        h.cpu_percent(None)
    print(f"graph: running {opts.duration:.0f} s at 100 Hz ...", flush=True)
    time.sleep(opts.duration)
    cpu = {name: float(h.cpu_percent(None)) for name, h in handles.items()}
    codes = {name: stop(p) for name, p in procs.items()}
    ticks = {name: tick_stats(logs[name]) for name in ("sim_driver", "tracker")}
    missed = sum(t["missed_deadlines"] for t in ticks.values() if t)
    deadlines = sum(t["missed_deadlines"] + t["ticks"] for t in ticks.values() if t)
    result["graph"] = {"duration_s": opts.duration, "rate_hz": 100.0, "cpu_percent_of_one_core": cpu,
                       "exit_codes": codes, "deadlines": ticks, "cores": psutil.cpu_count(),
                       "load_average_1min": os.getloadavg()[0]}
    result["missed_deadline_fraction"] = missed / deadlines if deadlines else float("nan")
    print(f"graph: missed deadlines {missed} of {deadlines} ({100 * result['missed_deadline_fraction']:.3f} %); "
          f"CPU % of one core: " + ", ".join(f"{k} {v:.1f}" for k, v in cpu.items()), flush=True)
    print(f"p99 ratio to the raw hop: {result['p99_ratio_to_raw_hop']:.2f} (event-driven; timer mode "
          f"{result['timer_mode_p99_ratio_to_raw_hop']:.2f}); logs in {work}", flush=True)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
