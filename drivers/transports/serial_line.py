"""Serial lines: a tty path or any pyserial URL, opened with a read timeout.

`serial_for_url` accepts plain device paths (`/dev/ttyS0`, a pty's slave
path) as well as pyserial URLs (`socket://`, `loop://`, `rfc2217://`), so the
same driver code talks to a real conditioner rack, its twin on a pty, or a
terminal server.
"""

from __future__ import annotations

from typing import Protocol

import serial


class SerialLine(Protocol):
    """The part of a pyserial port the line-based drivers use."""

    timeout: float | None

    @property
    def in_waiting(self) -> int: ...

    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int = 1) -> bytes: ...

    def reset_input_buffer(self) -> None: ...

    def close(self) -> None: ...


def read_line(line: SerialLine, limit: int) -> bytes:
    """One line up to and including its newline, or what came before the line timed out.

    Reads whatever has arrived in one call, where pyserial's `readline` makes
    one system call per byte. A reply that is already there then costs a
    read or two instead of one per character. In a process where the
    control loop shares the interpreter, each of those calls hands the lock
    over. Bytes read past the newline are dropped (a request gets one reply
    line). At most `limit` bytes are read: a longer line comes back cut
    there, without its newline, and the rest stays unread.
    """
    received = bytearray()
    while len(received) < limit:
        chunk = line.read(max(1, min(line.in_waiting, limit - len(received))))
        if not chunk:
            break
        received += chunk
        end = received.find(b"\n")
        if end >= 0:
            return bytes(received[: end + 1])
    return bytes(received)


def open_serial_line(port: str, baudrate: int = 9600, timeout_s: float = 0.2) -> serial.SerialBase:
    """Open `port` (path or URL) at `baudrate`, 8N1, reads giving up after `timeout_s`."""
    return serial.serial_for_url(
        port, baudrate=baudrate, timeout=timeout_s, write_timeout=timeout_s
    )
