"""Safety: the run's state machine, limit detectors, arming interlocks and the watchdog.

States: idle → armed → running ⇄ holding → safing → safe (or tripped). The
transitions are a table; anything else is a programming error. Limit
detectors run on every block (vectorised over channels: one min and one max
per channel per block) and each carries its action:

- indicate: log an event, carry on;
- hold: freeze the load command at its present value;
- stop: end the step and unload at a bounded rate, then make the stand safe;
- interlock: valve to null, drive quick-stop, pump unloaded, at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

import numpy as np

Action = Literal["indicate", "hold", "stop", "interlock"]
#: Severity order of actions: a stronger action overrides a weaker one.
ACTION_RANK: dict[str, int] = {"indicate": 0, "hold": 1, "stop": 2, "interlock": 3}


class RunState(StrEnum):
    """Where a run is in its life."""

    IDLE = "idle"
    ARMED = "armed"
    RUNNING = "running"
    HOLDING = "holding"
    SAFING = "safing"
    SAFE = "safe"
    TRIPPED = "tripped"


_TRANSITIONS: dict[tuple[RunState, str], RunState] = {
    (RunState.IDLE, "arm"): RunState.ARMED,
    (RunState.IDLE, "safe"): RunState.SAFING,
    (RunState.ARMED, "start"): RunState.RUNNING,
    (RunState.ARMED, "safe"): RunState.SAFING,
    (RunState.RUNNING, "hold"): RunState.HOLDING,
    (RunState.HOLDING, "resume"): RunState.RUNNING,
    (RunState.RUNNING, "safe"): RunState.SAFING,
    (RunState.HOLDING, "safe"): RunState.SAFING,
    (RunState.SAFING, "safe"): RunState.SAFING,
    (RunState.SAFING, "done"): RunState.SAFE,
    (RunState.SAFING, "tripped"): RunState.TRIPPED,
}


class StateMachine:
    """The run's state, changed only through the transition table."""

    def __init__(self) -> None:
        self.state = RunState.IDLE
        self.history: list[tuple[RunState, str, RunState]] = []

    def fire(self, event: str) -> RunState:
        """Apply `event`; an event the table does not allow is a bug, not an operator error."""
        try:
            new = _TRANSITIONS[(self.state, event)]
        except KeyError:
            raise RuntimeError(f"no transition from {self.state} on {event!r}") from None
        self.history.append((self.state, event, new))
        self.state = new
        return new

    def can(self, event: str) -> bool:
        """True when `event` is allowed now."""
        return (self.state, event) in _TRANSITIONS


@dataclass(frozen=True)
class Trip:
    """A safety finding: what tripped, when, and what the runner must do."""

    t_s: float
    kind: str
    source: str
    action: Action
    message: str


@dataclass(frozen=True)
class Detector:
    """A limit on one channel (its index in the block's columns), in channel units."""

    name: str
    channel: str
    column: int
    low: float | None
    high: float | None
    action: Action
    units: str = ""


class LimitBank:
    """All active limit detectors, checked together on each block's per-channel extremes.

    A detector fires once when its channel leaves the band and re-arms when
    the channel is back inside by a small hysteresis.
    """

    HYSTERESIS = 0.02

    def __init__(self, detectors: Sequence[Detector]) -> None:
        self.detectors = list(detectors)
        self._bounds = [
            (
                d.column,
                -math.inf if d.low is None else d.low,
                math.inf if d.high is None else d.high,
            )
            for d in self.detectors
        ]
        self._bands = [
            abs(high - low) * self.HYSTERESIS if math.isfinite(high - low) else self.HYSTERESIS
            for _, low, high in self._bounds
        ]
        self._active = [False] * len(self.detectors)

    def check(self, block_min: np.ndarray, block_max: np.ndarray, t_s: float) -> list[Trip]:
        """New crossings in this block (block_min/max hold one value per column).

        A plain loop: a bank holds a handful of detectors, and per-element numpy
        calls would cost more than the comparisons.
        """
        if not self.detectors:
            return []
        lows, highs = block_min.tolist(), block_max.tolist()
        trips = []
        for index, (column, low, high) in enumerate(self._bounds):
            smallest, largest = lows[column], highs[column]
            if smallest < low or largest > high:
                if not self._active[index]:
                    self._active[index] = True
                    trips.append(self._trip(index, smallest, largest, t_s))
            elif self._active[index]:
                band = self._bands[index]
                if smallest > low + band and largest < high - band:
                    self._active[index] = False
        return trips

    def _trip(self, index: int, smallest: float, largest: float, t_s: float) -> Trip:
        detector = self.detectors[index]
        above = largest > self._bounds[index][2]
        value = largest if above else smallest
        bound = detector.high if above else detector.low
        return Trip(
            t_s,
            "limit",
            detector.channel,
            detector.action,
            f"{detector.name}: {detector.channel} reached {value:.6g}{_units(detector.units)},"
            f" {'above its high' if above else 'below its low'} limit"
            f" {bound:g}{_units(detector.units)}",
        )


