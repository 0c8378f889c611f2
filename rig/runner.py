"""The runner: one tick loop, the same for the real and the simulated stand.

The DAQ pacer is the clock: each tick waits for the next block of scans
(`StandIO.read_block`), then, in this order and on this thread only:

1. engineering units come with the block (raw codes kept for the log);
2. the CAN cycle when due: SYNC, this cycle's TPDOs;
3. safety: limit detectors on the block's extremes, the safety chain, the watchdog;
4. control: the hydraulic PIDF for the fitted cylinder and mode, the motor target;
5. outputs: valve current through the D/A, the RPDO to the drive;
6. hand-off: blocks queued to the recorder and the live view (never waited on).

Every way a run can end — plan done, a trip, an abort, Ctrl-C, an exception
in experiment code or in the runner itself — goes through `_make_safe`,
which reaches the safe state within a bounded time and logs why.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Protocol, TypeVar, cast

import numpy as np

from rig.config import CONTROLLER_OK_LINE, Cia402Device, StandConfig, whole_scans_rate_hz
from rig.control import MotionCompensation, Pidf, PidfGains, RateLimiter
from rig.safety import (
    ACTION_RANK,
    Action,
    Detector,
    ErrorWatch,
    InterlockInputs,
    LimitBank,
    RunState,
    StateMachine,
    Trip,
    Watchdog,
    arming_problems,
    spherical_bearing_load,
)
from rig.sequence import (
    CheckResult,
    DerivedSignal,
    HydraulicCommand,
    LevelCrossing,
    MotorCommand,
    Plan,
    Step,
    StepKind,
)
from rig.stand import (
    AnalogBlock,
    DeviceFaultError,
    DeviceSilentError,
    DriveReading,
    ShuntResult,
    StandIO,
)
from rig.tick_lateness import LatenessSummary, TickLateness
from rig.units import conversion_factor

#: Ticks of control and drive rows gathered before one hand-off to the recorder and view.
HANDOFF_TICKS = 200

#: How long a call beside the loop has to unwind (a shunt switched off) when the run ends.
CALL_UNWIND_S = 1.0
#: Time constant of a step record's `settled` average: long enough to average out a
#: noisy sensor, short enough to be what the step ended on.
SETTLED_S = 0.05

T = TypeVar("T")
#: How a call made beside the loop asks for work done on the loop's thread (and its result).
InLoop = Callable[[Callable[[], Any]], Any]
#: How long the supply may take to reach pressure after the pump is loaded.
PRESSURE_TIMEOUT_S = 5.0
#: Drive speed under which a quick stop counts as finished, screw rev/s.
STOPPED_SPEED_REV_S = 0.05
#: Slack on the stand's clock when a time is compared with a limit, s.
CLOCK_TOLERANCE_S = 1e-9
#: CiA 402 states in which a drive is stopping its motor by itself.
DRIVE_STOPPING_STATES = ("FAULT REACTION ACTIVE", "QUICK STOP ACTIVE")
#: Force within which an unload counts as finished, as a fraction of the frame rating.
UNLOADED_FRACTION = 0.005
#: CAN cycles in which a drive shows it took a quick stop: sent, applied at SYNC, reported.
QUICK_STOP_SEEN_CYCLES = 3
#: Newtons per pound-force.
LBF_N = conversion_factor("lbf", "N")
#: Axial load a stopped screw may hold when its drive lets go: its ring is harmless.
LET_OFF_MIN_N = 1_000 * LBF_N
#: Shortest let-off of a held load: several periods of the nut's ring on the trapped oil.
LET_OFF_MIN_S = 0.1
#: Scan backlog beyond which the newest reading no longer tells the load now.
STALE_READING_S = 0.02
#: Load still read after a let-off that counts as locked in: a sound screw is left with
#: well under 1 kip once it has settled, a seized one with most of it.
LOCKED_MIN_N = 2_000 * LBF_N
#: ... and as a share of the load read as the let-off began.
LOCKED_SHARE = 0.1
#: Time at zero torque after the let-off over which the load left is averaged: the nut
#: rings on the oil for a while (up to 3 kip either way after a 100 ms let-off).
LOCKED_SETTLE_S = 0.05


class Sink(Protocol):
    """Where tick data goes off the tick: the recorder, the live view.

    A sink whose `essential` attribute is false (the live view) that fails to
    take a block is dropped with a warning; the run goes on. Any other sink
    failing ends the run: its samples would be lost.
    """

    def append(self, group: str, values: np.ndarray, raw: np.ndarray | None = None) -> None: ...

    def event(self, t_s: float, severity: str, kind: str, source: str, message: str) -> None: ...

    def step_started(self, index: int, name: str, kind: str, t_start_s: float) -> None: ...

    def step_finished(self, index: int, t_end_s: float, outcome: str) -> None: ...


class CycleSink(Protocol):
    """A sink that also keeps per-cycle peak/valley tables (the recorder)."""

    def cycles(
        self,
        name: str,
        cycle_index: np.ndarray,
        t_s: np.ndarray,
        peak: np.ndarray,
        valley: np.ndarray,
        *,
        units: str = "",
        channel: str = "",
    ) -> None: ...


class Monitor(Protocol):
    """An on-line estimator fed with consecutive ticks (the motor health monitor)."""

    def units(self) -> list[tuple[str, str]]:
        """The output columns and their units."""
        ...

    def update_block(
        self,
        t0_s: float,
        current_a: np.ndarray,
        speed_rad_s: np.ndarray,
        voltage_v: np.ndarray,
        load_nm: np.ndarray,
    ) -> tuple[np.ndarray, list[tuple[float, str, str, str]]]:
        """One row of outputs per tick from `t0_s` on, and new events (t_s, severity, kind, msg)."""
        ...


@dataclass(frozen=True)
class RunOptions:
    """How to run: rates, answers to gates, and the backend's name for the log."""

    backend: str
    scan_rate_hz: float
    control_rate_hz: float
    can_cycle_rate_hz: float
    late_tick_threshold: int
    yes: bool = False
    paced: bool = False


@dataclass(frozen=True)
class Event:
    """One row of the run's event table."""

    t_s: float
    severity: str
    kind: str
    source: str
    message: str

    def as_json(self) -> dict[str, Any]:
        """The event as the run's JSON output gives it."""
        return {
            "t_s": round(self.t_s, 6),
            "severity": self.severity,
            "kind": self.kind,
            "source": self.source,
            "message": self.message,
        }


@dataclass
class StepRecord:
    """What happened in one step: its span, outcome and per-signal extremes."""

    index: int
    name: str
    kind: str
    level: str | None
    t_start_s: float
    t_end_s: float = math.nan
    outcome: str = "running"
    minimum: np.ndarray = field(default_factory=lambda: np.empty(0))
    maximum: np.ndarray = field(default_factory=lambda: np.empty(0))
    first: np.ndarray = field(default_factory=lambda: np.empty(0))
    last: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: Each signal averaged over about the step's last `SETTLED_S`: what the step left,
    #: which one noisy tick (`last`) does not say.
    settled: np.ndarray = field(default_factory=lambda: np.empty(0))
    check: CheckResult | None = None


class RunContext:
    """What a check step sees: the steps so far with their signal extremes, and the events."""

    def __init__(self, signals: Sequence[str], steps: list[StepRecord], events: list[Event]):
        self.signals = tuple(signals)
        self._column = {name: index for index, name in enumerate(signals)}
        self.steps = steps
        self.events = events

    def record(self, step_name: str) -> StepRecord:
        """The latest record of the step called `step_name`."""
        for record in reversed(self.steps):
            if record.name == step_name:
                return record
        raise KeyError(f"no step {step_name!r} has run")

    def level_records(self, level: str) -> list[StepRecord]:
        """Every step of a campaign level."""
        return [record for record in self.steps if record.level == level]

    def extreme(self, step_name: str, signal: str, which: str = "max") -> float:
        """max, min, first, last or settled value of a signal within a step."""
        record = self.record(step_name)
        array = {
            "max": record.maximum,
            "min": record.minimum,
            "first": record.first,
            "settled": record.settled,
        }.get(which, record.last)
        return float(array[self._column[signal]])

    def column(self, signal: str) -> int:
        """Index of a signal in the records' arrays."""
        return self._column[signal]

    def trips(self) -> list[Event]:
        """Events of trip severity so far."""
        return [event for event in self.events if event.severity == "trip"]


@dataclass
class RunOutcome:
    """How the run ended."""

    status: str
    sim_time_s: float
    cause: str
    events: list[Event]
    steps: list[StepRecord]
    safe_time_s: float | None
    late_ticks: int
    achieved_scan_rate_hz: float
    tick_lateness: LatenessSummary | None = None
    #: False when the safe-state procedure could not confirm every stage (see the `safe` event).
    safe_confirmed: bool = True


class _StopRunError(Exception):
    """Unwinds the step loop: the run must end now, safely."""

    def __init__(self, status: str, cause: str, interlock: bool, kind: str = "trip") -> None:
        super().__init__(cause)
        self.status = status
        self.cause = cause
        self.interlock = interlock
        self.kind = kind


class _PlanEndedError(Exception):
    """The operator ended the plan at a gate: the steps after it are not run, nothing failed."""


@dataclass
class _Hydraulic:
    """The load axis as the controller holds it."""

    mode: str = "force"
    cylinder: str | None = None
    setpoint: float = 0.0
    rate: float = 0.0
    command: HydraulicCommand | None = None
    origin: float = 0.0
    started_s: float = 0.0
    frozen: bool = False


@dataclass
class _Motor:
    """The motor as the runner commands it."""

    mode: str = "velocity"
    target: float = 0.0
    command: MotorCommand | None = None
    origin_rad: float = 0.0
    started_s: float = 0.0
    enabled: bool = False


