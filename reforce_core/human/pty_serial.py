"""A fake FSR board on a pseudo-terminal pair, so a serial reader opens a real device path.

``PtySerialDevice`` opens a pty pair (``os.openpty``): the *slave* side is a tty device
(``/dev/pts/N``, exposed as ``device_path`` and optionally through a symlink at ``link_path``)
that pyserial opens like any serial port; this side writes FSR protocol lines
(``reforce_core.human.fsr_protocol.format_fsr_line``) into the *master*. The slave is put in raw
mode (no echo, no line editing), as a real USB serial adapter behaves, and this side keeps a
slave descriptor open so the device never hangs up between readers. Writes never block: when
nobody reads and the kernel buffer is full, the line is dropped and counted (a board does the
same: its UART does not wait for the host).
"""
from __future__ import annotations

import errno
import os
import tty
from pathlib import Path
from typing import Sequence

from reforce_core.human.fsr_protocol import SEQ_MODULUS, format_fsr_line


class PtySerialDevice:
    """One pty pair. ``write_counts(counts)`` sends the next protocol line (seq counts up from ``first_seq``)."""

    def __init__(self, link_path: str | Path | None = None, first_seq: int = 0):
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)
        os.set_blocking(self.master_fd, False)
        self.device_path = os.ttyname(self.slave_fd)
        """The serial device to open (``/dev/pts/N``)."""
        self.link_path: Path | None = None
        if link_path:
            link = Path(link_path)
            if link.is_symlink() or link.exists():
                if not link.is_symlink():
                    self.close()
                    raise FileExistsError(f"{link} exists and is not a symlink; refusing to replace it")
                link.unlink()
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(self.device_path)
            self.link_path = link
        self.seq = int(first_seq) % SEQ_MODULUS
        self.written = 0
        self.dropped = 0

    def write_line(self, line: bytes) -> bool:
        """Write raw bytes (a line, or garbage for a test); False when dropped because the buffer is full."""
        try:
            sent = os.write(self.master_fd, line)
        except BlockingIOError:
            self.dropped += 1
            return False
        except OSError as err:
            if err.errno in (errno.EAGAIN, errno.EIO):
                self.dropped += 1
                return False
            raise
        if sent < len(line):  # a partial write: the reader sees a broken line, as on a real wire
            self.dropped += 1
            return False
        self.written += 1
        self._drain_echo()
        return True

    def write_counts(self, counts: Sequence[int]) -> bool:
        """Send the counts as the next protocol line (ADC counts in finger order); see ``write_line``."""
        line = format_fsr_line(self.seq, counts)
        self.seq = (self.seq + 1) % SEQ_MODULUS
        return self.write_line(line)

    def _drain_echo(self) -> None:
        """Discard anything the reader wrote back (a reader may send commands; none are expected)."""
        try:
            while os.read(self.master_fd, 4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        """Close both ends and remove the symlink; a reader then sees the device vanish."""
        if self.link_path is not None and self.link_path.is_symlink():
            self.link_path.unlink()
        for fd in (self.master_fd, self.slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        self.master_fd = self.slave_fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
