"""Reading a run's own log for its analysis: series by name, windows by step, sine fits.

Analyses open the log read-only through `rig.review`'s reader, so they see
exactly what any engineer with the log sees; nothing is taken from memory of
the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from rig.record import layout
from rig.review.logfile import RunLog, open_log


@dataclass(frozen=True)
class SineFit:
    """y ≈ mean + amplitude·sin(2πft + phase), by linear least squares."""

    mean: float
    amplitude: float
    phase_rad: float
    residual_rms: float


def sine_fit(t_s: np.ndarray, values: np.ndarray, frequency_hz: float) -> SineFit:
    """Fit a sine of known frequency (and an offset) to samples."""
    omega_t = 2 * np.pi * frequency_hz * np.asarray(t_s, float)
    design = np.column_stack([np.ones_like(omega_t), np.sin(omega_t), np.cos(omega_t)])
    coefficients, *_ = np.linalg.lstsq(design, np.asarray(values, float), rcond=None)
    mean, in_phase, quadrature = coefficients
    residual = values - design @ coefficients
    return SineFit(
        mean=float(mean),
        amplitude=float(math.hypot(in_phase, quadrature)),
        phase_rad=float(math.atan2(quadrature, in_phase)),
        residual_rms=float(np.sqrt(np.mean(residual**2))) if residual.size else math.nan,
    )


def wrap_phase(phase_rad: float) -> float:
    """A phase in (-π, π]."""
    return float((phase_rad + math.pi) % (2 * math.pi) - math.pi)


class LogData:
    """A run log opened for analysis; use as a context manager."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.log: RunLog = open_log(self.path)
        self.steps = self.log.steps()
        self.events = self.log.events()

    def __enter__(self) -> LogData:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.log.close()

    def held_spans(self) -> list[tuple[float, float]]:
        """(start, end) of each hold: its `hold` event to the `resume` after it, or the log's end.

        While held the plan's waveforms stood still, so a cycle clock counted
        from a step's start runs ahead of them by every hold before it.
        """
        spans: list[tuple[float, float]] = []
        held_from: float | None = None
        for event in self.events:
            if event["kind"] == "hold" and held_from is None:
                held_from = float(event["t_s"])
            elif event["kind"] == "resume" and held_from is not None:
                spans.append((held_from, float(event["t_s"])))
                held_from = None
        if held_from is not None:
            spans.append((held_from, math.inf))
        return spans

    def unheld(
        self, t_s: np.ndarray, values: np.ndarray, since_s: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The samples outside every hold, on the plan's clock from run time `since_s`.

        Each hold after `since_s` (the part of one after it, if it began
        before) is taken out, samples and time: a sample's time is its run time
        less the holding that came between `since_s` and it.
        """
        t_s = np.asarray(t_s, dtype=np.float64)
        kept = np.ones(t_s.shape, dtype=bool)
        plan_t_s = t_s.copy()
        for held_from, end in self.held_spans():
            if end <= since_s:
                continue
            start = max(held_from, since_s)
            kept &= (t_s < start) | (t_s >= end)
            if math.isfinite(end):
                plan_t_s[t_s >= end] -= end - start
        return plan_t_s[kept], np.asarray(values)[kept]

    def plan_duration(self, t0_s: float, t1_s: float) -> float:
        """Seconds of the plan's clock between two run times: the holds between them take none."""
        return max(0.0, (t1_s - t0_s) - self._held_within(t0_s, t1_s))

    def plan_end(self, t0_s: float, plan_s: float) -> float:
        """The run time at which `plan_s` of the plan's clock have passed since `t0_s`."""
        end_s = t0_s + plan_s
        for start, stop in self.held_spans():
            if stop <= t0_s:
                continue
            if start >= end_s:
                break
            end_s += stop - max(start, t0_s)
        return end_s

    def plan_series(
        self, name: str, t0_s: float, from_s: float, to_s: float, read_only: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """A series from `from_s` to `to_s` of the plan's clock after `t0_s`, holds taken out.

        `read_only` leaves out the samples the run did not read (as `read_series`).
        """
        reader = self.read_series if read_only else self.series
        start_s, end_s = self.plan_end(t0_s, from_s), self.plan_end(t0_s, to_s)
        return self.unheld(*reader(name, start_s, end_s), since_s=t0_s)

    def _held_within(self, t0_s: float, t1_s: float) -> float:
        return sum(
            max(0.0, min(stop, t1_s) - max(start, t0_s)) for start, stop in self.held_spans()
        )

    def has(self, name: str) -> bool:
        """True when the log holds a series of that name (bare or with its group)."""
        return name in self.log.series or any(
            info.name == name for info in self.log.series.values()
        )

    def series(
        self, name: str, t0_s: float | None = None, t1_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Times and values of a series, optionally within [t0_s, t1_s)."""
        info = self.log.resolve([name])[0]
        start = 0 if t0_s is None else info.index_at(t0_s)
        stop = info.n_samples if t1_s is None else info.index_at(t1_s)
        values = np.asarray(info.dataset[start:stop], dtype=np.float64)
        return info.times_s(start, stop), values

    def read_series(
        self, name: str, t0_s: float | None = None, t1_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """`series` without its NaN samples: those the run did not read (a disabled drive)."""
        t_s, values = self.series(name, t0_s, t1_s)
        read = np.isfinite(values)
        return t_s[read], values[read]

    def measured_series(
        self, name: str, t0_s: float | None = None, t1_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """`read_series` without the samples read at a rail of the input range.

        A reading at the end of the A/D's range is a sensor fault or an
        overload past what the input reads, never a measured value (decision
        0021): a mean over a step that ended in a trip leaves it out. Only
        analog channels have raw codes; other series are `read_series`.
        """
        info = self.log.resolve([name])[0]
        t_s, values = self.series(name, t0_s, t1_s)
        kept = np.isfinite(values)
        raw = self.log.raw_series.get(f"raw/{info.name}") if info.kind == "channels" else None
        if raw is not None and raw.rate_hz == info.rate_hz and raw.t0_s == info.t0_s:
            start = 0 if t0_s is None else raw.index_at(t0_s)
            codes = np.asarray(raw.dataset[start : start + len(values)])
            # the samples the codes cover (a log cut between its two writes holds fewer codes)
            kept[: len(codes)] &= ~np.isin(codes, layout.RAIL_CODES)
        return t_s[kept], values[kept]

    def units(self, name: str) -> str:
        """The units attribute of a series."""
        return str(self.log.resolve([name])[0].units)

    def rate_hz(self, name: str) -> float:
        """Sample rate of a series."""
        return float(self.log.resolve([name])[0].rate_hz)

    def step(self, name: str) -> dict[str, Any]:
        """The last step row with this name."""
        row = self.find_step(name)
        if row is None:
            raise KeyError(f"{self.path}: no step {name!r} in the log")
        return row

    def find_step(self, name: str) -> dict[str, Any] | None:
        """The last step row with this name, or None when the run never reached it."""
        rows = [row for row in self.steps if row["name"] == name]
        return rows[-1] if rows else None

    def ended_early(self, last_step: str) -> str | None:
        """How the run fell short of its plan, or None when every step finished.

        `last_step` is the plan's last step: a run that finished every step
        it began but never began that one also ended early.
        """
        if not self.steps:
            return "the run ended before its first step"
        for row in self.steps:
            if not self.completed(row):
                return f"the {row['name']} step did not finish"
        if self.find_step(last_step) is None:
            return f"the {last_step} step did not run"
        return None

    def steps_starting(self, prefix: str) -> list[dict[str, Any]]:
        """Step rows whose name starts with `prefix`, in order."""
        return [row for row in self.steps if str(row["name"]).startswith(prefix)]

    def span(self, row: dict[str, Any]) -> tuple[float, float]:
        """Start and end time of a step row (an unfinished step ends at the log's end)."""
        end = row["t_end_s"] if row["t_end_s"] is not None else self.log.duration_s
        return float(row["t_start_s"]), float(end)

    def step_series(self, name: str, step_name: str) -> tuple[np.ndarray, np.ndarray]:
        """A series within one step."""
        return self.series(name, *self.span(self.step(step_name)))

    def completed(self, row: dict[str, Any]) -> bool:
        """True when a step ran to its end (or was confirmed or passed)."""
        return str(row["outcome"]) in {"completed", "passed", "confirmed"} or str(
            row["outcome"]
        ).startswith("ended:")

    def trips(self) -> list[dict[str, Any]]:
        """Events of trip severity."""
        return [event for event in self.events if event["severity"] == "trip"]