class Runner:
    """Executes one plan on one stand; see the module docstring."""

    def __init__(
        self,
        io: StandIO,
        stand: StandConfig,
        plan: Plan,
        options: RunOptions,
        sinks: Sequence[Sink] = (),
        cycle_sink: CycleSink | None = None,
        monitor: Monitor | None = None,
        progress: Callable[[float, str], None] | None = None,
    ) -> None:
        self.io = io
        self.stand = stand
        self.plan = plan
        self.options = options
        self.sinks = list(sinks)
        self.cycle_sink = cycle_sink
        self.monitor = monitor
        self.progress = progress
        self.machine = StateMachine()
        self.events: list[Event] = []
        self.steps: list[StepRecord] = []
        self.analog_names = [channel.name for channel in io.analog]
        self.drive_names = list(stand.drive_channels)
        self._bearing_to_lbf = conversion_factor(
            stand.channels[stand.feedback.bearing_load].units, "lbf"
        )
        self._preload_lbf = stand.bearings.locknut_preload_n / conversion_factor("lbf", "N")
        self._lead_per_rad_m = stand.screw.lead_m / (2 * math.pi)
        #: The drive ends a quick stop at rest under power (0x605A = 6), not switched off.
        self._quick_stop_holds = any(
            isinstance(device, Cia402Device) and device.quick_stop_end == "hold"
            for device in stand.devices.values()
        )
        self.derived = [
            DerivedSignal(SPHERICAL_BEARING, "lbf", self._spherical_bearing),
            *plan.derived,
        ]
        self.signals = [*self.analog_names, *self.drive_names, *(d.name for d in self.derived)]
        self.context = RunContext(self.signals, self.steps, self.events)
        self._column = {name: index for index, name in enumerate(self.signals)}
        self._dt_s = 1.0 / options.control_rate_hz
        self._settling = 1.0 - math.exp(-self._dt_s / SETTLED_S)
        self._can_every = max(1, round(options.control_rate_hz / options.can_cycle_rate_hz))
        #: Stand time between changes of the watchdog relay's line: four per drop-out time.
        self._pulse_period_s = (
            stand.safety.controller_watchdog_timeout_s / 4
            if CONTROLLER_OK_LINE in stand.digital
            else None
        )
        self._pulse_high = False
        self._last_pulse_s = -math.inf
        self._watchdog = Watchdog(options.late_tick_threshold)
        self._lateness = TickLateness() if options.paced else None
        self._last_read_end_s: float | None = None
        self._longest_read_gap_s = 0.0
        errors = stand.safety.errors
        self._force_error = ErrorWatch(
            "force loop error",
            errors.force.limit,
            errors.force.duration_s,
            errors.force.action,
            "lbf",
        )
        self._displacement_error = ErrorWatch(
            "displacement loop error",
            errors.displacement.limit,
            errors.displacement.duration_s,
            errors.displacement.action,
            "in",
        )
        self._motor_error = ErrorWatch(
            "motor position error",
            errors.motor_position.limit,
            errors.motor_position.duration_s,
            errors.motor_position.action,
            "rev",
        )
        self._motor_speed_error = ErrorWatch(
            "motor speed error",
            errors.motor_velocity.limit,
            errors.motor_velocity.duration_s,
            errors.motor_velocity.action,
            "rev/s",
        )
        load_cells = errors.load_cells
        self._load_cell_error = (
            ErrorWatch(
                "load-cell disagreement",
                load_cells.limit,
                load_cells.duration_s,
                load_cells.action,
                "lbf",
                f"{stand.feedback.force} and {stand.feedback.bearing_load} carry the same load in"
                " series (a stuck or drifting load cell?)",
            )
            if load_cells is not None
            else None
        )
        self._to_lbf = 1 / conversion_factor("lbf", "N")
        self._bearing_to_n = conversion_factor(
            stand.channels[stand.feedback.bearing_load].units, "N"
        )
        stall = stand.safety.stall
        self._stall = ErrorWatch(
            "motor torque",
            stall.torque_fraction,
            stall.duration_s,
            stall.action,
            "% of its limit",
            "the motor has stalled at its torque limit"
            " (jammed screw, binding nut, or more load than it can hold?)",
        )
        self._torque_limit_nm = stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
        self._motor_may_yield = False
        self._next_poll_s = 0.0
        self._saturated_reported: set[int] = set()
        #: The inputs at their rail on the block read last (watched or not, as when safing).
        self._railed_now = np.zeros(0, dtype=bool)
        self._pending_trips: list[Trip] = []
        #: The stand's limits, watched from the first tick to the end of a controlled unload.
        self._stand_limits = LimitBank([self._detector(d) for d in stand.safety.limits.values()])
        #: The running step's own limits.
        self._step_limits = LimitBank([])
        self._controllers: dict[tuple[str, str], Pidf] = {}
        self._compensations: dict[str, MotionCompensation] = {}
        self._compensation_a = 0.0
        self._hydraulic = _Hydraulic()
        self._motor = _Motor()
        self._valve_current_a = 0.0
        self._scans = 0
        #: Time waited without a scan (a safe-state procedure that lost its tick).
        self._unscanned_s = 0.0
        #: Scan time read but not yet processed, behind the newest block.
        self._backlog_s = 0.0
        #: When the running motion step started, moved on by the holds inside it.
        self._step_start_s = 0.0
        #: A confirmed destructive gate covers the destructive steps that follow it directly.
        self._destructive_confirmed = False
        self._acquiring = False
        self._blind = False
        #: The drive is started: the tick cycles it (SYNC and its TPDOs) even while it is
        #: disabled, so a drive that falls silent or faults is found in any plan, and the
        #: drive's channels in the log are readings. The safe-state procedure takes it over.
        self._drive_idle_watch = False
        #: This tick's drive values are readings (the drive is cycled), else not known.
        self._drive_watched = False
        #: The safe-state procedure reads a drive that stops by itself, beside the tick.
        self._watching_stop = False
        #: The drive's failure ended the run; the tick no longer cycles it.
        self._drive_lost = False
        #: That drive was enabled and still answers: it is stopping its motor by itself.
        self._drive_stops_itself = False
        #: The interlocks held and the supply came up: from here the stand may carry load.
        self._armed = False
        #: The controlled unload of the safe-state procedure is under way (its limits watched).
        self._unloading = False
        #: The supply was up when the unload began: losing it now is an interlock.
        self._unloading_under_pressure = False
        #: What the safety checks found during the unload, each logged once.
        self._unload_findings: set[str] = set()
        #: Blocking calls now running beside the loop (`_beside_the_loop`).
        self._calls_beside = 0
        self._unwinding: list[tuple[threading.Thread, queue.Queue[tuple[bool, Any]]]] = []
        self._shunt_checks: list[threading.Thread] = []
        #: The safe-state procedure has asked the drive to stop.
        self._drive_stopping = False
        self._ticks = 0
        self._scan_rate_hz = options.scan_rate_hz
        self._scans_per_tick = 1
        self._configured = False
        self._last_values = np.zeros(len(self.signals))
        self._extremes = (np.zeros(len(self.signals)), np.zeros(len(self.signals)))
        self._drive = _idle_reading()
        self._current_step: StepRecord | None = None
        self._interrupts = 0
        #: Why the run was told to end (a signal), or None.
        self._terminate: str | None = None
        self._hold_reason: str | None = None
        self._safe_confirmed = True
        #: True while an operator prompt is open: nothing may open another over it.
        self._asking = False
        self._lock = threading.Lock()
        self._control_rows: list[np.ndarray] = []
        self._drive_rows: list[np.ndarray] = []
        self._health_rows: list[np.ndarray] = []
        self._analog_values: list[np.ndarray] = []
        self._analog_raw: list[np.ndarray] = []
        self._health_inputs: list[tuple[float, float, float, float, float] | None] = []
        self._cycle_state: dict[str, Any] | None = None
        self._answer: threading.Event | None = None
        self._answer_value = False
        self._to_n = conversion_factor(stand.channels[stand.feedback.force].units, "N")
        self._to_m = conversion_factor(stand.channels[stand.feedback.displacement].units, "m")
        self._load_torque_to_nm = conversion_factor(
            stand.channels[stand.feedback.load_torque].units, "N*m"
        )
        self._safe_time_s: float | None = None
        self._armed_angle_rad = 0.0

    # --- public -------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Run time of the newest scan."""
        return self._scans / self._scan_rate_hz + self._unscanned_s

    @property
    def stand_time_s(self) -> float:
        """The stand's time now: the newest scan read plus what waits behind it unread.

        Equal to `time_s` while the loop keeps up; ahead of it by the backlog
        when the loop falls behind. Events are stamped with it, and the safe
        state's time is measured in it.
        """
        return self.time_s + self._backlog_s

    @property
    def control_columns(self) -> tuple[tuple[str, str], ...]:
        """The series of the control group, in order, with their units."""
        return CONTROL_COLUMNS

    @property
    def control_rate_hz(self) -> float:
        """The tick rate the pacer achieves (scans per tick over the scan rate)."""
        return self._scan_rate_hz / self._scans_per_tick

    @property
    def drive_rate_hz(self) -> float:
        """The CAN cycle rate."""
        return self.control_rate_hz / self._can_every

    def configure_acquisition(self) -> float:
        """Set the scan up (once); returns the scan rate the pacer's integer divisors achieve.

        The pacer itself starts with the run, so nothing between here and
        `execute` (opening the log, the live view) can let the FIFO overflow.
        """
        if self._configured:
            return self._scan_rate_hz
        requested = whole_scans_rate_hz(self.options.scan_rate_hz, self.options.control_rate_hz)
        self._scans_per_tick = round(requested / self.options.control_rate_hz)
        achieved = self.io.configure_acquisition(requested, self._scans_per_tick)
        self._scan_rate_hz = achieved
        self._dt_s = self._scans_per_tick / achieved
        self._settling = 1.0 - math.exp(-self._dt_s / SETTLED_S)
        self._configured = True
        if not math.isclose(achieved, requested, rel_tol=1e-6):
            self._event(
                "info",
                "acquisition",
                "daq",
                f"scan rate {achieved:.6g} Hz (asked {requested:.6g} Hz) from the pacer's divisors",
            )
        return achieved

    def interrupt(self) -> None:
        """Ctrl-C: the first holds and asks, the second makes the stand safe and ends."""
        with self._lock:
            self._interrupts += 1

    def terminate(self, why: str = "terminated (SIGTERM)") -> None:
        """SIGTERM (or the terminal closing): make the stand safe and end; `why` is logged."""
        with self._lock:
            self._terminate = why

    def execute(self) -> RunOutcome:
        """Run the whole plan; always ends with the stand safe."""
        status, cause, interlock = "completed", "plan completed", False
        lost_device: str | None = None
        lost_silent = False
        try:
            self._prepare()
            for index, step in enumerate(self.plan.steps):
                self._run_step(index, step)
        except _StopRunError as ending:
            status, cause, interlock = ending.status, ending.cause, ending.interlock
            if ending.kind != "logged":
                self._event("warning", ending.kind, "runner", cause)
        except _PlanEndedError as ended:
            cause = str(ended)
            self._event("info", "gate", "operator", cause)
            self._finish_step("ended the plan")
        except (DeviceSilentError, DeviceFaultError) as exc:
            # a drive lost while disabled leaves the load under control: it is unloaded so
            status, cause = "tripped", str(exc)
            interlock = exc.device != "drive" or self._motor.enabled
            lost_device, lost_silent = exc.device, isinstance(exc, DeviceSilentError)
            self._event("trip", "device", exc.device, cause)
        except (Exception, SystemExit) as exc:  # a sys.exit() in experiment code is an error too
            status, cause, interlock = "aborted", f"{type(exc).__name__}: {exc}", True
            where = traceback.format_exception_only(type(exc), exc)[-1].strip()
            self._event("error", "exception", "runner", f"stand made safe after: {where}")
        except BaseException as exc:  # KeyboardInterrupt: the stand first, then go on
            cause = f"{type(exc).__name__} ({exc})" if str(exc) else type(exc).__name__
            self._event("error", "exception", "runner", f"stand made safe after: {cause}")
            self._finish_step("aborted")
            self._make_safe(cause, interlock=True, tripped=True)
            self._let_calls_unwind()
            self._final_handoff()
            raise
        self._finish_step(status if status != "completed" else None)
        self._make_safe(
            cause,
            interlock=interlock,
            tripped=status != "completed",
            lost_device=lost_device,
            lost_silent=lost_silent,
        )
        self._let_calls_unwind()
        lateness = None
        try:
            lateness = self._lateness.summary() if self._lateness is not None else None
            if lateness is not None:
                self._event("info", "timing", "runner", lateness.text())
                self._warn_of_an_overrun_rehearsed()
        except Exception as exc:  # the stand is safe: a figure that fails only goes unreported
            self._event("warning", "timing", "runner", f"tick lateness not summarised: {exc}")
        self._final_handoff()
        return RunOutcome(
            status=status,
            sim_time_s=self.time_s,
            cause=cause,
            events=self.events,
            steps=self.steps,
            safe_time_s=self._safe_time_s,
            late_ticks=self._watchdog.late_ticks_total,
            achieved_scan_rate_hz=self._scan_rate_hz,
            tick_lateness=lateness,
            safe_confirmed=self._safe_confirmed,
        )

    def _warn_of_an_overrun_rehearsed(self) -> None:
        """A paced simulation falls behind where the card would overrun: say when it would have.

        The card overruns when the FIFO goes unread longer than it holds: the
        longest wall-clock gap between the end of one read and the start of
        the next, against `StandIO.buffered_s`.
        """
        buffered_s, gap_s = self.io.buffered_s, self._longest_read_gap_s
        if self.io.backend != "sim" or buffered_s is None or gap_s <= buffered_s:
            return
        self._event(
            "warning",
            "timing",
            "runner",
            f"the scan once went {gap_s * 1e3:.1f} ms unread, longer than the"
            f" {buffered_s * 1e3:.1f} ms of scans the DAQ's FIFO holds: on the hardware the FIFO"
            " would have overrun there and ended the run",
        )

    def _final_handoff(self) -> None:
        """Hand the last rows to the sinks; a sink that fails then is noted, not raised."""
        try:
            self._handoff(force=True)
        except Exception as exc:
            self._event("error", "recording", "runner", f"last hand-off failed: {exc}")

    # --- set-up and arming --------------------------------------------------------------------

    def _prepare(self) -> None:
        operator = self.io.operator
        operator.set_article(self.plan.article)
        operator.set_motor_coupling(self.plan.motor_coupled)
        cylinders = sorted(self.plan.cylinders)
        if len(cylinders) > 1:
            raise _StopRunError(
                "aborted", f"a plan may use one cylinder, not {cylinders}", True, "plan"
            )
        self._hydraulic.cylinder = cylinders[0] if cylinders else None
        if self._hydraulic.cylinder is not None:
            operator.fit_cylinder(self._hydraulic.cylinder)
        self.configure_acquisition()
        # the drive's SDO set-up first: once the pacer runs, the FIFO holds milliseconds
        self.io.drive.start()
        self.io.start_acquisition()
        self._acquiring = True
        self._drive_idle_watch = True
        self._settle(0.05)
        for index, step in enumerate(self.plan.preflight):
            self._run_step(-1 - index, step)
        self._check_safety_chain(require_pressure=False)
        self._poll_requests()  # a Ctrl-C during the pre-flight stops here, before the pump
        self.io.set_lines(pump_run=True, unload_valve=False, beacon=True)
        self._settle(0.1)
        self.io.set_lines(pump_run=True, unload_valve=True, beacon=True)
        self._event("info", "hydraulics", "pump", "pump running, unload valve energised")
        self._wait_for_pressure()
        self._check_safety_chain(require_pressure=True)
        self.machine.fire("arm")
        self._armed = True
        self._event("info", "state", "runner", "armed: interlocks closed, supply at pressure")
        if self.plan.uses_motor:
            self.io.drive.enable("velocity")
            self._motor.enabled = True
            self._motor.mode, self._motor.target = "velocity", 0.0
            self._drive = self.io.drive.sync()
            self._armed_angle_rad = self._drive.screw_angle_rev * 2 * math.pi
        force_now = self._last_values[self._column[self.stand.feedback.force]] * self._to_n
        self._hydraulic.mode, self._hydraulic.setpoint = "force", force_now
        self._controller("force").transfer(0.0, force_now, force_now)
        self.machine.fire("start")
        self._event("info", "state", "runner", "running")

    def _check_safety_chain(self, require_pressure: bool) -> None:
        inputs = self.io.read_interlocks()
        codes = {name: cylinder.coding for name, cylinder in self.stand.cylinders.items()}
        bearing_lbf = self.spherical_bearing_load_lbf()
        problems = arming_problems(
            inputs,
            codes,
            self._hydraulic.cylinder,
            bearing_lbf if self.plan.article == "screw" else None,
            self.stand.bearings.min_axial_load_n / conversion_factor("lbf", "N"),
            require_pressure,
        )
        if problems:
            raise _StopRunError("aborted", "cannot arm: " + "; ".join(problems), True, "interlock")

    def spherical_bearing_load_lbf(self) -> float:
        """The spherical roller bearing's axial load now (see rig.safety.spherical_bearing_load)."""
        return float(self._last_values[self._column[SPHERICAL_BEARING]])

    def _spherical_bearing(self, values: Mapping[str, float]) -> float:
        load_lbf = values[self.stand.feedback.bearing_load] * self._bearing_to_lbf
        return spherical_bearing_load(load_lbf, self._preload_lbf)

    def _wait_for_pressure(self) -> None:
        ticks = round(PRESSURE_TIMEOUT_S / self._dt_s)
        for _ in range(ticks):
            self._tick(control=False)
            if self.io.read_interlocks().pressure_ok:
                self._settle(0.1)
                return
        raise _StopRunError("aborted", "supply pressure did not come up", True, "interlock")

    def _settle(self, duration_s: float) -> None:
        for _ in range(max(1, round(duration_s / self._dt_s))):
            self._tick(control=False)

    # --- steps --------------------------------------------------------------------------------

    def _run_step(self, index: int, step: Step) -> None:
        record = StepRecord(index, step.name, step.kind.value, step.level, self.time_s)
        self._current_step = record
        self.steps.append(record)
        self._tell_sinks(
            "step start",
            lambda sink: sink.step_started(index, step.name, step.kind.value, record.t_start_s),
        )
        if self.progress is not None:
            self.progress(self.time_s, step.name)
        if step.kind is not StepKind.GATE:
            if step.destructive and not self._destructive_confirmed:
                self._confirm(step, f"Step {step.name!r} is destructive. Run it?")
            self._destructive_confirmed = step.destructive and self._destructive_confirmed
        handler = {
            StepKind.GATE: self._gate,
            StepKind.SET_DEVICE: self._set_device,
            StepKind.CHECK: self._check,
            StepKind.WAIT: self._wait,
        }.get(step.kind, self._motion)
        outcome = handler(step)
        self._finish_step(outcome)

    def _finish_step(self, outcome: str | None) -> None:
        record = self._current_step
        if record is None:
            return
        record.t_end_s = self.time_s
        record.outcome = outcome or "completed"
        self._tell_sinks(
            "step end",
            lambda sink: sink.step_finished(record.index, record.t_end_s, record.outcome),
        )
        self._flush_cycles()
        self._current_step = None

    def _motion(self, step: Step) -> str:
        if step.cylinder is not None and step.cylinder != self._hydraulic.cylinder:
            raise _StopRunError(
                "aborted", f"step {step.name!r} needs the {step.cylinder} cylinder", True
            )
        # the motor first: a force loop taking over carries the motion compensation of the
        # nut's new command across the switch
        if step.motor is not None:
            self._engage_motor(step.motor)
        if step.hydraulic is not None:
            self._engage_hydraulic(step.hydraulic)
        self._step_limits = LimitBank([self._step_detector(limit) for limit in step.limits])
        if step.cycles_channel and step.cycle_period_s:
            self._cycle_state = {
                "name": step.name,
                "channel": step.cycles_channel,
                "period": step.cycle_period_s,
                "start": self.time_s + step.cycle_start_s,
                "index": 0,
                "peak": -math.inf,
                "valley": math.inf,
                "rows": [],
            }
        self._step_start_s = self.time_s
        duration = step.planned_duration_s
        previous = self._last_values.copy()
        outcome = "completed"
        while self.time_s - self._step_start_s < duration - 1e-9:
            self._tick(control=True)
            crossing = _crossed(step.end_on, previous, self._last_values, self._column)
            if crossing is not None:
                outcome = f"ended: {crossing.channel} crossed {crossing.level:g}"
                break
            previous = self._last_values.copy()
        self._hydraulic.command = None
        if step.motor is not None:
            self._motor_hold()
        self._step_limits = LimitBank([])
        return outcome

    def _motor_hold(self) -> None:
        """After a motor step: stand still (no speed, no torque; a position holds where it is)."""
        motor = self._motor
        motor.command = None
        if motor.mode in ("velocity", "torque"):
            motor.target = 0.0

    def _engage_hydraulic(self, command: HydraulicCommand) -> None:
        hydraulic = self._hydraulic
        feedback = self._feedback(command.mode)
        if command.mode != hydraulic.mode:
            hydraulic.mode = command.mode
            self._controller(command.mode).transfer(
                self._valve_current_a,
                feedback,
                feedback,
                feedforward=self._compensation_now(feedback),
            )
        hydraulic.origin = 0.0 if command.absolute else feedback
        self._force_error.reset()
        self._displacement_error.reset()
        hydraulic.command = command
        hydraulic.frozen = False
        hydraulic.started_s = self.time_s

    def _engage_motor(self, command: MotorCommand) -> None:
        motor = self._motor
        if not motor.enabled:
            raise _StopRunError(
                "aborted", "a motor step in a plan that leaves the drive off", True, "plan"
            )
        if command.mode != motor.mode:
            self.io.drive.set_mode(command.mode)
            motor.mode = command.mode
        angle_now = self._drive.screw_angle_rev * 2 * math.pi
        motor.origin_rad = angle_now if command.relative else self._armed_angle_rad
        peak_nm = self.stand.motor.torque_constant_nm_per_a * self.stand.motor.peak_current_a
        limit_nm = peak_nm if command.torque_limit_nm is None else command.torque_limit_nm
        if not limit_nm > 0:
            raise _StopRunError(
                "aborted",
                f"a torque limit of {limit_nm:g} N*m leaves the motor no torque",
                True,
                "plan",
            )
        self.io.drive.set_torque_limit(command.torque_limit_nm)
        self._torque_limit_nm = min(limit_nm, peak_nm)
        # A plan that limits the torque below the peak lets the load back-drive the screw;
        # the motor's trips then say so rather than blame a jam.
        self._motor_may_yield = limit_nm < peak_nm
        motor.command = command
        motor.started_s = self.time_s
        self._motor_error.reset()
        self._motor_speed_error.reset()

    def _gate(self, step: Step) -> str:
        self._confirm(step, step.prompt)
        self._destructive_confirmed = step.destructive
        return "confirmed"

    def _confirm(self, step: Step, prompt: str) -> None:
        """Ask before `step`; a destructive one also needs the stand to allow it on hardware.

        A destructive step that no confirmed gate leads straight into is asked
        about itself, so no plan can reach one unasked.
        """
        if (
            step.destructive
            and self.options.backend == "hardware"
            and not self.stand.stand.allow_destructive
        ):
            raise _StopRunError(
                "aborted", f"{step.name}: destructive steps are not allowed on this stand", False
            )
        decision = self._decide(prompt)
        if decision == "end":
            index = self._current_step.index if self._current_step is not None else 0
            not_run = len(self.plan.steps) - index - (1 if step.kind is StepKind.GATE else 0)
            raise _PlanEndedError(
                f"{step.name}: the operator ended the plan here; {not_run} step(s) not run"
            )
        if decision != "go":
            raise _StopRunError("aborted", f"{step.name}: the operator declined", False, "abort")
        answered_by = "--yes (nobody was asked)" if self.options.yes else "the operator"
        self._event("info", "gate", "operator", f"{step.name}: confirmed by {answered_by}")

    def _set_device(self, step: Step) -> str:
        settings = dict(step.settings)
        settings.pop("parameter", None)
        settings.pop("flow_limited_ok", None)
        if "side_load_n" in settings:
            self._beside_the_loop(partial(self._set_side_load, float(settings.pop("side_load_n"))))
            self._settle(0.1)
        for channel in settings.pop("zero", ()):
            removed = self._beside_the_loop(partial(self._zero, channel))
            self._event("info", "zero", channel, f"auto-zero removed {removed * 1e3:.3f} mV")
        failed = []
        for channel in settings.pop("shunt_check", ()):
            self._settle(0.02)
            result = self._beside_the_loop(partial(self._shunt_check, channel), shunting=True)
            verdict = "pass" if result.passed else "FAIL"
            self._event(
                "info" if result.passed else "error",
                "shunt-cal",
                channel,
                f"shunt-cal {verdict}: read {result.measured:.5g} {result.units},"
                f" expected {result.expected:.5g} {result.units}",
            )
            if not result.passed:
                failed.append(channel)
        if settings:
            raise _StopRunError(
                "aborted", f"{step.name}: unknown device settings {sorted(settings)}", True
            )
        if failed:
            raise _StopRunError(
                "aborted", f"shunt calibration failed on {', '.join(failed)}", True, "shunt-cal"
            )
        return "completed"

    def _set_side_load(self, load_n: float, in_loop: InLoop) -> None:
        """The side-load rod turned to `load_n` (on the hardware, by the operator, asked)."""
        self.io.operator.set_side_load(load_n)

    def _zero(self, channel: str, in_loop: InLoop) -> float:
        """The conditioner's auto-zero of `channel`; the volts it removed."""
        return self.io.conditioners.zero(channel)

    def _shunt_check(self, channel: str, in_loop: InLoop) -> ShuntResult:
        """The conditioner's shunt check; the channel is measured on the loop's thread."""
        return self.io.conditioners.shunt_check(
            channel, lambda: float(in_loop(partial(self._measure, channel)))
        )

    def _beside_the_loop(self, action: Callable[[InLoop], T], shunting: bool = False) -> T:
        """A blocking device or operator call, made while the loop keeps reading the scan.

        On a paced stand (the hardware, or `--realtime`) `action` runs on its
        own thread and the loop ticks meanwhile: a serial exchange at 9600
        baud or an operator's answer outlasts what the DAQ's FIFO holds. What
        `action` needs from the loop (a measurement over ticks) it asks for
        through the `in_loop` it is given, which runs it on the loop's thread.
        On the simulated stand run as fast as possible, it runs in the
        caller, at a definite simulated time.
        """
        if not self.options.paced:
            return action(lambda work: work())
        asked: queue.Queue[tuple[Callable[[], Any], queue.Queue[tuple[bool, Any]]]]
        asked = queue.Queue()
        finished: queue.Queue[tuple[bool, Any]] = queue.Queue()
        loop_left = threading.Event()

        def in_loop(work: Callable[[], Any]) -> Any:
            answer: queue.Queue[tuple[bool, Any]] = queue.Queue()
            asked.put((work, answer))
            while True:
                if loop_left.is_set():  # the run ended: let the call unwind (shunt off, …)
                    raise RuntimeError("the run ended while this call was waiting for the loop")
                try:
                    ok, value = answer.get(timeout=0.05)
                except queue.Empty:
                    continue
                if not ok:
                    raise value
                return value

        def run() -> None:
            try:
                finished.put((True, action(in_loop)))
            except BaseException as exc:  # handed to the loop's thread, raised there
                finished.put((False, exc))

        worker = threading.Thread(target=run, name="rig-device-call", daemon=True)
        worker.start()
        if shunting:  # a shunt switched in: an unload waits for it to be switched off
            self._shunt_checks.append(worker)
        self._calls_beside += 1
        try:
            while finished.empty():
                try:
                    work, answer = asked.get_nowait()
                except queue.Empty:
                    self._tick(control=True)
                    continue
                try:
                    answer.put((True, work()))
                except BaseException as exc:
                    answer.put((False, exc))
                    raise
        except BaseException:
            # the stand is made safe first; the call unwinds beside it and is waited for after
            loop_left.set()
            self._unwinding.append((worker, finished))
            raise
        finally:
            self._calls_beside -= 1
        ok, value = finished.get()
        if not ok:
            raise value
        return cast(T, value)

    def _let_calls_unwind(self) -> None:
        """Wait, once the stand is safe, for the calls beside the loop the run's end cut short.

        Each is given `CALL_UNWIND_S` to finish what it must (a shunt switched
        off); one still waiting then (an operator's unanswered prompt) is named.
        """
        while self._unwinding:
            worker, finished = self._unwinding.pop()
            worker.join(timeout=CALL_UNWIND_S)
            if worker.is_alive():
                self._event(
                    "warning",
                    "device",
                    "runner",
                    f"a call beside the loop had not returned {CALL_UNWIND_S:g} s after the"
                    " stand was made safe",
                )
            elif not (left := finished.get())[0]:
                self._event("warning", "device", "runner", f"a call ended with the run: {left[1]}")

    def _measure(self, channel: str, duration_s: float = 0.05) -> float:
        """Mean of a channel over a short stretch of ticks (the loops stay as they are)."""
        column = self._column[channel]
        self._settle(0.02)
        total, count = 0.0, 0
        for _ in range(max(1, round(duration_s / self._dt_s))):
            self._tick(control=False)
            total += float(self._last_values[column])
            count += 1
        return total / count

    def _check(self, step: Step) -> str:
        assert step.check is not None
        result = step.check(self.context)
        if self._current_step is not None:
            self._current_step.check = result
        self._event("info" if result.passed else "warning", "check", step.name, result.message)
        if not result.passed:
            raise _StopRunError("aborted", f"{step.name} failed: {result.message}", False, "check")
        return "passed"

    def _wait(self, step: Step) -> str:
        start = self.time_s
        previous = self._last_values.copy()
        while self.time_s - start < step.planned_duration_s:
            self._tick(control=True)
            if _crossed(step.end_on, previous, self._last_values, self._column) is not None:
                return "completed"
            previous = self._last_values.copy()
        raise _StopRunError(
            "aborted", f"{step.name}: the condition was not met in time", False, "timeout"
        )

    # --- the tick -----------------------------------------------------------------------------

    def _tick(self, control: bool) -> None:
        self._poll_requests()
        if self._lateness is None:
            block = self.io.read_block()
        else:  # paced: how long the FIFO went unread between two reads
            started_s = time.perf_counter()
            if self._last_read_end_s is not None:
                self._longest_read_gap_s = max(
                    self._longest_read_gap_s, started_s - self._last_read_end_s
                )
            block = self.io.read_block()
            self._last_read_end_s = time.perf_counter()
        values = block.values
        self._scans = block.first_scan + values.shape[0]
        self._backlog_s = block.backlog_scans / self._scan_rate_hz
        self._ticks += 1
        t_s = self.time_s
        try:
            self._tick_on(block, t_s, control)
        except BaseException:
            # The block that tripped is the log's evidence of why, and every later
            # sample is placed by its count: it is kept whatever ended the tick. It
            # is only gathered here; the hand-off waits until the stand is safe.
            try:
                self._gather_tick(t_s, block)
            except Exception as exc:
                self._not_recorded("the last tick's block", exc)
            raise
        self._gather_tick(t_s, block)
        if len(self._control_rows) >= HANDOFF_TICKS:
            self._handoff()

    def _tick_on(self, block: AnalogBlock, t_s: float, control: bool) -> None:
        """The tick's work on a block read: limits, safety, control, outputs, the watchdog."""
        values = block.values
        n_analog = values.shape[1]
        low, high = self._extremes
        self._railed_now = block.saturated
        low[:n_analog] = values.min(axis=0)
        high[:n_analog] = values.max(axis=0)
        self._last_values[:n_analog] = values[-1]
        cycled = self._motor.enabled or self._drive_idle_watch
        if self._ticks % self._can_every == 0 and cycled:
            self._drive_watched = False  # a CAN cycle that fails leaves the drive unread
            try:
                self._read_drive()
            except BaseException:
                # the tick's row is the log's evidence: its derived values from its own scan
                with contextlib.suppress(Exception):
                    self._derived_values()
                raise
        # a drive stopping by itself is read by the procedure watching it, not by the tick
        self._drive_watched = cycled or self._watching_stop
        self._derived_values()
        low[n_analog:] = self._last_values[n_analog:]
        high[n_analog:] = self._last_values[n_analog:]
        self._update_step_stats(low, high)
        self._safety(t_s, low, high, block)
        if control and self.machine.state in (RunState.RUNNING, RunState.HOLDING, RunState.SAFING):
            self._control(t_s)
        if self._motor.enabled and self._ticks % self._can_every == 0:
            self.io.drive.send(self._motor.target)
        if self._pulse_period_s is not None:
            self._pulse_watchdog_relay(self._pulse_period_s)
        if self._lateness is not None:
            self._lateness.tick_done(t_s)

    def _read_drive(self) -> None:
        """One CAN cycle's reading; a fault, or leaving OPERATION ENABLED unasked, trips."""
        self._drive = self.io.drive.sync()
        self._drive_values()
        self._log_emergencies()
        if self._drive.fault:
            raise DeviceFaultError(
                "drive", f"drive in fault, error code 0x{self._drive.error_code:04X}"
            )
        if (
            self._motor.enabled
            and self._drive.state != "OPERATION ENABLED"
            and not self._drive_stopping
        ):
            raise DeviceFaultError(
                "drive", f"drive left OPERATION ENABLED by itself: now {self._drive.state}"
            )

    def _pulse_watchdog_relay(self, period_s: float) -> None:
        """Change the relay's line once a pulse period has passed on the stand's clock.

        By the clock, not by ticks: a loop that runs late but still runs keeps
        the relay closed (the lateness watchdog deals with it); one that stops
        lets it drop out.
        """
        now_s = self.stand_time_s
        if now_s - self._last_pulse_s >= period_s - CLOCK_TOLERANCE_S:
            self._pulse_high = not self._pulse_high
            self.io.set_lines(controller_ok=self._pulse_high)
            self._last_pulse_s = now_s

    def _log_emergencies(self) -> None:
        """Each emergency message the drive sent, as a warning event (a reset as info)."""
        for text in self.io.drive.take_emergencies():
            severity = "info" if text.startswith("EMCY 0x0000") else "warning"
            self._event(severity, "emcy", "drive", text)

    def _derived_values(self) -> None:
        named = dict(zip(self.signals, self._last_values.tolist(), strict=True))
        offset = len(self.analog_names) + len(self.drive_names)
        for index, signal in enumerate(self.derived):
            self._last_values[offset + index] = signal.compute(named)

    def _drive_values(self) -> None:
        reading = self._drive
        by_object = {
            "position_actual": reading.screw_angle_rev,
            "velocity_actual": reading.screw_speed_rev_s,
            "torque_actual": reading.motor_torque_nm,
            "current_actual": reading.current_a,
        }
        offset = len(self.analog_names)
        for index, name in enumerate(self.drive_names):
            channel = self.stand.drive_channels[name]
            self._last_values[offset + index] = by_object[channel.object]

    def _update_step_stats(self, low: np.ndarray, high: np.ndarray) -> None:
        record = self._current_step
        if record is None:
            return
        if record.minimum.size == 0:
            record.minimum, record.maximum = low.copy(), high.copy()
            record.first = self._last_values.copy()
            record.settled = self._last_values.copy()
        else:
            np.minimum(record.minimum, low, out=record.minimum)
            np.maximum(record.maximum, high, out=record.maximum)
            record.settled += self._settling * (self._last_values - record.settled)
        record.last = self._last_values.copy()
        state = self._cycle_state
        if state is not None and self.machine.state is not RunState.HOLDING:
            self._track_cycle(state, low, high)  # a held step is not cycling: its clock stops

    def _track_cycle(self, state: dict[str, Any], low: np.ndarray, high: np.ndarray) -> None:
        if self.time_s < state["start"]:
            return  # the step's lead-in, before its first cycle
        column = self._column[state["channel"]]
        index = int((self.time_s - state["start"]) // state["period"])
        if index != state["index"]:
            if math.isfinite(state["peak"]):
                state["rows"].append((state["index"], self.time_s, state["peak"], state["valley"]))
            state["index"], state["peak"], state["valley"] = index, -math.inf, math.inf
        state["peak"] = max(state["peak"], float(high[column]))
        state["valley"] = min(state["valley"], float(low[column]))

    def _flush_cycles(self) -> None:
        state = self._cycle_state
        self._cycle_state = None
        if state is None or self.cycle_sink is None or not state["rows"]:
            return
        rows = np.array(state["rows"])
        channel = state["channel"]
        units = self._units(channel)
        try:
            self.cycle_sink.cycles(
                state["name"],
                rows[:, 0].astype(int),
                rows[:, 1],
                rows[:, 2],
                rows[:, 3],
                units=units,
                channel=channel,
            )
        except Exception as exc:  # a failed log must never keep the stand from its safe state
            self._not_recorded("cycles", exc)

    # --- safety in the tick -------------------------------------------------------------------

    def _safety(self, t_s: float, low: np.ndarray, high: np.ndarray, block: AnalogBlock) -> None:
        if self.machine.state is RunState.SAFING:
            if self._unloading:
                self._safety_while_unloading(t_s, low, high, block)
            return
        trips = self._stand_limits.check(low, high, t_s) + self._step_limits.check(low, high, t_s)
        inputs = self.io.read_interlocks()
        running = self.machine.state in (RunState.RUNNING, RunState.HOLDING)
        if running:
            trips += _chain_trips(inputs, t_s)
            if t_s >= self._next_poll_s:
                self._next_poll_s = t_s + self.stand.safety.conditioner_poll_period_s
                trips += [
                    Trip(
                        t_s, "device", name, "interlock", f"{name} does not answer (serial silent)"
                    )
                    for name in self.io.conditioners.poll()
                ]
        if block.saturated.any():
            trips += self._saturation_trips(block.saturated, t_s)
        watchdog = self._watchdog.tick(block.backlog_scans / self._scan_rate_hz, self._dt_s, t_s)
        if watchdog is not None:
            trips.append(watchdog)
        trips += self._pending_trips
        self._pending_trips = []
        if not trips:
            return
        cause, action = self._log_findings(trips, self._railed(block))
        if action == "indicate":
            return
        if action == "hold":
            self._hold_reason = cause.message
            return
        raise _StopRunError("tripped", cause.message, action == "interlock", "logged")

    def _safety_while_unloading(
        self, t_s: float, low: np.ndarray, high: np.ndarray, block: AnalogBlock
    ) -> None:
        """A controlled unload still answers to the stand's limits and the safety chain.

        Each new finding is logged; one whose action is an interlock (the
        chain opening, a sensor at its rail, the load past its interlock
        limit, a loop that no longer follows) ends the unload, so the valve
        is nulled and the pump unloaded at once.
        """
        trips = self._stand_limits.check(low, high, t_s)
        chain = _chain_trips(self.io.read_interlocks(), t_s)
        trips += [t for t in chain if t.kind != "pressure" or self._unloading_under_pressure]
        if block.saturated.any():
            trips += self._saturation_trips(block.saturated, t_s)
        trips += self._pending_trips
        self._pending_trips = []
        railed = self._railed(block)
        new = [trip for trip in trips if trip.message not in self._unload_findings]
        self._unload_findings.update(trip.message for trip in new)
        if new:
            self._log_findings(new, railed, "during the unload: ")
        if any(trip.action == "interlock" for trip in trips):
            cause = _cause_of(trips, railed)
            raise _UnloadInterlockError(f"interlock during the unload: {cause.message}")

    def _railed(self, block: AnalogBlock) -> set[str]:
        """The channels this block read at the end of their input range."""
        return {self.analog_names[column] for column in np.flatnonzero(block.saturated)}

    def _log_findings(
        self, trips: list[Trip], railed: set[str], prefix: str = ""
    ) -> tuple[Trip, Action]:
        """Log a tick's findings, the cause first; the cause and the strongest action.

        The cause is logged as a trip unless nothing stronger than `indicate`
        is to be done. A limit crossed by a reading at the rail is logged as a
        warning that says so, unless nothing else can name the cause.
        """
        action = max(trips, key=lambda trip: ACTION_RANK[trip.action]).action
        cause = _cause_of(trips, railed)
        for trip in [cause, *(trip for trip in trips if trip is not cause)]:
            at_rail = trip.kind == "limit" and trip.source in railed
            if trip is cause:
                severity = "warning" if action == "indicate" else "trip"
            else:
                severity = "warning" if at_rail or trip.action == "indicate" else "trip"
            message = f"{prefix}{trip.message} {_AT_RAIL}" if at_rail else prefix + trip.message
            self._event(severity, trip.kind, trip.source, message)
        return cause, action

    def _saturation_trips(self, saturated: np.ndarray, t_s: float) -> list[Trip]:
        trips = []
        for column in np.flatnonzero(saturated):
            if column in self._saturated_reported:
                continue
            self._saturated_reported.add(int(column))
            name = self.analog_names[column]
            trips.append(
                Trip(
                    t_s,
                    "sensor",
                    name,
                    self.stand.safety.saturation_action,
                    f"{name} reads at the end of its input range: open bridge, broken lead or"
                    " overload",
                )
            )
        return trips

    def _poll_requests(self) -> None:
        if self.machine.state is RunState.SAFING:
            return  # the run is already ending; a signal now changes nothing
        with self._lock:
            interrupts, terminate = self._interrupts, self._terminate
        if terminate:
            raise _StopRunError("aborted", terminate, False, "abort")
        if interrupts >= 2:
            raise _StopRunError("aborted", "interrupted twice (Ctrl-C)", False, "abort")
        if interrupts == 1 and not self._armed:
            # nothing is loaded yet, so there is nothing to hold: the pump is never started
            raise _StopRunError(
                "aborted", "interrupted (Ctrl-C) before the stand was armed", False, "abort"
            )
        if self.machine.state is not RunState.RUNNING or self._calls_beside or self._asking:
            return  # a hold asks the operator: not over a prompt, nor beside a call that asks
        if interrupts == 1:
            self._hold("held by Ctrl-C", scripted_resume=True)
        elif self._hold_reason is not None:
            reason, self._hold_reason = self._hold_reason, None
            self._hold(f"held on a limit ({reason})", scripted_resume=False)

    def _hold(self, why: str, scripted_resume: bool) -> None:
        """Freeze the commands and ask the operator whether to resume; keep ticking meanwhile.

        A limit hold is never resumed by `--yes`: a script that reaches a limit ends.
        """
        self.machine.fire("hold")
        self._hydraulic.frozen = True
        if self._motor.mode == "velocity":
            self._motor.target = 0.0  # a held motor stands still; position and torque keep theirs
        held_from_s = self.time_s
        self._event("warning", "hold", "operator", f"{why}: commands frozen")
        if not scripted_resume and self.options.yes:
            raise _StopRunError("aborted", f"{why}; a scripted run does not resume", False, "hold")
        if self._ask(f"{why}. Resume the run?", force_prompt=True):
            with self._lock:
                self._interrupts = 0
            self.machine.fire("resume")
            self._hydraulic.frozen = False
            self._pause_step_clock(self.time_s - held_from_s)
            self._event("info", "resume", "operator", "resumed")
        else:
            raise _StopRunError("aborted", f"aborted by the operator ({why})", False, "abort")

    def _pause_step_clock(self, held_s: float) -> None:
        """Take a hold out of the running step: its waveforms go on from where they froze.

        The step's own time, its commands' time and its cycle count all skip
        the `held_s` the run spent held, so a resumed ramp neither jumps to
        where it would have been nor ends early.
        """
        self._step_start_s += held_s
        self._hydraulic.started_s += held_s
        self._motor.started_s += held_s
        if self._cycle_state is not None:
            self._cycle_state["start"] += held_s

    # --- control ------------------------------------------------------------------------------

    def _controller(self, mode: str) -> Pidf:
        cylinder = self._hydraulic.cylinder or next(iter(self.stand.cylinders))
        key = (cylinder, mode)
        if key not in self._controllers:
            gains = getattr(self.stand.control[cylinder], mode)
            self._controllers[key] = Pidf(
                PidfGains(
                    gains.kp,
                    gains.ki,
                    gains.kd,
                    gains.kff,
                    gains.output_limit_a,
                    gains.rate_limit_a_per_s,
                ),
                self._dt_s,
            )
        return self._controllers[key]

    def _motion_compensation(self) -> MotionCompensation:
        """The fitted cylinder's force loop compensation for the motion the motor gives the nut."""
        cylinder_name = self._hydraulic.cylinder or next(iter(self.stand.cylinders))
        compensation = self._compensations.get(cylinder_name)
        if compensation is None:
            cylinder = self.stand.cylinders[cylinder_name]
            hydraulics = self.stand.hydraulics
            valve = hydraulics.servo_valve
            compensation = MotionCompensation(
                share=self.stand.control[cylinder_name].force.motion_compensation,
                cap_area_m2=cylinder.cap_area_m2,
                annulus_area_m2=cylinder.annulus_area_m2,
                rated_flow_m3_s=valve.rated_flow_m3_s,
                rated_drop_pa=valve.rated_pressure_drop_pa,
                rated_current_a=valve.rated_current_a,
                supply_pa=hydraulics.pump.relief_pressure_pa,
            )
            self._compensations[cylinder_name] = compensation
        return compensation

    def _feedback(self, mode: str) -> float:
        if mode == "force":
            return float(self._last_values[self._column[self.stand.feedback.force]] * self._to_n)
        return float(self._last_values[self._column[self.stand.feedback.displacement]] * self._to_m)

    def _imposed_nut_speed_m_s(self) -> float:
        """The speed at which the motor is moving the nut along the screw, for the compensation.

        It is the drive's measured speed, so the valve follows what the nut
        does, the drive's lag at a reversal included, and only while a motor
        command without a torque limit runs: the motor then imposes the
        motion. A torque-limited command lets the load move the nut, and
        compensating that motion would push the nut along it.
        """
        motor = self._motor
        command = motor.command
        if not (motor.enabled and self.plan.motor_coupled) or self.machine.state is RunState.SAFING:
            return 0.0
        if command is None or command.torque_limit_nm is not None or motor.mode == "torque":
            return 0.0
        speed_rad_s = self._drive.screw_speed_rev_s * 2 * math.pi
        return speed_rad_s * self._lead_per_rad_m if math.isfinite(speed_rad_s) else 0.0

    def _compensation_now(self, feedback: float) -> float:
        """This tick's motion compensation current for the force loop (0 in other modes).

        A late tick keeps the last on-time tick's: its force reading comes from
        the scan's backlog while the drive's speed is this instant's, and
        compensating a motion the stale reading has not seen yet makes the
        load overshoot; held, the late loop acts as an uncompensated one
        (decision 0024).
        """
        if self._hydraulic.mode != "force":
            self._compensation_a = 0.0
        # the safe state counts no late ticks; computed afresh there, it is 0
        elif not self._watchdog.late_in_a_row or self.machine.state is RunState.SAFING:
            self._compensation_a = self._motion_compensation().current_a(
                self._imposed_nut_speed_m_s(), feedback
            )
        return self._compensation_a

    def _control(self, t_s: float) -> None:
        hydraulic = self._hydraulic
        command = hydraulic.command
        if command is not None and not hydraulic.frozen:
            elapsed = t_s - hydraulic.started_s
            waveform = command.waveform
            hydraulic.setpoint = waveform.sample(elapsed) + hydraulic.origin
            previous = waveform.sample(elapsed - self._dt_s) + hydraulic.origin
            hydraulic.rate = (hydraulic.setpoint - previous) / self._dt_s if elapsed > 0 else 0.0
        elif hydraulic.frozen or command is None:
            hydraulic.rate = 0.0
        if hydraulic.cylinder is not None:
            controller = self._controller(hydraulic.mode)
            feedback = self._feedback(hydraulic.mode)
            compensation_a = self._compensation_now(feedback)
            self._valve_current_a = controller.update(
                hydraulic.setpoint, feedback, hydraulic.rate, compensation_a
            )
            self.io.set_valve_current(self._valve_current_a)
            if self.machine.state is not RunState.SAFING or self._unloading:
                self._watch_errors(hydraulic.setpoint - feedback, t_s)
                self._watch_load_cells(t_s)
        motor = self._motor
        if motor.command is not None and not hydraulic.frozen:
            elapsed = t_s - motor.started_s
            value = motor.command.waveform.sample(elapsed)
            motor.target = motor.origin_rad + value if motor.mode == "position" else value
        if motor.enabled and self.machine.state is not RunState.SAFING:
            trip = None
            if motor.mode == "position":
                actual = self._drive.screw_angle_rev * 2 * math.pi
                trip = self._motor_error.update(motor.target - actual, t_s, 1 / (2 * math.pi))
            elif motor.mode == "velocity":
                actual = self._drive.screw_speed_rev_s * 2 * math.pi
                trip = self._motor_speed_error.update(motor.target - actual, t_s, 1 / (2 * math.pi))
            if trip is None:
                fraction = abs(self._drive.motor_torque_nm) / self._torque_limit_nm
                trip = self._stall.update(fraction, t_s, scale=100.0)
                if trip is not None and self._motor_may_yield:
                    measured = trip.message.split(": ", 1)[0]
                    trip = replace(
                        trip,
                        message=f"{measured}: the load is back-driving the screw past the"
                        f" {self._torque_limit_nm:.4g} N*m the plan limits the motor to",
                    )
            if trip is not None:
                self._pending_trips.append(trip)

    def _watch_errors(self, error: float, t_s: float) -> None:
        """The hydraulic loop's error detector (its units for the message)."""
        if self._hydraulic.mode == "force":
            trip = self._force_error.update(error, t_s, 1 / self._to_n)
        else:
            trip = self._displacement_error.update(error, t_s, 1 / self._to_m)
        if trip is not None:
            self._pending_trips.append(trip)

    def _watch_load_cells(self, t_s: float) -> None:
        """The two load cells in series must read the same load; not while a shunt is in.

        A shunt check made inline ticks without control, so this is not
        called then; one on its own thread (a paced stand) is a live worker.
        """
        watch = self._load_cell_error
        if watch is None:
            return
        if self._shunted():
            watch.reset()
            return
        values, column, feedback = self._last_values, self._column, self.stand.feedback
        rod_n = float(values[column[feedback.force]]) * self._to_n
        bearing_n = float(values[column[feedback.bearing_load]]) * self._bearing_to_n
        trip = watch.update(rod_n - bearing_n, t_s, self._to_lbf)
        if trip is not None:
            self._pending_trips.append(trip)

    # --- hand-off to recorder and view --------------------------------------------------------

    def _gather_tick(self, t_s: float, block: Any) -> None:
        """The tick's block and its control, drive and health rows, kept for the next hand-off."""
        self._analog_values.append(block.values)
        self._analog_raw.append(block.raw)
        hydraulic, motor = self._hydraulic, self._motor
        force_units = self._to_n
        disp_units = self._to_m
        drive = self._drive
        load_torque = float(self._last_values[self._column[self.stand.feedback.load_torque]])
        row = np.array(
            [
                hydraulic.setpoint / force_units if hydraulic.mode == "force" else math.nan,
                self._feedback("force") / force_units,
                hydraulic.setpoint / disp_units if hydraulic.mode == "displacement" else math.nan,
                self._feedback("displacement") / disp_units,
                self._valve_current_a * 1e3,
                motor.target / (2 * math.pi) if motor.mode == "velocity" else math.nan,
                motor.target / (2 * math.pi) if motor.mode == "position" else math.nan,
                motor.target if motor.mode == "torque" else math.nan,
                *(
                    (drive.current_a, drive.motor_speed_rad_s, drive.armature_voltage_v)
                    if self._drive_watched
                    else (math.nan, math.nan, math.nan)
                ),
                load_torque * self._load_torque_to_nm,
                -1.0 if self._current_step is None else float(self._current_step.index),
                float(_STATE_CODE[self.machine.state]),
                float(self._watchdog.worst_backlog_s * 1e3),
                float(self._last_values[self._column[SPHERICAL_BEARING]]),
            ]
        )
        self._control_rows.append(row)
        if self.monitor is not None:
            self._health_inputs.append(
                (
                    t_s,
                    drive.current_a,
                    drive.motor_speed_rad_s,
                    drive.armature_voltage_v,
                    load_torque * self._load_torque_to_nm,
                )
                if self._motor.enabled
                else None
            )
        if self._ticks % self._can_every == 0:
            offset = len(self.analog_names)
            # a drive no longer read (disabled at the end) is not known: NaN, not its last value
            self._drive_rows.append(
                self._last_values[offset : offset + len(self.drive_names)].copy()
                if self._drive_watched
                else np.full(len(self.drive_names), np.nan)
            )

    def _handoff(self, force: bool = False) -> None:
        """Every gathered block to every sink; then the first essential sink's failure, if any.

        Each group's rows are taken before any sink sees them, so a failure
        neither hands a block over twice nor keeps the other groups back.
        """
        if not self._control_rows and not force:
            return
        if self.monitor is not None and self._health_inputs:
            self._health_rows.append(self._assess_health(self.monitor))
        blocks: list[tuple[str, np.ndarray, np.ndarray | None]] = []
        if self._analog_values:
            blocks.append(("analog", np.vstack(self._analog_values), np.vstack(self._analog_raw)))
            self._analog_values.clear()
            self._analog_raw.clear()
        for group, rows in (
            ("control", self._control_rows),
            ("drive", self._drive_rows),
            ("health", self._health_rows),
        ):
            if rows:
                blocks.append((group, np.vstack(rows), None))
                rows.clear()
        ending: _StopRunError | None = None
        for group, values, raw in blocks:
            for sink in list(self.sinks):
                failure = self._append_to(sink, group, values, raw)
                ending = ending or failure
        if ending is not None:
            raise ending

    def _append_to(
        self, sink: Sink, group: str, values: np.ndarray, raw: np.ndarray | None = None
    ) -> _StopRunError | None:
        """Hand a block to one sink; what its failure means for the run, if it failed.

        The live view (not essential) is dropped. The log ends the run, which
        is unloaded under control since the loop itself is sound; a log that
        can take nothing more is let go, one short of room keeps the ending.
        Once the stand is being made safe, nothing ends the procedure: the
        failure is only noted.
        """
        try:
            sink.append(group, values, raw)
        except Exception as exc:
            if not getattr(sink, "essential", True):
                self.sinks.remove(sink)
                self._event(
                    "warning",
                    "live-view",
                    "runner",
                    f"the live view stopped ({type(exc).__name__}: {exc}); the log has the"
                    " whole run",
                )
                return None
            if getattr(sink, "failed", True):
                self.sinks.remove(sink)
            if self.machine.state in (RunState.SAFING, RunState.SAFE, RunState.TRIPPED):
                self._event("error", "recording", "runner", f"the log cannot go on: {exc}")
                return None
            ending = _StopRunError("aborted", f"the log cannot go on: {exc}", False, "recording")
            ending.__cause__ = exc
            return ending
        return None

    def _assess_health(self, monitor: Monitor) -> np.ndarray:
        """Run the monitor over the ticks gathered since the last hand-off, one row per tick.

        Ticks with the drive off get rows of NaN; each stretch with it on goes
        to the monitor as one block (it restarts after a gap).
        """
        inputs, self._health_inputs = self._health_inputs, []
        columns = len(monitor.units())
        rows = np.full((len(inputs), columns), np.nan)
        start = 0
        while start < len(inputs):
            if inputs[start] is None:
                start += 1
                continue
            stop = start
            while stop < len(inputs) and inputs[stop] is not None:
                stop += 1
            stretch = np.array(inputs[start:stop], dtype=float)
            block, events = monitor.update_block(
                float(stretch[0, 0]), stretch[:, 1], stretch[:, 2], stretch[:, 3], stretch[:, 4]
            )
            rows[start:stop] = block
            for event_t, severity, kind, message in events:
                self._event(severity, kind, "health", message, event_t)
            start = stop
        return rows

    def _event(
        self, severity: str, kind: str, source: str, message: str, t_s: float | None = None
    ) -> None:
        event = Event(self.stand_time_s if t_s is None else t_s, severity, kind, source, message)
        self.events.append(event)
        self._tell_sinks(
            "event", lambda sink: sink.event(event.t_s, severity, kind, source, message)
        )

    def _tell_sinks(self, what: str, call: Callable[[Sink], None]) -> None:
        """Pass an event or a step boundary to each sink; one that fails is noted, not raised.

        A failed log must never keep the stand from its safe state; the samples
        that can no longer be handed over end the run (in the tick's hand-off).
        """
        for sink in self.sinks:
            try:
                call(sink)
            except Exception as exc:
                self._not_recorded(what, exc)

    def _not_recorded(self, what: str, exc: Exception) -> None:
        """Note in the run's own events (not the failed sink) what could not be recorded."""
        self.events.append(
            Event(self.stand_time_s, "error", "recording", "runner", f"{what} not recorded: {exc}")
        )

    def _units(self, signal: str) -> str:
        if signal in self.stand.channels:
            return self.stand.channels[signal].units
        if signal in self.stand.drive_channels:
            return self.stand.drive_channels[signal].units
        return next(d.units for d in self.derived if d.name == signal)

    def _detector(self, limit: Any) -> Detector:
        return Detector(
            limit.name,
            limit.channel,
            self._column[limit.channel],
            limit.low,
            limit.high,
            limit.action,
            self._units(limit.channel),
        )

    def _step_detector(self, limit: Any) -> Detector:
        return self._detector(limit)

    # --- operator prompts, off the tick -------------------------------------------------------

    def _ask(self, prompt: str, force_prompt: bool = False) -> bool:
        """Ask the operator yes or no while the loop keeps ticking (commands held).

        `--yes` answers gates; a hold always asks (`force_prompt`).
        """
        if self.options.yes and not force_prompt:
            return True
        return bool(self._ask_operator(lambda: self.io.operator.confirm(prompt), force_prompt))

    def _decide(self, prompt: str) -> str:
        """A gate's answer: "go", "decline", or "end" (the plan ends here); `--yes` goes on."""
        if self.options.yes:
            return "go"
        return str(self._ask_operator(lambda: self.io.operator.decide(prompt), False) or "decline")

    def _ask_operator(self, question: Callable[[], Any], force_prompt: bool) -> Any:
        """Put a question to the operator on its own thread; the loop ticks until it is answered."""
        if not force_prompt:
            self._poll_requests()  # a hold already due is held (and asked about) first
        answered = threading.Event()
        result: list[Any] = []
        failure: list[Exception] = []

        def ask() -> None:
            try:
                result.append(question())
            except Exception as exc:  # raised on the loop's thread: not an operator's no
                failure.append(exc)
            answered.set()

        with self._lock:
            interrupts_before = self._interrupts
        threading.Thread(target=ask, name="rig-operator-prompt", daemon=True).start()
        self.io.pace_realtime(True)
        self._asking = True
        try:
            while not answered.is_set():
                with self._lock:
                    cut_short = self._terminate is not None or self._interrupts > interrupts_before
                if cut_short or (not force_prompt and self._hold_reason is not None):
                    self._end_unanswered(interrupts_before)
                self._tick(control=True)
        finally:
            self._asking = False
            self.io.pace_realtime(False)
        if failure:
            raise failure[0]
        if self.progress is not None and self._current_step is not None:
            self.progress(self.time_s, self._current_step.name)  # a display that stepped aside
        return result[0] if result else None

    def _end_unanswered(self, interrupts_before: int) -> None:
        """A prompt cut short: by a signal, a Ctrl-C, or a hold limit met while a gate asks.

        The question is left unanswered rather than taken as a no, so the log
        says what ended the run; nothing else may read the terminal after it
        (the prompt's reader may still be waiting on it).
        """
        with self._lock:
            terminate, interrupts = self._terminate, self._interrupts
        if terminate is not None:
            raise _StopRunError(
                "aborted", f"{terminate} while the operator was asked", False, "abort"
            )
        if interrupts >= 2:
            raise _StopRunError("aborted", "interrupted twice (Ctrl-C)", False, "abort")
        if interrupts > interrupts_before:
            raise _StopRunError(
                "aborted", "interrupted (Ctrl-C) while the operator was asked", False, "abort"
            )
        raise _StopRunError(
            "aborted",
            f"held on a limit ({self._hold_reason}) while the operator was asked",
            False,
            "hold",
        )

    # --- the safe state -----------------------------------------------------------------------

    def _make_safe(
        self,
        cause: str,
        interlock: bool,
        tripped: bool,
        lost_device: str | None = None,
        lost_silent: bool = False,
    ) -> None:
        """Bring the stand to its safe state within the configured time and log how long it took.

        Each stage is attempted on its own, so one that fails (a drive that no
        longer answers, a scan that cannot be read) does not skip the others;
        the closing `safe` event lists what was done and what could not be
        confirmed. The outputs are set directly once more at the end, whatever
        happened. `lost_device` names a device whose failure ended the run;
        `lost_silent` says it stopped answering (rather than reporting a fault).
        """
        start = self.stand_time_s
        self._drive_idle_watch = False
        if self.machine.can("safe"):
            self.machine.fire("safe")
        done: list[str] = []
        unconfirmed: list[str] = []
        try:
            self._event("info", "safing", "runner", f"making the stand safe: {cause}")
            if lost_device == "drive":
                self._drive_stops_itself = self._motor.enabled and not lost_silent
                self._motor.enabled = False  # the tick stops cycling a drive that failed
                self._drive_lost = True
            if not self._acquiring:
                self._blind = True  # the run ended before its scan started: nothing to watch
            elif lost_device == "daq":
                self._go_blind(f"the scan failed ({cause})")
            # a stand never armed has carried no load: nothing to unload
            loaded = self._armed and self._hydraulic.cylinder is not None
            if not interlock and loaded and not self._blind:
                self._stage("controlled unload", self._unload_under_control, done, unconfirmed)
            # valve to null and pump unloaded: after a controlled unload, or at once on an
            # interlock, a stuck valve or a lost loop, whatever the drive does next
            self._stage("valve null", self._valve_null, done, unconfirmed)

            def unload_pump() -> None:
                self.io.set_lines(unload_valve=False, pump_run=False, beacon=tripped)

            unloaded = self._stage("pump unloaded", unload_pump, done, unconfirmed)
            # at once, not after the vent wait: the supply cannot vent with the pump loaded
            if not unloaded and self._stage(
                "pump unloaded at the second try", unload_pump, done, unconfirmed
            ):
                unconfirmed.pop()
            if unconfirmed and unconfirmed[-1].startswith("pump unloaded") and self._pulse_period_s:
                # the relay in series with the pump's coils drops once the loop stops pulsing it
                self._pulse_period_s = None
                self._event(
                    "error",
                    "safing",
                    "runner",
                    "controller_ok no longer pulsed: its watchdog relay drops the pump and the"
                    " unload valve",
                )
            self._stage("drive disabled", self._stop_drive, done, unconfirmed)
            self._stage("supply vented", self._wait_vented, done, unconfirmed)
        except Exception as exc:
            unconfirmed.append(f"the safe-state procedure itself ({exc})")
        finally:
            self._direct_safe_actions(beacon=tripped)
        try:
            self._log_emergencies()  # those the drive sent while it was stopped and disabled
        except Exception as exc:
            unconfirmed.append(f"the drive's emergency messages ({exc})")
        self._safe_time_s = self.stand_time_s - start
        self._safe_confirmed = not unconfirmed
        if self.machine.can("tripped") and tripped:
            self.machine.fire("tripped")
        elif self.machine.can("done"):
            self.machine.fire("done")
        after = f"{self._safe_time_s * 1e3:.0f} ms after the cause"
        if unconfirmed:
            self._event(
                "warning",
                "safe",
                "runner",
                f"stand commanded safe {after} ({', '.join(done) or 'direct actions only'});"
                f" not confirmed: {'; '.join(unconfirmed)}",
            )
        else:
            self._event("info", "safe", "runner", f"stand safe {after} ({', '.join(done)})")

    def _stage(
        self, name: str, action: Callable[[], None], done: list[str], unconfirmed: list[str]
    ) -> bool:
        """One stage of the safe-state procedure: done (True), or logged and listed unconfirmed."""
        try:
            action()
        except Exception as exc:
            self._event("error", "safing", "runner", f"not confirmed, {name}: {exc}")
            unconfirmed.append(f"{name} ({exc})")
            return False
        done.append(name)
        return True

    def _safing_tick(self, control: bool) -> None:
        """A tick of the safe-state procedure; if the tick itself fails, wait without it.

        Without a readable scan the procedure still commands the outputs, and
        waits by the transport's clock, watching the interlock lines.
        """
        if not self._blind:
            try:
                self._tick(control=control)
                return
            except _UnloadInterlockError:
                raise
            except Exception as exc:
                self._go_blind(f"a tick failed while safing ({exc})")
        self._unscanned_s += self.io.wait_s(self._dt_s)

    def _go_blind(self, why: str) -> None:
        """Stop ticking: null the valve and unload the pump now, and say so in the log."""
        self._blind = True
        self._event(
            "error",
            "safing",
            "runner",
            f"{why}: valve to null and pump unloaded at once; waiting on the interlock lines",
        )
        self._valve_current_a = 0.0
        for output, write in (
            ("valve to null", lambda: self.io.set_valve_current(0.0)),
            ("pump unloaded", lambda: self.io.set_lines(unload_valve=False, pump_run=False)),
        ):
            try:
                write()
            except Exception as exc:  # the procedure's direct actions try once more at its end
                self._event("error", "safing", "runner", f"not confirmed, {output}: {exc}")

    def _within_safe_state_time(self) -> Iterator[int]:
        """0, 1, 2, … until the safe-state time has passed on the stand's clock.

        The stand's clock, not a count of ticks: a wait without the scan may
        take longer than asked. Twice the count the time allows is the limit
        whatever the clock says, so that no stage waits for ever.
        """
        timeout_s = self.stand.safety.safe_state_timeout_s
        deadline_s = self.stand_time_s + timeout_s
        for count in range(2 * round(timeout_s / self._dt_s)):
            if self.stand_time_s >= deadline_s - CLOCK_TOLERANCE_S:
                return
            yield count

    def _shunted(self) -> bool:
        """Whether a shunt check on a thread of its own may still have a bridge shunted.

        Finished checks are forgotten, so the paced tick asks only the live ones.
        """
        self._shunt_checks = [worker for worker in self._shunt_checks if worker.is_alive()]
        return bool(self._shunt_checks)

    def _hold_for_shunt_checks(self) -> None:
        """Hold the load, watched as the unload is, while an interrupted shunt check unwinds.

        It switches its shunt off as it unwinds: the unload must not steer on a
        shunted bridge. At most `CALL_UNWIND_S`, and said in the log.
        """
        held_ticks = 0
        for _ in range(round(CALL_UNWIND_S / self._dt_s)):
            if not self._shunted():
                break
            self._safing_tick(control=True)
            held_ticks += 1
        if held_ticks:
            still_shunted = self._shunted()
            self._note_shunt_wait(held_ticks, still_shunted)

    def _note_shunt_wait(self, held_ticks: int, still_shunted: bool) -> None:
        """Say how long the unload held the load for an interrupted shunt check."""
        waited_ms = held_ticks * self._dt_s * 1e3
        if still_shunted:
            self._event(
                "warning",
                "safing",
                "runner",
                f"the unload waited {waited_ms:.0f} ms for an interrupted shunt check to switch"
                " its shunt off, and goes on without: that bridge's reading may be shunted",
            )
        else:
            self._event(
                "info",
                "safing",
                "runner",
                f"the unload waited {waited_ms:.0f} ms for an interrupted shunt check to switch"
                " its shunt off",
            )

    def _unload_under_control(self) -> None:
        """Ramp the load to zero at the bounded unload rate under force control."""
        hydraulic = self._hydraulic
        feedback = self._feedback("force")
        if hydraulic.mode != "force":
            self._controller("force").transfer(self._valve_current_a, feedback, feedback)
            hydraulic.mode = "force"
            hydraulic.setpoint = feedback
        hydraulic.command, hydraulic.frozen = None, True
        limiter = RateLimiter(hydraulic.setpoint, self.stand.safety.unload_rate_n_per_s, self._dt_s)
        band = UNLOADED_FRACTION * self.stand.frame.transient_rating_n
        self._motor.command = None
        if self._motor.enabled and self._motor.mode == "velocity":
            self._motor.target = 0.0
        self._force_error.reset()
        self._unloading_under_pressure = self.io.read_interlocks().pressure_ok
        try:
            self._unloading = True
            self._hold_for_shunt_checks()
            for _ in self._within_safe_state_time():
                hydraulic.setpoint = limiter.toward(0.0)
                self._safing_tick(control=True)
                if self._blind:
                    raise _SafingError("the scan was lost during the unload")
                if limiter.reached(0.0) and abs(self._feedback("force")) < band:
                    return
        finally:
            self._unloading = False
        raise _SafingError(
            f"the load was still {self._feedback('force') / self._to_n:.0f} lbf"
            f" after {self.stand.safety.safe_state_timeout_s:g} s"
        )

    def _stop_drive(self) -> None:
        """Quick stop, wait for the screw to stop, disable.

        A drive whose failure ended the run is only told to disable, unless
        it was enabled and still answers: one that faulted, or left
        OPERATION ENABLED by itself, stops the motor by its own fault
        reaction or quick stop, and the procedure watches that end (within
        the safe-state time) before it disables the drive.
        """
        if self._drive_lost:
            if self._drive_stops_itself:

                def watched_then_let_off() -> None:
                    self._watch_drive_stop()
                    self._let_off_held_load()  # a drive that holds its own stop at rest

                self._disabled_after(watched_then_let_off)
            else:
                self.io.drive.disable()
            return
        if not self._motor.enabled:
            return
        self._drive_stopping = True

        def quick_stop() -> None:
            self.io.drive.quick_stop()
            for tick in self._within_safe_state_time():
                self._safing_tick(control=False)
                if self._blind:
                    self._read_stopping_drive()
                    self.io.drive.send(self._motor.target)
                # a motor already at rest is stopped once the drive shows it took the stop
                taken = (
                    self._drive.state != "OPERATION ENABLED"
                    or tick >= QUICK_STOP_SEEN_CYCLES * self._can_every
                )
                if abs(self._drive.screw_speed_rev_s) < STOPPED_SPEED_REV_S and taken:
                    self._let_off_held_load()
                    break

        try:
            self._disabled_after(quick_stop)
        finally:
            self._motor.enabled = False  # however it ended, the tick no longer cycles the drive

    def _let_off_held_load(self) -> None:
        """Ramp a load the stopped screw holds down through the motor's torque, then let go.

        A cylinder whose valve the procedure nulled keeps the load it had. A
        drive switched off then lets that load back-drive the screw, and the
        nut rings on the trapped oil through zero into the other direction
        (-20 kip after a 25 kip hold on the simulated stand). A drive that
        holds its quick stop (`quick_stop_end = "hold"`) is brought back to
        torque mode at the torque it holds, which falls to zero at the
        unload rate; the nut gives way as the oil relaxes (decision 0026).
        It needs only the drive and the clock: where the tick does not cycle
        the drive (no scan, or a drive that stopped by itself), it is cycled
        here, as the quick stop and the watch of a stopping drive cycle it.
        """
        if not self._quick_stop_holds or self._drive.state != "QUICK STOP ACTIVE":
            return  # a drive that switches itself off lets go by itself
        holding_nm = self._drive.motor_torque_nm * self.stand.gear.ratio
        load_n, read = self._held_load_n(holding_nm)
        if not math.isfinite(load_n) or load_n < LET_OFF_MIN_N:
            return
        source = f"as {self.stand.feedback.force} reads" if read else "at most, by the torque"
        # a half cosine, whose steepest rate is the unload rate: no kink to ring the nut at
        # its start or end
        ramp_s = max(LET_OFF_MIN_S, math.pi / 2 * load_n / self.stand.safety.unload_rate_n_per_s)
        self._event(
            "info",
            "safing",
            "drive",
            f"the stopped motor holds {holding_nm:.0f} N*m against the locked cylinder,"
            f" {load_n / LBF_N / 1000:.1f} kip {source}: letting it off through the motor's"
            f" torque over {ramp_s * 1e3:.0f} ms",
        )
        self._motor.mode, self._motor.target = "torque", holding_nm
        self.io.drive.resume("torque")
        watching = self._watching_stop
        self._watching_stop = True  # the tick's rows record the drive read here
        read_at_start_n = self._trusted_force_n()
        try:
            left_n = self._ramp_held_torque_down(holding_nm, ramp_s)
        finally:
            self._watching_stop = watching
        held_n = load_n if read_at_start_n is None else abs(read_at_start_n)
        self._check_load_left(held_n, left_n)

    def _ramp_held_torque_down(self, holding_nm: float, ramp_s: float) -> float | None:
        """The let-off's ramp, tick by tick; cut short if the drive leaves torque control.

        Until the drive has taken torque mode it may still show its held
        quick stop; after that, anything but OPERATION ENABLED (a fault, a
        quick stop of its own, silence) cuts the let-off short. The ramp is
        followed by `LOCKED_SETTLE_S` at zero torque; returns the mean force
        reading over it, or None where a reading in it was not to be trusted.
        """
        start_s = self.stand_time_s
        resumed = False
        elapsed_s = 0.0
        settling: list[float] = []
        trusted = True
        try:
            for tick in self._within_safe_state_time():
                elapsed_s = self.stand_time_s - start_s
                share = 0.5 * (1.0 + math.cos(math.pi * min(1.0, elapsed_s / ramp_s)))
                self._motor.target = holding_nm * share
                self._safing_tick(control=False)
                if (self._blind or not self._motor.enabled) and tick % self._can_every == 0:
                    self._read_stopping_drive()
                    self.io.drive.send(self._motor.target)
                state = self._drive.state
                resumed = resumed or state == "OPERATION ENABLED"
                if elapsed_s >= ramp_s and not resumed:
                    raise _LetOffError(
                        f"the drive stayed {state} through the let-off: it did not take torque"
                        " mode, and the load was not let off"
                    )
                if state != "OPERATION ENABLED" and (resumed or state != "QUICK STOP ACTIVE"):
                    raise _LetOffError(f"the drive is {state}")
                if elapsed_s >= ramp_s:
                    reading_n = self._trusted_force_n()
                    trusted = trusted and reading_n is not None
                    settling.append(reading_n if reading_n is not None else 0.0)
                    if elapsed_s >= ramp_s + LOCKED_SETTLE_S - CLOCK_TOLERANCE_S:
                        return sum(settling) / len(settling) if trusted else None
        except Exception as exc:
            why = exc if isinstance(exc, _LetOffError) else f"{exc}"
            raise _LetOffError(
                f"the let-off was cut short {elapsed_s * 1e3:.0f} ms into its"
                f" {ramp_s * 1e3:.0f} ms ({why}), with {abs(self._motor.target):.0f} N*m of the"
                " held load's torque not let off"
            ) from exc
        raise _LetOffError(
            f"the held load was not let off within {self.stand.safety.safe_state_timeout_s:g} s"
        )

    def _held_load_n(self, holding_nm: float) -> tuple[float, bool]:
        """The axial load a screw holding `holding_nm` at rest carries; whether it was read.

        At rest the screw's friction takes a share either way, so the torque
        only bounds the load: between what that torque would drive (F·L/(2π·η))
        and what back-drives against it (F·L·η′/(2π)). The force reading is
        used when it falls between the two; otherwise (no reading to trust, or
        one the torque cannot be holding) the upper bound, so the let-off is
        never hurried.
        """
        torque_nm = abs(holding_nm)
        lowest_n = torque_nm * self.stand.screw.efficiency_driving / self._lead_per_rad_m
        highest_n = torque_nm / (self._lead_per_rad_m * self.stand.screw.efficiency_backdriving)
        reading_n = self._trusted_force_n()
        if reading_n is not None and lowest_n <= abs(reading_n) <= highest_n:
            return abs(reading_n), True
        return highest_n, False

    def _trusted_force_n(self) -> float | None:
        """The force reading now, or None where it says nothing of the load now.

        None without a scan or a cylinder, behind a backlog (the reading is
        that old), when the channel is at its rail or has been this run, or
        when the other load cell in series does not bear it out (beyond the
        load-cell comparison's limit: one of them is stuck or broken).
        """
        if self._blind or self._hydraulic.cylinder is None or self._backlog_s > STALE_READING_S:
            return None
        column = self._column[self.stand.feedback.force]
        if column in self._saturated_reported or (
            column < self._railed_now.size and self._railed_now[column]
        ):
            return None
        reading_n = self._feedback("force")
        comparison = self.stand.safety.errors.load_cells
        if comparison is not None:
            bearing_column = self._column[self.stand.feedback.bearing_load]
            bearing_n = float(self._last_values[bearing_column]) * self._bearing_to_n
            railed = bearing_column in self._saturated_reported or (
                bearing_column < self._railed_now.size and self._railed_now[bearing_column]
            )
            if railed or abs(reading_n - bearing_n) > comparison.limit:
                return None
        return reading_n

    def _check_load_left(self, held_n: float, left_n: float | None) -> None:
        """Leave the drive stage unconfirmed when trusted readings show the load still there.

        A screw seized in its bearings holds the load itself, and the motor's
        torque never carried it: the cylinder keeps it locked, and whoever
        goes near the stand must know. `held_n` is the load read as the
        let-off began, or the torque's bound where there was no reading;
        `left_n` the mean reading over the settle after it (None: not known).
        """
        if left_n is not None and abs(left_n) >= max(LOCKED_MIN_N, LOCKED_SHARE * held_n):
            raise _LetOffError(
                f"{self.stand.feedback.force} still reads {left_n / LBF_N:.0f} lbf after the"
                " let-off: the screw holds it, not the motor (seized?), and the cylinder keeps"
                " it locked"
            )

    def _disabled_after(self, stop: Callable[[], None]) -> None:
        """`stop` the drive, then disable it, even when the stop could not be followed.

        A drive whose cyclic exchange broke cannot be watched to rest; its
        disable then goes over SDO (see the drive's `disable`). The stage is
        still left unconfirmed, saying so: the motor may have been coasting.
        """
        try:
            stop()
        except Exception as exc:
            cut_short = isinstance(exc, _LetOffError)
            try:
                self.io.drive.disable()
            except Exception as refused:
                raise _SafingError(f"{exc}; then the disable failed too: {refused}") from exc
            then = "disabled with it" if cut_short else "disabled without being seen to stop"
            raise _SafingError(f"{exc}; {then}") from exc
        self.io.drive.disable()

    def _watch_drive_stop(self) -> None:
        """Cycle a drive stopping by itself, the scan going on, until it has ended the stop.

        The driver is first asked for a quick stop, so that no cycle walks
        the drive back towards OPERATION ENABLED.
        """
        self.io.drive.quick_stop()
        self._watching_stop = True
        try:
            for tick in self._within_safe_state_time():
                self._safing_tick(control=False)
                if tick % self._can_every:
                    continue
                self._read_stopping_drive()
                self._log_emergencies()
                held = self._quick_stop_holds and self._drive.state == "QUICK STOP ACTIVE"
                if self._drive.state not in DRIVE_STOPPING_STATES or (
                    held and abs(self._drive.screw_speed_rev_s) < STOPPED_SPEED_REV_S
                ):
                    return
                self.io.drive.send(self._motor.target)
        finally:
            self._watching_stop = False
        raise _SafingError(
            f"the drive was still {self._drive.state}"
            f" after {self.stand.safety.safe_state_timeout_s:g} s"
        )

    def _read_stopping_drive(self) -> None:
        """A reading of a drive the procedure watches stop; the next tick's row records it."""
        self._drive = self.io.drive.sync()
        self._drive_values()

    def _wait_vented(self) -> None:
        """Wait until the pressure switch shows the supply vented, within the safe-state time."""
        for _ in self._within_safe_state_time():
            if not self.io.read_interlocks().pressure_ok:
                return
            self._safing_tick(control=False)
        raise _SafingError(
            f"the pressure switch still showed pressure after"
            f" {self.stand.safety.safe_state_timeout_s:g} s"
        )

    def _valve_null(self) -> None:
        self.io.set_valve_current(0.0)
        self._valve_current_a = 0.0
        self._safing_tick(control=False)

    def _direct_safe_actions(self, beacon: bool) -> None:
        """The last line: each action on its own, so one failing does not stop the others."""
        actions: list[tuple[str, Callable[[], None]]] = [
            ("valve null", lambda: self.io.set_valve_current(0.0)),
            (
                "pump unload",
                lambda: self.io.set_lines(unload_valve=False, pump_run=False, beacon=beacon),
            ),
            # last: a drive that stopped answering costs its timeout, and is asked once more
            ("drive disable", self.io.drive.disable),
        ]
        for name, action in actions:
            try:
                action()
            except Exception as exc:
                self._event("error", "safing", "runner", f"{name} failed: {exc}")
        self._motor.enabled = False


class _SafingError(RuntimeError):
    """A stage of the safe-state procedure that did not reach its end state in time."""


class _LetOffError(_SafingError):
    """The load the stopped screw held was not let off: cut short, or still there after."""


class _UnloadInterlockError(_SafingError):
    """An interlock during the controlled unload: the unload gives way to valve null."""


CONTROL_COLUMNS = (
    ("force_command", "lbf"),
    ("force_feedback", "lbf"),
    ("displacement_command", "in"),
    ("displacement_feedback", "in"),
    ("valve_command", "mA"),
    ("motor_speed_command", "rev/s"),
    ("motor_position_command", "rev"),
    ("motor_torque_command", "N*m"),
    ("motor_current", "A"),
    ("motor_speed", "rad/s"),
    ("motor_voltage", "V"),
    ("load_torque", "N*m"),
    ("step_index", ""),
    ("run_state", ""),
    ("worst_backlog", "ms"),
    ("spherical_bearing_load", "lbf"),
)
#: The derived signal every run carries: the spherical bearing's axial load, lbf.
SPHERICAL_BEARING = "spherical_bearing"

_STATE_CODE = {state: code for code, state in enumerate(RunState)}


def _idle_reading() -> DriveReading:
    return DriveReading("SWITCH ON DISABLED", False, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


#: Said of a limit crossed by a channel read at the end of its input range.
_AT_RAIL = "(the input is at the end of its range: the rail, not a measured load)"


def _cause_of(trips: list[Trip], railed: set[str]) -> Trip:
    """The finding that names why the run stops: the strongest, and the sensor's among equals.

    A channel read at the end of its input range also crosses every limit set
    on it. Those limits are not the cause, whatever their action, while any
    other finding (the sensor's own, in this tick or before) can be.
    """
    candidates = [
        trip for trip in trips if not (trip.kind == "limit" and trip.source in railed)
    ] or trips
    return max(candidates, key=lambda trip: (ACTION_RANK[trip.action], trip.kind == "sensor"))


def _chain_trips(inputs: InterlockInputs, t_s: float) -> list[Trip]:
    trips = []
    if not inputs.estop_closed:
        trips.append(Trip(t_s, "estop", "safety chain", "interlock", "e-stop chain opened"))
    if not inputs.gate_closed:
        trips.append(Trip(t_s, "gate", "safety chain", "interlock", "fence gate opened"))
    if not inputs.pressure_ok:
        trips.append(Trip(t_s, "pressure", "pressure switch", "interlock", "supply pressure lost"))
    return trips


def _crossed(
    crossings: Sequence[LevelCrossing],
    previous: np.ndarray,
    current: np.ndarray,
    column: dict[str, int],
) -> LevelCrossing | None:
    for crossing in crossings:
        index = column[crossing.channel]
        before, after = previous[index] - crossing.level, current[index] - crossing.level
        rising = before < 0 <= after
        falling = before > 0 >= after
        if (
            (crossing.direction == "rising" and rising)
            or (crossing.direction == "falling" and falling)
            or (crossing.direction == "either" and (rising or falling))
        ):
            return crossing
    return None
