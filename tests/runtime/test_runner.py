"""The runner's logic on a stand double: steps, trips, holds, exceptions, always ending safe."""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rig.config import StandConfig, load_stand, parse_stand
from rig.record import LogShortOfRoomError
from rig.runner import (
    CONTROL_COLUMNS,
    HANDOFF_TICKS,
    LOCKED_SETTLE_S,
    STOPPED_SPEED_REV_S,
    Event,
    Runner,
    RunOptions,
    RunOutcome,
)
from rig.safety import RunState, spherical_bearing_load
from rig.sequence import (
    CheckResult,
    HydraulicCommand,
    MotorCommand,
    Plan,
    Step,
    StepKind,
    StepLimit,
    check,
    cycle,
    gate,
    hold,
    ramp,
    set_device,
)
from rig.stand import AnalogBlock, DeviceSilentError, DriveReading, ShuntResult
from rig.waveforms import Hold, Ramp, Sine
from rig.waveforms import Sequence as WaveformSequence
from tests.runtime.fake_stand import FakeStand, sim_run_options

STAND_PATH = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
STAND = load_stand(STAND_PATH)
LBF = 4.4482216152605


def options(**overrides: object) -> RunOptions:
    return sim_run_options(**overrides)


def ramp_hold_plan(level_lbf: float = 20_000.0) -> Plan:
    return Plan(
        "test",
        (
            ramp("up", "large", "force", 0.0, level_lbf * LBF, 40_000 * LBF),
            hold("hold", "large", "force", level_lbf * LBF, 1.0),
        ),
    )


def assert_safe(fake: FakeStand) -> None:
    assert fake.valve_current_a == 0.0
    assert not fake.lines["pump_run"] and not fake.lines["unload_valve"]
    assert not fake.drive.enabled


def test_ramp_hold_completes_tracks_and_ends_safe() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    outcome = runner.execute()
    assert outcome.status == "completed"
    held = runner.context.record("hold")
    force = runner.context.column("thrust_rod")
    assert held.last[force] == pytest.approx(20_000.0, rel=0.01)
    assert_safe(fake)
    assert fake.force_n == pytest.approx(0.0, abs=0.01 * 100_000 * LBF), "unloaded at the end"
    assert fake.operator.cylinder == "large"
    assert outcome.sim_time_s > 1.5


def test_step_limit_stop_unloads_at_bounded_rate() -> None:
    fake = FakeStand(STAND)
    plan = Plan(
        "test",
        (
            ramp(
                "up",
                "large",
                "force",
                0.0,
                60_000 * LBF,
                40_000 * LBF,
                limits=(StepLimit("too much", "thrust_rod", high=30_000.0, action="stop"),),
            ),
        ),
    )
    outcome = Runner(fake, STAND, plan, options()).execute()
    assert outcome.status == "tripped"
    assert "too much" in outcome.cause
    # 30 kip at 200 kip/s takes 0.15 s; safe within that plus the drive and valve steps.
    assert outcome.safe_time_s is not None and outcome.safe_time_s < 0.5
    assert_safe(fake)
    assert fake.lines["beacon"], "a trip leaves the beacon lit"
    trip_s = next(event.t_s for event in outcome.events if event.kind == "safing")
    unloading = np.array([(t, f) for t, f in fake.force_history if t >= trip_s])
    window = 20  # 10 ms of 2 kHz scans
    rates_lbf_s = np.diff(unloading[::window, 1]) / np.diff(unloading[::window, 0]) / LBF
    assert rates_lbf_s.min() > -1.1 * 200_000, "the unload keeps to its bounded rate"
    assert unloading[-1, 1] / LBF < 0.01 * 100_000, "and ends unloaded"


def terminated_at(fake: FakeStand, runner: Runner, t_s: float) -> None:
    """SIGTERM once the stand's clock reaches `t_s` (the hold at 20 kip)."""
    original = fake.read_block

    def read_block():  # type: ignore[no-untyped-def]
        if fake.clock[0] >= t_s:
            runner.terminate()
        return original()

    fake.read_block = read_block  # type: ignore[method-assign]


def unload_started_s(outcome: RunOutcome) -> float:
    return next(event.t_s for event in outcome.events if event.kind == "safing")


def test_a_valve_that_sticks_during_the_unload_ends_it_on_the_loop_error() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    terminated_at(fake, runner, 1.2)
    fake.valve_stuck_at_s = 1.21  # the load stays at 20 kip whatever the valve is told
    outcome = runner.execute()
    assert outcome.status == "aborted"
    (finding,) = [e for e in outcome.events if e.message.startswith("during the unload")]
    assert finding.severity == "trip" and "force loop error" in finding.message
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    assert "not confirmed: controlled unload (interlock during the unload" in safe.message
    # the loop error's 0.2 s, then valve null and the vent; not the 2 s unload time-out
    assert outcome.safe_time_s is not None and 0.2 < outcome.safe_time_s < 0.5
    assert_safe(fake)


def test_a_sensor_at_its_rail_during_the_unload_is_named_not_the_load_it_reads() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    terminated_at(fake, runner, 1.2)
    assert fake.analog[0].name == "thrust_rod"  # the column the fake saturates
    # the block read at 1.249 s: flagged at the rail, its scan (1.250 s) past the rod-force limit
    fake.saturate_at_s = 1.2485
    fake.extra_force_at = (1.2495, 200_000.0)
    outcome = runner.execute()
    findings = [e for e in outcome.events if e.message.startswith("during the unload")]
    logged = [(e.severity, e.kind, e.source) for e in findings]
    # the bearing cell is not at its rail in the fake: its limit is a load, and a trip
    assert logged == [
        ("trip", "sensor", "thrust_rod"),
        ("warning", "limit", "thrust_rod"),
        ("trip", "limit", "thrust_bearing"),
    ]
    assert "not a measured load" in findings[1].message
    assert "interlock during the unload: thrust_rod reads at the end" in safe_event(outcome).message
    assert_safe(fake)


def test_an_estop_during_the_unload_nulls_the_valve_on_that_scan() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    terminated_at(fake, runner, 1.2)
    fake.estop_open_at_s = 1.25
    outcome = runner.execute()
    assert unload_started_s(outcome) < 1.25
    (finding,) = [e for e in outcome.events if e.message.startswith("during the unload")]
    assert finding.kind == "estop" and finding.t_s == pytest.approx(1.25, abs=2e-3)
    assert "interlock during the unload: e-stop chain opened" in safe_event(outcome).message
    after_estop = [f for t, f in fake.force_history if t >= 1.25 + 2e-3]
    assert max(after_estop) == pytest.approx(after_estop[0]), "the valve is nulled: no more unload"
    assert_safe(fake)


def test_a_pump_unload_that_fails_once_is_tried_again_at_once() -> None:
    fake = FakeStand(STAND)
    fake.estop_open_at_s = 1.0
    original = fake.set_lines
    failures = {"left": 1}

    def set_lines(**states: bool) -> None:
        if states.get("pump_run") is False and failures["left"]:
            failures["left"] -= 1
            raise OSError("DIO write failed")
        original(**states)

    fake.set_lines = set_lines  # type: ignore[method-assign]
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    safe = safe_event(outcome)
    assert "pump unloaded at the second try" in safe.message
    assert safe.severity == "info", "the second try confirmed it"
    assert outcome.safe_time_s is not None and outcome.safe_time_s < 0.1
    assert_safe(fake)


def test_a_keyboard_interrupt_inside_the_run_is_safed_then_raised() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    original = fake.read_block

    def read_block():  # type: ignore[no-untyped-def]
        if fake.clock[0] >= 1.0 and runner.machine.state.name == "RUNNING":
            raise KeyboardInterrupt
        return original()

    fake.read_block = read_block  # type: ignore[method-assign]
    with pytest.raises(KeyboardInterrupt):
        runner.execute()
    assert any(e.kind == "safe" for e in runner.events)
    assert_safe(fake)


def test_step_events_that_a_broken_log_refuses_do_not_keep_the_stand_from_safe() -> None:
    class RefusingLog:
        def append(self, *args: object) -> None:
            pass

        def event(self, *args: object) -> None:
            pass

        def step_started(self, *args: object) -> None:
            raise OSError(28, "No space left on device")

        def step_finished(self, *args: object) -> None:
            raise OSError(28, "No space left on device")

    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    runner.sinks.append(RefusingLog())  # type: ignore[arg-type]
    outcome = runner.execute()
    assert outcome.status == "completed"
    assert next(e.message for e in outcome.events if e.kind == "recording").startswith(
        "step start not recorded"
    )
    assert safe_event(outcome).severity == "info"
    assert_safe(fake)


def test_a_completed_run_ends_with_the_beacon_off() -> None:
    fake = FakeStand(STAND)
    assert Runner(fake, STAND, ramp_hold_plan(), options()).execute().status == "completed"
    assert not fake.lines["beacon"]


def test_estop_interlocks_at_once() -> None:
    fake = FakeStand(STAND)
    fake.estop_open_at_s = 0.8
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    assert any(event.kind == "estop" for event in outcome.events)
    assert outcome.safe_time_s is not None and outcome.safe_time_s < 0.1
    assert_safe(fake)


def test_exception_in_a_check_is_safed_then_reported() -> None:
    def broken(context: object) -> CheckResult:
        raise ZeroDivisionError("analysis bug")

    fake = FakeStand(STAND)
    plan = Plan("test", (*ramp_hold_plan().steps, check("judge", broken)))
    outcome = Runner(fake, STAND, plan, options()).execute()
    assert outcome.status == "aborted"
    assert "ZeroDivisionError" in outcome.cause
    assert any(event.kind == "exception" for event in outcome.events)
    assert_safe(fake)


