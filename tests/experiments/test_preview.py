"""Every experiment previews cleanly with its defaults and refuses what the stand cannot do."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from rig.cli import main
from rig.config import load_stand
from rig.planning import RunRequest, prepare
from rig.preview import PlanCheck, Violation, check_plan
from rig.sequence import (
    HydraulicCommand,
    LevelCrossing,
    MotorCommand,
    Plan,
    Step,
    StepKind,
    preflight,
    set_device,
)
from rig.waveforms import Hold, Ramp, Sequence, Waveform, Window

EXPERIMENTS = [
    "transient",
    "transverse",
    "friction",
    "duty_cycle",
    "passive_damping",
    "stiff_arm",
    "load_tracking",
]


def preview(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict]:
    status = main(["preview", *args, "--json"])
    return status, json.loads(capsys.readouterr().out)


def test_all_are_registered(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list", "--json"]) == 0
    names = {row["name"] for row in json.loads(capsys.readouterr().out)["experiments"]}
    assert set(EXPERIMENTS) <= names


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_defaults_pass_preview(experiment: str, capsys: pytest.CaptureFixture[str]) -> None:
    status, report = preview(capsys, experiment)
    assert status == 0, report["violations"]
    assert report["ok"] is True
    assert report["experiment"] == experiment
    assert report["steps"], "a plan has steps"
    for row in report["steps"]:
        assert {"index", "name", "kind", "duration_s"} <= set(row)


@pytest.mark.parametrize(
    ("phase", "bound"),
    [("-20 deg", "below the minimum 0 deg"), ("2000 deg", "above the maximum 180 deg")],
)
def test_a_phase_target_outside_0_to_180_degrees_is_refused(
    phase: str, bound: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A lag target a measured phase can never meet (or always meets) is a typo."""
    status, report = preview(capsys, "duty_cycle", "--set", f"phase_target={phase}")
    assert status == 2
    assert f"parameter 'phase_target': {phase} is {bound}" in report["error"]


