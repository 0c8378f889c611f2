"""A run from request to results: parameters, plan, checks, stand, log, runner, analysis.

The command line stays thin; this module does the work in the order that
keeps the rules: everything that can be refused is refused before a device
is touched or a file written (exit 2), and once the stand is built every
path ends with it safe, the log closed with its final status, and the
analysis of the run's own log stored in `/results`.
"""

from __future__ import annotations

import contextlib
import gc
import getpass
import logging
import math
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import astuple, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rig import __version__
from rig.backends import build_stand
from rig.config import DriveChannel, StandConfig
from rig.errors import RigInputError
from rig.health import MachineParameters
from rig.health.tick import DRIVE_NOISE, TickMonitor
from rig.json_text import to_json
from rig.live import LiveView
from rig.planning import Prepared, RunRequest, prepare, refuse_if_unsafe
from rig.preview import Violation
from rig.record import (
    MIN_ROOM_BYTES,
    ChannelSpec,
    ClockedGroup,
    Panel,
    RunInfo,
    RunRecorder,
    append_results,
    layout,
    room_bytes,
)
from rig.record.writer import PARTIAL_SUFFIX
from rig.runner import CONTROL_COLUMNS, Event, Runner, RunOptions, RunOutcome
from rig.stand import AnalogChannelInfo
from rig.viewer import viewer_problem

_log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What a finished run reports (the `rig run --json` object)."""

    run_id: str
    experiment: str
    status: str
    log: str
    rrd: str
    sim_time_s: float
    wall_time_s: float
    events: list[Event]
    results: dict[str, Any]
    outcome: RunOutcome | None = None
    analysis_error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def safe_confirmed(self) -> bool:
        """False when the safe-state procedure could not confirm every stage."""
        return self.outcome is None or self.outcome.safe_confirmed

    def exit_status(self) -> int:
        """0 for a completed run whose analysis ran and whose stand was confirmed safe, else 1.

        A stand not confirmed safe (its `safe` event names the stage) is never 0, even
        when the plan completed: someone must go and look before anyone nears the article.
        """
        completed = exit_status(self.status) == 0
        return 0 if completed and self.analysis_error is None and self.safe_confirmed else 1

    def as_json(self) -> dict[str, Any]:
        """The JSON contract of `rig run --json`."""
        return {
            "run_id": self.run_id,
            "experiment": self.experiment,
            "status": self.status,
            "log": self.log,
            "rrd": self.rrd,
            "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 3),
            "events": [
                {key: value for key, value in event.as_json().items() if key != "source"}
                | {"source": event.source}
                for event in self.events
            ],
            "results": self.results,
            **self.extra,
        }


def new_run_id(experiment: str, out_dir: Path) -> str:
    """A readable, sortable, unique run name: experiment and UTC start time."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    base = f"{stamp}-{experiment}"
    run_id, counter = base, 1
    taken = (".h5", f".h5{PARTIAL_SUFFIX}")  # a `.partial` is a log a killed run was creating
    while any((out_dir / f"{run_id}{suffix}").exists() for suffix in taken):
        counter += 1
        run_id = f"{base}-{counter}"
    return run_id


def run(
    request: RunRequest,
    progress: Callable[[float, float, str], None] | None = None,
    warn: Callable[[Violation], None] | None = None,
) -> RunResult:
    """Run the request end to end; see the module docstring.

    `warn` is told each of preview's warnings once the plan is accepted,
    before anything moves (they are in the log and the result as well).
    """
    prepared = prepare(request)
    refuse_if_unsafe(prepared, request)
    if warn is not None:
        for warning in prepared.check.warnings:
            warn(warning)
    stand = prepared.stand
    if not str(request.out_dir).strip():
        raise RigInputError("--out: expected a folder for the logs, got nothing")
    out_dir = Path(request.out_dir)
    viewer_missing = viewer_problem() if request.view else None
    if viewer_missing is not None:
        raise RigInputError(
            f"--view: {viewer_missing}; run without --view, the .rrd file is written either way"
        )
    created = _writable_folder(out_dir)
    wall_start = time.perf_counter()
    try:
        io = build_stand(
            stand,
            request.backend,
            seed=request.seed,
            faults=prepared.faults,
            realtime=request.realtime,
        )
    except BaseException as exc:  # a Ctrl-C while the devices open leaves nothing either
        _remove_folders(created)
        if isinstance(exc, RigInputError) or not isinstance(exc, Exception):
            raise
        if isinstance(exc, OSError):
            raise RigInputError(
                f"--backend {request.backend}: cannot open the stand's devices ({exc})"
            ) from None
        raise RigInputError(
            f"{stand.source}: the {request.backend} stand cannot be built from it"
            f" ({type(exc).__name__}: {exc})"
        ) from exc
    with contextlib.ExitStack() as ending:
        close_stand = _once(io.close)
        ending.callback(close_stand)  # on every way out, a Ctrl-C during the set-up too
        try:
            try:
                runner, groups = _set_up(io, request, prepared, progress)
            except Exception as exc:  # nothing has moved: the stand config cannot be run
                if isinstance(exc, RigInputError):
                    raise
                raise RigInputError(
                    f"{stand.source}: the run cannot be set up from it"
                    f" ({type(exc).__name__}: {exc})"
                ) from exc
            for problem in _panel_problems(prepared, groups):
                prepared.check.warnings.append(problem)  # logged with the preview's warnings
                if warn is not None:
                    warn(problem)
            signals = ending.enter_context(_signals_to(runner))
            run_id, log_path, rrd_path, recorder = _new_log(out_dir, request, prepared, groups)
        except BaseException:
            try:
                close_stand()
            finally:
                _remove_folders(created)  # no log was made: a refused run leaves nothing behind
            raise
        try:
            live: LiveView | None = None
            try:
                live, live_failure = _live_view(
                    rrd_path, run_id, groups, _panels(prepared), request.view
                )
                outcome, before_the_run = _execute(runner, recorder, live, live_failure, prepared)
            except BaseException:
                # the stand is safe (the runner safes it before anything leaves it); close
                # what was opened so that the log says the run was aborted, then go on
                _close_outputs(recorder, live, "aborted")
                raise
            signals.phase = "closing"  # the stand is safe: a signal now waits for the log
            for fault in prepared.faults:
                if fault.time_s > outcome.sim_time_s:
                    unfired = Event(
                        outcome.sim_time_s,
                        "warning",
                        "fault-not-fired",
                        "sim",
                        f"fault {fault.text()} never fired: the run ended at"
                        f" {outcome.sim_time_s:.3f} s",
                    )
                    outcome.events.append(unfired)
                    _tell(recorder, live, unfired)
            outcome.events[:0] = before_the_run
            recording_error = _close_outputs(recorder, live, outcome.status, outcome.events)
        finally:
            close_stand()
        signals.phase = "analysis"  # from here a signal ends the analysis, not the run
        if signals.late is not None:
            recording_error = recording_error or f"{signals.late} as the log was being closed"
        if recording_error is None:
            results, analysis_error = _analyze(prepared, log_path, outcome)
            results, analysis_error = _store_results(log_path, results, analysis_error, outcome)
        else:
            analysis_error = f"not analysed: {recording_error}"
            results = {"analysis_error": analysis_error, "run_status": outcome.status}
    return RunResult(
        run_id=run_id,
        experiment=prepared.experiment.name,
        status=outcome.status,
        log=str(log_path),
        rrd=str(rrd_path),
        sim_time_s=outcome.sim_time_s,
        wall_time_s=time.perf_counter() - wall_start,
        events=outcome.events,
        results=results,
        outcome=outcome,
        analysis_error=analysis_error,
        extra={
            "cause": outcome.cause,
            "safe_time_s": outcome.safe_time_s,
            "late_ticks": outcome.late_ticks,
            "tick_lateness": (
                outcome.tick_lateness.as_json() if outcome.tick_lateness is not None else None
            ),
            "scan_rate_hz": outcome.achieved_scan_rate_hz,
            "safe_confirmed": outcome.safe_confirmed,
        },
    )


def _once(action: Callable[[], None]) -> Callable[[], None]:
    """`action`, done the first time the result is called and never again."""
    done = False

    def once() -> None:
        nonlocal done
        if not done:
            done = True
            action()

    return once


def _set_up(
    io: Any,
    request: RunRequest,
    prepared: Prepared,
    progress: Callable[[float, float, str], None] | None,
) -> tuple[Runner, list[ClockedGroup]]:
    """The runner on the built stand, its acquisition configured, and the log's groups."""
    stand, plan = prepared.stand, prepared.plan
    options = RunOptions(
        backend=request.backend,
        scan_rate_hz=prepared.scan_rate_hz,
        control_rate_hz=stand.acquisition.control_rate_hz,
        can_cycle_rate_hz=stand.acquisition.can_cycle_rate_hz,
        late_tick_threshold=stand.acquisition.late_tick_threshold,
        yes=request.yes,
        paced=_paced(request),
    )
    total_s = plan.duration_s

    def step_progress(t_s: float, step: str) -> None:
        if progress is not None:
            progress(t_s, total_s, step)

    runner = Runner(io, stand, plan, options, progress=step_progress)
    achieved_hz = runner.configure_acquisition()
    # on the tick rate the pacer achieves (999.001 Hz for 1 kHz asked), as the log is
    monitor = health_monitor(stand, runner.control_rate_hz)
    runner.monitor = monitor
    return runner, _groups(runner, stand, achieved_hz, monitor)


def _paced(request: RunRequest) -> bool:
    """A run paced by the wall clock (the hardware, or `--realtime`), whose tick never waits."""
    return request.realtime or request.backend == "hardware"


def _new_log(
    out_dir: Path, request: RunRequest, prepared: Prepared, groups: list[ClockedGroup]
) -> tuple[str, Path, Path, RunRecorder]:
    """A run id no other run has taken, and the recorder of its log."""
    panels = _panels(prepared)
    while True:
        run_id = new_run_id(prepared.experiment.name, out_dir)
        log_path, rrd_path = out_dir / f"{run_id}.h5", out_dir / f"{run_id}.rrd"
        info = RunInfo(
            run_id=run_id,
            experiment=prepared.experiment.name,
            backend=request.backend,
            seed=request.seed if request.backend == "sim" else None,
            software_version=__version__,
            stand=prepared.stand.stand.name,
            operator=_login_name() if request.operator is None else request.operator,
            article_id=request.article_id,
            note=request.note,
            stand_toml=prepared.stand.text,
            params_toml=prepared.params.to_toml(),
            panels=panels,
        )
        try:
            recorder = RunRecorder(log_path, info, groups, wait_when_full=not _paced(request))
            return run_id, log_path, rrd_path, recorder
        except FileExistsError:
            continue  # another run took the name between the check and the create
        except OSError as exc:
            raise RigInputError(f"--out {out_dir}: cannot create the log ({exc})") from None


def _panel_problems(prepared: Prepared, groups: list[ClockedGroup]) -> list[Violation]:
    """A live-view panel series the run does not record (a misspelt name shows nothing)."""
    recorded = {f"{group.kind}/{channel.name}" for group in groups for channel in group.channels}
    return [
        Violation(
            "view",
            f"the panel {title!r} shows {name}, which this run does not record"
            f" (series are named like channels/thrust_rod or control/force_command)",
        )
        for title, series in prepared.experiment.panels()
        for name in series
        if name not in recorded
    ]


def _panels(prepared: Prepared) -> list[Panel]:
    return [Panel(title, list(series)) for title, series in prepared.experiment.panels()]


def _execute(
    runner: Runner,
    recorder: RunRecorder,
    live: LiveView | None,
    live_failure: str | None,
    prepared: Prepared,
) -> tuple[RunOutcome, list[Event]]:
    """What came before the run logged and shown, then the runner's whole run."""
    # What the runner said while the acquisition was set up came before the log.
    for event in runner.events:
        _tell(recorder, live, event)
    runner.sinks.extend([recorder] if live is None else [recorder, live])
    runner.cycle_sink = recorder
    before_the_run: list[Event] = []
    if live_failure is not None:
        message = f"the live view could not start ({live_failure}); the log has the whole run"
        before_the_run.append(Event(0.0, "warning", "live-view", "live view", message))
    before_the_run += [
        Event(0.0, "warning", "preview", warning.step or "plan", warning.message)
        for warning in prepared.check.warnings
    ]
    before_the_run += [
        Event(
            0.0,
            "info",
            layout.FAULT_SCHEDULED_KIND,
            "sim",
            layout.fault_scheduled_message(fault.text(), fault.time_s),
        )
        for fault in prepared.faults
    ]
    for event in before_the_run:
        _tell(recorder, live, event)
    with _quiet_interpreter(runner.options.paced):
        return runner.execute(), before_the_run


def _writable_folder(out_dir: Path) -> list[Path]:
    """Make sure the logs can be written into `out_dir` (refused otherwise).

    Returns the folders made here, innermost first, for a run refused before
    its log is created to remove again.
    """
    created = [folder for folder in (out_dir, *out_dir.parents) if not folder.exists()]
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out_dir):
            pass
        room = room_bytes(out_dir)
    except OSError as exc:
        _remove_folders(created)
        raise RigInputError(f"--out {out_dir}: cannot write logs there ({exc})") from None
    if room < MIN_ROOM_BYTES:
        _remove_folders(created)
        raise RigInputError(
            f"--out {out_dir}: {room / 1e6:.0f} MB of room for the log (disk space or file-size"
            f" limit); a run needs at least {MIN_ROOM_BYTES / 1e6:.0f} MB"
        )
    return created


def _remove_folders(created: list[Path]) -> None:
    """Remove the folders a refused run made, innermost first, if they are still empty."""
    for folder in created:
        with contextlib.suppress(OSError):
            folder.rmdir()


def _login_name() -> str:
    """Who ran the test when no `--operator` says: the login, also under cron or a service."""
    try:
        return getpass.getuser()
    except Exception:  # no login name anywhere (no variable, no passwd entry)
        return ""


def _tell(recorder: RunRecorder, live: LiveView | None, event: Event) -> None:
    """An event outside the runner's loop, to the log and to the live view, as the loop's go."""
    recorder.event(*astuple(event))
    if live is not None:
        live.event(*astuple(event))


def _close_outputs(
    recorder: RunRecorder, live: LiveView | None, status: str, events: list[Event] | None = None
) -> str | None:
    """Close the live view, then the log with its final status; why the log failed, if it did.

    Each is closed on its own: a live view that failed does not keep the log
    open, and the reason is added to `events` (the run's, as reported).
    """
    if live is not None:
        try:
            live.close()
        except Exception as exc:
            _log.warning("live view: could not close (%s)", exc)
        if live.failure is not None and events is not None:
            stopped = Event(
                events[-1].t_s if events else 0.0,
                "warning",
                "live-view",
                "live view",
                f"the live view stopped during the run ({live.failure}); the log has it all",
            )
            events.append(stopped)
            with contextlib.suppress(Exception):  # a log that failed says so below
                recorder.event(*astuple(stopped))
    try:
        recorder.close(status)
    except Exception as exc:
        return f"the log is incomplete ({exc})"
    return None


def _analyze(
    prepared: Prepared, log_path: Path, outcome: RunOutcome
) -> tuple[dict[str, Any], str | None]:
    """The experiment's analysis of its own log; a failure is reported, not raised.

    Ctrl-C during the analysis ends only the analysis: the run and its log
    are complete, and `rig review` or the analysis can be run on it later.
    """
    try:
        results = dict(prepared.experiment.analyze(log_path, prepared.params, prepared.stand))
    except (Exception, KeyboardInterrupt, SystemExit) as exc:
        message = (
            str(exc) or "interrupted (Ctrl-C)"
            if isinstance(exc, KeyboardInterrupt)
            else f"{type(exc).__name__}: {exc}"
        )
        return {"analysis_error": message, "run_status": outcome.status}, message
    results.setdefault("run_status", outcome.status)
    return results, None


def _store_results(
    log_path: Path, results: dict[str, Any], analysis_error: str | None, outcome: RunOutcome
) -> tuple[dict[str, Any], str | None]:
    """Append the results to the log; results it cannot hold are replaced by why."""
    try:
        append_results(log_path, results)
    except (Exception, KeyboardInterrupt) as exc:
        message = f"results not stored in the log: {type(exc).__name__}: {exc}"
        results = {"analysis_error": message, "run_status": outcome.status}
        try:
            append_results(log_path, results)
        except Exception as again:
            _log.warning("%s; nor the error itself (%s)", message, again)
        return results, message
    return results, analysis_error


def analog_group(infos: Iterable[AnalogChannelInfo], scan_rate_hz: float) -> ClockedGroup:
    """The log's "analog" group: every scanned input, its sensor and calibration, raw codes kept."""
    channels = [
        ChannelSpec(
            info.name,
            info.units,
            sensor=info.sensor,
            calibration=info.calibration_json,
            source=info.source,
            full_scale=info.full_scale,
        )
        for info in infos
    ]
    return ClockedGroup("analog", "channels", scan_rate_hz, channels, has_raw=True)


def _groups(
    runner: Runner, stand: StandConfig, scan_rate_hz: float, monitor: Any
) -> list[ClockedGroup]:
    control_rate_hz = runner.control_rate_hz
    analog = analog_group(runner.io.analog, scan_rate_hz)
    # A tick's rows (control, health, and the drive's cycle when it falls on the tick) come
    # from its newest scan, taken one control period less one scan period after the tick's
    # first: stamped so, a row's feedback lines up with the channel it was read from.
    tick_t0_s = 1.0 / control_rate_hz - 1.0 / scan_rate_hz
    drive = ClockedGroup(
        "drive",
        kind="channels",
        rate_hz=runner.drive_rate_hz,
        channels=[
            ChannelSpec(
                name,
                channel.units,
                sensor="motor drive",
                calibration=_drive_calibration_json(channel, stand),
                source=f"drive:{channel.object}",
            )
            for name, channel in stand.drive_channels.items()
        ],
        t0_s=tick_t0_s,
    )
    control = ClockedGroup(
        "control",
        kind="control",
        rate_hz=control_rate_hz,
        channels=[ChannelSpec(name, units, dtype="float64") for name, units in CONTROL_COLUMNS],
        t0_s=tick_t0_s,
    )
    groups = [analog, drive, control]
    if monitor is not None:
        groups.append(
            ClockedGroup(
                "health",
                kind="health",
                rate_hz=control_rate_hz,
                channels=[ChannelSpec(name, units) for name, units in monitor.units()],
                t0_s=tick_t0_s,
            )
        )
    return groups


def _drive_calibration_json(channel: DriveChannel, stand: StandConfig) -> str:
    """What turns the drive's integer object into the channel's units, as the log stores it.

    An encoder channel names the encoder's counts per screw revolution, which
    the scaling takes from the stand's `[encoder]`.
    """
    calibration = channel.calibration.model_dump(by_alias=True)
    if calibration["kind"] == "encoder":
        calibration["counts_per_screw_rev"] = stand.encoder.counts_per_screw_rev
    return to_json(calibration)


def health_monitor(stand: StandConfig, control_rate_hz: float) -> TickMonitor:
    """The seed's Kalman bank on the stand's motor, on the control clock (fed in blocks)."""
    motor = stand.motor
    machine = MachineParameters(
        armature_resistance_ohm=motor.resistance_ohm,
        armature_inductance_h=motor.inductance_h,
        inertia_kg_m2=motor.inertia_kg_m2,
        damping_nm_s_per_rad=motor.damping_nm_s_per_rad,
        km_nm_per_a=motor.torque_constant_nm_per_a,
    )
    return TickMonitor.for_machine(
        machine,
        dt_s=1.0 / control_rate_hz,
        noise=DRIVE_NOISE,
        rated_speed_rad_s=motor.rated_speed_rad_s,
        rated_current_a=motor.rated_current_a,
    )


def _live_view(
    rrd_path: Path, run_id: str, groups: list[ClockedGroup], panels: list[Panel], view: bool
) -> tuple[LiveView | None, str | None]:
    """The run's live view, or None and why when it cannot start: the run goes on without it."""
    try:
        return LiveView(rrd_path, run_id, groups, panels=panels or None, view=view), None
    except Exception as exc:
        return None, f"{type(exc).__name__}: {exc}"


#: GIL hand-over interval while a paced run ticks: another thread holding the
#: interpreter (the recorder, the live view) makes the tick wait at most this long.
PACED_SWITCH_INTERVAL_S = 0.0005


@contextmanager
def _quiet_interpreter(paced: bool) -> Iterator[None]:
    """The interpreter set up for the length of the run, and restored after.

    The garbage collector collects once and freezes what exists, so a full
    pass during the run walks only what the run allocated, not the program's
    start-up. On a paced run (hardware, or `--realtime`) the GIL hand-over
    interval drops from 5 ms to 0.5 ms: the tick, waking for its next block,
    no longer waits out a recorder or view thread's whole time slice.
    """
    switch_interval_s = sys.getswitchinterval()
    gc.collect()
    gc.freeze()
    if paced:
        sys.setswitchinterval(PACED_SWITCH_INTERVAL_S)
    try:
        yield
    finally:
        sys.setswitchinterval(switch_interval_s)
        gc.unfreeze()


#: The signals that end a run, and how the log says so. SIGHUP is the terminal (or the
#: SSH session) closing under the run.
ENDING_SIGNALS = {
    "SIGTERM": "terminated (SIGTERM)",
    "SIGHUP": "terminated (SIGHUP: the terminal closed)",
    "SIGQUIT": "terminated (SIGQUIT)",
}


class _Signals:
    """Where a signal goes as a run moves on.

    While the runner runs (`phase` "run"), Ctrl-C holds (twice aborts) and
    the ending signals abort: each ends with the stand safe. Once the stand
    is safe and the log is being closed ("closing"), a signal is noted and
    the log closed whole; the analysis is then left out. During the analysis
    ("analysis") a signal ends the analysis only.
    """

    def __init__(self, runner: Runner) -> None:
        self.runner = runner
        self.phase = "run"
        self.late: str | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        why = ENDING_SIGNALS.get(name, "interrupted (Ctrl-C)")
        if self.phase == "run":
            if signum == signal.SIGINT:
                self.runner.interrupt()
            else:
                self.runner.terminate(why)
        elif self.phase == "closing":
            self.late = self.late or why
        else:
            raise KeyboardInterrupt(why)


@contextmanager
def _signals_to(runner: Runner) -> Iterator[_Signals]:
    """The run's signal handling (see `_Signals`), the earlier handlers restored after."""
    handler = _Signals(runner)
    handled = [signal.SIGINT] + [
        getattr(signal, name) for name in ENDING_SIGNALS if hasattr(signal, name)
    ]
    previous = {signum: signal.signal(signum, handler) for signum in handled}
    try:
        yield handler
    finally:
        for signum, earlier in previous.items():
            signal.signal(signum, earlier)


def exit_status(status: str) -> int:
    """0 for a completed run, 1 for one ended by a trip or an abort."""
    return 0 if status == "completed" else 1


def finite(value: float) -> float | None:
    """A JSON-safe number."""
    return value if math.isfinite(value) else None
