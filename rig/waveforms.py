"""Command waveforms: each one knows its value over time, its extremes and its fastest rate.

A preview checks every step's waveform against the stand's ratings before
anything moves, so each waveform answers `extremes()` and `max_rate()`
exactly (closed form where one exists, a dense evaluation otherwise).
Values are in whatever unit the step's loop uses (SI inside the runtime).
"""

from __future__ import annotations

import bisect
import csv
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

import h5py
import numpy as np
from scipy.optimize import minimize_scalar

from rig.errors import RigInputError
from rig.record import layout

#: Samples per period used where extremes have no closed form.
_DENSE_SAMPLES_PER_PERIOD = 400
#: Parts of a sequence meet when their values differ by no more than this share of the
#: sequence's largest magnitude (what a part's end is off by in floating point).
JOIN_TOLERANCE = 1e-6


class Waveform(Protocol):
    """A command over time, starting at t = 0 and lasting `duration_s`."""

    @property
    def duration_s(self) -> float: ...

    def value(self, t_s: np.ndarray) -> np.ndarray:
        """The command at times `t_s` (clipped to [0, duration])."""
        ...

    def sample(self, t_s: float) -> float:
        """The command at one time, without numpy (the control tick asks for one value)."""
        ...

    def extremes(self) -> tuple[float, float]:
        """Lowest and highest value over the whole waveform."""
        ...

    def max_rate(self) -> float:
        """Largest |d value / dt| over the waveform, per second."""
        ...


def peak(waveform: Waveform) -> float:
    """Largest magnitude a waveform reaches."""
    low, high = waveform.extremes()
    return max(abs(low), abs(high))


def at(waveform: Waveform, t_s: float) -> float:
    """The waveform's value at one instant."""
    return float(waveform.sample(t_s))


def _clip(t_s: float, duration_s: float) -> float:
    return min(max(t_s, 0.0), duration_s)


def _clip_time(t_s: np.ndarray, duration_s: float) -> np.ndarray:
    return np.clip(np.asarray(t_s, dtype=float), 0.0, duration_s)


def _check_blend(blend_s: float, edge_s: float, what: str) -> None:
    if not 0 <= blend_s <= edge_s / 2:
        raise RigInputError(
            f"{what}'s blends ({blend_s:g} s) must fit in half its edge ({edge_s:g} s)"
        )


def _edge_progress(tau_s: float, edge_s: float, blend_s: float) -> float:
    """How far (0 to 1) along an edge of `edge_s` the command is at `tau_s` into it.

    With `blend_s` > 0 the edge starts and ends at rest: constant acceleration
    for `blend_s`, the cruise, constant deceleration for `blend_s`, so the
    speed never steps (a trapezoidal speed profile).
    """
    tau = min(max(tau_s, 0.0), edge_s)
    if blend_s == 0:
        return tau / edge_s
    speed = 1.0 / (edge_s - blend_s)
    if tau < blend_s:
        return 0.5 * speed * tau * tau / blend_s
    if tau > edge_s - blend_s:
        left = edge_s - tau
        return 1.0 - 0.5 * speed * left * left / blend_s
    return speed * (tau - 0.5 * blend_s)


def _edge_progress_array(tau_s: np.ndarray, edge_s: float, blend_s: float) -> np.ndarray:
    """`_edge_progress` of many times at once."""
    tau = np.clip(tau_s, 0.0, edge_s)
    if blend_s == 0:
        return tau / edge_s
    speed = 1.0 / (edge_s - blend_s)
    left = edge_s - tau
    return np.where(
        tau < blend_s,
        0.5 * speed * tau * tau / blend_s,
        np.where(
            left < blend_s,
            1.0 - 0.5 * speed * left * left / blend_s,
            speed * (tau - 0.5 * blend_s),
        ),
    )


@dataclass(frozen=True)
class Hold:
    """A constant value for a time."""

    level: float
    duration_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.level) and self.duration_s >= 0):
            raise RigInputError(
                f"a hold needs a finite level and a duration of 0 s or more, got"
                f" {self.level:g} for {self.duration_s:g} s"
            )

    def value(self, t_s: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t_s), self.level, dtype=float)

    def sample(self, t_s: float) -> float:
        return self.level

    def extremes(self) -> tuple[float, float]:
        return (self.level, self.level)

    def max_rate(self) -> float:
        return 0.0


