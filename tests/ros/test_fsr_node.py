"""fsr_node over real DDS, reading a real pseudo-terminal as its serial port: calibrated forces and raw
counts, the tare service, saturation, serial garbage / partial lines / bad checksums, and a device that
vanishes and comes back (reconnect), with nothing published from bad input and no crash."""
from __future__ import annotations

import errno
import os
import threading
import time
import tty
from pathlib import Path

import numpy as np
from ros_helpers import REPO, NodeProcess, Probe, wait_until
from std_msgs.msg import Float32MultiArray, Int32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from reforce_core.hand import load_hand_spec
from reforce_core.human.fsr_calibration import FsrCalibration, FsrCurve
from reforce_core.human.fsr_protocol import checksum, format_fsr_line
from reforce_msgs_py.conversions import force_msg_to_array
from reforce_msgs_py.human import fsr_counts_msg_to_array
from reforce_msgs_py.qos import recording_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS

WAIT_S = 60.0
SATURATION_COUNTS = 4000


class PtyBoard:
    """A fake FSR board: a pty pair whose slave path is reached through a symlink (so it can be replaced).

    A thread writes the current ``counts`` as protocol lines at ``rate_hz``; ``inject`` writes raw bytes."""

    def __init__(self, link: Path, rate_hz: float = 100.0):
        self.link = link
        self.rate_hz = rate_hz
        self.counts: list[int] | None = None
        self.seq = 0
        self.lock = threading.Lock()
        self._open()
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = self.link.with_suffix(".tmp")
        if tmp.is_symlink():
            tmp.unlink()
        tmp.symlink_to(os.ttyname(self.slave))
        os.replace(tmp, self.link)

    def _write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except OSError as err:  # nobody reading (buffer full) or the pair is closed
            if err.errno not in (errno.EAGAIN, errno.EIO, errno.EBADF):
                raise

    def _run(self) -> None:
        while self._running:
            with self.lock:
                if self.counts is not None and self.master is not None:
                    self._write(format_fsr_line(self.seq, self.counts))
                    self.seq += 1
            time.sleep(1.0 / self.rate_hz)

    def send(self, counts) -> None:
        with self.lock:
            self.counts = [int(c) for c in counts]

    def inject(self, data: bytes) -> None:
        with self.lock:
            self._write(data)

    def vanish(self) -> None:
        """Unplug: close both ends, so the node's reads fail and its device path is gone."""
        with self.lock:
            os.close(self.master)
            os.close(self.slave)
            self.master = self.slave = None

    def replug(self) -> None:
        with self.lock:
            self._open()

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        if self.master is not None:
            os.close(self.master)
            os.close(self.slave)


class Streams:
    def __init__(self, probe: Probe, spec):
        self.spec = spec
        self.lock = threading.Lock()
        self.forces: list[np.ndarray] = []
        self.counts: list[np.ndarray] = []
        self.saturated: list[list[int]] = []
        node = probe.node
        node.create_subscription(Float32MultiArray, DEFAULT_TOPICS.human_fingertip_force,
                                 lambda m: self._add(self.forces, force_msg_to_array(m, spec)), recording_qos())
        node.create_subscription(Int32MultiArray, DEFAULT_TOPICS.human_fsr_counts,
                                 lambda m: self._add(self.counts, fsr_counts_msg_to_array(m, spec)), recording_qos())
        node.create_subscription(UInt8MultiArray, "/fsr_node/saturated",
                                 lambda m: self._add(self.saturated, list(m.data)), recording_qos())

    def _add(self, rows, value):
        with self.lock:
            rows.append(value)

    def counts_seen(self) -> list[list[int]]:
        with self.lock:
            return [c.tolist() for c in self.counts]

    def latest_force_for(self, counts, calibration, timeout_s: float = WAIT_S) -> np.ndarray:
        """Wait until counts ``counts`` arrive (on /human/fsr_counts) and a force follows; return the newest force."""
        target = [int(c) for c in counts]
        wait_until(lambda: target in self.counts_seen(), timeout_s, f"counts {target} on /human/fsr_counts")
        with self.lock:
            start = len(self.forces)
        wait_until(lambda: len(self.forces) > start + 2, timeout_s, "forces after those counts")
        with self.lock:
            return self.forces[-1].copy()