def test_exception_in_the_acquisition_path_still_ends_safe() -> None:
    fake = FakeStand(STAND)
    fake.read_error_at_s = 0.9
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "aborted"
    assert_safe(fake)


def test_failed_check_stops_the_campaign() -> None:
    fake = FakeStand(STAND)
    plan = Plan(
        "test",
        (
            *ramp_hold_plan().steps,
            check("level 1", lambda context: CheckResult(False, "back-drove 0.3 in")),
            hold("never", "large", "force", 0.0, 1.0),
        ),
    )
    runner = Runner(fake, STAND, plan, options())
    outcome = runner.execute()
    assert outcome.status == "aborted"
    assert "back-drove" in outcome.cause
    assert [record.name for record in outcome.steps] == ["up", "hold", "level 1"]


def test_a_step_record_s_settled_values_average_out_a_noisy_sensor_its_last_does_not() -> None:
    """The bearing cell reads 60 lbf, ±100 lbf tick by tick: what the hold left is 60 lbf."""
    fake = FakeStand(STAND)
    ticks = [0]
    sample = fake._sample

    def noisy(*args: object) -> np.ndarray:
        values = sample()
        values[fake._index["thrust_bearing"]] += 100.0 if ticks[0] % 2 else -100.0
        return values

    read_block = fake.read_block

    def counted() -> AnalogBlock:
        ticks[0] += 1
        return read_block()

    fake._sample = noisy  # type: ignore[method-assign]
    fake.read_block = counted  # type: ignore[method-assign]
    seen: dict[str, float] = {}

    def look(context: Any) -> CheckResult:
        seen["settled"] = context.extreme("rest", "thrust_bearing", "settled")
        seen["last"] = context.extreme("rest", "thrust_bearing", "last")
        return CheckResult(True, "looked")

    plan = Plan("test", (hold("rest", "large", "force", 0.0, 1.0), check("look", look)))
    assert Runner(fake, STAND, plan, options()).execute().status == "completed"
    assert seen["settled"] == pytest.approx(60.0, abs=3.0)
    assert abs(seen["last"] - 60.0) == pytest.approx(100.0, abs=3.0)


def test_gate_declined_without_yes() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [False]
    plan = Plan("test", (gate("really?", "Apply the design shock?", destructive=True),))
    outcome = Runner(fake, STAND, plan, options(yes=False)).execute()
    assert outcome.status == "aborted"
    assert fake.operator.asked == ["Apply the design shock?"]
    assert_safe(fake)


def test_a_prompt_that_fails_is_logged_as_its_failure_not_as_the_operator_s_no() -> None:
    fake = FakeStand(STAND)

    def terminal_gone(prompt: str) -> str:
        raise OSError("the terminal went away")

    fake.operator.decide = terminal_gone  # type: ignore[method-assign]
    plan = Plan("test", (gate("really?", "Apply the design shock?", destructive=True),))
    outcome = Runner(fake, STAND, plan, options(yes=False)).execute()
    assert outcome.status == "aborted"
    assert outcome.cause == "OSError: the terminal went away"
    assert not any("declined" in event.message for event in outcome.events)
    assert_safe(fake)


def test_a_sys_exit_in_experiment_code_ends_the_run_aborted_like_any_error() -> None:
    """It must not pass for a clean exit: the run returns its outcome, and the CLI exits 1."""
    fake = FakeStand(STAND)

    def leaves(context: object) -> CheckResult:
        raise SystemExit(0)

    outcome = Runner(fake, STAND, Plan("test", (check("level 1", leaves),)), options()).execute()
    assert outcome.status == "aborted" and outcome.cause.startswith("SystemExit")
    assert_safe(fake)


def test_an_operator_who_ends_the_plan_at_a_gate_completes_the_run_without_what_follows() -> None:
    """The design shock declined without aborting: the steps before it stand, none after runs."""
    fake = FakeStand(STAND)
    fake.operator.answers = ["end"]
    plan = Plan(
        "test",
        (
            hold("rest", "large", "force", 0.0, 0.2),
            gate("shock gate", "Apply the design shock?", destructive=True),
            hold("shock", "large", "force", 0.0, 0.2),
            check("shock check", lambda context: CheckResult(True, "fine")),
        ),
    )
    outcome = Runner(fake, STAND, plan, options(yes=False)).execute()
    assert outcome.status == "completed"
    assert outcome.cause == "shock gate: the operator ended the plan here; 2 step(s) not run"
    assert [(record.name, record.outcome) for record in outcome.steps] == [
        ("rest", "completed"),
        ("shock gate", "ended the plan"),
    ]
    assert fake.operator.asked == ["Apply the design shock?"]
    assert_safe(fake)


@pytest.mark.parametrize(
    ("yes", "answered_by"), [(True, "--yes (nobody was asked)"), (False, "the operator")]
)
def test_a_confirmed_gate_logs_who_answered_it(yes: bool, answered_by: str) -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    plan = Plan("test", (gate("really?", "Apply the design shock?", destructive=True),))
    outcome = Runner(fake, STAND, plan, options(yes=yes)).execute()
    assert outcome.status == "completed"
    gates = [event.message for event in outcome.events if event.kind == "gate"]
    assert gates == [f"really?: confirmed by {answered_by}"]
    assert fake.operator.asked == ([] if yes else ["Apply the design shock?"])


def test_progress_is_reported_again_once_a_prompt_is_answered() -> None:
    """A progress display that stepped aside for the prompt comes back at the answer."""
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    reported: list[str] = []
    plan = Plan("test", (gate("really?", "Apply the design shock?", destructive=True),))
    runner = Runner(
        fake, STAND, plan, options(yes=False), progress=lambda t_s, step: reported.append(step)
    )
    assert runner.execute().status == "completed"
    assert reported == ["really?", "really?"]


def test_destructive_gate_refused_on_hardware_unless_allowed() -> None:
    fake = FakeStand(STAND)
    plan = Plan("test", (gate("really?", "Shock?", destructive=True),))
    outcome = Runner(fake, STAND, plan, options(backend="hardware")).execute()
    assert outcome.status == "aborted"
    assert "not allowed" in outcome.cause


def test_shunt_check_failure_aborts() -> None:
    fake = FakeStand(STAND)
    fake.conditioners.broken.add("thrust_rod")
    plan = Plan("test", (set_device("cal", shunt_check=["thrust_rod", "thrust_bearing"]),))
    outcome = Runner(fake, STAND, plan, options()).execute()
    assert outcome.status == "aborted"
    assert "thrust_rod" in outcome.cause
    assert_safe(fake)


def test_ctrl_c_once_holds_and_asks_twice_aborts() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    original = fake.read_block
    calls = {"n": 0}

    def read_block():  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 700:
            runner.interrupt()
        return original()

    fake.read_block = read_block  # type: ignore[method-assign]
    outcome = runner.execute()
    assert outcome.status == "completed", "the operator resumed"
    assert fake.operator.asked and "Ctrl-C" in fake.operator.asked[0]
    assert any(event.kind == "hold" for event in outcome.events)


def ctrl_c_then_resume(
    fake: FakeStand, runner: Runner, interrupt_at_read: int, resume_at_read: int
) -> None:
    """Ctrl-C at one block read; the operator answers "resume" only once another is reached."""
    original, answer = fake.read_block, fake.operator.confirm
    fake.operator.answers = [True]
    calls = {"n": 0}
    held_long_enough = threading.Event()

    def read_block():  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == interrupt_at_read:
            runner.interrupt()
        if calls["n"] == resume_at_read:
            held_long_enough.set()
        return original()

    def confirm(prompt: str) -> bool:
        held_long_enough.wait(timeout=30)
        return answer(prompt)

    fake.read_block = read_block  # type: ignore[method-assign]
    fake.operator.confirm = confirm  # type: ignore[method-assign]


def test_a_resumed_ramp_goes_on_from_where_the_hold_froze_it() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    plan = Plan(
        "test",
        (
            ramp("up", "large", "force", 0.0, 10_000 * LBF, 2_000 * LBF),
            hold("top", "large", "force", 10_000 * LBF, 0.5),
        ),
    )
    runner = Runner(fake, STAND, plan, options())
    ctrl_c_then_resume(fake, runner, 2000, 6000)  # 1 s into the 5 s ramp, at about 2 kip
    outcome = runner.execute()
    assert outcome.status == "completed"
    hold_s = next(e.t_s for e in outcome.events if e.kind == "hold")
    resume_s = next(e.t_s for e in outcome.events if e.kind == "resume")
    up = next(step for step in outcome.steps if step.name == "up")
    assert up.t_end_s - up.t_start_s == pytest.approx(5.0 + (resume_s - hold_s), abs=0.01)
    history = np.array([(t, f) for t, f in fake.force_history if t <= up.t_end_s])
    window = 100  # 50 ms of 2 kHz scans
    rates_lbf_s = np.diff(history[::window, 1]) / np.diff(history[::window, 0]) / LBF
    assert rates_lbf_s.max() < 1.5 * 2_000, "no jump to where the ramp would have been"


class CycleSink:
    """Collects the per-cycle rows the runner hands over; a cycle sink needs only this."""

    def __init__(self) -> None:
        self.indices: list[int] = []
        self.ends_s: list[float] = []
        self.peaks: list[float] = []

    def cycles(
        self,
        name: str,
        cycle_index: np.ndarray,
        t_s: np.ndarray,
        peak: np.ndarray,
        *args: object,
        **kwargs: object,
    ) -> None:
        self.indices += [int(index) for index in cycle_index]
        self.ends_s += [float(t) for t in t_s]
        self.peaks += [float(value) for value in peak]