@dataclass(frozen=True)
class Ramp:
    """A straight line from `start` to `end` over `duration_s`.

    With `blend_s`, it leaves `start` and reaches `end` at rest, accelerating
    and decelerating evenly over `blend_s` at either end (a move whose speed
    never steps).
    """

    start: float
    end: float
    duration_s: float
    blend_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise RigInputError(f"a ramp needs a positive duration, got {self.duration_s:g} s")
        _check_blend(self.blend_s, self.duration_s, "a ramp")

    @classmethod
    def at_rate(cls, start: float, end: float, rate_per_s: float) -> Ramp:
        """A ramp between two levels at a given rate."""
        if not rate_per_s > 0:
            raise RigInputError(f"a ramp rate must be positive, got {rate_per_s:g}")
        return cls(start, end, max(abs(end - start) / rate_per_s, 1e-6))

    def value(self, t_s: np.ndarray) -> np.ndarray:
        progress = _edge_progress_array(np.asarray(t_s, dtype=float), self.duration_s, self.blend_s)
        return self.start + (self.end - self.start) * progress

    def sample(self, t_s: float) -> float:
        progress = _edge_progress(t_s, self.duration_s, self.blend_s)
        return self.start + (self.end - self.start) * progress

    def extremes(self) -> tuple[float, float]:
        return (min(self.start, self.end), max(self.start, self.end))

    def max_rate(self) -> float:
        return abs(self.end - self.start) / (self.duration_s - self.blend_s)


@dataclass(frozen=True)
class Sine:
    """`cycles` whole cycles of a sine about `mean`, starting at the mean and rising.

    With `taper_cycles` the amplitude rises and falls over that many cycles at
    each end (a raised-cosine envelope), so a heavy load is not asked to jump
    to full speed at the start nor to stop dead at the end.
    """

    mean: float
    amplitude: float
    frequency_hz: float
    cycles: float
    taper_cycles: float = 0.0

    def __post_init__(self) -> None:
        if not (self.frequency_hz > 0 and self.cycles > 0):
            raise RigInputError("a sine needs a positive frequency and cycle count")
        if not 0 <= 2 * self.taper_cycles <= self.cycles:
            raise RigInputError("a sine's tapers must fit within its cycles")

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz

    def _envelope(self, t: np.ndarray) -> np.ndarray:
        if self.taper_cycles <= 0:
            return np.ones_like(t)
        taper_s = self.taper_cycles / self.frequency_hz
        edge = np.minimum(t, self.duration_s - t) / taper_s
        return np.where(edge < 1.0, 0.5 * (1 - np.cos(np.pi * np.clip(edge, 0, 1))), 1.0)

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        wave = np.sin(2 * np.pi * self.frequency_hz * t)
        return self.mean + self.amplitude * self._envelope(t) * wave

    def sample(self, t_s: float) -> float:
        t = _clip(t_s, self.duration_s)
        envelope = 1.0
        if self.taper_cycles > 0:
            edge = min(t, self.duration_s - t) * self.frequency_hz / self.taper_cycles
            if edge < 1.0:
                envelope = 0.5 * (1 - math.cos(math.pi * max(edge, 0.0)))
        return self.mean + self.amplitude * envelope * math.sin(2 * math.pi * self.frequency_hz * t)

    def extremes(self) -> tuple[float, float]:
        """Full amplitude when the plateau holds a peak, else found around the middle.

        Without a plateau the rising and falling tapers meet in the middle,
        and the envelope only rises before it.
        """
        amplitude = abs(self.amplitude)
        if self.cycles - 2 * self.taper_cycles >= 0.75:
            return (self.mean - amplitude, self.mean + amplitude)
        period_s, middle_s = 1 / self.frequency_hz, self.duration_s / 2
        start_s, end_s = max(0.0, middle_s - period_s), min(self.duration_s, middle_s + period_s)
        t_s = np.linspace(start_s, end_s, self._samples(end_s - start_s))
        values = self.value(t_s)
        step_s = float(t_s[1] - t_s[0])
        return (
            -_polished_peak(lambda t: -self.sample(t), float(t_s[np.argmin(values)]), step_s),
            _polished_peak(self.sample, float(t_s[np.argmax(values)]), step_s),
        )

    def max_rate(self) -> float:
        """2 pi f A on the plateau, or more in a taper, which is sampled.

        In a taper the envelope's own slope adds to the sine's, so both tapers
        are sampled, and nothing in between.
        """
        plateau = 2 * math.pi * self.frequency_hz * abs(self.amplitude)
        if self.taper_cycles <= 0:
            return plateau
        span_s = min(self.duration_s, (self.taper_cycles + 1) / self.frequency_hz)
        taper = 0.0
        for start_s in (0.0, self.duration_s - span_s):  # the two tapers need not mirror
            t = np.linspace(start_s, start_s + span_s, self._samples(span_s))
            taper = max(taper, float(np.max(np.abs(np.diff(self.value(t)) / np.diff(t)))))
        return max(taper, plateau if self.cycles > 2 * self.taper_cycles else 0.0)

    def _samples(self, span_s: float) -> int:
        """Samples over `span_s`: 400 per period, and 400 per taper however short it is."""
        per_s = self.frequency_hz * _DENSE_SAMPLES_PER_PERIOD
        if self.taper_cycles > 0:
            per_s *= max(1.0, 1.0 / self.taper_cycles)
        return max(2, int(span_s * per_s))


