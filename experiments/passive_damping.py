"""passive_damping: the 2¼ in cylinder drives the nut at 6 Hz, 1.3 in peak to peak.

The motor coupling is removed, so the nut back-drives the free screw and the
force needed is the screw train's own impedance (inertia through the lead,
friction). The plan steps up through `sweep_frequencies` to `frequency` at
`amplitude_pp` — all within the pump's flow — then on to
`rolloff_frequencies`, where the demand exceeds the pump by design so the
achieved amplitude rolls off; the analysis measures both.
"""

from __future__ import annotations

import math

from experiments.common import (
    BRIDGE_CHANNELS,
    IN_M,
    MAX_COMMAND_HZ,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    kip,
)
from experiments.passive_damping_analysis import analyze
from rig.config import StandConfig
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import Plan, Step, cycle, preflight
from rig.waveforms import Hold, Sequence, Sine

CYLINDER = "small"
#: Cycles over which each frequency's amplitude rises and falls (the analysis skips them).
TAPER_CYCLES = 1.0

PARAMETERS = (
    Parameter(
        "frequency",
        "quantity",
        "6 Hz",
        "the test frequency",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.1,
    ),
    Parameter(
        "amplitude_pp", "quantity", "1.3 in", "nut motion, peak to peak", unit="m", minimum=1e-4
    ),
    Parameter(
        "sweep_frequencies",
        "quantity_list",
        ["1 Hz", "2 Hz", "3 Hz", "4 Hz", "5 Hz"],
        "frequencies run before the test frequency",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.1,
    ),
    Parameter(
        "rolloff_frequencies",
        "quantity_list",
        ["6.5 Hz", "7 Hz"],
        "frequencies beyond the pump's flow, run to show the roll-off",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.1,
    ),
    Parameter("cycles", "integer", 10, "full-amplitude cycles at each frequency", minimum=2),
)


def _step(frequency_hz: float, params: ParameterSet, flow_limited: bool) -> Step:
    amplitude = params["amplitude_pp"] / 2
    sine = Sine(0.0, amplitude, frequency_hz, params["cycles"] + 2 * TAPER_CYCLES, TAPER_CYCLES)
    waveform = Sequence((sine, Hold(0.0, 0.5)))
    parameter = "rolloff_frequencies" if flow_limited else "amplitude_pp"
    return cycle(
        f"{frequency_hz:g} Hz",
        CYLINDER,
        waveform,
        mode="displacement",
        parameter=parameter,
        period_s=1.0 / frequency_hz,
        absolute=False,
        cycles_channel="thrust_rod",
        settings={"flow_limited_ok": True} if flow_limited else {},
    )


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Rising frequencies at the test amplitude, the flow-limited ones last."""
    within = sorted({*params["sweep_frequencies"], params["frequency"]})
    beyond = sorted(f for f in params["rolloff_frequencies"] if f > params["frequency"])
    steps = [_step(f, params, flow_limited=False) for f in within]
    steps += [_step(f, params, flow_limited=True) for f in beyond]
    return Plan(
        "passive_damping",
        tuple(steps),
        scan_rate_hz=5000.0,
        summary=f"{params['amplitude_pp'] / IN_M:.3g} in p-p, {params['frequency']:g} Hz and up",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
        motor_coupled=False,
        uses_motor=False,
    )


def inertial_force_n(frequency_hz: float, amplitude_m: float, stand: StandConfig) -> float:
    """Peak force to swing the free screw train sinusoidally: reflected inertia, carriage, piston.

    The screw's inertia appears at the nut as J·(2π/L)²; friction is left out.
    """
    screw_mass_kg = stand.screw.inertia_kg_m2 * (2 * math.pi / stand.screw.lead_m) ** 2
    moving_kg = screw_mass_kg + stand.load_train.carriage_mass_kg
    moving_kg += stand.cylinders[CYLINDER].piston_mass_kg
    return moving_kg * (2 * math.pi * frequency_hz) ** 2 * amplitude_m


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """The motion must fit the stroke; no frequency may need more force than the cylinder has."""
    violations = []
    cylinder = stand.cylinders[CYLINDER]
    pull_n = cylinder.annulus_area_m2 * stand.hydraulics.pump.relief_pressure_pa
    amplitude = params["amplitude_pp"] / 2
    for name in ("frequency", "sweep_frequencies", "rolloff_frequencies"):
        values = params[name] if isinstance(params[name], list) else [params[name]]
        for frequency in values:
            needed = inertial_force_n(frequency, amplitude, stand)
            if needed > pull_n:
                violations.append(
                    Violation(
                        name,
                        f"{frequency:g} Hz at {params['amplitude_pp'] / IN_M:.3g} in p-p needs"
                        f" {kip(needed):.3g} kip to swing the screw train, more than the"
                        f" {CYLINDER} cylinder's {kip(pull_n):.3g} kip pull at relief",
                    )
                )
    stroke = stand.cylinders[CYLINDER].stroke_m
    if params["amplitude_pp"] > stroke:
        violations.append(
            Violation(
                "amplitude_pp", f"more than the {CYLINDER} cylinder's {stroke / IN_M:g} in stroke"
            )
        )
    if not math.isfinite(params["frequency"]):
        violations.append(Violation("frequency", "must be a finite frequency"))
    return violations


EXPERIMENT = ExperimentDefinition(
    name="passive_damping",
    summary="the small cylinder drives the free nut at 6 Hz, 1.3 in p-p; impedance and roll-off",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=(
        (
            "Displacement: command vs feedback",
            ("control/displacement_command", "control/displacement_feedback"),
        ),
        ("Rod force", ("channels/thrust_rod", "channels/thrust_bearing")),
        ("Screw speed", ("channels/screw_speed",)),
        (
            "Pressures",
            ("channels/pressure_supply", "channels/pressure_cap", "channels/pressure_rod"),
        ),
        ("Valve", ("control/valve_command", "channels/valve_current")),
    ),
    headline=(
        ("amplitude ratio at the test frequency", "test_amplitude_ratio", ""),
        ("impedance at the test frequency", "test_impedance_lbf_s_per_in", "lbf*s/in"),
        ("roll-off", "rolloff_frequency_hz", "Hz"),
    ),
)