def spherical_bearing_load(axial_load: float, locknut_preload: float) -> float:
    """The spherical roller bearing's axial load under an axial load on the screw shaft.

    The locknut preloads the spherical and the tapered roller bearing against
    each other. Up to twice the preload an axial load shares between them and
    the spherical carries preload + load/2; beyond, it carries the whole load in
    compression, and nothing in tension. Any consistent force unit.
    """
    if axial_load >= 2 * locknut_preload:
        return axial_load
    return max(0.0, locknut_preload + axial_load / 2)


def _units(units: str) -> str:
    return f" {units}" if units else ""


@dataclass(frozen=True)
class InterlockInputs:
    """The safety chain as the DIO board reads it."""

    estop_closed: bool
    gate_closed: bool
    pressure_ok: bool
    cylinder_code: int


def arming_problems(
    inputs: InterlockInputs,
    cylinder_codes: Mapping[str, int],
    required_cylinder: str | None,
    bearing_load_lbf: float | None,
    bearing_min_lbf: float,
    require_pressure: bool,
) -> list[str]:
    """Why the stand may not be armed now; empty when it may."""
    problems = []
    if not inputs.estop_closed:
        problems.append("the e-stop chain is open")
    if not inputs.gate_closed:
        problems.append("the fence gate is open")
    if require_pressure and not inputs.pressure_ok:
        problems.append("supply pressure is not up (pressure switch open)")
    if required_cylinder is not None:
        fitted = next(
            (name for name, code in cylinder_codes.items() if code == inputs.cylinder_code), None
        )
        if fitted != required_cylinder:
            problems.append(
                f"the plan needs the {required_cylinder} cylinder but the coding plug reads"
                f" {inputs.cylinder_code} ({fitted or 'no known cylinder'})"
            )
    if bearing_load_lbf is not None and bearing_load_lbf < bearing_min_lbf:
        problems.append(
            f"the spherical bearing carries {bearing_load_lbf:.1f} lbf, below its"
            f" {bearing_min_lbf:g} lbf minimum (tighten the locknut)"
        )
    return problems


class Watchdog:
    """Counts late ticks and silent devices; trips past its thresholds."""

    def __init__(self, late_tick_threshold: int) -> None:
        self.late_tick_threshold = late_tick_threshold
        self.late_ticks_total = 0
        self.late_in_a_row = 0
        self.worst_backlog_s = 0.0

    def tick(self, backlog_s: float, tick_period_s: float, t_s: float) -> Trip | None:
        """Account one tick whose data waited `backlog_s` behind the newest scan."""
        self.worst_backlog_s = max(self.worst_backlog_s, backlog_s)
        if backlog_s >= tick_period_s:
            self.late_ticks_total += 1
            self.late_in_a_row += 1
        else:
            self.late_in_a_row = 0
        if self.late_in_a_row >= self.late_tick_threshold:
            return Trip(
                t_s,
                "watchdog",
                "runner",
                "interlock",
                f"{self.late_in_a_row} late ticks in a row (backlog {backlog_s * 1e3:.1f} ms)",
            )
        return None


class ErrorWatch:
    """A persistence detector: |value| above `limit` for `duration_s` trips.

    The loops' error detectors feed it command minus feedback; the stall
    detector the motor torque as a fraction of its limit.
    """

    def __init__(
        self,
        name: str,
        limit: float,
        duration_s: float,
        action: Action,
        units: str,
        meaning: str = "the loop has lost control (stuck sensor or valve, jammed screw?)",
    ) -> None:
        self.name = name
        self.meaning = meaning
        self.limit = limit
        self.duration_s = duration_s
        self.action = action
        self.units = units
        self._over_since: float | None = None
        self._fired = False

    def reset(self) -> None:
        """Forget the error so far (a new command, a mode change)."""
        self._over_since = None

    def update(self, error: float, t_s: float, scale: float = 1.0) -> Trip | None:
        """Account one tick's error; a trip once it has been too large for too long.

        `scale` turns the SI error into the units the message speaks.
        """
        if abs(error) <= self.limit:
            self._over_since = None
            return None
        if self._over_since is None:
            self._over_since = t_s
        if self._fired or t_s - self._over_since < self.duration_s:
            return None
        self._fired = True
        return Trip(
            t_s,
            "error",
            self.name,
            self.action,
            f"{self.name} at {abs(error) * scale:.4g} {self.units}, over"
            f" {self.limit * scale:.4g} {self.units} for {self.duration_s:g} s: {self.meaning}",
        )