def _calibration(spec) -> FsrCalibration:
    curves = tuple(FsrCurve(gain_n=6.0 + i, exponent=1.1, offset_n=0.0, saturation_counts=SATURATION_COUNTS)
                   for i in range(spec.n_fingers))
    return FsrCalibration(finger_names=spec.finger_names, curves=curves)


def _call_tare(probe: Probe) -> Trigger.Response:
    client = probe.node.create_client(Trigger, "/fsr_node/tare")
    assert client.wait_for_service(timeout_sec=WAIT_S), "no ~/tare service"
    future = client.call_async(Trigger.Request())
    wait_until(future.done, WAIT_S, "the tare response")
    return future.result()


def _start(tmp_path, domain, **params):
    spec = load_hand_spec()
    calibration = _calibration(spec)
    calibration_file = calibration.to_yaml(tmp_path / "fsr_calibration.yaml")
    board = PtyBoard(tmp_path / "fsr_port")
    probe = Probe(domain)
    streams = Streams(probe, spec)
    node = NodeProcess("fsr_node", domain, tmp_path, ros_args=["--params-file", str(REPO / "config" / "fsr.yaml")],
                       params={"port": str(board.link), "calibration_file": str(calibration_file),
                               "tare_samples": 10, "reconnect_initial_s": 0.05, "reconnect_max_s": 0.4, **params})
    return spec, calibration, board, probe, streams, node


