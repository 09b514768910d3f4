"""The fake FSR board: pyserial reads protocol lines from the pty's device path (and its symlink)."""
from __future__ import annotations

import time

import numpy as np
import serial

from reforce_core.human.fsr_protocol import FsrSample, FsrStreamDecoder
from reforce_core.human.pty_serial import PtySerialDevice


def read_samples(port: serial.Serial, decoder: FsrStreamDecoder, wanted: int, timeout_s: float = 10.0):
    samples = []
    deadline = time.monotonic() + timeout_s
    while len(samples) < wanted and time.monotonic() < deadline:
        chunk = port.read(port.in_waiting or 1)
        samples += [s for s in decoder.feed(chunk) if isinstance(s, FsrSample)]
    return samples


def test_pyserial_reads_the_lines_through_the_symlink(tmp_path):
    link = tmp_path / "fsr_tty"
    with PtySerialDevice(link_path=link) as device:
        assert link.is_symlink() and str(link.resolve()) == device.device_path
        port = serial.Serial(str(link), 115200, timeout=0.1)
        try:
            sent = [np.array([k, 2 * k, 4095, 0, k % 7]) for k in range(50)]
            for counts in sent:
                assert device.write_counts(counts)
            samples = read_samples(port, FsrStreamDecoder(5), len(sent))
        finally:
            port.close()
    assert [s.seq for s in samples] == list(range(50))
    assert all(np.array_equal(s.counts, c) for s, c in zip(samples, sent))
    assert not link.exists()                 # closing removes the device path


def test_writes_never_block_without_a_reader():
    with PtySerialDevice() as device:
        for _ in range(20_000):              # far more than the pty buffer holds
            device.write_counts([1, 2, 3, 4, 5])
        assert device.dropped > 0 and device.written > 0


def test_refuses_to_replace_a_real_file(tmp_path):
    target = tmp_path / "not_a_link"
    target.write_text("keep me")
    try:
        PtySerialDevice(link_path=target)
    except FileExistsError as err:
        assert "not a symlink" in str(err)
    else:
        raise AssertionError("a regular file was replaced")
    assert target.read_text() == "keep me"
