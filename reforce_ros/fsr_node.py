"""fsr_node: fingertip FSRs from a serial device -> calibrated fingertip forces (N) and raw counts.

Reads the line protocol of ``reforce_core.human.fsr_protocol`` (``F,<seq>,<counts...>*XX``,
115200 baud) with pyserial in a reader thread, so the executor never blocks on the device;
each valid line is calibrated (``FsrCalibration`` from ``calibration_file``), tared and
published at once from that thread.

Publishes (sensor QoS)
  /human/fingertip_force  std_msgs/Float32MultiArray, N per fingertip in finger order, the contract's
                          labelled layout (not published without a calibration_file)
  /human/fsr_counts       std_msgs/Int32MultiArray, raw ADC counts 0..4095, layout "fsr_counts"
  ~/saturated             std_msgs/UInt8MultiArray, 1 per finger whose reading is at or above its
                          calibration's saturation_counts (layout "fsr_saturated"), with every force sample
Services
  ~/tare                  std_srvs/Trigger: zero every finger on the mean of the last tare_samples samples
                          (refused while a finger is saturated or too few samples arrived)

Saturation: a saturated finger is flagged on ~/saturated and counted with a throttled warning;
with ``on_saturation:=clamp`` (default) the force sample is still published, the saturated
fingers reading the force at the saturation count (a lower bound); with ``drop`` no force is
published for that sample (counted as a ``saturated`` drop).
Bad lines (garbage, partial lines, bad checksums, out-of-range values) are counted by reason and
warned about (throttled); a seq gap is counted as lost samples. A device that is missing or
vanishes is reopened with exponential backoff (reconnect_initial_s doubling up to
reconnect_max_s); the node never exits for it.
"""
from __future__ import annotations

import sys
import threading

import numpy as np
import rclpy
import serial
from rclpy.node import Node
from std_msgs.msg import Float32MultiArray, Int32MultiArray, UInt8MultiArray
from std_srvs.srv import Trigger

from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.human.fsr_protocol import DEFAULT_BAUD, FsrProtocolError
from reforce_core.human.fsr_stream import FsrReading, FsrStream
from reforce_msgs_py.conversions import force_array_to_msg
from reforce_msgs_py.drops import DropCounter
from reforce_msgs_py.human import fsr_counts_to_msg, saturation_flags_to_msg
from reforce_msgs_py.qos import sensor_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.common import (
    CHAIN_EXECUTOR,
    DROP_WARN_PERIOD_S,
    declare,
    declare_hand,
    executor_choice,
    main_guard,
    report_logger,
    run_nodes,
)

NODE_NAME = "fsr_node"
SATURATION_POLICIES = ("clamp", "drop")
SATURATED = "saturated"
DISCONNECTED = "disconnected"
UNAVAILABLE = "unavailable"
LOST = "lost_samples"


