"""Benchmark of the ACT reference server: query latency, publish jitter, missed query deadlines.

Prints human-readable lines, then exactly one JSON line of figures. Ratios compare against a
baseline measured in the same run:

- policy query latency (``ACTReferencePolicy.query``: input checks, standardisation, tensors,
  forward pass, de-standardisation, clip) against the bare forward pass of the same weights on
  already standardised tensors, timed interleaved so both see the same load: p50, p99 and
  ``query_p99_ratio_to_forward``, by wall clock and by thread CPU time (``*_cpu_*``, which a
  shared machine's descheduling does not inflate);
- act_node's publish jitter at 100 Hz: it runs as its own process, fed joint states by a probe in
  this process, for ``--seconds``; the intervals between its q* messages as received here, against
  a bare rclpy node publishing a JointState on a 100 Hz timer, measured the same way in the same
  run (``jitter_p99_ratio_to_bare_timer``); once with each query on act_node's worker thread (its
  default, ``act_node``) and once with the query in the timer callback (``background_query:=false``,
  ``act_node_timer_callback``), so the figures show what the worker thread buys;
- missed query deadlines at 10 Hz: act_node's own count (its shutdown report), per query.

Usage: ``.venv/bin/python bench/act_server.py [--checkpoint models/act_paper_cup.pt] [--seconds 10]``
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
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DOMAIN = 158
BARE_TIMER_NODE = """
import rclpy
from sensor_msgs.msg import JointState
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
rclpy.init()
node = rclpy.create_node("bare_timer")
pub = node.create_publisher(JointState, DEFAULT_TOPICS.reference_joint_states, sensor_qos())
msg = JointState(name=[f"j{i}" for i in range(12)], position=[0.0] * 12)
node.create_timer(0.01, lambda: pub.publish(msg))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""


def percentiles(values_ms) -> dict:
    values = np.asarray(values_ms, dtype=float)
    return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
            "max": float(values.max())}


def bench_query(checkpoint: str, repeats: int) -> dict:
    import torch

    from reforce_core.act.dataset import phase_features
    from reforce_core.act.runtime import ACTReferencePolicy

    torch.set_num_threads(1)
    policy = ACTReferencePolicy.from_checkpoint(checkpoint)
    spec = policy.spec
    history = np.tile(spec.lower + 0.3 * (spec.upper - spec.lower), (policy.config.history_frames, 1))
    bar = torch.as_tensor(policy.normalizer.standardize_joints(history)[None], dtype=torch.float32)
    phase = torch.as_tensor(phase_features(0.4)[None], dtype=torch.float32)
    for _ in range(20):
        policy.query(history, 0.4)
        policy.forward_standardized(bar, phase)
    wall = {"query": [], "forward": []}
    cpu = {"query": [], "forward": []}
    for i in range(repeats):
        for name in (("query", "forward") if i % 2 == 0 else ("forward", "query")):
            w0, c0 = time.perf_counter(), time.thread_time()
            if name == "query":
                policy.query(history, 0.4)
            else:
                policy.forward_standardized(bar, phase)
            wall[name].append((time.perf_counter() - w0) * 1e3)
            cpu[name].append((time.thread_time() - c0) * 1e3)
    out = {"query_ms": percentiles(wall["query"]), "forward_ms": percentiles(wall["forward"]),
           "query_cpu_ms": percentiles(cpu["query"]), "forward_cpu_ms": percentiles(cpu["forward"])}
    out["query_p99_ratio_to_forward"] = out["query_ms"]["p99"] / out["forward_ms"]["p99"]
    out["query_p99_ratio_to_forward_cpu_time"] = out["query_cpu_ms"]["p99"] / out["forward_cpu_ms"]["p99"]
    out["parameters"] = int(sum(p.numel() for p in policy.network.parameters()))
    return out


