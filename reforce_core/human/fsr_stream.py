"""The FSR reading pipeline without ROS: serial bytes -> parsed samples -> calibrated forces, with tare.

``FsrStream.feed(chunk)`` takes whatever a serial read returned and gives back, in
order, one ``FsrReading`` per valid line (counts, forces in N, saturation flags,
samples lost before it) or the ``FsrProtocolError`` of a bad line. ``tare()``
zeroes the forces on the mean of the most recent samples. It is safe to call
``tare`` from another thread than ``feed`` (a node's executor vs its reader).
"""
from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.human.fsr_protocol import FsrProtocolError, FsrSample, FsrStreamDecoder


@dataclass(frozen=True)
class FsrReading:
    """One valid sample: ``seq``; ``counts`` [F] ADC counts; ``forces_n`` [F] N after tare (None without a
    calibration); ``saturated`` [F] bool (all False without a calibration); ``lost`` samples missing before it."""

    seq: int
    counts: np.ndarray
    forces_n: np.ndarray | None
    saturated: np.ndarray
    lost: int


class FsrStream:
    """Decode, calibrate and tare one FSR board's stream. ``tare_window``: samples the tare averages."""

    def __init__(self, n_fingers: int, calibration: FsrCalibration | None = None, tare_window: int = 50):
        if calibration is not None and calibration.n_fingers != n_fingers:
            raise ValueError(f"FSR calibration has {calibration.n_fingers} fingers, the stream {n_fingers}")
        if tare_window < 1:
            raise ValueError(f"tare_window must be >= 1 sample, got {tare_window}")
        self.n_fingers = int(n_fingers)
        self.decoder = FsrStreamDecoder(n_fingers)
        self._calibration = calibration
        self._recent: deque[np.ndarray] = deque(maxlen=int(tare_window))
        self._lock = threading.Lock()

    @property
    def calibration(self) -> FsrCalibration | None:
        return self._calibration

    def reset(self) -> None:
        """Forget a partial line and the last seq (after a reconnect); the tare is kept."""
        with self._lock:
            self.decoder.reset()

    def feed(self, chunk: bytes) -> list[FsrReading | FsrProtocolError]:
        with self._lock:
            items = self.decoder.feed(chunk)
            calibration = self._calibration
            out: list[FsrReading | FsrProtocolError] = []
            for item in items:
                if not isinstance(item, FsrSample):
                    out.append(item)
                    continue
                self._recent.append(item.counts)
                if calibration is None:
                    out.append(FsrReading(item.seq, item.counts, None, np.zeros(self.n_fingers, bool), item.lost))
                else:
                    out.append(FsrReading(item.seq, item.counts, calibration.counts_to_newtons(item.counts),
                                          calibration.saturated(item.counts), item.lost))
            return out

    def tare(self, min_samples: int | None = None) -> tuple[float, ...]:
        """Zero each finger on the mean force of the last ``tare_window`` samples; returns the tare, N.

        Raises ValueError without a calibration, or with fewer than ``min_samples``
        (default: the whole window) recent samples.
        """
        with self._lock:
            if self._calibration is None:
                raise ValueError("no calibration loaded: nothing to tare")
            needed = self._recent.maxlen if min_samples is None else int(min_samples)
            if len(self._recent) < needed:
                raise ValueError(f"tare needs {needed} recent samples, have {len(self._recent)} (is the board sending?)")
            if np.any(self._calibration.saturated(np.array(self._recent))):
                raise ValueError("a finger is saturated: unload the sensors before taring")
            self._calibration = self._calibration.tared(np.array(self._recent))
            return self._calibration.tare_n
