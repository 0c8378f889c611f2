"""The force loop's motion compensation on the simulated stand: the load held while the nut strokes.

transverse holds 30 kip on the medium cylinder while the motor strokes the
nut 2 in each way at 2 in/s. The piston rides with the nut, so the valve
must pass the flow of that motion: with the compensation the valve opens
for it as the nut starts; without it the force error has to ask for it
first, and the load sags while the nut moves out.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from experiments.logdata import LogData
from rig.cli import main
from rig.config import StandConfig, load_stand
from rig.control import Pidf
from rig.runner import Runner
from rig.safety import RunState
from rig.sequence import HydraulicCommand, MotorCommand, Plan, hold, profile, ramp
from rig.waveforms import Hold
from tests.runtime.fake_stand import FakeStand, sim_run_options

STAND_PATH = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
STAND = load_stand(STAND_PATH)
TARGET_LBF = 30_000.0
LBF_N = 4.4482216152605


def stroked_out_rms_error_lbf(tmp_path: Path, share: float) -> float:
    """RMS of thrust_rod minus its 30 kip target while the nut moves out."""
    data = tomllib.loads(STAND_PATH.read_text())
    data["control"]["medium"]["force"]["motion_compensation"] = share
    drive = data["devices"]["drive"]
    drive["eds"] = str(STAND_PATH.parent / drive["eds"])
    config = tmp_path / f"stand-{share:g}.toml"
    config.write_bytes(tomli_w.dumps(data).encode())
    out = tmp_path / f"runs-{share:g}"
    arguments = ["run", "transverse", "--config", str(config), "--out", str(out), "--yes"]
    for override in ("cycles=2", "speed=2 in/s", "stroke=2 in"):
        arguments += ["--set", override]
    assert main(arguments) == 0
    [log_path] = out.glob("*.h5")
    with LogData(log_path) as log:
        t0_s, t1_s = log.span(log.step("stroking"))
        speed_t, speed_rev_s = log.read_series("screw_speed", t0_s, t1_s)
        force_t, force_lbf = log.series("thrust_rod", t0_s, t1_s)
    moving_out = np.interp(force_t, speed_t, speed_rev_s) > 0.5
    assert moving_out.sum() > 0.5 * 2000, "the nut moved out for more than half a second"
    return float(np.sqrt(np.mean((force_lbf[moving_out] - TARGET_LBF) ** 2)))


def test_the_load_holds_while_the_nut_moves_out_with_compensation_and_sags_without(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    compensated = stroked_out_rms_error_lbf(tmp_path, 1.0)
    uncompensated = stroked_out_rms_error_lbf(tmp_path, 0.0)
    capsys.readouterr()
    assert compensated < 0.03 * TARGET_LBF
    assert compensated < 0.5 * uncompensated


def stand_with_compensation(share: float) -> StandConfig:
    """The shipped stand with every force loop's motion compensation set to `share`."""
    control = {
        name: gains.model_copy(
            update={"force": gains.force.model_copy(update={"motion_compensation": share})}
        )
        for name, gains in STAND.control.items()
    }
    return STAND.model_copy(update={"control": control})


def valve_currents_a(stand: StandConfig, torque_limit_nm: float | None) -> list[float]:
    """Valve commands of a 20 kip hold on the large cylinder while the motor turns the screw."""
    turn = MotorCommand("velocity", Hold(math.pi, 1.0), torque_limit_nm=torque_limit_nm)
    plan = Plan(
        "compensation",
        (
            ramp("load", "large", "force", 0.0, 20_000 * LBF_N, 40_000 * LBF_N),
            profile(
                "turn",
                "large",
                HydraulicCommand("force", Hold(20_000 * LBF_N, 1.0)),
                turn,
            ),
        ),
    )
    fake = FakeStand(stand)
    assert Runner(fake, stand, plan, sim_run_options()).execute().status == "completed"
    return fake.valve_history


def test_the_motor_turning_the_screw_opens_the_valve_for_the_nut_s_motion() -> None:
    """0.25 in/s of the nut out on the 8 in bore under 20 kip: 1.3 mA more, opening P to A."""
    compensated = valve_currents_a(stand_with_compensation(1.0), torque_limit_nm=None)
    plain = valve_currents_a(stand_with_compensation(0.0), torque_limit_nm=None)
    ticks = min(len(compensated), len(plain))
    differences = np.subtract(compensated[:ticks], plain[:ticks])
    largest = differences[np.argmax(np.abs(differences))]
    assert largest > 1e-3, "more current, and of the sign that extends the piston"


def test_a_torque_limited_motor_lets_the_load_move_the_nut_uncompensated() -> None:
    compensated = valve_currents_a(stand_with_compensation(1.0), torque_limit_nm=500.0)
    plain = valve_currents_a(stand_with_compensation(0.0), torque_limit_nm=500.0)
    assert compensated == plain


def armed_runner(stand: StandConfig = STAND, coupled: bool = True) -> Runner:
    """A runner as it stands mid-plan: the large cylinder in force control, the drive enabled."""
    plan = Plan("compensation", (hold("hold", "large", "force", 20_000 * LBF_N, 1.0),))
    if not coupled:
        plan = replace(plan, motor_coupled=False)
    runner = Runner(FakeStand(stand), stand, plan, sim_run_options())
    runner._hydraulic.cylinder, runner._hydraulic.mode = "large", "force"
    runner._motor.enabled = True
    runner._motor.mode = "velocity"
    runner._motor.command = MotorCommand("velocity", Hold(math.pi, 1.0))
    runner._drive = replace(runner._drive, screw_speed_rev_s=0.5)
    return runner


#: The nut's speed at 0.5 rev/s of the 0.5 in lead screw, m/s.
NUT_SPEED_M_S = 0.5 * 0.5 * 0.0254


def test_the_imposed_speed_is_the_drive_s_screw_speed_through_the_lead() -> None:
    assert armed_runner()._imposed_nut_speed_m_s() == pytest.approx(NUT_SPEED_M_S)


@pytest.mark.parametrize(
    "case",
    [
        "drive disabled",
        "coupling removed",
        "safe state",
        "torque mode",
        "torque limited",
        "no command",
        "speed not read",
    ],
)
def test_no_compensation_where_the_motor_does_not_impose_the_motion(case: str) -> None:
    runner = armed_runner(coupled=case != "coupling removed")
    motor = runner._motor
    if case == "drive disabled":
        motor.enabled = False
    elif case == "safe state":
        runner.machine.state = RunState.SAFING
    elif case == "torque mode":
        motor.mode = "torque"
    elif case == "torque limited":
        motor.command = MotorCommand("velocity", Hold(math.pi, 1.0), torque_limit_nm=500.0)
    elif case == "no command":
        motor.command = None
    elif case == "speed not read":
        runner._drive = replace(runner._drive, screw_speed_rev_s=math.nan)
    assert runner._imposed_nut_speed_m_s() == 0.0


def test_a_late_tick_keeps_the_last_on_time_tick_s_compensation() -> None:
    runner = armed_runner()
    force_n = 20_000 * LBF_N
    on_time_a = runner._compensation_now(force_n)
    assert on_time_a == pytest.approx(
        runner._motion_compensation().current_a(NUT_SPEED_M_S, force_n)
    )
    assert on_time_a > 0
    runner._drive = replace(runner._drive, screw_speed_rev_s=2.0)
    runner._watchdog.late_in_a_row = 1
    assert runner._compensation_now(force_n) == on_time_a
    runner._watchdog.late_in_a_row = 0
    assert runner._compensation_now(force_n) == pytest.approx(4 * on_time_a)


def test_a_force_loop_taking_over_while_the_nut_moves_carries_the_compensation(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Displacement, then force control, the screw turning at 0.5 rev/s through both steps.

    The force loop's bumpless transfer must count the compensation of the
    nut's motion, or the valve jumps by it on the first force tick.
    """
    turning = MotorCommand("velocity", Hold(math.pi, 0.5))
    plan = Plan(
        "takeover",
        (
            ramp("load", "large", "force", 0.0, 20_000 * LBF_N, 40_000 * LBF_N),
            profile("position", "large", HydraulicCommand("displacement", Hold(0.0, 0.5)), turning),
            profile(
                "force", "large", HydraulicCommand("force", Hold(20_000 * LBF_N, 0.5)), turning
            ),
        ),
    )
    carried: list[tuple[float, float]] = []
    transfer = Pidf.transfer

    def recording_transfer(self: Pidf, *args: float, feedforward: float = 0.0) -> None:
        feedback = args[2]
        carried.append((feedback, feedforward))
        transfer(self, *args, feedforward=feedforward)

    monkeypatch.setattr(Pidf, "transfer", recording_transfer)
    runner = Runner(FakeStand(STAND), STAND, plan, sim_run_options())
    assert runner.execute().status == "completed"
    *_, (_, into_displacement), (force_n, into_force) = carried  # the first: the arming's
    assert into_displacement == 0.0
    expected_a = runner._motion_compensation().current_a(NUT_SPEED_M_S, force_n)
    assert expected_a > 1e-3
    assert into_force == pytest.approx(expected_a, rel=1e-6)
