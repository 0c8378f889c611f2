"""The stand config loads into typed, immutable SI values that match the specification."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pydantic
import pytest

from drivers.drive402 import Cia402Params
from rig.backends.common import cia402
from rig.cli import main
from rig.config import StandConfig, load_stand
from rig.units import QuantityError, parse_quantity
from tests.stand_files import stand_with_line

STAND = Path(__file__).resolve().parents[2] / "configs" / "stand.toml"
LBF_N = 4.4482216152605
IN_M = 0.0254
PSI_PA = 6894.757293168


@pytest.fixture(scope="module")
def stand() -> StandConfig:
    return load_stand(STAND)


def test_quantities_are_converted_to_si(stand: StandConfig) -> None:
    assert stand.frame.transient_rating_n == pytest.approx(100_000 * LBF_N)
    assert stand.hydraulics.pump.relief_pressure_pa == pytest.approx(2500 * PSI_PA)
    assert stand.hydraulics.pump.flow_m3_s == pytest.approx(26 * 231 * IN_M**3 / 60)
    assert stand.cylinders["medium"].bore_m == pytest.approx(4.25 * IN_M)
    assert stand.transverse_loader.spring_rate_n_per_m == pytest.approx(1650 * LBF_N / IN_M)
    assert stand.bearings.min_axial_load_n == pytest.approx(20 * LBF_N)


def test_the_specifications_numbers_are_consistent(stand: StandConfig) -> None:
    relief = stand.hydraulics.pump.relief_pressure_pa
    large = stand.cylinders["large"]
    assert large.cap_area_m2 * relief / LBF_N == pytest.approx(125_664, rel=1e-3)
    medium = stand.cylinders["medium"]
    flow_at_7_in_s = medium.cap_area_m2 * 7 * IN_M * 60 / (231 * IN_M**3)
    assert flow_at_7_in_s == pytest.approx(25.8, abs=0.05)
    small = stand.cylinders["small"]
    peak_speed = math.pi * 6 * 1.3 * IN_M
    assert small.cap_area_m2 * peak_speed * 60 / (231 * IN_M**3) == pytest.approx(25.3, abs=0.1)


def test_channel_quantities_stay_in_channel_units(stand: StandConfig) -> None:
    thrust = stand.channels["thrust_rod"]
    assert thrust.units == "lbf"
    assert thrust.range == pytest.approx(100_000)
    assert thrust.volts_per_unit == pytest.approx(2.0031e-3 * 10 * 399.4 / 100_000)
    assert stand.safety.limits["rod_force"].high == pytest.approx(105_000)
    assert stand.channels["axial_position"].calibration.scale_v_per_unit == pytest.approx(0.5)


def test_gains_are_si(stand: StandConfig) -> None:
    gains = stand.control["large"].force
    assert gains.kp == pytest.approx(2e-3 * 1e-3 / LBF_N)
    assert stand.control["large"].displacement.kp == pytest.approx(60e-3 / IN_M)


def test_config_objects_are_immutable(stand: StandConfig) -> None:
    with pytest.raises(pydantic.ValidationError):
        stand.frame.transient_rating_n = 1.0


def test_check_config_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(STAND), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True
    assert {"ok", "channels", "devices", "limits"} <= set(report)
    assert len(report["channels"]) == 17
    assert report["limits"]["frame_transient_rating_lbf"] == pytest.approx(100_000)
    assert report["limits"]["frame_static_design_rating_lbf"] == pytest.approx(200_000)
    assert report["limits"]["supply_pressure_max_psi"] == pytest.approx(2500)
    assert report["limits"]["bearing_min_axial_load_lbf"] == pytest.approx(20)
    inputs = next(row for row in report["requirement"] if row["item"] == "analog inputs")
    assert inputs["met"] is False, "one DAS16/330 cannot give 20 differential inputs"


@pytest.mark.parametrize(
    ("text", "unit", "expected"),
    [
        ("100 kip", "N", 100_000 * LBF_N),
        ("7 in/s", "m/s", 7 * IN_M),
        ("1440 rpm", "rad/s", 48 * math.pi),
    ],
)
def test_parse_quantity(text: str, unit: str, expected: float) -> None:
    assert parse_quantity(text, unit) == pytest.approx(expected)


@pytest.mark.parametrize("text", ["5 psi", "12", "twelve", "3 blorps"])
def test_parse_quantity_rejects(text: str) -> None:
    with pytest.raises(QuantityError):
        parse_quantity(text, "N")


def _drive_params(tmp_path: Path, line: str, replacement: str) -> Cia402Params:
    """The drive's parameters from the stand config with one line of it replaced."""
    _, _, params = cia402(load_stand(stand_with_line(tmp_path, line, replacement)))
    return params


@pytest.mark.parametrize(
    ("reaction", "option"),
    [("quick-stop", 3), ("disable", 2), ("fault", 1), ("none", 0), ("keep", None)],
)
def test_the_drive_s_lost_master_reaction_becomes_its_abort_connection_option(
    reaction: str, option: int | None, tmp_path: Path
) -> None:
    line = 'lost_master_reaction = "quick-stop"'
    params = _drive_params(tmp_path, line, f'lost_master_reaction = "{reaction}"')
    assert params.abort_connection_option == option


@pytest.mark.parametrize(("end", "option"), [("hold", 6), ("disable", 2), ("keep", None)])
def test_the_drive_s_quick_stop_end_becomes_its_quick_stop_option_code(
    end: str, option: int | None, tmp_path: Path
) -> None:
    line = 'quick_stop_end = "hold"'
    assert _drive_params(tmp_path, line, f'quick_stop_end = "{end}"').quick_stop_option == option


def test_the_drive_s_quick_stop_deceleration_is_written_in_encoder_counts(tmp_path: Path) -> None:
    """2000 rev/s^2 of the motor at 20,000 counts per motor turn (2500 lines, x4, 2:1)."""
    line = 'quick_stop_deceleration = "2000 rev/s^2"'
    params = _drive_params(tmp_path, line, line)
    assert params.quick_stop_deceleration_counts_s2 == 2000 * 20_000
    params = _drive_params(tmp_path / "not-set", line, "")
    assert params.quick_stop_deceleration_counts_s2 is None, "the drive's own value is kept"


@pytest.mark.parametrize(("timeout", "seconds"), [("100 ms", 0.1), ("0.25 s", 0.25), ("0 s", 0.0)])
def test_the_drive_s_lost_master_timeout_becomes_its_consumer_heartbeat_time(
    timeout: str, seconds: float, tmp_path: Path
) -> None:
    line = 'lost_master_timeout = "100 ms"'
    params = _drive_params(tmp_path, line, f'lost_master_timeout = "{timeout}"')
    assert params.controller_heartbeat_timeout_s == pytest.approx(seconds)
    assert params.controller_node_id == 127
