"""Helpers of the ROS integration tests: node processes and an in-test rclpy probe.

Every test runs on its own ROS_DOMAIN_ID (100-160) with discovery kept on loopback, starts
real node processes (``python -m reforce_ros.<node>``) and talks to them over Fast DDS from a
probe node on a private ``rclpy.Context`` in the test process. Every wait is on a predicate
(a log line, a matched publisher or subscription, messages that arrived), with a generous
deadline that only bounds how long a failing test waits: CI has 2 loaded cores. No test
asserts a wall-clock rate.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

REPO = Path(__file__).resolve().parents[2]
LOG_LINE = re.compile(r"\[\w+\] \[(\d+\.\d+)\] \[[^\]]+\]: (.*)")
"""An rclpy log line: "[INFO] [1734355221.123456789] [node]: message" -> (time s, message)."""
STARTUP_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 20.0


def ros_env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", RCUTILS_COLORIZED_OUTPUT="0",
               PYTHONFAULTHANDLER="1")   # a node stopped with SIGABRT leaves every thread's traceback
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


class NodeProcess:
    """A node started as ``python -m reforce_ros.<module> [args] --ros-args -p k:=v ...``; output to files."""

    def __init__(self, module: str, domain: int, log_dir: Path, params: dict | None = None,
                 args: list[str] | None = None, ros_args: list[str] | None = None):
        self.module = module
        self.stdout_path = log_dir / f"{module}.{domain}.stdout"
        self.stderr_path = log_dir / f"{module}.{domain}.stderr"
        cmd = [sys.executable, "-m", f"reforce_ros.{module}", *(args or []), "--ros-args", *(ros_args or [])]
        for key, value in (params or {}).items():
            cmd += ["-p", f"{key}:={_param_text(value)}"]
        self._out = open(self.stdout_path, "w")
        self._err = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=ros_env(domain), stdout=self._out, stderr=self._err)

    def output(self) -> str:
        """stdout + stderr so far (rclpy logs to stderr)."""
        return self.stdout_path.read_text() + self.stderr_path.read_text()

    def stderr(self) -> str:
        return self.stderr_path.read_text()

    def log_times(self, text: str) -> list[float]:
        """ROS-clock times (s) of the log lines whose message contains ``text`` (rclpy's default format)."""
        times = []
        for line in self.output().splitlines():
            match = LOG_LINE.match(line)
            if match and text in match.group(2):
                times.append(float(match.group(1)))
        return times

    def wait_for_log(self, text: str, timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.module} exited ({self.proc.returncode}) before logging {text!r}:\n"
                                     f"{self.output()[-3000:]}")
            time.sleep(0.1)
        raise AssertionError(f"{self.module} did not log {text!r} within {timeout_s} s:\n{self.output()[-3000:]}")

    def interrupt(self, timeout_s: float = STOP_TIMEOUT_S) -> int:
        """Ctrl-C (SIGINT) and wait; returns the exit status. A node still running after ``timeout_s``
        is stopped with SIGABRT, so its log holds where it hung, and the test fails with that log."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGABRT)
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            raise AssertionError(f"{self.module} did not stop within {timeout_s} s of SIGINT; its log, with the "
                                 f"traceback of the hang:\n{self.output()[-6000:]}") from None
        finally:
            self._out.close()
            self._err.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=STOP_TIMEOUT_S)
        self._out.close()
        self._err.close()


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_param_text(v) for v in value) + "]"
    return str(value)


class Probe:
    """A test-side node on a private context and domain, spun in a background thread."""

    def __init__(self, domain: int, name: str = "probe", sim_time: bool = False):
        from rclpy.parameter import Parameter

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.sim_time = sim_time
        overrides = [Parameter("use_sim_time", value=True)] if sim_time else []
        self.node = rclpy.create_node(name, context=self.context, parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def now_s(self) -> float:
        """Monotonic seconds, or the /clock time (s) for a sim-time probe."""
        if self.sim_time:
            return self.node.get_clock().now().nanoseconds * 1e-9
        return time.monotonic()

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def wait_matched(endpoint, timeout_s: float = STARTUP_TIMEOUT_S, what: str = "", count: int = 1) -> None:
    """Wait until a probe publisher has ``count`` matched subscriptions (or a subscription ``count``
    matched publishers): DDS has paired them, so what is sent from now on can arrive."""
    matched = getattr(endpoint, "get_subscription_count", None) or endpoint.get_publisher_count
    wait_until(lambda: matched() >= count, timeout_s, f"{what or endpoint.topic_name} matched ({count})")


def wait_until(condition, timeout_s: float, what: str, period_s: float = 0.05) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(period_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class Recorder:
    """Records validated messages of the graph's topics on a probe, with arrival times (``Probe.now_s``).

    ``topics``: {key: (message type, topic, reader)}; default: the graph's five streams."""

    def __init__(self, probe: Probe, spec, topics=None):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float32MultiArray

        from reforce_msgs_py.conversions import force_msg_to_array, joint_state_to_array
        from reforce_msgs_py.qos import recording_qos
        from reforce_msgs_py.topics import DEFAULT_TOPICS

        self.probe, self.spec = probe, spec
        self.rows: dict[str, list] = {}
        self.raw: dict[str, list] = {}
        self.subscriptions = {}
        topics = topics or {
            "force": (Float32MultiArray, DEFAULT_TOPICS.xhand_fingertip_force, force_msg_to_array),
            "joints": (JointState, DEFAULT_TOPICS.xhand_joint_states, joint_state_to_array),
            "command": (JointState, DEFAULT_TOPICS.xhand_joint_command, joint_state_to_array),
            "reference": (JointState, DEFAULT_TOPICS.reference_joint_states, joint_state_to_array),
            "reference_force": (Float32MultiArray, DEFAULT_TOPICS.reference_fingertip_force, force_msg_to_array),
        }
        # A deep best-effort history: the probe shares 2 cores with the graph and may fall behind; with
        # the control loop's own depth-1 command profile it would lose commands that were sent.
        for key, (msg_type, topic, reader) in topics.items():
            self.rows[key] = []
            self.raw[key] = []
            self.subscriptions[key] = probe.node.create_subscription(
                msg_type, topic, lambda m, k=key, r=reader: self._on(k, r, m), recording_qos())

    def _on(self, key, reader, msg) -> None:
        t = self.probe.now_s()
        try:
            value = reader(msg, self.spec)
        except ValueError:  # MessageRejected: kept in ``raw`` only, so a test can see it
            value = None
        with self.probe.lock:
            self.raw[key].append((t, msg))
            if value is not None:
                self.rows[key].append((t, value))

    def wait_matched(self, *keys: str, timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        """Wait until each recorded topic in ``keys`` has a matched publisher."""
        for key in keys:
            wait_matched(self.subscriptions[key], timeout_s, f"recorded topic {key!r}")

    def last_time(self, key: str) -> float:
        """Arrival time of the newest valid message of ``key`` (-inf before the first)."""
        with self.probe.lock:
            return self.rows[key][-1][0] if self.rows[key] else float("-inf")

    def count(self, key: str) -> int:
        with self.probe.lock:
            return len(self.rows[key])

    def arrays(self, key: str):
        import numpy as np

        with self.probe.lock:
            rows = list(self.rows[key])
        return np.array([t for t, _ in rows]), np.array([v for _, v in rows])

    def recording(self) -> dict:
        """In the layout of ``graph_runner --record`` (what ``reforce_core.evaluation.force_tracking.score_recording`` reads)."""
        force_t, force = self.arrays("force")
        reference_t, _ = self.arrays("reference")
        command_t, command = self.arrays("command")
        return {"force_t_s": force_t, "force_n": force, "reference_start_s": reference_t[0],
                "command_t_s": command_t, "command_rad": command}
