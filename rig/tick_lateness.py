"""How late each control tick's outputs leave, against the wall clock the stand runs on.

Only a stand that keeps wall-clock pace has a lateness: the hardware always,
the simulated stand under `--realtime`. A tick's offset is the wall time at
which its outputs left minus the stand time of its last scan. Its lateness
is that offset beyond the smallest offset of the run: the tick that followed
its scan most closely is on time, and every other is late by how much
longer it took. A first tick that comes late (the stand's clock started
while the drive was being set up) is counted late itself, and does not hide
the others' lateness; a loop that falls steadily behind shows growing
lateness. The histogram has fixed bins, so an eight-hour run costs the same
memory as a minute.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

#: Histogram bin width, and the span of offsets either side of the first tick's it holds:
#: 10 µs bins over ±2 s. The end bins take what lies beyond, and are read as the
#: smallest and the largest offset of the run.
BIN_S = 10e-6
SPAN_S = 2.0


@dataclass(frozen=True)
class LatenessSummary:
    """Median, 99th percentile and largest tick lateness, ms, over `ticks` ticks."""

    ticks: int
    median_ms: float
    p99_ms: float
    max_ms: float

    def as_json(self) -> dict[str, float | int]:
        """The `tick_lateness` object of `rig run --json`."""
        return {
            "ticks": self.ticks,
            "median_ms": round(self.median_ms, 4),
            "p99_ms": round(self.p99_ms, 4),
            "max_ms": round(self.max_ms, 4),
        }

    def text(self) -> str:
        """One line for the event log."""
        return (
            f"tick lateness over {self.ticks} ticks: median {self.median_ms:.3f} ms,"
            f" p99 {self.p99_ms:.3f} ms, max {self.max_ms:.3f} ms"
        )


class TickLateness:
    """Accumulates tick offsets in a fixed histogram; `summary()` reads lateness from it."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._half_bins = round(SPAN_S / BIN_S)
        self._bins = [0] * (2 * self._half_bins + 1)
        self._anchor: tuple[float, float] | None = None
        self._ticks = 0
        self._smallest_s = math.inf
        self._largest_s = -math.inf

    def tick_done(self, scan_time_s: float) -> None:
        """Account a tick whose last scan was taken at stand time `scan_time_s`."""
        now = self._clock()
        if self._anchor is None:
            self._anchor = (now, scan_time_s)
        wall_anchor, scan_anchor = self._anchor
        offset_s = (now - wall_anchor) - (scan_time_s - scan_anchor)
        index = self._half_bins + math.floor(offset_s / BIN_S)
        self._bins[min(max(index, 0), len(self._bins) - 1)] += 1
        self._ticks += 1
        self._smallest_s = min(self._smallest_s, offset_s)
        self._largest_s = max(self._largest_s, offset_s)

    def summary(self) -> LatenessSummary | None:
        """The distribution so far, or None before the first tick."""
        if self._ticks == 0:
            return None
        max_s = self._largest_s - self._smallest_s
        return LatenessSummary(
            ticks=self._ticks,
            median_ms=self._quantile_s(0.5, max_s) * 1e3,
            p99_ms=self._quantile_s(0.99, max_s) * 1e3,
            max_ms=max_s * 1e3,
        )

    def _quantile_s(self, fraction: float, max_s: float) -> float:
        """Lateness at the middle of the bin holding the `fraction` quantile (within 0..max)."""
        wanted = fraction * self._ticks
        seen = 0
        last = len(self._bins) - 1
        for index, count in enumerate(self._bins):
            seen += count
            if seen >= wanted and count:
                if index == 0:
                    return 0.0  # below the span: read as the smallest offset
                if index == last:
                    return max_s  # above it: read as the largest
                middle_s = (index - self._half_bins + 0.5) * BIN_S
                return min(max(middle_s - self._smallest_s, 0.0), max_s)
        return max_s