@dataclass(frozen=True)
class SineSweep:
    """A sine whose frequency moves from `start_hz` to `end_hz` (log or linear) in `duration_s`."""

    mean: float
    amplitude: float
    start_hz: float
    end_hz: float
    duration_s: float
    logarithmic: bool = True

    def __post_init__(self) -> None:
        if not all(x > 0 for x in (self.start_hz, self.end_hz, self.duration_s)):
            raise RigInputError("a sweep needs positive frequencies and duration")

    def _phase(self, t: np.ndarray) -> np.ndarray:
        f0, f1, span = self.start_hz, self.end_hz, self.duration_s
        if self.logarithmic and not math.isclose(f0, f1):
            k = math.log(f1 / f0) / span
            return 2 * np.pi * f0 * (np.exp(k * t) - 1) / k
        return 2 * np.pi * (f0 * t + (f1 - f0) * t**2 / (2 * span))

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        return self.mean + self.amplitude * np.sin(self._phase(t))

    def sample(self, t_s: float) -> float:
        return float(self.value(np.array([t_s]))[0])

    def extremes(self) -> tuple[float, float]:
        return (self.mean - abs(self.amplitude), self.mean + abs(self.amplitude))

    def max_rate(self) -> float:
        return 2 * math.pi * max(self.start_hz, self.end_hz) * abs(self.amplitude)


@dataclass(frozen=True)
class DecayingOscillation:
    """offset + amplitude · e^(−t/τ) · sin(2πft): a ringing transient like an engine start.

    `amplitude` is the envelope at t = 0; the first peak is slightly lower.
    """

    amplitude: float
    frequency_hz: float
    decay_time_s: float
    duration_s: float
    offset: float = 0.0

    def __post_init__(self) -> None:
        if not all(x > 0 for x in (self.frequency_hz, self.decay_time_s, self.duration_s)):
            raise RigInputError(
                "a decaying oscillation needs positive frequency, decay and duration"
            )

    @classmethod
    def with_peak(
        cls, peak_value: float, frequency_hz: float, decay_time_s: float, duration_s: float
    ) -> DecayingOscillation:
        """The oscillation whose largest excursion is exactly `peak_value`."""
        unit = cls(1.0, frequency_hz, decay_time_s, duration_s)
        low, high = unit.extremes()
        return cls(peak_value / max(abs(low), abs(high)), frequency_hz, decay_time_s, duration_s)

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        envelope = np.exp(-t / self.decay_time_s)
        return self.offset + self.amplitude * envelope * np.sin(2 * np.pi * self.frequency_hz * t)

    def sample(self, t_s: float) -> float:
        t = _clip(t_s, self.duration_s)
        envelope = math.exp(-t / self.decay_time_s)
        return self.offset + self.amplitude * envelope * math.sin(
            2 * math.pi * self.frequency_hz * t
        )

    def extremes(self) -> tuple[float, float]:
        """In closed form: the turning points t_k = (atan(omega / alpha) + k pi) / omega.

        The envelope only falls, so the first two turning points inside the
        duration (one of each sign) and the two ends hold both extremes.
        """
        omega = 2 * math.pi * self.frequency_hz
        first = math.atan(omega * self.decay_time_s) / omega
        candidates = [0.0, self.duration_s]
        candidates += [t for t in (first, first + math.pi / omega) if t < self.duration_s]
        values = [self.sample(t) for t in candidates]
        return (min(values), max(values))

    def max_rate(self) -> float:
        """|A| omega, the slope at t = 0.

        The slope's envelope |A| sqrt(omega^2 + alpha^2) e^(-alpha t) has
        fallen below |A| omega by the slope's first turning point.
        """
        return abs(self.amplitude) * 2 * math.pi * self.frequency_hz


@dataclass(frozen=True)
class Pulse:
    """A half-sine shock pulse of `peak` lasting `width_s`, then `tail_s` at rest."""

    peak: float
    width_s: float
    tail_s: float = 0.0

    def __post_init__(self) -> None:
        if not (self.width_s > 0 and self.tail_s >= 0):
            raise RigInputError("a pulse needs a positive width and a non-negative tail")

    @property
    def duration_s(self) -> float:
        return self.width_s + self.tail_s

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        inside = t < self.width_s
        return np.where(
            inside, self.peak * np.sin(np.pi * np.minimum(t, self.width_s) / self.width_s), 0.0
        )

    def sample(self, t_s: float) -> float:
        t = _clip(t_s, self.duration_s)
        return self.peak * math.sin(math.pi * t / self.width_s) if t < self.width_s else 0.0

    def extremes(self) -> tuple[float, float]:
        return (min(0.0, self.peak), max(0.0, self.peak))

    def max_rate(self) -> float:
        return math.pi * abs(self.peak) / self.width_s


@dataclass(frozen=True)
class Trapezoid:
    """Cycles between `low` and `high` with linear edges of `rise_s` (a square wave as rise → 0).

    Each cycle: rise low→high, dwell at high, fall high→low, dwell at low.
    Starts at `low`. With `blend_s`, each edge starts and ends at rest, as a
    blended `Ramp` does.
    """

    low: float
    high: float
    period_s: float
    rise_s: float
    cycles: int
    blend_s: float = 0.0

    def __post_init__(self) -> None:
        if not (self.period_s > 0 and self.cycles > 0):
            raise RigInputError("a trapezoid needs a positive period and cycle count")
        if not 0 < self.rise_s <= self.period_s / 2:
            raise RigInputError(
                f"a trapezoid's edges ({self.rise_s:g} s) must fit in half its period"
            )
        _check_blend(self.blend_s, self.rise_s, "a trapezoid")

    @property
    def duration_s(self) -> float:
        return self.period_s * self.cycles

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        phase = np.mod(t, self.period_s)
        phase = np.where(t >= self.duration_s, self.period_s, phase)
        dwell = self.period_s / 2 - self.rise_s
        span = self.high - self.low
        rising = _edge_progress_array(phase, self.rise_s, self.blend_s)
        falling = _edge_progress_array(phase - self.rise_s - dwell, self.rise_s, self.blend_s)
        return self.low + span * (rising - falling)

    def sample(self, t_s: float) -> float:
        t = _clip(t_s, self.duration_s)
        phase = self.period_s if t >= self.duration_s else math.fmod(t, self.period_s)
        dwell = self.period_s / 2 - self.rise_s
        rising = _edge_progress(phase, self.rise_s, self.blend_s)
        falling = _edge_progress(phase - self.rise_s - dwell, self.rise_s, self.blend_s)
        return self.low + (self.high - self.low) * (rising - falling)

    def extremes(self) -> tuple[float, float]:
        return (min(self.low, self.high), max(self.low, self.high))

    def max_rate(self) -> float:
        return abs(self.high - self.low) / (self.rise_s - self.blend_s)


@dataclass(frozen=True)
class Sequence:
    """Waveforms played one after another."""

    parts: tuple[Waveform, ...]

    @property
    def duration_s(self) -> float:
        return sum(part.duration_s for part in self.parts)

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s)
        result = np.empty_like(t)
        start = 0.0
        for index, part in enumerate(self.parts):
            end = start + part.duration_s
            last = index == len(self.parts) - 1
            mask = (t >= start) & ((t < end) | last)
            result[mask] = part.value(t[mask] - start)
            start = end
        return result

    def sample(self, t_s: float) -> float:
        ends = self._ends
        index = min(bisect.bisect_right(ends, t_s), len(self.parts) - 1)
        start = ends[index - 1] if index else 0.0
        return self.parts[index].sample(t_s - start)

    @cached_property
    def _ends(self) -> list[float]:
        return list(itertools.accumulate(part.duration_s for part in self.parts))

    def extremes(self) -> tuple[float, float]:
        lows, highs = zip(*(part.extremes() for part in self.parts), strict=True)
        return (min(lows), max(highs))

    def max_rate(self) -> float:
        """The fastest rate inside the parts; where two parts do not meet, see `jumps()`."""
        return max(part.max_rate() for part in self.parts)

    def jumps(self) -> tuple[Jump, ...]:
        """Where the command changes in no time: between parts that do not meet, or inside one."""
        low, high = self.extremes()
        tolerance = JOIN_TOLERANCE * max(abs(low), abs(high))
        played = [part for part in self.parts if part.duration_s > 0]  # `sample` skips the rest
        found: list[Jump] = []
        start_s = 0.0
        for index, part in enumerate(played):
            found += [Jump(start_s + jump.time_s, jump.before, jump.after) for jump in jumps(part)]
            start_s += part.duration_s
            if index + 1 < len(played):
                before = part.sample(part.duration_s)
                after = played[index + 1].sample(0.0)
                if abs(after - before) > tolerance:
                    found.append(Jump(start_s, before, after))
        return tuple(found)