def test_cycles_are_counted_from_the_end_of_the_steps_lead_in() -> None:
    """A step that ramps in for 0.25 s before its cycles: each row is one whole cycle."""
    fake = FakeStand(STAND)
    lead_in_s, mean, amplitude = 0.25, 10_000 * LBF, 5_000 * LBF
    waveform = WaveformSequence((Ramp(mean, mean, lead_in_s), Sine(mean, amplitude, 1.0, 3)))
    plan = Plan(
        "test",
        (
            ramp("up", "large", "force", 0.0, mean, 40_000 * LBF),
            cycle(
                "sine",
                "large",
                waveform,
                period_s=1.0,
                cycles_channel="thrust_rod",
                cycle_start_s=lead_in_s,
            ),
        ),
    )
    runner = Runner(fake, STAND, plan, options())
    sink = CycleSink()
    runner.cycle_sink = sink  # type: ignore[assignment]
    assert runner.execute().status == "completed"
    started_s = next(record.t_start_s for record in runner.steps if record.name == "sine")
    assert sink.indices[:2] == [0, 1]
    for index, end_s in zip(sink.indices, sink.ends_s, strict=True):
        assert end_s - started_s == pytest.approx(lead_in_s + index + 1, abs=2e-3)


def test_a_hold_inside_a_cycle_step_neither_counts_nor_repeats_cycles() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    sine = Sine(10_000 * LBF, 5_000 * LBF, 1.0, 6)
    plan = Plan(
        "test",
        (
            ramp("up", "large", "force", 0.0, 10_000 * LBF, 40_000 * LBF),
            cycle("sine", "large", sine, period_s=1.0, cycles_channel="thrust_rod"),
        ),
    )
    runner = Runner(fake, STAND, plan, options())
    sink = CycleSink()
    runner.cycle_sink = sink  # type: ignore[assignment]
    # Ctrl-C 1.5 s into the sine; six seconds of hold: six fake cycles if it kept counting
    ctrl_c_then_resume(fake, runner, 4000, 16000)
    assert runner.execute().status == "completed"
    assert sink.indices == sorted(set(sink.indices)), "no cycle counted twice"
    assert max(sink.indices) <= 5, "no cycles made up while held"


def test_a_drive_disable_that_fails_once_is_tried_again() -> None:
    fake = FakeStand(STAND)
    fake.drive.silent_at_s = 1.0
    disables = {"n": 0}

    def disable_answering_the_second_time() -> None:
        disables["n"] += 1
        if disables["n"] == 1:
            raise DeviceSilentError("drive", "no answer to the disable")
        fake.drive.enabled = False

    fake.drive.disable = disable_answering_the_second_time  # type: ignore[method-assign]
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    assert disables["n"] == 2 and not fake.drive.enabled


def test_a_drive_that_falls_silent_is_recorded_as_unread_not_as_its_last_reading() -> None:
    fake = FakeStand(STAND)
    fake.drive.silent_at_s = 1.0
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    silent_tick = {}
    original_sync = fake.drive.sync

    def sync_noting_the_first_silence() -> DriveReading:
        try:
            return original_sync()
        except DeviceSilentError:
            silent_tick.setdefault("tick", runner._ticks)
            raise

    fake.drive.sync = sync_noting_the_first_silence  # type: ignore[method-assign]
    sink = NoteSink()
    runner.sinks.append(sink)
    assert runner.execute().status == "tripped"
    current = sink.stacked("control")[
        :, [name for name, _ in CONTROL_COLUMNS].index("motor_current")
    ]
    row = silent_tick["tick"] - 1  # every tick gathers one control row, from the first
    assert np.isfinite(current[row - 1]) and np.isnan(current[row])
    # the derived values of the tick that found the drive silent are from its own scan
    columns = [name for name, _ in CONTROL_COLUMNS]
    bearing = sink.stacked("control")[:, columns.index("spherical_bearing_load")]
    analog = sink.stacked("analog")
    last_scan = analog[(row + 1) * fake.scans_per_tick - 1]
    load_lbf = float(last_scan[runner.analog_names.index(STAND.feedback.bearing_load)])
    assert bearing[row] == pytest.approx(spherical_bearing_load(load_lbf, runner._preload_lbf))
    assert bearing[row] != bearing[row - 1], "the load moves: a stale value would show"


class FailingSink:
    """A sink whose appends raise `error` (and its events too, with `events_fail`)."""

    def __init__(self, error: Exception, essential: bool, events_fail: bool = False) -> None:
        self.error, self.essential, self.events_fail = error, essential, events_fail

    def append(self, *args: object) -> None:
        raise self.error

    def event(self, *args: object) -> None:
        if self.events_fail:
            raise self.error

    def step_started(self, *args: object) -> None:
        pass

    def step_finished(self, *args: object) -> None:
        pass


def test_a_log_that_fails_does_not_keep_the_stand_from_its_safe_state() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    disk_full = OSError(28, "No space left on device")
    runner.sinks.append(FailingSink(disk_full, essential=True, events_fail=True))
    outcome = runner.execute()
    assert outcome.status != "completed"
    assert any(event.kind == "recording" for event in outcome.events)
    assert_safe(fake)


def test_drive_fault_trips() -> None:
    fake = FakeStand(STAND)
    fake.drive.fault_at_s = 1.0
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    assert "0x2310" in outcome.cause
    assert_safe(fake)


def safe_event(outcome: RunOutcome) -> Event:
    (safe,) = [event for event in outcome.events if event.kind == "safe"]
    return safe


def test_a_silent_drive_is_left_unconfirmed_and_the_supply_still_vents() -> None:
    fake = FakeStand(STAND)
    fake.drive.silent_at_s = 1.0
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    assert "supply vented" in safe.message
    assert "not confirmed: drive disabled" in safe.message
    # the pressure switch (1500 psi of 2500, 50 ms time constant) opens after about 25 ms
    assert outcome.safe_time_s is not None and 0.015 < outcome.safe_time_s < 0.5
    assert fake.pressure_psi < 1500.0
    assert fake.valve_current_a == 0.0
    assert not fake.lines["pump_run"] and not fake.lines["unload_valve"]


def hydraulics_only(plan: Plan) -> Plan:
    return replace(plan, uses_motor=False)


@pytest.mark.parametrize("loss", ["silent", "fault"])
def test_a_drive_lost_while_disabled_trips_and_the_load_is_unloaded_under_control(
    loss: str,
) -> None:
    fake = FakeStand(STAND)
    setattr(fake.drive, f"{loss}_at_s", 1.0)
    outcome = Runner(fake, STAND, hydraulics_only(ramp_hold_plan()), options()).execute()
    assert outcome.status == "tripped"
    (trip,) = [event for event in outcome.events if event.severity == "trip"]
    assert trip.source == "drive" and trip.t_s == pytest.approx(1.0, abs=2e-3)
    safe = safe_event(outcome)
    # the load stayed under control: it is ramped down, not held by a nulled valve
    assert "(controlled unload," in safe.message and "supply vented" in safe.message
    assert "not confirmed: controlled unload" not in safe.message
    assert fake.valve_current_a == 0.0
    assert not fake.lines["pump_run"] and not fake.lines["unload_valve"]


def test_a_drive_lost_while_enabled_nulls_the_valve_at_once() -> None:
    fake = FakeStand(STAND)
    fake.drive.silent_at_s = 1.0
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert "controlled unload" not in safe_event(outcome).message


def test_a_disabled_drive_is_cycled_every_can_cycle() -> None:
    fake = FakeStand(STAND)
    readings: list[str] = []
    sync = fake.drive.sync

    def counted_sync() -> DriveReading:
        reading = sync()
        readings.append(reading.state)
        return reading

    fake.drive.sync = counted_sync  # type: ignore[method-assign]
    runner = Runner(fake, STAND, hydraulics_only(ramp_hold_plan()), options())
    outcome = runner.execute()
    assert outcome.status == "completed"
    assert set(readings) == {"SWITCH ON DISABLED"}
    # one reading per tick (the CAN cycle runs at the control rate) from the drive's start
    # until the safe-state procedure takes the drive over
    (safing,) = [event for event in outcome.events if event.kind == "safing"]
    assert len(readings) == pytest.approx(safing.t_s * 1000.0, abs=2)


def test_a_scan_lost_while_safing_still_waits_for_the_vent_on_the_interlock_lines() -> None:
    fake = FakeStand(STAND)
    fake.read_error_at_s = 0.9
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "aborted"
    assert any("waiting on the interlock lines" in event.message for event in outcome.events)
    safe = safe_event(outcome)
    assert safe.severity == "info", safe.message
    assert "supply vented" in safe.message
    assert outcome.safe_time_s is not None and 0.015 < outcome.safe_time_s < 0.5
    assert fake.pressure_psi < 1500.0
    assert_safe(fake)


def test_waits_without_the_scan_are_counted_as_long_as_they_really_took() -> None:
    """A sleep that overshoots by half: the safe-state time still ends at 2 s of stand time."""
    fake = FakeStand(STAND)
    fake.read_error_at_s = 0.9
    interlocks = fake.read_interlocks
    fake.read_interlocks = lambda: replace(interlocks(), pressure_ok=True)  # type: ignore[method-assign]
    waited: list[float] = []

    def overshooting_wait(duration_s: float) -> float:
        fake._advance(1.5 * duration_s)
        waited.append(1.5 * duration_s)
        return 1.5 * duration_s

    fake.wait_s = overshooting_wait  # type: ignore[method-assign]
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    safe = safe_event(outcome)
    assert "not confirmed: supply vented (the pressure switch still showed pressure" in safe.message
    timeout_s = STAND.safety.safe_state_timeout_s
    # the vent's 1334 waits of 1.5 ms (not 2000, 3 s), and the few the stages before it took
    assert timeout_s <= sum(waited) < timeout_s + 0.01
    assert outcome.safe_time_s == pytest.approx(sum(waited), abs=0.01)


def destructive_plan(with_gate: bool) -> Plan:
    push = ramp("push", "large", "force", 0.0, 20_000 * LBF, 40_000 * LBF, destructive=True)
    steps = (gate("about to push", "Push? It may damage the screw.", destructive=True),) * with_gate
    return Plan("test", (*steps, push, hold("rest", "large", "force", 0.0, 0.2)))


def test_a_destructive_step_no_gate_leads_into_is_asked_about_itself() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [False]
    outcome = Runner(fake, STAND, destructive_plan(with_gate=False), options(yes=False)).execute()
    assert outcome.status == "aborted" and "declined" in outcome.cause
    assert fake.operator.asked == ["Step 'push' is destructive. Run it?"]
    assert fake.force_n == pytest.approx(0.0, abs=100.0), "nothing was pushed"
    assert_safe(fake)


def test_a_destructive_gate_covers_the_destructive_step_it_leads_into() -> None:
    fake = FakeStand(STAND)
    fake.operator.answers = [True]
    outcome = Runner(fake, STAND, destructive_plan(with_gate=True), options(yes=False)).execute()
    assert outcome.status == "completed"
    assert fake.operator.asked == ["Push? It may damage the screw."]


def test_side_load_setting_reaches_the_operator() -> None:
    fake = FakeStand(STAND)
    plan = Plan("test", (set_device("side", side_load_n=1000 * LBF),))
    assert Runner(fake, STAND, plan, options()).execute().status == "completed"
    assert fake.operator.side_load_n == pytest.approx(1000 * LBF)


def test_saturated_sensor_interlocks() -> None:
    fake = FakeStand(STAND)
    fake.saturate_at_s = 0.9
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    assert any(event.kind == "sensor" and "thrust_rod" in event.message for event in outcome.events)
    assert_safe(fake)


def test_silent_conditioner_trips_within_a_poll_period() -> None:
    fake = FakeStand(STAND)
    fake.conditioners.silent_at_s = 0.8
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "tripped"
    trip = next(event for event in outcome.events if event.kind == "device")
    assert 0.8 <= trip.t_s <= 0.8 + STAND.safety.conditioner_poll_period_s + 0.01
    assert_safe(fake)


def test_force_error_detector_catches_a_loop_that_cannot_follow() -> None:
    fake = FakeStand(STAND)
    fake.valve_stuck_at_s = 0.35  # early in the ramp: the force stops following the valve
    outcome = Runner(fake, STAND, ramp_hold_plan(60_000.0), options()).execute()
    assert outcome.status == "tripped"
    assert any(event.kind == "error" for event in outcome.events)
    assert_safe(fake)


def with_quick_stop_end(end: str) -> StandConfig:
    """The stand config with the drive's `quick_stop_end` set to `end`."""
    drive = STAND.devices["drive"].model_copy(update={"quick_stop_end": end})
    return STAND.model_copy(update={"devices": {**STAND.devices, "drive": drive}})


@pytest.mark.parametrize("end", ["disable", "hold"])
def test_a_drive_that_stops_by_itself_trips_and_is_watched_to_rest_before_it_is_disabled(
    end: str,
) -> None:
    """Watched to the end of its own stop; one that holds at rest (0x605A = 6), to rest."""
    holds = end == "hold"
    stand = with_quick_stop_end(end)
    fake = FakeStand(stand)
    assert fake.drive.holds_quick_stop is holds
    fake.drive.own_stop_at_s = 1.0  # a quick stop of its own, as on a lost master
    spin = Step("spin", StepKind.HOLD, motor=MotorCommand("velocity", Hold(20.0, 3.0)))
    outcome = Runner(fake, stand, Plan("test", (spin,)), options()).execute()
    assert outcome.status == "tripped"
    assert "left OPERATION ENABLED by itself: now QUICK STOP ACTIVE" in outcome.cause
    emcy = [event for event in outcome.events if event.kind == "emcy"]
    assert [(e.severity, e.source, e.message[:11]) for e in emcy] == [
        ("warning", "drive", "EMCY 0x8130")
    ]
    assert safe_event(outcome).severity == "info"
    assert fake.drive.speed_at_disable_rad_s is not None
    at_rest_rad_s = 0.01 if not holds else STOPPED_SPEED_REV_S * 2 * math.pi
    assert abs(fake.drive.speed_at_disable_rad_s) <= at_rest_rad_s  # its own stop ran to the end
    assert_safe(fake)


#: Holding torque of the let-off tests. The load it holds at rest lies between what it
#: would drive, F = 2*pi*T*eta / L = 84.1 kN (18.9 kip), and what back-drives against it,
#: F = 2*pi*T / (L*eta') = 126.9 kN (28.5 kip), for the 0.5 in lead at 0.85 and 0.78.
HELD_NM = 200.0
HELD_N = 2 * math.pi * HELD_NM / (0.5 * 0.0254 * 0.78)
#: Time from the e-stop into the let-off at which the second faults strike.
DURING_LET_OFF_S = 1.05


def held_then_estop(
    holds_quick_stop: bool,
    torque_nm: float = HELD_NM,
    load_lbf: float | None = None,
    fault: Callable[[FakeStand], None] | None = None,
    drive_answers: bool = True,
) -> tuple[FakeStand, RunOutcome]:
    """A motor holding `torque_nm` (the cylinder `load_lbf`) as the e-stop opens at 1 s.

    The stand is left safe: the drive disabled too, unless it stopped answering.
    """
    fake = FakeStand(STAND)
    fake.drive.torque_nm = torque_nm
    fake.drive.holds_quick_stop = holds_quick_stop
    fake.estop_open_at_s = 1.0
    if fault is not None:
        fault(fake)
    motor = MotorCommand("velocity", Hold(0, 3))
    if load_lbf is None:
        step = Step("hold", StepKind.HOLD, motor=motor)
    else:
        hydraulic = HydraulicCommand("force", Hold(load_lbf * LBF, 3))
        step = Step("hold", StepKind.HOLD, hydraulic=hydraulic, motor=motor, cylinder="large")
    outcome = Runner(fake, STAND, Plan("test", (step,)), options()).execute()
    assert outcome.status == "tripped"
    assert fake.valve_current_a == 0.0
    assert not fake.lines["pump_run"] and not fake.lines["unload_valve"]
    assert not fake.drive.enabled or not drive_answers
    return fake, outcome


def torque_targets(fake: FakeStand) -> tuple[np.ndarray, np.ndarray]:
    """(times, torques) the runner sent the drive in torque mode."""
    times, targets = np.array([(t, x) for t, mode, x in fake.drive.sent if mode == "torque"]).T
    return times, targets


def let_off_targets(fake: FakeStand) -> tuple[np.ndarray, np.ndarray]:
    """The let-off's ramp: the torque targets up to the first zero (the settle follows)."""
    times, targets = torque_targets(fake)
    zero = np.flatnonzero(targets == 0.0)
    end = int(zero[0]) + 1 if zero.size else targets.size
    return times[:end], targets[:end]


def test_a_held_quick_stop_lets_the_load_off_through_the_motor_at_the_unload_rate() -> None:
    """A half cosine from the held torque, steepest at the unload rate, for 28.5 kip at most."""
    fake, outcome = held_then_estop(holds_quick_stop=True)
    rate_n_per_s = STAND.safety.unload_rate_n_per_s
    ramp_s = math.pi / 2 * HELD_N / rate_n_per_s  # 126.9 kN, steepest at 200 kip/s: 224 ms
    times, targets = let_off_targets(fake)
    assert targets[0] == pytest.approx(HELD_NM, rel=1e-3), "from the torque it held: no jolt"
    assert targets[-1] == 0.0
    tau = times - times[0]
    assert targets == pytest.approx(HELD_NM * (1 + np.cos(np.pi * np.minimum(tau / ramp_s, 1))) / 2)
    assert tau[-1] == pytest.approx(ramp_s, abs=2e-3)
    steepest_nm_per_s = np.max(-np.diff(targets) / np.diff(times))
    assert steepest_nm_per_s * HELD_N / HELD_NM == pytest.approx(rate_n_per_s, rel=0.01)
    all_times, all_targets = torque_targets(fake)
    settle = all_times > times[-1]
    assert (all_targets[settle] == 0.0).all(), "then at no torque while the load left is read"
    assert all_times[-1] - times[-1] == pytest.approx(LOCKED_SETTLE_S, abs=2e-3)
    [event] = [e for e in outcome.events if "letting it off" in e.message]
    assert event.message == (
        f"the stopped motor holds {HELD_NM:.0f} N*m against the locked cylinder, 28.5 kip at"
        f" most, by the torque: letting it off through the motor's torque over"
        f" {ramp_s * 1e3:.0f} ms"
    )


@pytest.mark.parametrize(
    ("load_lbf", "let_off_lbf"), [(25_000.0, 25_000.0), (5_000.0, HELD_N / LBF)]
)
def test_the_let_off_is_timed_by_the_force_read_when_the_torque_allows_it(
    load_lbf: float, let_off_lbf: float
) -> None:
    """25 kip is a load 200 N*m can hold; 5 kip is not (a bad reading): the torque's bound."""
    fake, outcome = held_then_estop(holds_quick_stop=True, load_lbf=load_lbf)
    times, _ = let_off_targets(fake)
    ramp_s = math.pi / 2 * let_off_lbf * LBF / STAND.safety.unload_rate_n_per_s
    assert times[-1] - times[0] == pytest.approx(ramp_s, abs=2e-3)
    [event] = [e for e in outcome.events if "letting it off" in e.message]
    read = "as thrust_rod reads" if load_lbf == let_off_lbf else "at most, by the torque"
    assert f"{let_off_lbf / 1000:.1f} kip {read}" in event.message


@pytest.mark.parametrize("load_lbf", [25_000.0, 40_000.0])
def test_a_load_still_read_after_the_let_off_leaves_the_drive_stage_unconfirmed(
    load_lbf: float,
) -> None:
    """The double's cylinder keeps its load whatever the motor does: a seized screw's picture.

    40 kip is more than 200 N*m can hold: the motor never carried it, which is the point.
    Whoever goes near the stand must know, so the `safe` event is a warning.
    """
    _, outcome = held_then_estop(holds_quick_stop=True, load_lbf=load_lbf)
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    left = re.search(
        r"not confirmed: drive disabled \(thrust_rod still reads (\d+) lbf after the let-off:"
        r" the screw holds it, not the motor \(seized\?\), and the cylinder keeps it locked;"
        r" disabled with it\)",
        safe.message,
    )
    assert left is not None and float(left.group(1)) == pytest.approx(load_lbf, rel=0.01)


def test_a_reading_the_other_load_cell_does_not_bear_out_is_not_trusted() -> None:
    """The rod cell stuck at 25 kip, the bearing cell at 0.7 kip: neither times nor warns."""

    def rod_cell_stuck(fake: FakeStand) -> None:
        read = fake.read_block
        bearing = fake._index["thrust_bearing"]

        def stuck() -> AnalogBlock:
            block = read()
            if fake.clock[0] >= 0.999:
                block.values[:, bearing] = 700.0
            return block

        fake.read_block = stuck  # type: ignore[method-assign]

    fake, outcome = held_then_estop(holds_quick_stop=True, load_lbf=25_000.0, fault=rod_cell_stuck)
    times, _ = let_off_targets(fake)
    ramp_s = math.pi / 2 * HELD_N / STAND.safety.unload_rate_n_per_s
    assert times[-1] - times[0] == pytest.approx(ramp_s, abs=2e-3)
    assert "28.5 kip at most, by the torque" in "".join(e.message for e in outcome.events)
    assert safe_event(outcome).severity == "info"


def test_a_drive_that_quick_stops_again_after_it_resumed_cuts_the_let_off_short() -> None:
    def stops_again(fake: FakeStand) -> None:
        resume = fake.drive.resume

        def resume_then_stop(mode: str) -> None:
            resume(mode)
            fake.drive.own_stop_at_s = fake.clock[0] + 0.05

        fake.drive.resume = resume_then_stop  # type: ignore[method-assign]

    _, outcome = held_then_estop(holds_quick_stop=True, fault=stops_again)
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    assert "(the drive is QUICK STOP ACTIVE), with" in safe.message


def test_a_drive_that_goes_silent_during_the_let_off_is_named_with_what_was_not_let_off() -> None:
    def silent(fake: FakeStand) -> None:
        fake.drive.silent_at_s = DURING_LET_OFF_S

    _, outcome = held_then_estop(holds_quick_stop=True, fault=silent, drive_answers=False)
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    assert "the let-off was cut short" in safe.message and "not let off" in safe.message
    assert "no TPDO within 20 ms" in safe.message, "what stopped it"


def test_a_reading_behind_a_backlog_neither_times_the_let_off_nor_warns() -> None:
    """From the e-stop on, 100 scans behind at 2 kHz (50 ms): the torque's bound, nothing said."""

    def fallen_behind(fake: FakeStand) -> None:
        read = fake.read_block

        def behind() -> AnalogBlock:
            block = read()
            return replace(block, backlog_scans=100) if fake.clock[0] >= 0.999 else block

        fake.read_block = behind  # type: ignore[method-assign]

    fake, outcome = held_then_estop(holds_quick_stop=True, load_lbf=25_000.0, fault=fallen_behind)
    times, _ = let_off_targets(fake)
    ramp_s = math.pi / 2 * HELD_N / STAND.safety.unload_rate_n_per_s
    assert times[-1] - times[0] == pytest.approx(ramp_s, abs=2e-3)
    assert not [e for e in outcome.events if "after the let-off" in e.message]


def test_a_drive_that_stops_by_itself_and_holds_is_let_off_before_it_is_disabled() -> None:
    """As on a lost master: its own quick stop, held at rest, then the same let-off."""
    fake = FakeStand(STAND)
    fake.drive.holds_quick_stop = True
    fake.drive.torque_nm = HELD_NM
    fake.drive.own_stop_at_s = 1.0
    spin = Step("spin", StepKind.HOLD, motor=MotorCommand("velocity", Hold(20.0, 3.0)))
    outcome = Runner(fake, STAND, Plan("test", (spin,)), options()).execute()
    assert outcome.status == "tripped"
    times, targets = let_off_targets(fake)
    assert targets[0] == pytest.approx(HELD_NM) and targets[-1] == 0.0
    ramp_s = math.pi / 2 * HELD_N / STAND.safety.unload_rate_n_per_s
    assert times[-1] - times[0] == pytest.approx(ramp_s, abs=2e-3)
    assert safe_event(outcome).severity == "info"
    assert_safe(fake)


def test_a_drive_that_faults_during_the_let_off_leaves_it_unconfirmed_and_says_so() -> None:
    def drive_fault(fake: FakeStand) -> None:
        fake.drive.fault_at_s = DURING_LET_OFF_S

    _, outcome = held_then_estop(holds_quick_stop=True, fault=drive_fault)
    safe = safe_event(outcome)
    assert safe.severity == "warning"
    assert "not confirmed: drive disabled (the let-off was cut short" in safe.message
    assert "(the drive is FAULT), with" in safe.message and "not let off" in safe.message
    assert safe.message.endswith("disabled with it)")


def test_a_scan_lost_during_the_let_off_does_not_stop_it() -> None:
    """It needs the drive and the clock only: the drive is cycled without the scan."""

    def scan_lost(fake: FakeStand) -> None:
        fake.read_error_at_s = DURING_LET_OFF_S

    fake, outcome = held_then_estop(holds_quick_stop=True, fault=scan_lost)
    times, targets = let_off_targets(fake)
    ramp_s = math.pi / 2 * HELD_N / STAND.safety.unload_rate_n_per_s
    assert times[-1] - times[0] == pytest.approx(ramp_s, abs=2e-3)
    assert targets[-1] == 0.0 and times[-1] > DURING_LET_OFF_S + 0.1
    assert not [e for e in outcome.events if "cut short" in e.message]


@pytest.mark.parametrize(
    ("holds", "torque_nm"),
    [(False, HELD_NM), (True, 6.0)],
    ids=["drive-switched-itself-off", "less-than-1-kip-held"],
)
def test_no_let_off_without_a_held_stop_or_a_load_worth_it(holds: bool, torque_nm: float) -> None:
    """6 N*m stands for 0.86 kip: its ring is harmless, and the drive is simply switched off."""
    fake, outcome = held_then_estop(holds_quick_stop=holds, torque_nm=torque_nm)
    assert not [mode for _, mode, _ in fake.drive.sent if mode == "torque"]
    assert not [e for e in outcome.events if "letting it off" in e.message]


@pytest.mark.parametrize(
    ("torque_limit_nm", "diagnosis"),
    [
        (
            None,
            "the motor has stalled at its torque limit"
            " (jammed screw, binding nut, or more load than it can hold?)",
        ),
        (330.0, "the load is back-driving the screw past the 330 N*m the plan limits the motor to"),
    ],
)
def test_a_motor_held_at_its_torque_limit_trips_with_the_cause_the_plan_implies(
    torque_limit_nm: float | None, diagnosis: str
) -> None:
    """At the peak the screw is jammed; at a limit the plan set, the load is back-driving it."""
    peak_nm = STAND.motor.torque_constant_nm_per_a * STAND.motor.peak_current_a
    torque_nm = peak_nm if torque_limit_nm is None else torque_limit_nm
    command = MotorCommand("velocity", Hold(0.0, 3.0), torque_limit_nm=torque_limit_nm)
    outcome = one_motor_step(command, torque_nm=torque_nm)
    assert outcome.status == "tripped"
    assert outcome.cause.startswith("motor torque") and outcome.cause.endswith(diagnosis)


def test_a_position_error_under_a_torque_limit_is_not_read_as_back_driving() -> None:
    """The motor gives no torque at all: its position error is the loop's, not the load's."""
    outcome = one_motor_step(MotorCommand("position", Hold(10.0, 3.0), torque_limit_nm=330.0))
    assert outcome.status == "tripped"
    assert outcome.cause.startswith("motor position error")
    assert "back-driving" not in outcome.cause


def test_a_motor_step_limited_to_no_torque_is_refused_and_the_stand_left_safe() -> None:
    outcome = one_motor_step(MotorCommand("velocity", Hold(0.0, 1.0), torque_limit_nm=0.0))
    assert outcome.status == "aborted"
    assert outcome.cause == "a torque limit of 0 N*m leaves the motor no torque"


def one_motor_step(command: MotorCommand, torque_nm: float = 0.0) -> RunOutcome:
    """One hold step of `command` on a fake stand whose motor reports `torque_nm`, left safe."""
    fake = FakeStand(STAND)
    fake.drive.torque_nm = torque_nm
    plan = Plan("test", (Step("hold", StepKind.HOLD, motor=command),))
    outcome = Runner(fake, STAND, plan, options()).execute()
    assert_safe(fake)
    return outcome


def test_the_loop_pulses_the_watchdog_relay_four_times_per_drop_out_time() -> None:
    fake = FakeStand(STAND)
    changes: list[float] = []
    set_lines = fake.set_lines

    def recording(**states: bool) -> None:
        if "controller_ok" in states and states["controller_ok"] != fake.lines.get("controller_ok"):
            changes.append(fake.clock[0])
        set_lines(**states)

    fake.set_lines = recording  # type: ignore[method-assign]
    outcome = Runner(fake, STAND, ramp_hold_plan(), options()).execute()
    assert outcome.status == "completed"
    gaps = np.diff(changes)
    # 50 ms / 4 = 12.5 ms of stand time: the 1 ms tick that first reaches it, 13 ms apart
    assert gaps.min() == pytest.approx(0.013, abs=1e-6)
    assert gaps.max() == pytest.approx(0.013, abs=1e-6)
    assert len(changes) == pytest.approx(outcome.sim_time_s / 0.013, abs=2)


def test_a_stand_without_the_watchdog_line_pulses_nothing() -> None:
    text = STAND_PATH.read_text()
    start = text.index("[digital.controller_ok]")
    without = text[:start] + text[text.index("[digital.estop_chain]") :]
    stand = parse_stand(without, str(STAND_PATH))
    fake = FakeStand(stand)
    assert Runner(fake, stand, ramp_hold_plan(), options()).execute().status == "completed"
    assert "controller_ok" not in fake.lines


def test_a_run_stopped_before_arming_has_nothing_to_unload() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    original = fake.read_block

    def read_block():  # type: ignore[no-untyped-def]
        if fake.clock[0] >= 0.03:  # in the set-up, before the pump starts
            runner.terminate()
        return original()

    fake.read_block = read_block  # type: ignore[method-assign]
    fake.estop_open_at_s = 0.0  # an open e-stop before arming is no finding
    outcome = runner.execute()
    assert outcome.status == "aborted"
    safe = safe_event(outcome)
    assert safe.severity == "info" and "controlled unload" not in safe.message, safe.message
    assert not [e for e in outcome.events if e.severity == "trip"]
    assert_safe(fake)


def test_a_read_that_fails_as_the_unload_begins_leaves_no_unload_watch_behind() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    terminated_at(fake, runner, 1.2)
    original = fake.read_interlocks
    failures = {"left": 0}

    def read_interlocks():  # type: ignore[no-untyped-def]
        if runner.machine.state.name == "SAFING" and failures["left"] == 0:
            failures["left"] = -1  # the first read of the safe state fails, once
            raise OSError("DIO read failed")
        return original()

    fake.read_interlocks = read_interlocks  # type: ignore[method-assign]
    outcome = runner.execute()
    assert not runner._unloading
    assert "supply vented" in safe_event(outcome).message
    assert_safe(fake)


def test_on_a_paced_stand_blocking_pre_flight_calls_run_beside_the_loop() -> None:
    """A zero and a shunt check that each take a while: the scan is read all the while,
    and only ever on the loop's thread (the shunt's measurement is handed back to it)."""
    fake = FakeStand(STAND)
    loop_thread = threading.current_thread()
    readers: set[threading.Thread] = set()
    read_during_calls = {"zero": 0, "shunt": 0}
    in_call: list[str] = []
    read_block, zero, shunt_check = (
        fake.read_block,
        fake.conditioners.zero,
        fake.conditioners.shunt_check,
    )

    def reading():  # type: ignore[no-untyped-def]
        readers.add(threading.current_thread())
        if in_call:
            read_during_calls[in_call[-1]] += 1
        return read_block()

    def slow(name: str, call: Callable[..., object]) -> Callable[..., object]:
        def wrapped(*args: object) -> object:
            in_call.append(name)
            try:
                time.sleep(0.05)  # a serial exchange at 9600 baud
                return call(*args)
            finally:
                in_call.pop()

        return wrapped

    fake.read_block = reading  # type: ignore[method-assign]
    fake.conditioners.zero = slow("zero", zero)  # type: ignore[method-assign]
    fake.conditioners.shunt_check = slow("shunt", shunt_check)  # type: ignore[method-assign]
    plan = Plan("test", (set_device("cal", zero=["thrust_rod"], shunt_check=["thrust_rod"]),))
    outcome = Runner(fake, STAND, plan, options(paced=True)).execute()
    assert outcome.status == "completed", outcome.cause
    assert readers == {loop_thread}
    assert read_during_calls["zero"] > 0 and read_during_calls["shunt"] > 0
    assert any(e.kind == "shunt-cal" and "pass" in e.message for e in outcome.events)


def test_a_paced_pre_flight_call_that_fails_fails_the_run_on_the_loop_s_thread() -> None:
    fake = FakeStand(STAND)

    def broken(channel: str) -> float:
        raise DeviceSilentError("bridge_conditioner", "no reply to ZERO")

    fake.conditioners.zero = broken  # type: ignore[method-assign]
    plan = Plan("test", (set_device("cal", zero=["thrust_rod"]),))
    outcome = Runner(fake, STAND, plan, options(paced=True)).execute()
    assert outcome.status == "tripped" and "no reply to ZERO" in outcome.cause
    assert_safe(fake)


def test_a_run_that_ends_during_a_call_beside_the_loop_lets_the_call_unwind() -> None:
    """SIGTERM between the shunt check's two measurements: the shunt is still switched off."""
    fake = FakeStand(STAND)
    runner = Runner(
        fake,
        STAND,
        Plan("test", (set_device("cal", shunt_check=["thrust_rod"]),)),
        options(paced=True),
    )
    shunt = {"on": False}
    workers: list[threading.Thread] = []

    def shunt_check(channel: str, measure: Callable[[], float]) -> ShuntResult:
        workers.append(threading.current_thread())
        shunt["on"] = True
        try:
            before = measure()
            runner.terminate()  # the operator's SIGTERM arrives now
            after = measure()
        finally:
            shunt["on"] = False
        return ShuntResult(channel, 1.0, after - before, "lbf", True)

    fake.conditioners.shunt_check = shunt_check  # type: ignore[method-assign]
    outcome = runner.execute()
    assert outcome.status == "aborted" and "SIGTERM" in outcome.cause
    assert not shunt["on"]
    assert workers and not workers[0].is_alive()
    assert any(e.message.startswith("a call ended with the run") for e in outcome.events)
    assert_safe(fake)


#: The load a shunt check after arming is made under, in the two tests below.
SHUNTED_LOAD_N = 5000 * LBF


def shunt_check_cut_short(fake: FakeStand, unwinding: Callable[[], None]) -> Runner:
    """A paced run loaded to 5 kip, then a shunt check SIGTERM cuts short between its reads.

    `unwinding` is what the shunt check does as it unwinds (its SHUNT OFF exchange).
    """
    plan = Plan(
        "test",
        (
            ramp("up", "large", "force", 0.0, SHUNTED_LOAD_N, 50_000 * LBF),
            set_device("cal", shunt_check=["thrust_rod"]),
        ),
    )
    runner = Runner(fake, STAND, plan, options(paced=True))

    def shunt_check(channel: str, measure: Callable[[], float]) -> ShuntResult:
        try:
            measure()
            runner.terminate()
            measure()  # the run ends here: the call unwinds
        finally:
            unwinding()
        return ShuntResult(channel, 1.0, 1.0, "lbf", True)

    fake.conditioners.shunt_check = shunt_check  # type: ignore[method-assign]
    return runner