@pytest.mark.parametrize(
    ("experiment", "override", "parameter", "words"),
    [
        ("transient", "peak_force=120 kip", "peak_force", "rating"),
        ("transient", "design_shock=130 kip", "design_shock", "relief"),
        ("transverse", "speed=10 in/s", "speed", "gal/min"),
        ("transverse", "side_load=2500 lbf", "side_load", "spring"),
        ("transverse", "axial_load=40 kip", "axial_load", "relief"),
        ("passive_damping", "amplitude_pp=2 in", "amplitude_pp", "gal/min"),
        ("friction", "speeds=40 in/s,1 in/s,2 in/s", "speeds", "rpm"),
        ("stiff_arm", "peak_force=110 kip", "peak_force", "rating"),
        ("load_tracking", "mean_force=110 kip", "mean_force", "rating"),
        ("passive_damping", "cycles=100000000", "plan", "days"),
        ("transverse", "cycles=999999999999999999999", "plan", "days"),
        ("transient", "levels=30 kip, 10 kip", "levels", "must rise"),
        ("transient", "levels=10 kip, 10 kip", "levels", "must rise"),
        ("transverse", "stroke=14 in", "stroke", "half the medium cylinder's"),
        ("transverse", "acceleration=8 in/s^2", "acceleration", "needs 4.5 in to reach 6 in/s"),
        ("friction", "axial_loads=2 kip", "axial_loads", "at least two different loads"),
        ("transient", "holding_torque=0 N*m", "holding_torque", "no torque to hold the nut"),
        ("transient", "holding_torque=5000 N*m", "holding_torque", "exceeds the motor's peak"),
    ],
)
def test_out_of_rating_is_refused_naming_the_parameter(
    experiment: str,
    override: str,
    parameter: str,
    words: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, report = preview(capsys, experiment, "--set", override)
    assert status == 2
    assert report["ok"] is False
    assert report["error"].startswith("parameter ")
    named = [v for v in report["violations"] if v["parameter"] == parameter]
    assert named, report["violations"]
    assert any(words in v["message"] for v in named)


def test_a_peak_above_what_the_cylinder_pushes_against_back_pressure_is_warned_about(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """4.25 in bore, 2 in rod: 2500 psi x 14.186 in^2 - 50 psi x 11.044 in^2 = 34.91 kip."""
    status, report = preview(capsys, "load_tracking", "--set", "amplitude=4.95 kip")
    assert status == 0 and report["ok"] is True
    flatten = [w for w in report["warnings"] if "the peak will flatten" in w["message"]]
    assert [w["parameter"] for w in flatten] == ["amplitude"]
    status, report = preview(capsys, "load_tracking", "--set", "amplitude=4.85 kip")
    assert not [w for w in report["warnings"] if "the peak will flatten" in w["message"]]


def test_run_refuses_what_preview_refuses_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arguments = ["run", "transient", "--set", "peak_force=120 kip", "--yes", "--out", str(tmp_path)]
    assert main(arguments) == 2
    message = capsys.readouterr().err
    assert (
        message.count("\n") == 1 and message.startswith("rig: error:") and "peak_force" in message
    )
    assert not tmp_path.exists() or not list(tmp_path.iterdir())


def test_destructive_steps_on_the_hardware_are_refused_by_preview_and_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status, report = preview(capsys, "transient", "--backend", "hardware")
    assert status == 2
    refused = {
        v["step"] for v in report["violations"] if v["parameter"] == "stand.allow_destructive"
    }
    destructive = {row["name"] for row in report["steps"] if row["destructive"]}
    assert destructive and refused == destructive
    assert preview(capsys, "transient", "--backend", "sim")[0] == 0, "the simulated stand may"
    arguments = ["run", "transient", "--backend", "hardware", "--yes", "--out", str(tmp_path)]
    assert main(arguments) == 2
    assert "stand.allow_destructive" in capsys.readouterr().err


def test_a_plan_with_gates_and_no_terminal_needs_yes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    assert main(["run", "transient", "--out", str(tmp_path)]) == 2
    assert "--yes" in capsys.readouterr().err


def test_duty_cycle_plays_profiles_from_a_log_s_series(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t_s = np.arange(0.0, 10.0, 0.01)
    path = tmp_path / "ascent.h5"
    with h5py.File(path, "w") as log:
        for name, values, units in (
            ("axial_position", 0.5 * np.sin(2 * np.pi * 0.2 * t_s), "in"),
            ("thrust_rod", 5000.0 + 2000.0 * np.sin(2 * np.pi * 0.2 * t_s), "lbf"),
        ):
            series = log.create_dataset(f"/channels/{name}", data=values)
            series.attrs.update({"rate_hz": 100.0, "t0_s": 0.0, "units": units})
    status, report = preview(
        capsys,
        "duty_cycle",
        "--set",
        f"profile={path}:/channels/axial_position",
        "--set",
        f"load_profile={path}:/channels/thrust_rod",
    )
    assert status == 0, report["violations"]
    assert any(row["name"] == "profile" for row in report["steps"])
    status, report = preview(capsys, "duty_cycle", "--set", f"profile={path}:/channels/thrust_rod")
    assert status == 2, "a force series is not a position profile"


def write_startup_csv(path: Path, rows: list[tuple[float, float]]) -> Path:
    path.write_text("t_s,force_lbf\n" + "".join(f"{t},{f}\n" for t, f in rows))
    return path


def test_a_measured_startup_transient_is_played_as_recorded_from_rest_and_back(
    tmp_path: Path,
) -> None:
    """20 kip to 60 kip and down to 10 kip: ramps at load_rate join it to rest both ways."""
    rows = [(0.0, 20_000.0), (0.1, 60_000.0), (0.3, -30_000.0), (0.5, 10_000.0)]
    path = write_startup_csv(tmp_path / "startup.csv", rows)
    overrides = (f"startup_profile={path}", "load_rate=100 kip/s", "settle_time=1 s")
    prepared = prepare(RunRequest("transient", overrides=overrides))
    (step,) = [s for s in prepared.plan.steps if s.name.startswith("startup transient (")]
    assert step.name == "startup transient (60 kip measured, startup.csv)"
    assert step.hydraulic is not None
    waveform = step.hydraulic.waveform
    ramp_in_s = 20_000.0 / 100_000.0
    for t_s, force_lbf in rows:
        assert waveform.sample(ramp_in_s + t_s) == pytest.approx(force_lbf * KIP_N / 1000)
    assert waveform.sample(0.0) == 0.0
    assert waveform.duration_s == pytest.approx(ramp_in_s + 0.5 + 10_000.0 / 100_000.0 + 1.0)
    assert waveform.sample(waveform.duration_s) == 0.0


def test_the_campaign_escalates_to_the_measured_startup_s_peak_not_peak_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_startup_csv(tmp_path / "startup.csv", [(0.0, 0.0), (0.1, -45_000.0), (0.2, 0.0)])
    status, report = preview(capsys, "transient", "--set", f"startup_profile={path}")
    assert status == 2
    (refused,) = report["violations"]
    assert (
        refused["parameter"] == "levels" and "the measured startup (45 kip)" in refused["message"]
    )
    status, report = preview(
        capsys, "transient", "--set", f"startup_profile={path}", "--set", "levels=10 kip, 25 kip"
    )
    assert status == 0, report["violations"]


def test_a_startup_profile_that_cannot_be_read_is_refused_naming_the_parameter(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "startup.csv"
    path.write_text("t_s,force_kip\n0,0\n0.1,50\n")
    status = main(["preview", "transient", "--set", f"startup_profile={path}"])
    assert status == 2
    message = capsys.readouterr().err
    assert "startup_profile" in message and "no column 'force_lbf'" in message


def test_a_load_beyond_relief_is_refused_without_a_flow_warning_that_says_nothing(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, report = preview(capsys, "transverse", "--set", "axial_load=40 kip")
    assert status == 2
    assert all("relief" in refusal["message"] for refusal in report["violations"])
    assert not [w for w in report["warnings"] if "gal/min" in w["message"]]


def test_a_step_meant_to_outrun_the_pump_is_warned_about_not_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, report = preview(capsys, "passive_damping")
    assert status == 0
    warned = [w for w in report["warnings"] if w["parameter"] == "rolloff_frequencies"]
    assert warned and all("more than the pump's" in w["message"] for w in warned)
    beyond = {row["name"] for row in report["steps"] if (row["flow_gal_min"] or 0) > 26.0}
    assert {w["step"] for w in warned} == beyond


def test_the_transient_ringing_ends_at_rest_so_its_hold_joins_without_a_step() -> None:
    overrides = ("frequency=5 Hz", "decay_time=0.25 s")  # 5 decay times are not a zero crossing
    prepared = prepare(RunRequest("transient", overrides=overrides))
    transients = [s for s in prepared.plan.steps if "transient" in s.name and s.hydraulic]
    assert transients
    for step in transients:
        assert step.hydraulic is not None
        waveform = step.hydraulic.waveform
        t_s = np.arange(0.0, waveform.duration_s, 1e-4)
        steps = np.abs(np.diff(waveform.value(t_s)))
        assert steps.max() <= 1.01 * waveform.max_rate() * 1e-4, step.name


STAND = load_stand(Path(__file__).resolve().parents[2] / "configs" / "stand.toml")
KIP_N = 4448.2216152605
INCH_M = 0.0254


def check_steps(*steps: Step) -> PlanCheck:
    return check_plan(Plan("hand-made", steps), STAND, 2000.0)


def load_step(name: str, mode: str, waveform: Waveform, **options: Any) -> Step:
    absolute = options.pop("absolute", True)
    command = HydraulicCommand(mode, waveform, absolute=absolute)  # type: ignore[arg-type]
    return Step(name, StepKind.PROFILE, hydraulic=command, cylinder="large", **options)


def jump_messages(found: list[Violation]) -> list[tuple[str | None, str]]:
    return [(v.step, v.message) for v in found if "jumps" in v.message]


def test_a_force_command_that_jumps_is_warned_about_not_refused() -> None:
    check = check_steps(
        load_step("load", "force", Sequence((Hold(0.0, 1.0), Hold(10 * KIP_N, 1.0))))
    )
    assert check.ok
    [(step, message)] = jump_messages(check.warnings)
    assert step == "load"
    assert "from 0 lbf to 10 kip at 1 s into the step" in message


def test_a_displacement_command_that_jumps_is_refused_unless_meant_to_be_flow_limited() -> None:
    jumping = Sequence((Ramp(0.0, 0.5 * INCH_M, 1.0), Hold(-0.5 * INCH_M, 1.0)))
    refused = check_steps(load_step("stroke", "displacement", jumping))
    [(_, message)] = jump_messages(refused.violations)
    assert "from 0.5 in to -0.5 in at 1 s into the step" in message
    warned = check_steps(
        load_step("stroke", "displacement", jumping, settings={"flow_limited_ok": True})
    )
    assert warned.ok and len(jump_messages(warned.warnings)) == 1


def test_a_step_that_starts_away_from_the_setpoint_held_since_the_last_one_jumps() -> None:
    up = load_step("up", "force", Ramp(0.0, 10 * KIP_N, 1.0))
    gate_between = Step("look", StepKind.GATE, prompt="ok?")
    check = check_steps(up, gate_between, load_step("hold", "force", Hold(5 * KIP_N, 1.0)))
    [(step, message)] = jump_messages(check.warnings)
    assert (
        step == "hold"
        and "from 10 kip to 5000 lbf at its start, away from where the step before left" in message
    )
    joined = check_steps(up, gate_between, load_step("hold", "force", Hold(10 * KIP_N, 1.0)))
    assert jump_messages(joined.warnings) == []
    # a step that may end early leaves the setpoint unknown: nothing to compare with
    early = load_step(
        "up", "force", Ramp(0.0, 10 * KIP_N, 1.0), end_on=(LevelCrossing("axial_load", 5e3),)
    )
    assert (
        jump_messages(check_steps(early, load_step("hold", "force", Hold(0.0, 1.0))).warnings) == []
    )


def test_a_relative_command_must_start_at_zero_and_a_motor_position_may_not_jump() -> None:
    away = load_step("back", "displacement", Ramp(INCH_M, 0.0, 5.0), absolute=False)
    [(_, message)] = jump_messages(check_steps(away).violations)
    assert "by 1 in at its start: the command is added to where the axis stands" in message
    turns = Sequence((Hold(0.0, 1.0), Hold(2 * math.pi, 1.0)))
    motor = Step("turn", StepKind.PROFILE, motor=MotorCommand("position", turns))
    [(_, message)] = jump_messages(check_steps(motor).violations)
    assert "motor position command jumps by 1 rev of the screw at 1 s" in message


def motor_step(name: str, waveform: Waveform, relative: bool = True) -> Step:
    command = MotorCommand("position", waveform, relative=relative)
    return Step(name, StepKind.PROFILE, motor=command)


def test_a_motor_position_step_must_start_where_the_motor_target_stands() -> None:
    turn = 2 * math.pi
    # relative: from where the motor stands, so it must start at 0
    [(step, _)] = jump_messages(check_steps(motor_step("back", Ramp(turn, 0.0, 1.0))).violations)
    assert step == "back"
    # absolute (from the angle at arming): the first must start at 0, the next where it left off
    out = motor_step("out", Ramp(0.0, turn, 1.0), relative=False)
    home = motor_step("home", Ramp(turn, 0.0, 1.0), relative=False)
    assert jump_messages(check_steps(out, home).violations) == []
    [(step, message)] = jump_messages(check_steps(home).violations)
    assert step == "home" and "by 1 rev of the screw at its start" in message
    # a velocity step moves the motor by an amount the plan does not fix: nothing to compare
    spin = Step("spin", StepKind.PROFILE, motor=MotorCommand("velocity", Hold(1.0, 1.0)))
    assert jump_messages(check_steps(spin, home).violations) == []


def test_a_part_that_lasts_no_time_is_never_played_and_makes_no_jump() -> None:
    blip = Sequence((Ramp(0.0, INCH_M, 1.0), Hold(3 * INCH_M, 0.0), Ramp(INCH_M, 0.0, 1.0)))
    assert jump_messages(check_steps(load_step("stroke", "displacement", blip)).violations) == []


def test_a_jump_at_the_end_of_one_window_is_reported_once_in_that_window() -> None:
    source = Sequence((Hold(0.0, 1.0), Hold(INCH_M, 1.0)))
    first = load_step("first", "displacement", Window(source, 0.0, 1.0))
    second = load_step("second", "displacement", Window(source, 1.0, 1.0))
    [(step, message)] = jump_messages(check_steps(first, second).violations)
    assert step == "first" and "from 0 in to 1 in at 1 s into the step" in message


def test_a_set_device_step_may_set_only_what_the_runner_can_on_conditioned_channels() -> None:
    """A misspelt setting or channel is refused by preview, not found after the pre-flight."""
    check = check_steps(
        set_device("typo", side_lod_n=100.0),
        set_device("zero", zero=["thrust_rod", "no_such_channel"]),
        set_device("shunt", shunt_check=["motor_current"]),
    )
    messages = {violation.step: violation.message for violation in check.violations}
    assert (
        "sets side_lod_n; a set-device step may set side_load_n, zero, shunt_check"
        in (messages["typo"])
    )
    assert "would zero no_such_channel, not on a signal conditioner" in messages["zero"]
    assert "thrust_rod" not in messages["zero"].split(";")[0]
    assert "would shunt-check motor_current" in messages["shunt"]
    assert check_steps(*preflight(zero=["thrust_rod"], shunt_check=["thrust_rod"])).ok


def test_the_step_table_reads_each_command_as_an_operator_would_say_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, checked = preview(capsys, "transverse")
    commands = [row["command"] for row in checked["steps"]]
    assert "zero thrust_rod, thrust_bearing" in commands[0]
    assert "side load 1000 lbf" in commands
    assert "force ramp 0 lbf to 30 kip" in commands
    assert "force hold at 30 kip" in commands
    assert any(command.startswith("force ramp 30 kip to 0 lbf") for command in commands)


def test_a_load_the_motor_cannot_hold_is_refused_and_one_above_its_rating_warned_about(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Holding F on the 0.5 in lead takes F L / 2π: 80 kip is 719 N*m, 45 kip 405 N*m.

    The stall detector trips at 95 % of 3.0 N*m/A x 250 A = 712 N*m; the rating
    is 3.0 N*m/A x 110 A = 330 N*m.
    """
    large = ["--set", "cylinder=large"]
    status, refused = preview(capsys, "load_tracking", *large, "--set", "mean_force=75 kip")
    assert status == 2 and not refused["ok"]
    [violation] = refused["violations"]
    assert violation["parameter"] == "amplitude" and violation["step"] == "sine"
    assert (
        "holding the nut against 80 kip on the screw's 0.5 in lead takes 719 N*m"
        in (violation["message"])
    )
    assert "stall detector trips at 712 N*m" in violation["message"]
    status, warned = preview(capsys, "load_tracking", *large, "--set", "mean_force=45 kip")
    assert status == 0
    hold = next(w for w in warned["warnings"] if w["step"] == "hold")
    assert "holding the nut against 45 kip takes 405 N*m" in hold["message"]
    assert "draws 135 A against a rated 110 A" in hold["message"]


@pytest.mark.parametrize(
    ("experiment", "parameter"),
    [
        ("stiff_arm", "frequency"),
        ("passive_damping", "frequency"),
        ("passive_damping", "sweep_frequencies"),
        ("load_tracking", "frequency"),
        ("transient", "frequency"),
        ("transient", "oscillation_frequencies"),
    ],
)
def test_a_frequency_past_what_the_loop_follows_is_refused_naming_it(
    experiment: str, parameter: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tenth of the 1 kHz control rate; 1e300 Hz used to overflow or pass with no time."""
    assert main(["preview", experiment, "--set", f"{parameter}=1e300 Hz"]) == 2
    [line] = capsys.readouterr().err.splitlines()
    assert f"parameter {parameter!r}: 1e+300 Hz is above the maximum 100 Hz" in line
