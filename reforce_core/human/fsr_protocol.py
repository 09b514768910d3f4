"""The FSR serial line protocol: raw ADC counts per fingertip, one ASCII line per sample.

A microcontroller samples one force-sensitive resistor per fingertip (a voltage
divider into a 12-bit ADC) at 100 Hz or more and writes, at 115200 baud 8N1::

    F,<seq>,<c_thumb>,<c_index>,<c_middle>,<c_ring>,<c_pinky>*<XX>\\n

- ``F``: the sentence tag.
- ``seq``: decimal uint32 sample counter (0..4294967295, wraps to 0); a gap means lost samples.
- ``c_*``: decimal ADC counts, 0..4095, one per finger in finger order (as many as
  ``HandSpec.n_fingers``); no sign, no spaces.
- ``XX``: two hex digits (written upper-case; either case is accepted), the XOR of
  every byte from ``F`` up to but not including ``*``.
- The line ends with ``\\n``; a ``\\r`` before it is tolerated.

Example: ``format_fsr_line(7, [0, 12, 4095, 300, 1])`` is ``b"F,7,0,12,4095,300,1*48\\n"``.

``FsrStreamDecoder`` splits a byte stream into lines (partial reads, garbage,
over-long lines) and parses each one, yielding samples or ``FsrProtocolError``s.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

import numpy as np

SENTENCE_TAG = b"F"
ADC_MAX_COUNTS = 4095
"""Largest ADC reading (12-bit)."""
SEQ_MODULUS = 2**32
"""``seq`` is a uint32 and wraps to 0 after ``SEQ_MODULUS - 1``."""
DEFAULT_BAUD = 115200
MAX_LINE_BYTES = 128
"""Longer lines (noise on the wire, a wrong baud rate) are discarded unparsed."""

# Reasons a line is refused (FsrProtocolError.reason).
MALFORMED = "malformed"
BAD_CHECKSUM = "bad_checksum"
WRONG_SIZE = "wrong_size"
OUT_OF_RANGE = "out_of_range"
TOO_LONG = "too_long"
FSR_REJECT_REASONS = frozenset({MALFORMED, BAD_CHECKSUM, WRONG_SIZE, OUT_OF_RANGE, TOO_LONG})

_LINE = re.compile(rb"^F,([0-9]+(?:,[0-9]+)*)\*([0-9A-Fa-f]{2})$")


class FsrProtocolError(ValueError):
    """A serial line breaks the FSR protocol; ``reason`` is one of ``FSR_REJECT_REASONS``."""

    def __init__(self, reason: str, detail: str):
        if reason not in FSR_REJECT_REASONS:
            raise ValueError(f"unknown FSR rejection reason {reason!r}")
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def checksum(body: bytes) -> int:
    """XOR of every byte of ``body`` (the line from ``F`` up to, not including, ``*``)."""
    value = 0
    for byte in body:
        value ^= byte
    return value


def format_fsr_line(seq: int, counts: Sequence[int]) -> bytes:
    """One protocol line (with its checksum and ``\\n``) for sample ``seq`` of ``counts`` (ADC counts, finger order)."""
    seq = int(seq)
    if not 0 <= seq < SEQ_MODULUS:
        raise ValueError(f"seq must be a uint32, got {seq}")
    values = [int(c) for c in counts]
    if not values:
        raise ValueError("an FSR line needs at least one count")
    bad = [c for c in values if not 0 <= c <= ADC_MAX_COUNTS]
    if bad:
        raise ValueError(f"FSR counts must be 0..{ADC_MAX_COUNTS}, got {bad}")
    body = b"F," + b",".join(str(v).encode("ascii") for v in (seq, *values))
    return body + b"*%02X\n" % checksum(body)


def _preview(line: bytes) -> str:
    text = repr(bytes(line[:40]))
    return text + ("..." if len(line) > 40 else "")


def parse_fsr_line(line: bytes, n_fingers: int) -> tuple[int, np.ndarray]:
    """(seq, counts [n_fingers] int64 ADC counts) of one protocol line, with or without its line end.

    Raises ``FsrProtocolError``: ``malformed`` (not ``F,<ints>*XX``), ``bad_checksum``,
    ``wrong_size`` (another number of counts than ``n_fingers``), ``out_of_range``
    (seq past uint32 or a count past 0..4095), ``too_long``.
    """
    raw = bytes(line)
    if len(raw) > MAX_LINE_BYTES:
        raise FsrProtocolError(TOO_LONG, f"line of {len(raw)} bytes exceeds {MAX_LINE_BYTES}: {_preview(raw)}")
    stripped = raw.rstrip(b"\n").rstrip(b"\r")
    match = _LINE.match(stripped)
    if match is None:
        raise FsrProtocolError(MALFORMED, f"not 'F,<seq>,<counts...>*XX': {_preview(raw)}")
    body = stripped[: stripped.index(b"*")]
    expected, sent = checksum(body), int(match.group(2), 16)
    if expected != sent:
        raise FsrProtocolError(BAD_CHECKSUM, f"checksum {sent:02X} but the line's XOR is {expected:02X}: {_preview(raw)}")
    fields = [int(v) for v in match.group(1).split(b",")]
    seq, counts = fields[0], fields[1:]
    if len(counts) != n_fingers:
        raise FsrProtocolError(WRONG_SIZE, f"{len(counts)} counts, the hand has {n_fingers} fingers")
    if seq >= SEQ_MODULUS:
        raise FsrProtocolError(OUT_OF_RANGE, f"seq {seq} is past uint32")
    out = np.array(counts, dtype=np.int64)
    if np.any(out > ADC_MAX_COUNTS):
        raise FsrProtocolError(OUT_OF_RANGE, f"counts {counts} past the ADC range 0..{ADC_MAX_COUNTS}")
    return seq, out


@dataclass(frozen=True)
class FsrSample:
    """One parsed line: ``seq`` and ``counts`` [F] ADC counts; ``lost`` samples missing before it (seq gap)."""

    seq: int
    counts: np.ndarray
    lost: int = 0


class FsrStreamDecoder:
    """Bytes from a serial port -> FSR samples and protocol errors, in arrival order.

    ``feed(chunk)`` may be called with any split of the stream (a read can end
    mid-line); a line longer than ``MAX_LINE_BYTES`` is discarded up to its
    ``\\n`` as one ``too_long`` error. ``reset()`` forgets a partial line and the
    last seq (call it after reconnecting: the first bytes may be a line's tail).
    """

    def __init__(self, n_fingers: int):
        if n_fingers < 1:
            raise ValueError(f"n_fingers must be >= 1, got {n_fingers}")
        self.n_fingers = int(n_fingers)
        self._buffer = bytearray()
        self._overflowed = False
        self._last_seq: int | None = None
        self.lost_samples = 0
        """Samples missing according to seq gaps, since construction."""

    def reset(self) -> None:
        self._buffer.clear()
        self._overflowed = False
        self._last_seq = None

    def feed(self, chunk: bytes) -> list[FsrSample | FsrProtocolError]:
        out: list[FsrSample | FsrProtocolError] = []
        self._buffer.extend(chunk)
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                if len(self._buffer) > MAX_LINE_BYTES:
                    if not self._overflowed:
                        out.append(FsrProtocolError(TOO_LONG, f"no line end within {MAX_LINE_BYTES} bytes: "
                                                              f"{_preview(self._buffer)}"))
                    self._overflowed = True
                    self._buffer.clear()
                return out
            line = bytes(self._buffer[: end + 1])
            del self._buffer[: end + 1]
            if self._overflowed:  # the tail of a discarded over-long line
                self._overflowed = False
                continue
            if not line.strip():
                continue
            try:
                seq, counts = parse_fsr_line(line, self.n_fingers)
            except FsrProtocolError as err:
                out.append(err)
                continue
            lost = 0
            if self._last_seq is not None:
                lost = (seq - self._last_seq - 1) % SEQ_MODULUS
                if lost > SEQ_MODULUS // 2:  # a restarted device counts from 0 again: not a loss
                    lost = 0
            self._last_seq = seq
            self.lost_samples += lost
            out.append(FsrSample(seq, counts, lost))
