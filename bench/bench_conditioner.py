"""The conditioner's status exchange over its serial line, alone and beside a busy thread.

A run polls every conditioner rack from a background thread while the
control loop runs in the same interpreter. Each system call of the poll
thread hands the interpreter lock over, and it must wait for the loop to let
go before going on. The table compares reading the reply line with
pyserial's `readline` (the baseline: one read per byte) against the
driver's `read_line` (what has arrived, in one read). Each is timed over the
twin's pty, alone and beside a thread that only counts in a Python loop,
which stands in for the control loop. Each figure is the median of 200
exchanges.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Callable

from bench.common import markdown_table
from drivers.conditioner import frame, unframe
from drivers.transports.serial_line import SerialLine, open_serial_line, read_line
from sim_backend.twins.conditioner import ConditionerSlot, ConditionerTwin

EXCHANGES = 200
MAX_LINE_BYTES = 256


class QuietRack:
    """Two healthy bridges at zero load: the analog side the twin reports on."""

    def set_shunt(self, slot: int, engaged: bool) -> None:
        """No shunt is engaged by a status poll."""

    def auto_zero(self, slot: int) -> float:
        return 0.0

    def bridge_ok(self, slot: int) -> bool:
        return True

    def output_v(self, slot: int) -> float:
        return 0.0


class _Busy:
    """A thread that only counts, as a control loop keeps the interpreter busy."""

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        count = 0
        while not self._stop.is_set():
            count += 1

    def __enter__(self) -> _Busy:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()


def _exchange(line: SerialLine, read_reply: Callable[[], bytes]) -> None:
    line.reset_input_buffer()
    line.write(frame("STAT 0"))
    reply = unframe(read_reply())
    if reply is None or not reply.startswith("OK STAT 0"):
        raise RuntimeError(f"unexpected reply {reply!r}")


def _measure(line: SerialLine, read_reply: Callable[[], bytes]) -> tuple[float, float]:
    """(median ms per exchange, reads per exchange)."""
    reads = 0
    plain_read = line.read

    def counted(size: int = 1) -> bytes:
        nonlocal reads
        reads += 1
        return plain_read(size)

    line.read = counted  # type: ignore[method-assign]
    times = []
    try:
        _exchange(line, read_reply)
        reads = 0
        for _ in range(EXCHANGES):
            start = time.perf_counter()
            _exchange(line, read_reply)
            times.append(time.perf_counter() - start)
    finally:
        line.read = plain_read  # type: ignore[method-assign]
    return statistics.median(times) * 1e3, reads / EXCHANGES


def main() -> None:
    """Print the table."""
    twin = ConditionerTwin(
        (ConditionerSlot(500.0, 10.0), ConditionerSlot(500.0, 10.0)), QuietRack()
    )
    twin.start()
    line = open_serial_line(twin.port_path, 9600, timeout_s=2.0)
    readers: dict[str, Callable[[], bytes]] = {
        "pyserial readline (baseline)": line.readline,
        "read_line": lambda: read_line(line, MAX_LINE_BYTES),
    }
    rows = []
    try:
        for beside in ("alone", "beside a busy thread"):
            measured = {}
            for name, reader in readers.items():
                if beside == "alone":
                    measured[name] = _measure(line, reader)
                else:
                    with _Busy():
                        measured[name] = _measure(line, reader)
            baseline_ms = measured["pyserial readline (baseline)"][0]
            for name, (ms, reads) in measured.items():
                rows.append((name, beside, ms, reads, baseline_ms / ms))
    finally:
        line.close()
        twin.stop()
    header = ("reply read by", "run", "ms per exchange", "reads per exchange", "x baseline")
    print(markdown_table(header, rows))


if __name__ == "__main__":
    main()
