"""The flow a force command asks of the servo valve, against hand calculations in inch-pounds.

The large cylinder: 8 in bore, 2 in rod, 2 in stroke, 10 in^3 dead volume;
the force path 9e6 (rod), 1e6 (screw) and 2e6 (frame) lbf/in in series; oil
at 200,000 psi; a Moog 631 of 26 gal/min at 1000 psi total drop on a
2500 psi relief (configs/stand.toml).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.config import load_stand
from rig.disk_springs import stack_compliance_m_per_n
from rig.preview import force_command_flow, motion_flow
from rig.sequence import HydraulicCommand, MotorCommand
from rig.units import convert
from rig.waveforms import Hold, Ramp, Sequence, Sine

STAND = load_stand(Path(__file__).resolve().parents[2] / "configs" / "stand.toml")
LBF_N = 4.4482216152605
CUBIC_INCHES_PER_GALLON = 231.0

CAP_AREA_IN2 = math.pi * 8.0**2 / 4
ANNULUS_AREA_IN2 = math.pi * (8.0**2 - 2.0**2) / 4
COMPLIANCE_IN_PER_LBF = 1 / 9e6 + 1 / 1e6 + 1 / 2e6


def expected_demand_gal_min(rate_lbf_s: float, area_in2: float) -> float:
    oil_in3 = area_in2 * 1.0 + 10.0
    in3_per_s = rate_lbf_s * (area_in2 * COMPLIANCE_IN_PER_LBF + oil_in3 / (200_000.0 * area_in2))
    return in3_per_s * 60.0 / CUBIC_INCHES_PER_GALLON


def gal_min(flow_m3_s: float) -> float:
    return convert(flow_m3_s, "m^3/s", "gal/min")


def test_a_rising_push_asks_rate_times_give_and_gets_the_drop_left_to_the_valve() -> None:
    # 0 -> 10 kip at 100 kip/s
    ramp = Ramp(0.0, 10_000 * LBF_N, 0.1)
    force, demand, capacity = force_command_flow(ramp, "large", STAND)
    assert convert(float(force[-1]), "N", "lbf") == pytest.approx(10_000.0)
    assert gal_min(demand[len(demand) // 2]) == pytest.approx(
        expected_demand_gal_min(100_000.0, CAP_AREA_IN2), rel=1e-6
    )
    load_psi = 10_000.0 / CAP_AREA_IN2
    assert gal_min(capacity[-1]) == pytest.approx(
        26.0 * math.sqrt((2500.0 - load_psi) / 1000.0), rel=1e-6
    )
    assert gal_min(capacity[0]) == pytest.approx(26.0 * math.sqrt(2.5), rel=1e-6)


def test_a_falling_push_is_helped_by_the_load_pressure() -> None:
    ramp = Ramp(10_000 * LBF_N, 0.0, 0.1)
    _, _, capacity = force_command_flow(ramp, "large", STAND)
    load_psi = 10_000.0 / CAP_AREA_IN2
    assert gal_min(capacity[0]) == pytest.approx(
        26.0 * math.sqrt((2500.0 + load_psi) / 1000.0), rel=1e-6
    )


def test_a_pull_loads_the_annulus() -> None:
    ramp = Ramp(0.0, -10_000 * LBF_N, 0.1)
    _, demand, capacity = force_command_flow(ramp, "large", STAND)
    assert gal_min(demand[len(demand) // 2]) == pytest.approx(
        expected_demand_gal_min(100_000.0, ANNULUS_AREA_IN2), rel=1e-6
    )
    load_psi = 10_000.0 / ANNULUS_AREA_IN2
    assert gal_min(capacity[-1]) == pytest.approx(
        26.0 * math.sqrt((2500.0 - load_psi) / 1000.0), rel=1e-6
    )


def test_preview_warns_of_the_steps_the_valve_cannot_follow_and_only_those(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["preview", "transient", "--json"]) == 0, "a warning does not refuse"
    report = json.loads(capsys.readouterr().out)
    warned = {warning["step"] for warning in report["warnings"]}
    assert {"startup transient (80 kip)", "design shock (100 kip)"} <= warned
    assert not any(step.startswith(("L1", "L2")) for step in warned)
    shock = next(row for row in report["steps"] if row["name"] == "design shock (100 kip)")
    assert shock["flow_gal_min"] > 26.0, "the shock asks for more than the valve's rating"


def test_a_command_too_long_to_sample_is_bounded_never_under_reported() -> None:
    short = Sine(0.0, 50_000 * LBF_N, 5.0, 100)
    endless = Sine(0.0, 50_000 * LBF_N, 5.0, 1_000_000)  # 55 hours: past what is sampled
    _, demand, capacity = force_command_flow(short, "large", STAND)
    _, bound_demand, bound_capacity = force_command_flow(endless, "large", STAND)
    assert bound_demand.size == 1
    assert (bound_demand / bound_capacity).max() >= (demand / capacity).max()


def stiff_arm_stack_lbf_per_in() -> float:
    """DIN 2093 A 200 (t 12 mm, h0 4.2 mm), 2 in parallel, 8 in series, each disc at 0.75 h0.

    The catalogue's 183 kN at s = 0.75 h0 fixes the law's scale; its slope there
    follows from F ∝ u((a - u)(a - u/2) + 1), u = s/t, a = h0/t, without it.
    The stack then carries 2 x 183 kN (82.3 kip).
    """
    thickness_m, cone_m = 0.012, 0.0042
    a, u = cone_m / thickness_m, 0.75 * cone_m / thickness_m
    shape = u * ((a - u) * (a - u / 2) + 1)
    slope = (a - u) * (a - u / 2) + 1 - u * (a - u / 2) - u * (a - u) / 2
    disc_n_per_m = 183e3 * slope / shape / thickness_m
    return disc_n_per_m * 2 / 8 / LBF_N * 0.0254


def test_the_stiff_arm_gives_by_the_slope_of_its_disk_spring_law() -> None:
    compliance_m_per_n = stack_compliance_m_per_n(np.array([2 * 183e3]), STAND.stiff_arm)
    stack_lbf_per_in = 1 / float(compliance_m_per_n[0]) / LBF_N * 0.0254
    assert stack_lbf_per_in == pytest.approx(stiff_arm_stack_lbf_per_in(), rel=0.01)


def test_a_fast_stiff_arm_cycle_is_warned_about_and_the_default_is_not(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """2 to 80 kip triangles at 2 Hz: 312 kip/s, against rod, stack and frame in series."""
    assert main(["preview", "stiff_arm", "--set", "frequency=2 Hz", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    [warning] = report["warnings"]
    assert warning["step"] == "load cycles" and "fall short" in warning["message"]
    cycles = next(row for row in report["steps"] if row["name"] == "load cycles")
    compliance_in_per_lbf = 1 / 9e6 + 1 / stiff_arm_stack_lbf_per_in() + 1 / 2e6
    oil_in3 = CAP_AREA_IN2 * 1.0 + 10.0
    rate_lbf_s = (80_000 - 2_000) / 0.25
    in3_per_s = rate_lbf_s * (
        CAP_AREA_IN2 * compliance_in_per_lbf + oil_in3 / (200_000.0 * CAP_AREA_IN2)
    )
    assert cycles["flow_gal_min"] == pytest.approx(
        in3_per_s * 60 / CUBIC_INCHES_PER_GALLON, rel=0.01
    )
    assert main(["preview", "stiff_arm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []


# The medium cylinder (4.25 in bore, 2 in rod) holding a push while the motor strokes the nut.
MEDIUM_CAP_IN2 = math.pi * 4.25**2 / 4


def test_the_nut_moving_under_a_held_push_asks_speed_times_area_of_the_valve() -> None:
    """Out at 6 in/s and back at 3 in/s (0.5 in lead) under 30 kip, sampled together."""
    lead_in = 0.5
    out_s, back_s = 1.0, 2.0
    stroke_rad = 6.0 / lead_in * 2 * math.pi
    motion = Sequence((Ramp(0.0, stroke_rad, out_s), Ramp(stroke_rad, 0.0, back_s)))
    hold = HydraulicCommand("force", Hold(30_000 * LBF_N, out_s + back_s))
    force, speed, demand, capacity, _ = motion_flow(
        hold, MotorCommand("position", motion), "medium", STAND
    )
    speed_in_s = speed / 0.0254
    extending = speed_in_s > 5.9
    retracting = speed_in_s < -2.9
    assert extending.sum() > 900 and retracting.sum() > 1900
    load_psi = 30_000 / MEDIUM_CAP_IN2
    assert gal_min(float(np.median(demand[extending]))) == pytest.approx(
        6.0 * MEDIUM_CAP_IN2 * 60 / CUBIC_INCHES_PER_GALLON, rel=1e-6
    )
    assert gal_min(float(capacity[extending][0])) == pytest.approx(
        26.0 * math.sqrt((2500 - load_psi) / 1000), rel=1e-6
    )
    assert gal_min(float(capacity[retracting][0])) == pytest.approx(
        26.0 * math.sqrt((2500 + load_psi) / 1000), rel=1e-6
    )
    assert np.all(force == pytest.approx(30_000 * LBF_N))


def test_preview_warns_when_the_valve_cannot_feed_the_cylinder_the_nut_extends(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """transverse's 6 in/s under 30 kip: 22.1 gal/min asked, 16.1 passed across 385 psi."""
    assert main(["preview", "transverse", "--json"]) == 0, "a warning does not refuse"
    [warning] = json.loads(capsys.readouterr().out)["warnings"]
    assert (warning["parameter"], warning["step"]) == ("speed", "stroking")
    demand = 6.0 * MEDIUM_CAP_IN2 * 60 / CUBIC_INCHES_PER_GALLON
    capacity = 26.0 * math.sqrt((2500 - 30_000 / MEDIUM_CAP_IN2) / 1000)
    assert f"needs {demand:.3g} gal/min" in warning["message"]
    assert f"passes {capacity:.3g} gal/min" in warning["message"]
    assert f"up to {6.0 * capacity / demand:.3g} in/s keeps up" in warning["message"]
    assert main(["preview", "transverse", "--set", "speed=4 in/s", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []
