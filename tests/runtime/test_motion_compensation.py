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
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from experiments.logdata import LogData
from rig.cli import main
from rig.config import StandConfig, load_stand
from rig.runner import Runner, RunOptions
from rig.sequence import HydraulicCommand, MotorCommand, Plan, profile, ramp
from rig.waveforms import Hold
from tests.runtime.fake_stand import FakeStand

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
    options = RunOptions(
        backend="sim",
        scan_rate_hz=2000.0,
        control_rate_hz=1000.0,
        can_cycle_rate_hz=1000.0,
        late_tick_threshold=50,
        yes=True,
    )
    assert Runner(fake, stand, plan, options).execute().status == "completed"
    return fake.valve_history


def test_the_motor_turning_the_screw_opens_the_valve_for_the_nut_s_motion() -> None:
    """0.25 in/s of the nut on the 8 in bore under 20 kip: about 1.3 mA more at first."""
    compensated = valve_currents_a(stand_with_compensation(1.0), torque_limit_nm=None)
    plain = valve_currents_a(stand_with_compensation(0.0), torque_limit_nm=None)
    ticks = min(len(compensated), len(plain))
    assert max(abs(a - b) for a, b in zip(compensated[:ticks], plain[:ticks], strict=True)) > 1e-3


def test_a_torque_limited_motor_lets_the_load_move_the_nut_uncompensated() -> None:
    compensated = valve_currents_a(stand_with_compensation(1.0), torque_limit_nm=500.0)
    plain = valve_currents_a(stand_with_compensation(0.0), torque_limit_nm=500.0)
    assert compensated == plain