def test_fsr_node_reads_a_pty_tares_and_survives_hostile_serial_input(tmp_path):
    spec, calibration, board, probe, streams, node = _start(tmp_path, 121)
    n = spec.n_fingers
    try:
        node.wait_for_log(f"connected to {board.link}")
        loaded = [500 + 300 * i for i in range(n)]
        board.send(loaded)
        force = streams.latest_force_for(loaded, calibration)
        np.testing.assert_allclose(force, calibration.counts_to_newtons(loaded), rtol=1e-5, atol=1e-5)
        assert np.all(force > 0.5)

        # tare at rest, then the loaded reading is its difference from the rest reading
        rest = [120 + 10 * i for i in range(n)]
        board.send(rest)
        streams.latest_force_for(rest, calibration)
        with streams.lock:
            before = len(streams.counts)
        wait_until(lambda: len(streams.counts) > before + 12, WAIT_S, "a window of rest samples")
        response = _call_tare(probe)
        assert response.success, response.message
        np.testing.assert_allclose(streams.latest_force_for(rest, calibration), 0.0, atol=1e-4)
        board.send(loaded)
        expected = calibration.counts_to_newtons(loaded) - calibration.counts_to_newtons(rest)
        np.testing.assert_allclose(streams.latest_force_for(loaded, calibration), expected, rtol=1e-4, atol=1e-4)

        # hostile serial input between good lines: each is a counted drop and publishes nothing
        board.send([0] * n)
        hostile_counts = [1234] * n
        body = b"F,9999," + b",".join(b"1234" for _ in range(n))
        hostile = {
            "malformed": b"\x00\xff garbage \xfe\n",
            "bad_checksum": body + b"*%02X\n" % (checksum(body) ^ 0x5A),
            "wrong_size": format_fsr_line(9998, hostile_counts[:-1]),
            "out_of_range": b"F,9997," + b",".join(b"5000" for _ in range(n)) + b"*00\n",
            "too_long": b"F,1," + b"7" * 300 + b"\n",
        }
        fixed = b"F,9997," + b",".join(b"5000" for _ in range(n))
        hostile["out_of_range"] = fixed + b"*%02X\n" % checksum(fixed)
        for reason, data in hostile.items():
            deadline = time.monotonic() + WAIT_S
            while f"dropped message ({reason})" not in node.output():
                assert time.monotonic() < deadline, f"no drop warning for {reason}:\n{node.output()[-2000:]}"
                board.inject(b"\n" + data)
                time.sleep(0.1)
        # a partial line: a line cut off mid-way, then the next line (two lines glued into one bad line)
        board.inject(b"\n" + body[: len(body) // 2])
        board.inject(format_fsr_line(9996, hostile_counts))
        sentinel = [7, 8, 9, 10, 11][:n] + [12] * max(0, n - 5)
        board.send(sentinel)
        streams.latest_force_for(sentinel, calibration)
        assert hostile_counts not in streams.counts_seen()
        assert [5000] * n not in streams.counts_seen()

        # saturation: flagged, counted, and (on_saturation clamp) published at the saturation force
        saturated = list(loaded)
        saturated[1] = 4095
        board.send(saturated)
        force = streams.latest_force_for(saturated, calibration)
        assert np.isfinite(force).all()
        at_saturation = calibration.curves[1].newtons(SATURATION_COUNTS) - calibration.counts_to_newtons(rest)[1]
        assert abs(force[1] - at_saturation) < 1e-3 * max(1.0, at_saturation)
        with streams.lock:
            assert streams.saturated[-1][1] == 1 and sum(streams.saturated[-1]) == 1
        node.wait_for_log("saturated:")
        response = _call_tare(probe)
        assert not response.success and "saturated" in response.message

        # the device vanishes: the node reports it, keeps running, and reconnects when it comes back
        board.send(loaded)
        streams.latest_force_for(loaded, calibration)
        board.vanish()
        node.wait_for_log(f"lost {board.link}")
        node.wait_for_log(f"cannot open {board.link}")  # the reopen attempts fail while it is unplugged
        assert node.proc.poll() is None, "fsr_node exited when its device vanished"
        board.replug()
        wait_until(lambda: node.output().count(f"connected to {board.link}") >= 2, WAIT_S, "the reconnect")
        after = [900 + 100 * i for i in range(n)]
        board.send(after)
        expected = calibration.counts_to_newtons(after) - calibration.counts_to_newtons(rest)
        np.testing.assert_allclose(streams.latest_force_for(after, calibration), expected, rtol=1e-4, atol=1e-4)
        assert node.interrupt() == 0
    finally:
        node.kill()
        board.close()
        probe.close()
    log = node.output()
    assert "Traceback" not in log
    for reason in ("malformed", "bad_checksum", "wrong_size", "out_of_range", "too_long"):
        assert f"{reason}=" in log, f"{reason} missing from the shutdown summary"


def test_fsr_node_drops_saturated_samples_when_asked_and_waits_for_a_late_device(tmp_path):
    link = tmp_path / "fsr_port"
    spec = load_hand_spec()
    calibration = _calibration(spec)
    calibration_file = calibration.to_yaml(tmp_path / "fsr_calibration.yaml")
    probe = Probe(122)
    streams = Streams(probe, spec)
    node = NodeProcess("fsr_node", 122, tmp_path, {"port": str(link), "calibration_file": str(calibration_file),
                                                   "on_saturation": "drop", "reconnect_initial_s": 0.05,
                                                   "reconnect_max_s": 0.2})
    board = None
    try:
        node.wait_for_log(f"cannot open {link}")  # no device yet: the node waits for it
        board = PtyBoard(link)
        node.wait_for_log(f"connected to {link}")
        n = spec.n_fingers
        good = [300] * n
        board.send(good)
        streams.latest_force_for(good, calibration)
        saturated = [300] * n
        saturated[0] = 4095
        board.send(saturated)
        wait_until(lambda: saturated in streams.counts_seen(), WAIT_S, "the raw saturated counts")
        node.wait_for_log("dropped message (saturated)")
        with streams.lock:
            forces_now = len(streams.forces)
            counts_now = len(streams.counts)
        wait_until(lambda: len(streams.counts) > counts_now + 20, WAIT_S, "more raw counts")
        with streams.lock:
            assert len(streams.forces) == forces_now, "a force was published from a saturated sample"
            assert streams.saturated[-1][0] == 1
        board.send(good)
        streams.latest_force_for(good, calibration)
        assert node.interrupt() == 0
    finally:
        node.kill()
        if board is not None:
            board.close()
        probe.close()
    assert "Traceback" not in node.output()
