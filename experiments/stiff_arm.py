"""stiff_arm: cyclic force-controlled loading of the stiff arm's disk-spring stack.

The disk-spring stack takes the screw's place in the load train; the 8 in
cylinder loads it under force control in triangular cycles between a small
preload and `peak_force`. The analysis measures the stack's stiffness and
the area of its friction hysteresis loop, and compares the measured curve
with the Almen–László (DIN 2092) law for the configured discs.
"""

from __future__ import annotations

from experiments.common import (
    BRIDGE_CHANNELS,
    MAX_COMMAND_HZ,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    kip,
)
from experiments.stiff_arm_analysis import analyze
from rig.config import StandConfig
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import Plan, cycle, hold, preflight, ramp
from rig.waveforms import Trapezoid

CYLINDER = "large"

PARAMETERS = (
    Parameter("peak_force", "quantity", "80 kip", "peak load of each cycle", unit="N", minimum=0.0),
    Parameter(
        "preload",
        "quantity",
        "2 kip",
        "load the cycles start from and return to",
        unit="N",
        minimum=0.0,
    ),
    Parameter("cycles", "integer", 5, "load cycles", minimum=1),
    Parameter(
        "frequency",
        "quantity",
        "0.25 Hz",
        "cycle rate (slow: quasi-static)",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=1e-3,
    ),
    Parameter(
        "load_rate",
        "quantity",
        "20 kip/s",
        "ramp rate to and from the preload",
        unit="N/s",
        minimum=1.0,
    ),
)


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Preload, triangular load cycles, unload."""
    period = 1.0 / params["frequency"]
    preload, peak = params["preload"], params["peak_force"]
    triangle = Trapezoid(preload, peak, period, period / 2, params["cycles"])
    steps = (
        ramp("preload", CYLINDER, "force", 0.0, preload, params["load_rate"], "preload"),
        hold("settle", CYLINDER, "force", preload, 1.0, "preload"),
        cycle(
            "load cycles",
            CYLINDER,
            triangle,
            parameter="peak_force",
            period_s=period,
            cycles_channel="axial_position",
        ),
        ramp("unload", CYLINDER, "force", preload, 0.0, params["load_rate"], "preload"),
    )
    return Plan(
        "stiff_arm",
        steps,
        article="stiff_arm",
        scan_rate_hz=1000.0,
        summary=f"{params['cycles']} cycles to {kip(peak):.0f} kip",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
        uses_motor=False,
    )


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """The preload must sit below the peak."""
    if params["preload"] >= params["peak_force"]:
        return [
            Violation("preload", f"must be below peak_force ({kip(params['peak_force']):.0f} kip)")
        ]
    return []


EXPERIMENT = ExperimentDefinition(
    name="stiff_arm",
    summary="force-deflection of the stiff arm's disk-spring stack: stiffness and hysteresis",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=(
        ("Force: command vs feedback", ("control/force_command", "control/force_feedback")),
        ("Stack deflection", ("channels/axial_position",)),
        ("Forces", ("channels/thrust_rod", "channels/thrust_bearing")),
        (
            "Pressures",
            ("channels/pressure_supply", "channels/pressure_cap", "channels/pressure_rod"),
        ),
    ),
    headline=(
        ("stiffness", "stiffness_lbf_per_in", "lbf/in"),
        ("peak force", "peak_force_lbf", "lbf"),
        ("hysteresis loss ratio", "hysteresis_loss_ratio", ""),
        ("against the Almen-Laszlo law", "law_rms_difference_percent", "% rms"),
    ),
)