def _env() -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def record_intervals(command: list[str], seconds: float, feed_joint_states: bool, log_path: Path) -> tuple:
    """Start ``command``, receive its q* messages here for ``seconds``; (intervals ms, its log)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from reforce_core.hand import load_hand_spec
    from reforce_msgs_py.conversions import array_to_joint_state
    from reforce_msgs_py.qos import recording_qos, sensor_qos
    from reforce_msgs_py.topics import DEFAULT_TOPICS

    spec = load_hand_spec()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = rclpy.create_node("act_bench_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    arrivals: list[float] = []
    node.create_subscription(JointState, DEFAULT_TOPICS.reference_joint_states,
                             lambda m: arrivals.append(time.monotonic()), recording_qos())
    feeder = node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_states, sensor_qos())
    q = spec.lower + 0.2 * (spec.upper - spec.lower)
    if feed_joint_states:
        node.create_timer(0.01, lambda: feeder.publish(array_to_joint_state(q, spec, stamp=node.get_clock().now())))
    with open(log_path, "w") as log:
        proc = subprocess.Popen(command, cwd=REPO, env=_env(), stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 120
            while len(arrivals) < 20 and time.monotonic() < deadline and proc.poll() is None:
                executor.spin_once(timeout_sec=0.01)
            arrivals.clear()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            context.try_shutdown()
    return np.diff(np.asarray(arrivals)) * 1e3, log_path.read_text()


def jitter_figures(intervals_ms: np.ndarray, period_ms: float = 10.0) -> dict:
    deviation = np.abs(intervals_ms - period_ms)
    return {"messages": int(intervals_ms.size + 1), "interval_ms": percentiles(intervals_ms),
            "jitter_ms": percentiles(deviation), "jitter_std_ms": float(np.std(intervals_ms))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=str(REPO / "models" / "act_paper_cup.pt"))
    parser.add_argument("--repeats", type=int, default=300, help="timed queries (and forward passes)")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds of act_node publishing recorded")
    args = parser.parse_args()
    from reforce_core.act.checkpoint import load_act_checkpoint

    task = load_act_checkpoint(args.checkpoint)["task"]
    figures = {"load_average_1min": os.getloadavg()[0], "checkpoint": args.checkpoint, "task": task}
    figures.update(bench_query(args.checkpoint, args.repeats))
    print(f"query p50 {figures['query_ms']['p50']:.2f} ms, p99 {figures['query_ms']['p99']:.2f} ms; bare forward "
          f"p50 {figures['forward_ms']['p50']:.2f} ms, p99 {figures['forward_ms']['p99']:.2f} ms; "
          f"p99 ratio {figures['query_p99_ratio_to_forward']:.2f} (CPU time "
          f"{figures['query_p99_ratio_to_forward_cpu_time']:.2f}); {figures['parameters']} parameters")
    # (figures key, act_node's background_query, suffix of the mode's ratio and deadline keys, in words)
    modes = (("act_node", "true", "", "worker thread"),
             ("act_node_timer_callback", "false", "_timer_callback", "timer callback"))
    logs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, background, _, _ in modes:
            act_cmd = [sys.executable, "-m", "reforce_ros.act_node", "--ros-args", "-p",
                       f"checkpoint:={args.checkpoint}", "-p", f"task:={task}", "-p", "history_source:=observed",
                       "-p", f"background_query:={background}"]
            intervals, logs[key] = record_intervals(act_cmd, args.seconds, True, Path(tmp) / f"{key}.log")
            figures[key] = jitter_figures(intervals)
        bare_intervals, _ = record_intervals([sys.executable, "-c", BARE_TIMER_NODE], args.seconds, False,
                                             Path(tmp) / "bare.log")
    figures["bare_timer"] = bare = jitter_figures(bare_intervals)
    for key, _, suffix, where in modes:
        figures[f"jitter_p99_ratio_to_bare_timer{suffix}"] = (figures[key]["jitter_ms"]["p99"]
                                                              / max(bare["jitter_ms"]["p99"], 1e-6))
        match = re.search(r"act stats: (\{.*\})", logs[key])
        stats = json.loads(match.group(1)) if match else {}
        figures[f"query_deadlines{suffix}"] = {"queries": stats.get("queries"), "missed": stats.get("missed_deadlines"),
                                               "node_query_ms_p50": stats.get("query_ms_p50"),
                                               "node_query_ms_p99": stats.get("query_ms_p99")}
        a = figures[key]
        print(f"act_node at 100 Hz, queries on the {where}: {a['messages']} messages, interval p50 "
              f"{a['interval_ms']['p50']:.2f} ms, jitter p99 {a['jitter_ms']['p99']:.2f} ms, ratio to the bare timer "
              f"{figures[f'jitter_p99_ratio_to_bare_timer{suffix}']:.2f}; missed query deadlines at 10 Hz: "
              f"{stats.get('missed_deadlines')} of {stats.get('queries')} queries")
    print(f"bare 100 Hz timer: jitter p99 {bare['jitter_ms']['p99']:.2f} ms")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