@dataclass(frozen=True)
class Jump:
    """A place where a command changes value in no time: at `time_s`, from `before` to `after`."""

    time_s: float
    before: float
    after: float


def jumps(waveform: Waveform) -> tuple[Jump, ...]:
    """Every jump in `waveform`, times from its start; `max_rate()` leaves them out.

    Only a sequence of parts can jump: every other waveform is continuous
    (a trapezoid's edges and a profile's points have finite slopes).
    """
    if isinstance(waveform, Sequence):
        return waveform.jumps()
    if isinstance(waveform, Scaled):
        factor = waveform.factor
        return tuple(
            Jump(jump.time_s, factor * jump.before, factor * jump.after)
            for jump in jumps(waveform.source)
        )
    if isinstance(waveform, Window):
        shifted = (
            Jump(jump.time_s - waveform.start_s, jump.before, jump.after)
            for jump in jumps(waveform.source)
        )
        return tuple(jump for jump in shifted if 0.0 < jump.time_s <= waveform.duration_s)
    return ()


@dataclass(frozen=True)
class Scaled:
    """Another waveform times a constant (a unit change, say nut metres to screw radians)."""

    source: Waveform
    factor: float

    @property
    def duration_s(self) -> float:
        return self.source.duration_s

    def value(self, t_s: np.ndarray) -> np.ndarray:
        return self.factor * self.source.value(t_s)

    def sample(self, t_s: float) -> float:
        return self.factor * self.source.sample(t_s)

    def extremes(self) -> tuple[float, float]:
        low, high = self.source.extremes()
        return (
            min(self.factor * low, self.factor * high),
            max(self.factor * low, self.factor * high),
        )

    def max_rate(self) -> float:
        return abs(self.factor) * self.source.max_rate()