class FsrNode(Node):
    """Serial FSR board -> /human/fingertip_force (N) and /human/fsr_counts, with tare and reconnect."""

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.spec = declare_hand(self)
        self.port = str(declare(self, "port", "", "serial device path of the FSR board, e.g. /dev/ttyACM0 or a "
                                "stable /dev/serial/by-id/... link (re-resolved at every reconnect)", read_only=True))
        self.baud = int(declare(self, "baud", DEFAULT_BAUD, "serial baud rate (8N1)", read_only=True))
        calibration_file = str(declare(self, "calibration_file", "", "FSR calibration YAML (reforce calibrate-fsr "
                                       "--out); empty: publish raw counts only", read_only=True))
        tare_samples = int(declare(self, "tare_samples", 50, "samples the ~/tare service averages (at 100 Hz, "
                                   "50 = 0.5 s)", read_only=True))
        self.on_saturation = str(declare(self, "on_saturation", "clamp", "clamp: publish a saturated sample with "
                                         "its fingers at the saturation force (flagged on ~/saturated); drop: "
                                         "publish no force for it", read_only=True))
        self.reconnect_initial_s = float(declare(self, "reconnect_initial_s", 0.1, "first wait before reopening a "
                                                 "missing or lost device (s); doubles on each failure"))
        self.reconnect_max_s = float(declare(self, "reconnect_max_s", 5.0, "longest wait between reopen attempts (s)"))
        self.read_timeout_s = float(declare(self, "read_timeout_s", 0.05, "serial read timeout (s): how long the "
                                            "reader waits for bytes before checking for shutdown", read_only=True))
        if not self.port:
            raise ValueError("fsr_node needs the serial device: -p port:=/dev/ttyACM0")
        if self.on_saturation not in SATURATION_POLICIES:
            raise ValueError(f"on_saturation must be one of {SATURATION_POLICIES}, got {self.on_saturation!r}")
        if not 0 < self.reconnect_initial_s <= self.reconnect_max_s:
            raise ValueError("need 0 < reconnect_initial_s <= reconnect_max_s")
        calibration = None
        if calibration_file:
            calibration = FsrCalibration.from_yaml(calibration_file)
            calibration.check_fingers(self.spec.finger_names)
        self.stream = FsrStream(self.spec.n_fingers, calibration, tare_window=max(tare_samples, 1))
        self.tare_samples = tare_samples

        topics = DEFAULT_TOPICS
        self.force_pub = self.create_publisher(Float32MultiArray, topics.human_fingertip_force, sensor_qos())
        self.counts_pub = self.create_publisher(Int32MultiArray, topics.human_fsr_counts, sensor_qos())
        self.saturated_pub = self.create_publisher(UInt8MultiArray, "~/saturated", sensor_qos())
        self.create_service(Trigger, "~/tare", self._on_tare)
        self.drops = DropCounter(DROP_WARN_PERIOD_S)      # bad lines and dropped samples, by reason
        self.events = DropCounter(DROP_WARN_PERIOD_S)     # saturation, disconnects, reopen failures, lost samples
        self.samples = 0
        self.forces_published = 0
        self.connects = 0
        self.lost_samples = 0
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_forever, name="fsr_reader", daemon=True)
        mode = f"calibration {calibration_file}" if calibration else "no calibration: raw counts only"
        self.get_logger().info(f"fsr_node: reading {self.port} at {self.baud} baud ({mode}, on_saturation "
                               f"{self.on_saturation})")
        self._reader.start()

    # ------------------------------------------------------------ reader
    def _read_forever(self) -> None:
        delay = self.reconnect_initial_s
        while not self._stop.is_set():
            try:
                device = serial.Serial(self.port, self.baud, timeout=self.read_timeout_s)
            except (serial.SerialException, OSError, ValueError) as err:
                self._event(UNAVAILABLE, f"cannot open {self.port} ({err}); retrying in {delay:.2g} s")
                self._stop.wait(delay)
                delay = min(2.0 * delay, self.reconnect_max_s)
                continue
            self.connects += 1
            self.stream.reset()  # the first bytes may be the tail of a line
            self.get_logger().info(f"connected to {self.port}")
            try:
                while not self._stop.is_set():
                    chunk = device.read(max(1, device.in_waiting))
                    if chunk and self._handle(chunk):
                        delay = self.reconnect_initial_s  # a good sample: the link is healthy again
            except (serial.SerialException, OSError) as err:
                if self._stop.is_set():
                    break
                self._event(DISCONNECTED, f"lost {self.port} ({err}); reconnecting in {delay:.2g} s")
            except Exception as err:  # a publish after shutdown began
                if self._stop.is_set() or not rclpy.ok():
                    break
                raise err
            finally:
                try:
                    device.close()
                except Exception:
                    pass
            self._stop.wait(delay)
            delay = min(2.0 * delay, self.reconnect_max_s)

    def _handle(self, chunk: bytes) -> bool:
        """Publish what ``chunk`` completes; True when it held at least one valid sample."""
        valid = False
        for item in self.stream.feed(chunk):
            if isinstance(item, FsrProtocolError):
                self._drop(item.reason, item.detail)
                continue
            valid = True
            self._publish(item)
        return valid

    def _publish(self, reading: FsrReading) -> None:
        self.samples += 1
        if reading.lost:
            self.lost_samples += reading.lost
            self._event(LOST, f"{reading.lost} samples missing before seq {reading.seq} "
                              f"({self.lost_samples} in all)")
        self.counts_pub.publish(fsr_counts_to_msg(reading.counts, self.spec))
        if reading.forces_n is None:
            return
        self.saturated_pub.publish(saturation_flags_to_msg(reading.saturated, self.spec))
        if np.any(reading.saturated):
            fingers = [self.spec.finger_names[i] for i in np.flatnonzero(reading.saturated)]
            what = f"counts {reading.counts.tolist()} at seq {reading.seq}: {', '.join(fingers)}"
            if self.on_saturation == "drop":
                self._drop(SATURATED, f"saturated {what}")
                return
            self._event(SATURATED, f"{what} (publishing the saturation force, a lower bound)")
        self.force_pub.publish(force_array_to_msg(reading.forces_n, self.spec))
        self.forces_published += 1

    def _drop(self, reason: str, detail: str) -> None:
        warning = self.drops.record(reason, detail)
        if warning:
            self.get_logger().warning(f"{self.port}: {warning}")

    def _event(self, kind: str, detail: str) -> None:
        warning = self.events.record(kind, detail)
        if warning:
            more = f", {warning.suppressed} more since the last warning" if warning.suppressed else ""
            self.get_logger().warning(f"{self.port}: {kind}: {detail} [{warning.count} so far{more}]")

    # ------------------------------------------------------------ service
    def _on_tare(self, request, response):
        try:
            tare = self.stream.tare(min_samples=self.tare_samples)
        except ValueError as err:
            response.success, response.message = False, f"tare refused: {err}"
            self.get_logger().warning(response.message)
            return response
        values = ", ".join(f"{name} {value:+.3f}" for name, value in zip(self.spec.finger_names, tare))
        response.success, response.message = True, f"tared on {self.tare_samples} samples (N): {values}"
        self.get_logger().info(response.message)
        return response

    def on_shutdown(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2.0 + self.read_timeout_s)
        report_logger(self).info(
            f"{self.samples} samples, {self.forces_published} forces published, {self.connects} connections, "
            f"{self.lost_samples} lost; line drops: {self.drops.summary()}; events: "
            f"{', '.join(f'{k}={v}' for k, v in sorted(self.events.counts.items())) or 'none'}")


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the FSR node (``fsr_node --ros-args -p port:=/dev/ttyACM0 -p calibration_file:=CALIB.yaml``)."""
    return run_nodes(lambda: [FsrNode()], args,
                     executor_factory=executor_choice(sys.argv if args is None else args, CHAIN_EXECUTOR))


if __name__ == "__main__":
    raise SystemExit(main())
