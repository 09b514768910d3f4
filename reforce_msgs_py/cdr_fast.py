"""Fast readers of JointState and Float32MultiArray CDR bytes, for converting long bags.

A bag stores each message as its CDR serialisation (little-endian XCDR1, 4-byte encapsulation
header, as ROS 2 and rosbags write it). Deserialising every message into an object and then
validating it costs most of a conversion; these readers take the arrays straight from the bytes:

- the part that is the same in every message of a stream (a JointState's name list, a force
  message's layout) is validated once by the full path (``validation.joint_state_to_array`` /
  ``force_msg_to_array`` on the deserialised message) and remembered by its bytes;
- the values (positions, forces) and the header stamp are read with ``struct`` / ``numpy.frombuffer``.

``parse`` returns the same result the full path gives, or None whenever the bytes are not the
simple case (big-endian, a name list or layout not validated yet, a non-finite value, a length
mismatch, truncated bytes): the caller then deserialises and validates, which accepts the message
(and ``learn`` remembers its name list or layout) or raises the contract's rejection.
"""
from __future__ import annotations

import struct

import numpy as np

from reforce_core.hand.spec import HandSpec

LITTLE_ENDIAN_CDR = b"\x00\x01"
PAYLOAD_START = 4                       # CDR alignment counts from the end of the encapsulation header
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")           # builtin_interfaces/Time: int32 sec, uint32 nanosec
NS_PER_S = 1_000_000_000


def _align(pos: int, size: int) -> int:
    return PAYLOAD_START + -(-(pos - PAYLOAD_START) // size) * size


def _skip_string(raw: bytes, pos: int) -> int:
    (length,) = _U32.unpack_from(raw, _align(pos, 4))
    return _align(pos, 4) + 4 + length


def _joint_names_span(raw: bytes) -> tuple[int, int, int]:
    """(start, end, count) of the name sequence of a JointState's bytes."""
    pos = _skip_string(raw, PAYLOAD_START + _STAMP.size)      # header.frame_id
    start = _align(pos, 4)
    (count,) = _U32.unpack_from(raw, start)
    pos = start + 4
    for _ in range(count):
        pos = _skip_string(raw, pos)
    return start, pos, count


class JointStateReader:
    """``parse(raw)`` -> (header stamp ns, positions [J] rad in spec order) or None; see the module docstring."""

    def __init__(self, spec: HandSpec):
        self.spec = spec
        self._orders: dict[bytes, np.ndarray] = {}
        self._last: tuple[bytes, np.ndarray] | None = None   # the name list seen last: compared, not walked

    def learn(self, raw: bytes, msg) -> None:
        """Remember the name list of ``raw`` (whose deserialised ``msg`` the full path accepted)."""
        try:
            start, end, _ = _joint_names_span(raw)
        except (struct.error, IndexError):
            return
        names = list(msg.name)
        self._orders[bytes(raw[start:end])] = np.array([names.index(j) for j in self.spec.joint_names], dtype=np.intp)

    def parse(self, raw: bytes):
        try:
            if raw[:2] != LITTLE_ENDIAN_CDR:
                return None
            sec, nanosec = _STAMP.unpack_from(raw, PAYLOAD_START)
            start = _align(_skip_string(raw, PAYLOAD_START + _STAMP.size), 4)
            # Identical bytes from the start of the name sequence on parse to the identical name list.
            last = self._last
            if last is not None and raw[start:start + len(last[0])] == last[0]:
                block, order = last
                pos = start + len(block)
            else:
                start, pos, _ = _joint_names_span(raw)
                block = bytes(raw[start:pos])
                order = self._orders.get(block)
                if order is None:
                    return None
                self._last = (block, order)
            n = len(order)
            pos = _align(pos, 4)
            (count,) = _U32.unpack_from(raw, pos)
            if count != n:
                return None
            pos = _align(pos + 4, 8)
            positions = np.frombuffer(raw, "<f8", count, pos)
            pos += 8 * count
            for _ in ("velocity", "effort"):
                pos = _align(pos, 4)
                (extra,) = _U32.unpack_from(raw, pos)
                if extra not in (0, n):
                    return None
                pos = _align(pos + 4, 8) + 8 * extra if extra else pos + 4
            if pos > len(raw):
                return None
            q = positions[order]
            if not np.isfinite(q).all():
                return None
            return sec * NS_PER_S + nanosec, q
        except (struct.error, ValueError, IndexError):
            return None


def _force_layout_end(raw: bytes) -> int:
    """End of a Float32MultiArray's layout (dims and data_offset) in its bytes."""
    (dims,) = _U32.unpack_from(raw, PAYLOAD_START)
    pos = PAYLOAD_START + 4
    for _ in range(dims):
        pos = _skip_string(raw, pos)
        pos = _align(pos, 4) + 8           # size, stride
    return _align(pos, 4) + 4              # data_offset


class ForceArrayReader:
    """``parse(raw)`` -> forces [F] N in finger order (float64) or None; see the module docstring."""

    def __init__(self, spec: HandSpec):
        self.spec = spec
        self._layouts: set[bytes] = set()

    def learn(self, raw: bytes, msg) -> None:
        try:
            self._layouts.add(bytes(raw[:_force_layout_end(raw)]))
        except (struct.error, IndexError):
            return

    def parse(self, raw: bytes):
        try:
            if raw[:2] != LITTLE_ENDIAN_CDR:
                return None
            pos = _force_layout_end(raw)
            if bytes(raw[:pos]) not in self._layouts:
                return None
            (count,) = _U32.unpack_from(raw, pos)
            if count != self.spec.n_fingers:
                return None
            values = np.frombuffer(raw, "<f4", count, pos + 4).astype(np.float64)
            if not np.isfinite(values).all():
                return None
            return values
        except (struct.error, ValueError, IndexError):
            return None


# ------------------------------------------------------------------ writers
class JointStateWriter:
    """CDR bytes of JointStates of one hand with the same names and frame id: a template serialised once
    (by rosbags, ``template_bytes``), then per message the stamp and positions written in.

    ``serialize(stamp_ns, q)``: ``q`` [J] float64 rad in spec order (checked by the caller)."""

    def __init__(self, template_bytes: bytes):
        raw = bytes(template_bytes)
        _, end, count = _joint_names_span(raw)
        position_count = _align(end, 4)
        self._positions = _align(position_count + 4, 8)
        self._count = count
        self._head = bytearray(raw[:self._positions])
        self._tail = raw[self._positions + 8 * count:]

    def serialize(self, stamp_ns: int, q: np.ndarray) -> bytes:
        head = self._head
        _STAMP.pack_into(head, PAYLOAD_START, int(stamp_ns) // NS_PER_S, int(stamp_ns) % NS_PER_S)
        return bytes(head) + np.ascontiguousarray(q, dtype="<f8").tobytes() + self._tail


class ForceArrayWriter:
    """CDR bytes of force messages of one layout: the template's layout, then the [F] float32 data."""

    def __init__(self, template_bytes: bytes):
        raw = bytes(template_bytes)
        self._data = _force_layout_end(raw) + 4
        (count,) = _U32.unpack_from(raw, self._data - 4)
        self._head = raw[:self._data]
        self._tail = raw[self._data + 4 * count:]

    def serialize(self, f: np.ndarray) -> bytes:
        return self._head + np.ascontiguousarray(f, dtype="<f4").tobytes() + self._tail