@dataclass(frozen=True)
class Window:
    """A stretch of another waveform: `source` from `start_s`, lasting `duration_s`."""

    source: Waveform
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.duration_s > 0):
            raise RigInputError(
                f"a window needs a finite start and a positive duration, got"
                f" {self.start_s:g} s for {self.duration_s:g} s"
            )

    def value(self, t_s: np.ndarray) -> np.ndarray:
        return self.source.value(_clip_time(t_s, self.duration_s) + self.start_s)

    def sample(self, t_s: float) -> float:
        return self.source.sample(_clip(t_s, self.duration_s) + self.start_s)

    def _holds_all(self) -> bool:
        return self.start_s <= 0 and self.start_s + self.duration_s >= self.source.duration_s

    def _samples(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and values inside the window: a 2 kHz grid plus the source's breakpoints.

        The breakpoints are a profile's points and a sequence's part boundaries,
        through any scaling: between them a profile is a straight line, so a
        recorded spike between grid points is neither missed nor flattened.
        """
        t_s = np.linspace(0.0, self.duration_s, max(2, int(self.duration_s * 2000)))
        inside = breakpoints(self.source) - self.start_s
        t_s = np.union1d(t_s, inside[(inside >= 0) & (inside <= self.duration_s)])
        return t_s, self.value(t_s)

    def extremes(self) -> tuple[float, float]:
        """The source's own extremes when the window holds all of it; else those inside it."""
        if self._holds_all():
            return self.source.extremes()
        _, values = self._samples()
        return (float(values.min()), float(values.max()))

    def max_rate(self) -> float:
        """The source's own when the window holds all of it; else the steepest inside it.

        As `max_rate` everywhere, a jump is not a rate (`jumps` reports it): the
        samples either side of one are not differenced.
        """
        if self._holds_all():
            return self.source.max_rate()
        t_s, values = self._samples()
        slopes = np.abs(np.diff(values) / np.diff(t_s))
        for jump in jumps(self):  # a jump at a sample: the value there is already `after`
            slopes[(t_s[:-1] < jump.time_s) & (t_s[1:] >= jump.time_s)] = 0.0
        return float(np.max(slopes))


def breakpoints(waveform: Waveform) -> np.ndarray:
    """Times from a waveform's start where its slope may change at once (none for a smooth one)."""
    if isinstance(waveform, Profile):
        return np.asarray(waveform.times_s, float) - float(waveform.times_s[0])
    if isinstance(waveform, Scaled):
        return breakpoints(waveform.source)
    if isinstance(waveform, Window):
        inside = breakpoints(waveform.source) - waveform.start_s
        return inside[(inside >= 0) & (inside <= waveform.duration_s)]
    if isinstance(waveform, Trapezoid):
        period, rise = waveform.period_s, waveform.rise_s
        corners = np.array([0.0, rise, period / 2, period / 2 + rise])
        return (np.arange(waveform.cycles)[:, None] * period + corners).ravel()
    if isinstance(waveform, Sequence):
        found, start_s = [np.zeros(1)], 0.0
        for part in waveform.parts:
            found += [start_s + breakpoints(part), np.array([start_s + part.duration_s])]
            start_s += part.duration_s
        return np.concatenate(found)
    return np.empty(0)


@dataclass(frozen=True)
class Profile:
    """A recorded or designed command played back, linearly interpolated between points."""

    times_s: np.ndarray = field(repr=False)
    values: np.ndarray = field(repr=False)
    source: str = "<array>"

    def __post_init__(self) -> None:
        times, values = np.asarray(self.times_s, float), np.asarray(self.values, float)
        if times.ndim != 1 or times.shape != values.shape or times.size < 2:
            raise RigInputError(f"{self.source}: a profile needs two or more (t, value) points")
        if not np.all(np.isfinite(times)) or not np.all(np.isfinite(values)):
            raise RigInputError(f"{self.source}: the profile holds non-finite numbers")
        if np.any(np.diff(times) <= 0):
            raise RigInputError(f"{self.source}: profile times must increase strictly")

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    def value(self, t_s: np.ndarray) -> np.ndarray:
        t = _clip_time(t_s, self.duration_s) + self.times_s[0]
        return np.interp(t, self.times_s, self.values)

    def sample(self, t_s: float) -> float:
        t = _clip(t_s, self.duration_s) + float(self.times_s[0])
        index = min(max(bisect.bisect_right(self._times, t), 1), len(self._times) - 1)
        t0, t1 = self._times[index - 1], self._times[index]
        v0, v1 = self._values[index - 1], self._values[index]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    @cached_property
    def _times(self) -> list[float]:
        return np.asarray(self.times_s, float).tolist()

    @cached_property
    def _values(self) -> list[float]:
        return np.asarray(self.values, float).tolist()

    def extremes(self) -> tuple[float, float]:
        return (float(np.min(self.values)), float(np.max(self.values)))

    def max_rate(self) -> float:
        return float(np.max(np.abs(np.diff(self.values) / np.diff(self.times_s))))

    def resampled(self, rate_hz: float) -> Profile:
        """The same profile on a uniform grid."""
        times = np.arange(self.times_s[0], self.times_s[-1], 1.0 / rate_hz)
        times = np.append(times, self.times_s[-1]) if times[-1] < self.times_s[-1] else times
        return Profile(times, np.interp(times, self.times_s, self.values), self.source)


def split_profile_source(text: str) -> tuple[Path, str | None]:
    """`FILE.csv`, `FILE.h5` or `FILE.h5:/dataset/path`: the file, and the dataset if named."""
    for suffix in (".h5:", ".hdf5:"):
        at = text.lower().rfind(suffix)
        if at >= 0:
            split = at + len(suffix) - 1
            return Path(text[:split]), text[split + 1 :] or None
    return Path(text), None


def load_profile(
    path: str | Path, column: str, scale: float = 1.0, units: str | None = None
) -> Profile:
    """A profile from a CSV file (a `t_s` column and `column`) or an HDF5 dataset.

    For HDF5, `column` is a dataset path of a sample-clocked series with
    `rate_hz` and `t0_s` attributes (as in a rig log, `/channels/<name>`);
    a dataset whose `units` attribute is not `units` is refused. `scale`
    converts the file's unit into the loop's SI unit.
    """
    path = Path(path)
    if path.is_dir():
        raise RigInputError(f"{path}: is a folder (expected a profile file, CSV or HDF5)")
    if not path.is_file():
        raise RigInputError(f"{path}: no such profile file")
    if path.suffix.lower() in {".h5", ".hdf5"}:
        return _load_hdf5_profile(path, column, scale, units)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is None or "t_s" not in reader.fieldnames:
                raise RigInputError(f"{path}: a profile CSV needs a header with a t_s column")
            if column not in reader.fieldnames:
                raise RigInputError(
                    f"{path}: no column {column!r} (columns: {', '.join(reader.fieldnames)})"
                )
            rows = []
            for row in reader:
                fields = _csv_fields(row)
                if fields != len(reader.fieldnames):
                    plural = "" if fields == 1 else "s"
                    raise RigInputError(
                        f"{path}: line {reader.line_num} has {fields} field{plural}; expected"
                        f" {len(reader.fieldnames)}, as in the header"
                    )
                try:
                    rows.append((float(row["t_s"]), float(row[column])))
                except ValueError as exc:
                    raise RigInputError(
                        f"{path}: line {reader.line_num}: a profile value is not a number ({exc})"
                    ) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise RigInputError(f"{path}: cannot be read as a CSV text file ({exc})") from None
    if not rows:
        raise RigInputError(f"{path}: the profile has no rows")
    times, values = np.array(rows).T
    return Profile(times, values * scale, str(path))


def _csv_fields(row: dict[str | None, Any]) -> int:
    """Fields on a `csv.DictReader` row: a short row's missing ones are None, extras under None."""
    named = sum(1 for key, value in row.items() if key is not None and value is not None)
    return named + len(row.get(None) or [])


def _load_hdf5_profile(path: Path, dataset: str, scale: float, units: str | None) -> Profile:
    try:
        with layout.open_for_reading(path) as handle:
            node = handle.get(dataset)
            if not isinstance(node, h5py.Dataset) or node.ndim != 1:
                raise RigInputError(f"{path}: no one-dimensional dataset {dataset!r}")
            if node.dtype.kind not in "iuf":
                raise RigInputError(
                    f"{path}:{dataset}: holds {node.dtype}, expected numbers (a profile)"
                )
            values = np.asarray(node[()], dtype=float)
            rate_hz = _number_attribute(path, dataset, node.attrs.get("rate_hz", 0.0), "rate_hz")
            t0_s = _number_attribute(path, dataset, node.attrs.get("t0_s", 0.0), "t0_s")
            stored_units = node.attrs.get("units")
    except OSError as exc:
        raise RigInputError(f"{path}: not a readable HDF5 file ({exc})") from None
    if isinstance(stored_units, bytes):
        stored_units = stored_units.decode(errors="replace")
    if stored_units is not None and not isinstance(stored_units, str):
        raise RigInputError(f"{path}:{dataset}: its units attribute is not text")
    if units is not None and stored_units is not None and stored_units != units:
        raise RigInputError(f"{path}:{dataset}: is in {stored_units!r}, expected {units!r}")
    if values.size == 0:
        raise RigInputError(f"{path}:{dataset}: the profile has no samples")
    if rate_hz <= 0:
        raise RigInputError(f"{path}:{dataset}: needs a positive rate_hz attribute")
    times = t0_s + np.arange(values.size) / rate_hz
    return Profile(times, values * scale, f"{path}:{dataset}")


def _number_attribute(path: Path, dataset: str, value: Any, name: str) -> float:
    """A scalar number attribute of a profile dataset, or an input error naming it."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise RigInputError(f"{path}:{dataset}: its {name} attribute is {value!r}, not a number")
    number = float(value)
    if not math.isfinite(number):
        raise RigInputError(f"{path}:{dataset}: its {name} attribute is not finite")
    return number


def _polished_peak(function: Callable[[float], float], near_s: float, step_s: float) -> float:
    """The maximum of `function` within one grid step of `near_s`, to rounding."""
    found = minimize_scalar(  # in the offset from near_s, so the tolerance is not relative to t
        lambda offset_s: -function(near_s + offset_s),
        bounds=(-step_s, step_s),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return max(function(near_s), -float(found.fun))