def test_a_loaded_stand_is_unloaded_only_once_an_interrupted_shunt_check_has_let_go(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The unload steers on the load cell: never while its bridge is still shunted."""
    monkeypatch.setattr("rig.runner.CALL_UNWIND_S", 30.0)
    fake = FakeStand(STAND)
    force_when_shunt_off: list[float] = []

    def switch_off_slowly() -> None:
        time.sleep(0.2)  # the SHUNT OFF exchange on the serial line
        force_when_shunt_off.append(fake.force_n)

    outcome = shunt_check_cut_short(fake, switch_off_slowly).execute()
    assert outcome.status == "aborted" and "SIGTERM" in outcome.cause
    assert force_when_shunt_off == [pytest.approx(SHUNTED_LOAD_N, rel=0.05)], "unloaded shunted"
    waited = [e.message for e in outcome.events if e.message.startswith("the unload waited")]
    assert len(waited) == 1 and waited[0].endswith("to switch its shunt off"), waited
    assert_safe(fake)


def test_the_load_held_for_a_shunt_check_is_still_watched_and_an_e_stop_ends_the_hold(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("rig.runner.CALL_UNWIND_S", 30.0)
    fake = FakeStand(STAND)
    shunt_off = threading.Event()
    pressed_at_s: list[float] = []

    def e_stop_while_switching_off() -> None:
        pressed_at_s.append(fake.clock[0])
        fake.estop_open_at_s = fake.clock[0]  # pressed while the load is held
        shunt_off.wait(timeout=5.0)  # the rack takes its time to answer

    runner = shunt_check_cut_short(fake, e_stop_while_switching_off)
    try:
        outcome = runner.execute()
    finally:
        shunt_off.set()
    (safe,) = [event for event in outcome.events if event.kind == "safe"]
    assert "controlled unload (interlock during the unload: " in safe.message
    found = [e for e in outcome.events if e.message.startswith("during the unload: ")]
    assert found and found[0].t_s - pressed_at_s[0] < 0.05, "the hold watched nothing"
    assert_safe(fake)


def test_a_run_that_ends_during_a_call_still_blocked_goes_safe_without_waiting_for_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A prompt left unanswered when the run ends must not hold the valve where it was."""
    monkeypatch.setattr("rig.runner.CALL_UNWIND_S", 30.0)
    fake = FakeStand(STAND)
    runner = Runner(
        fake,
        STAND,
        Plan("test", (set_device("side", side_load_n=1000 * LBF),)),
        options(paced=True),
    )
    valve_nulled = threading.Event()
    released_by_the_safe_state: list[bool] = []
    set_valve_current = fake.set_valve_current

    def watch_for_null(current_a: float) -> None:
        set_valve_current(current_a)
        if runner.machine.state is RunState.SAFING and current_a == 0.0:
            valve_nulled.set()

    def operator_does_not_answer(load_n: float) -> None:
        runner.terminate()  # SIGTERM while the prompt waits
        released_by_the_safe_state.append(valve_nulled.wait(timeout=2.0))

    fake.set_valve_current = watch_for_null  # type: ignore[method-assign]
    fake.operator.set_side_load = operator_does_not_answer  # type: ignore[method-assign]
    outcome = runner.execute()
    assert outcome.status == "aborted" and "SIGTERM" in outcome.cause
    assert released_by_the_safe_state == [True], "the safe state waited for the blocked call"
    assert_safe(fake)


def test_a_call_that_has_not_returned_after_the_safe_state_is_named_in_the_log(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("rig.runner.CALL_UNWIND_S", 0.05)
    fake = FakeStand(STAND)
    plan = Plan("test", (set_device("side", side_load_n=1000 * LBF),))
    runner = Runner(fake, STAND, plan, options(paced=True))
    never_answered = threading.Event()

    def operator_does_not_answer(load_n: float) -> None:
        runner.terminate()
        never_answered.wait(timeout=5.0)

    fake.operator.set_side_load = operator_does_not_answer  # type: ignore[method-assign]
    try:
        outcome = runner.execute()
    finally:
        never_answered.set()
    assert any("had not returned" in e.message for e in outcome.events)
    assert_safe(fake)


def test_ctrl_c_during_an_operator_call_beside_the_loop_holds_only_once_it_is_answered() -> None:
    """Two prompts at once would share the terminal: the hold's waits for the side-load one."""
    fake = FakeStand(STAND)
    plan = Plan("test", (set_device("side", side_load_n=1000 * LBF),))
    runner = Runner(fake, STAND, plan, options(paced=True))
    asked_during_the_call: list[int] = []
    set_side_load = fake.operator.set_side_load

    def operator_turns_the_rod(load_n: float) -> None:
        runner.interrupt()  # Ctrl-C once, while the side-load instruction is open
        time.sleep(0.05)
        asked_during_the_call.append(len(fake.operator.asked))
        set_side_load(load_n)

    fake.operator.set_side_load = operator_turns_the_rod  # type: ignore[method-assign]
    outcome = runner.execute()
    assert asked_during_the_call == [0]
    assert fake.operator.asked and "Ctrl-C" in fake.operator.asked[0], "the hold came after"
    assert outcome.status == "aborted"
    assert_safe(fake)


def an_operator_who_does_not_answer(fake: FakeStand) -> threading.Event:
    """Prompts stay open until the returned event is set (then they answer yes)."""
    release = threading.Event()
    asked = fake.operator.asked

    def confirm(prompt: str) -> bool:
        asked.append(prompt)
        release.wait(timeout=30)
        return True

    def decide(prompt: str) -> str:
        return "go" if confirm(prompt) else "decline"

    fake.operator.confirm = confirm  # type: ignore[method-assign]
    fake.operator.decide = decide  # type: ignore[method-assign]
    return release


def once_asked(fake: FakeStand, act: Callable[[], None]) -> None:
    """Call `act` at the first block read after a prompt has opened."""
    original = fake.read_block
    done = {"yet": False}

    def read_block():  # type: ignore[no-untyped-def]
        if fake.operator.asked and not done["yet"]:
            done["yet"] = True
            act()
        return original()

    fake.read_block = read_block  # type: ignore[method-assign]


@pytest.mark.parametrize(
    ("signal_name", "cause"),
    [
        ("interrupt", "interrupted (Ctrl-C) while the operator was asked"),
        ("terminate", "terminated (SIGTERM) while the operator was asked"),
    ],
)
def test_a_signal_at_a_gate_ends_the_run_without_a_second_prompt_or_the_step(
    signal_name: str, cause: str
) -> None:
    """The gate's question stays unanswered: no later prompt may take its reader's answer."""
    fake = FakeStand(STAND)
    release = an_operator_who_does_not_answer(fake)
    runner = Runner(fake, STAND, destructive_plan(with_gate=True), options(yes=False))
    once_asked(fake, getattr(runner, signal_name))
    try:
        outcome = runner.execute()
    finally:
        release.set()
    assert outcome.status == "aborted" and outcome.cause == cause
    assert fake.operator.asked == ["Push? It may damage the screw."]
    assert not any(event.kind == "gate" for event in outcome.events), "nobody confirmed it"
    assert fake.force_n == pytest.approx(0.0, abs=100.0), "nothing was pushed"
    assert_safe(fake)


def test_a_hold_limit_met_while_a_gate_asks_ends_the_run_instead_of_asking_again() -> None:
    held_on_pressure = STAND_PATH.read_text() + (
        '\n[safety.limits.supply_hold]\nchannel = "pressure_supply"\nhigh = "2600 psi"\n'
        'action = "hold"\n'
    )
    stand = parse_stand(held_on_pressure, str(STAND_PATH))
    fake = FakeStand(stand)
    release = an_operator_who_does_not_answer(fake)

    def supply_surges() -> None:
        fake.pressure_psi = 2700.0

    once_asked(fake, supply_surges)
    plan = Plan("test", (gate("about to push", "Push?"), hold("rest", "large", "force", 0.0, 0.2)))
    try:
        outcome = Runner(fake, stand, plan, options(yes=False)).execute()
    finally:
        release.set()
    assert outcome.status == "aborted"
    assert outcome.cause.startswith("held on a limit (") and "while the operator was asked" in (
        outcome.cause
    )
    assert fake.operator.asked == ["Push?"]
    assert_safe(fake)


def test_ctrl_c_during_the_pre_flight_ends_the_run_before_the_pump_starts() -> None:
    fake = FakeStand(STAND)
    plan = replace(ramp_hold_plan(), preflight=(set_device("auto-zero", zero=["thrust_rod"]),))
    runner = Runner(fake, STAND, plan, options())
    zero = fake.conditioners.zero
    pump_started: list[bool] = []
    set_lines = fake.set_lines

    def zero_and_interrupt(channel: str) -> float:
        runner.interrupt()
        return zero(channel)

    def recording(**states: bool) -> None:
        pump_started.append(states.get("pump_run", False))
        set_lines(**states)

    fake.conditioners.zero = zero_and_interrupt  # type: ignore[method-assign]
    fake.set_lines = recording  # type: ignore[method-assign]
    outcome = runner.execute()
    assert outcome.status == "aborted"
    assert outcome.cause == "interrupted (Ctrl-C) before the stand was armed"
    assert not any(pump_started), "the pump was never started"
    assert_safe(fake)


def test_a_pump_that_cannot_be_unloaded_leaves_the_run_unconfirmed_and_the_relay_unpulsed() -> None:
    fake = FakeStand(STAND)
    fake.estop_open_at_s = 1.0
    set_lines = fake.set_lines
    pulses_after: list[float] = []

    def stuck_pump(**states: bool) -> None:
        if states.get("pump_run") is False:
            raise OSError("DIO write failed")
        if "controller_ok" in states and any(e.kind == "safing" for e in runner.events):
            pulses_after.append(fake.clock[0])
        set_lines(**states)

    fake.set_lines = stuck_pump  # type: ignore[method-assign]
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    outcome = runner.execute()
    assert not outcome.safe_confirmed
    messages = [event.message for event in outcome.events]
    assert any("controller_ok no longer pulsed" in message for message in messages)
    stopped_s = next(e.t_s for e in outcome.events if "no longer pulsed" in e.message)
    assert all(t_s <= stopped_s for t_s in pulses_after)


def test_a_live_view_that_fails_to_take_a_block_is_dropped_and_the_run_goes_on() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    runner.sinks.append(FailingSink(RuntimeError("viewer gone"), essential=False))
    outcome = runner.execute()
    assert outcome.status == "completed" and outcome.safe_confirmed
    [stopped] = [event for event in outcome.events if event.kind == "live-view"]
    assert "viewer gone" in stopped.message and stopped.severity == "warning"


def test_a_log_short_of_room_ends_the_run_with_a_controlled_unload_and_keeps_recording() -> None:
    said = {"yet": False}

    def short_of_room_once_loaded(group: str) -> Exception | None:
        """The disk nearly full, said once the load is on."""
        if fake.force_n > 10_000 * LBF and not said["yet"]:
            said["yet"] = True
            return LogShortOfRoomError("the log has 50 MB of room left")
        return None

    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    log = NoteSink(short_of_room_once_loaded)
    runner.sinks.append(log)
    outcome = runner.execute()
    assert outcome.status == "aborted"
    assert outcome.cause == "the log cannot go on: the log has 50 MB of room left"
    assert "controlled unload" in safe_event(outcome).message, "the loop was sound: unloaded"
    assert log in runner.sinks and len(log.blocks["control"]) > 1, "the ending was still recorded"
    assert_safe(fake)


def test_a_drive_whose_cyclic_exchange_breaks_is_still_disabled_and_left_unconfirmed() -> None:
    fake = FakeStand(STAND)
    sync = fake.drive.sync

    def breaking() -> DriveReading:
        if fake.clock[0] >= 1.0:
            raise RuntimeError("PDO mapping lost")
        return sync()

    fake.drive.sync = breaking  # type: ignore[method-assign]
    command = MotorCommand("velocity", Hold(2.0, 3.0))
    plan = Plan("test", (Step("spin", StepKind.PROFILE, motor=command),))
    outcome = Runner(fake, STAND, plan, options()).execute()
    assert outcome.status == "aborted" and not outcome.safe_confirmed
    assert "not confirmed: drive disabled (PDO mapping lost; disabled without being seen to" in (
        safe_event(outcome).message
    )
    assert not fake.drive.enabled, "disabled all the same"
    assert_safe(fake)


def test_drive_values_after_the_drive_is_disabled_are_unknown_not_held() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    blocks = NoteSink()
    runner.sinks.append(blocks)
    assert runner.execute().status == "completed"
    drive, control = blocks.stacked("drive"), blocks.stacked("control")
    assert np.isfinite(drive[0]).all(), "read while the run went on"
    assert np.isnan(drive[-1]).all(), "not read once disabled at the end"
    current = [name for name, _ in CONTROL_COLUMNS].index("motor_current")
    assert np.isnan(control[-1, current]) and np.isfinite(control[0, current])


class NoteSink:
    """Keeps the blocks each group hands over; `fail` decides when an append then raises."""

    essential, failed = True, False

    def __init__(self, fail: Callable[[str], Exception | None] = lambda group: None) -> None:
        self.blocks: dict[str, list[np.ndarray]] = {}
        self.fail = fail
        self.started: list[str] = []
        self.on_step: Callable[[str], None] = lambda name: None

    @property
    def rows(self) -> dict[str, int]:
        """Rows handed over, per group."""
        return {group: sum(map(len, blocks)) for group, blocks in self.blocks.items()}

    def stacked(self, group: str) -> np.ndarray:
        return np.vstack(self.blocks[group])

    def append(self, group: str, values: np.ndarray, raw: object = None) -> None:
        self.blocks.setdefault(group, []).append(values)
        error = self.fail(group)
        if error is not None:
            raise error

    def event(self, *args: object) -> None:
        pass

    def step_started(self, index: int, name: str, kind: str, t_start_s: float) -> None:
        self.started.append(name)
        self.on_step(name)

    def step_finished(self, *args: object) -> None:
        pass


def test_the_block_that_trips_reaches_the_log_only_after_the_stand_is_made_safe() -> None:
    """The tick that trips keeps its block, but a hand-off then must not delay the safe state."""
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    handed: list[tuple[RunState, bool]] = []
    sink = NoteSink(lambda group: handed.append((runner.machine.state, tripped["now"])))
    runner.sinks.append(sink)
    tripped = {"now": False}
    original = fake.read_block

    def rail_on_a_tick_that_fills_a_hand_off() -> AnalogBlock:
        filling = len(runner._control_rows) == HANDOFF_TICKS - 1
        if runner.machine.state is RunState.RUNNING and filling and not tripped["now"]:
            tripped["now"] = True
            fake.saturate_at_s = 0.0
        return original()

    fake.read_block = rail_on_a_tick_that_fills_a_hand_off  # type: ignore[method-assign]
    assert runner.execute().status == "tripped"
    assert (RunState.RUNNING, True) not in handed
    assert (RunState.SAFING, True) in handed  # the rows, that block's too, come with the unload


def test_a_log_short_of_room_while_safing_does_not_cut_the_unload_short() -> None:
    fake = FakeStand(STAND)
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    said = {"yet": False}

    def short_once_safing(group: str) -> Exception | None:
        if runner.machine.state.name == "SAFING" and not said["yet"]:
            said["yet"] = True
            return LogShortOfRoomError("the log has 50 MB of room left")
        return None

    runner.sinks.append(NoteSink(short_once_safing))
    terminated_at(fake, runner, 1.5)
    outcome = runner.execute()
    assert said["yet"]
    assert outcome.safe_confirmed and "controlled unload" in safe_event(outcome).message
    assert any("the log cannot go on" in event.message for event in outcome.events)
    assert_safe(fake)


def test_a_hand_off_a_sink_refuses_is_neither_given_twice_nor_kept_from_the_others() -> None:
    fake = FakeStand(STAND)
    reads = {"n": 0}
    read_block = fake.read_block

    def counting():  # type: ignore[no-untyped-def]
        reads["n"] += 1
        return read_block()

    fake.read_block = counting  # type: ignore[method-assign]
    runner = Runner(fake, STAND, ramp_hold_plan(), options())
    said = {"yet": False}

    def short_on_the_drive(group: str) -> Exception | None:
        if group == "drive" and fake.force_n > 10_000 * LBF and not said["yet"]:
            said["yet"] = True
            return LogShortOfRoomError("the log has 50 MB of room left")
        return None

    refusing, other = NoteSink(short_on_the_drive), NoteSink()
    runner.sinks.extend([refusing, other])
    outcome = runner.execute()
    assert outcome.status == "aborted" and said["yet"]
    # the CAN cycle is the control tick here: one control and one drive row per tick
    for group in ("control", "drive"):
        assert other.rows[group] == refusing.rows[group] == reads["n"], f"{group}: each tick once"


def test_a_hold_already_due_as_a_gate_opens_is_held_and_asked_about_first() -> None:
    """A hold limit met on a step's last tick: the gate after it holds, then asks its question."""
    fake = FakeStand(STAND)
    fake.operator.answers = [True, True]
    plan = Plan("test", (hold("rest", "large", "force", 0.0, 0.2), gate("about to push", "Push?")))
    runner = Runner(fake, STAND, plan, options(yes=False))
    sink = NoteSink()

    def limit_met_as_the_gate_begins(name: str) -> None:
        if name == "about to push":
            runner._hold_reason = "pressure_supply reached 2700 psi"

    sink.on_step = limit_met_as_the_gate_begins
    runner.sinks.append(sink)
    outcome = runner.execute()
    assert outcome.status == "completed", outcome.cause
    assert "held on a limit" in fake.operator.asked[0] and fake.operator.asked[1] == "Push?"


def test_a_drive_watched_stopping_by_itself_is_recorded_and_then_no_longer_cycled() -> None:
    """Its readings while the procedure watches it stop are kept, not written as unknown."""
    fake = FakeStand(STAND)
    fake.drive.own_stop_at_s = 1.0
    spin = Step("spin", StepKind.HOLD, motor=MotorCommand("velocity", Hold(20.0, 3.0)))
    runner = Runner(fake, STAND, Plan("test", (spin,)), options())
    rows = NoteSink()
    runner.sinks.append(rows)
    after_disable = cycles_after_the_disable(fake)
    outcome = runner.execute()
    assert outcome.status == "tripped"
    control = rows.stacked("control")
    speed = control[:, [name for name, _ in CONTROL_COLUMNS].index("motor_speed")]
    stopping = control[:, [name for name, _ in CONTROL_COLUMNS].index("run_state")] == 4
    watched = speed[stopping]
    assert np.isfinite(watched[1 : len(watched) // 2]).all(), "read while it stopped"
    assert np.nanmax(np.abs(watched)) > 1.0, "the stop is in the record, from speed"
    assert after_disable == [], "the drive is no longer cycled once disabled"


def cycles_after_the_disable(fake: FakeStand) -> list[str]:
    """The drive's sync and send calls made after its disable, in order (filled as it runs)."""
    calls: list[str] = []
    disabled = {"yet": False}
    for name in ("sync", "send"):
        original = getattr(fake.drive, name)

        def noting(*args: object, _name: str = name, _call: Any = original) -> object:
            if disabled["yet"]:
                calls.append(_name)
            return _call(*args)

        setattr(fake.drive, name, noting)
    disable = fake.drive.disable

    def disabling() -> None:
        disable()
        disabled["yet"] = True

    fake.drive.disable = disabling  # type: ignore[method-assign]
    return calls


def test_a_drive_whose_quick_stop_fails_is_disabled_and_no_longer_cycled() -> None:
    fake = FakeStand(STAND)

    def no_quick_stop() -> None:
        raise RuntimeError("quick stop refused")

    fake.drive.quick_stop = no_quick_stop  # type: ignore[method-assign]
    fake.estop_open_at_s = 1.0
    spin = Step("spin", StepKind.HOLD, motor=MotorCommand("velocity", Hold(20.0, 3.0)))
    after_disable = cycles_after_the_disable(fake)
    outcome = Runner(fake, STAND, Plan("test", (spin,)), options()).execute()
    assert "not confirmed: drive disabled (quick stop refused; disabled without being seen" in (
        safe_event(outcome).message
    )
    assert after_disable == [], "no cycle reaches a drive disabled while the supply vents"
    assert_safe(fake)
