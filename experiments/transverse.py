"""transverse: a side load on the nut while the motor strokes it against an axial load.

The spring loader (1650 lbf/in, set by its threaded rod) pushes the nut
sideways with `side_load`; the 4¼ in cylinder holds `axial_load` under force
control while the motor drives the nut back and forth at `speed` over a
`stroke`-long section of the screw centred where the nut starts, for
`cycles` round trips.

Default cycle count: 200. An SSME TVC actuator's ground tests and a flight
add up to some tens of full-stroke equivalent cycles; 200 round trips over
the section exceeds that several times, which is what the test plan asks
("far exceed the duty cycle"), and still runs in minutes of simulated time.
"""

from __future__ import annotations

import math

from experiments.common import (
    BRIDGE_CHANNELS,
    IN_M,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    nut_to_screw_rad,
)
from experiments.transverse_analysis import analyze, stroke_timing
from rig.config import StandConfig
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import (
    HydraulicCommand,
    MotorCommand,
    Plan,
    hold,
    preflight,
    profile,
    ramp,
    set_device,
)
from rig.waveforms import Hold, Ramp, Sequence, Trapezoid

CYLINDER = "medium"

PARAMETERS = (
    Parameter(
        "side_load", "quantity", "1000 lbf", "spring side load on the nut", unit="N", minimum=0.0
    ),
    Parameter(
        "axial_load", "quantity", "30 kip", "axial load held by the 4¼ in cylinder", unit="N"
    ),
    Parameter("speed", "quantity", "6 in/s", "nut speed while stroking", unit="m/s", minimum=1e-4),
    Parameter(
        "acceleration",
        "quantity",
        "100 in/s^2",
        "nut acceleration leaving and reaching each end of the section",
        unit="m/s^2",
        minimum=1e-3,
    ),
    Parameter("cycles", "integer", 200, "round trips over the screw section", minimum=1),
    Parameter("stroke", "quantity", "8 in", "length of the screw section", unit="m", minimum=1e-3),
    Parameter(
        "dwell", "quantity", "0.2 s", "pause at each end of the section", unit="s", minimum=0.0
    ),
    Parameter("load_rate", "quantity", "20 kip/s", "axial load ramp rate", unit="N/s", minimum=1.0),
)


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Set the side load, load axially, stroke the nut, unload."""
    timing = stroke_timing(params)
    half = nut_to_screw_rad(params["stroke"] / 2, stand)
    axial = params["axial_load"]
    blend_s, period = timing.blend_s, timing.period_s
    motion = Sequence(
        (
            Ramp(0.0, -half, timing.half_travel_s, blend_s),
            Trapezoid(-half, half, period, timing.travel_s, params["cycles"], blend_s),
            Ramp(-half, 0.0, timing.half_travel_s, blend_s),
        )
    )
    duration = motion.duration_s
    cycling = profile(
        "stroking",
        CYLINDER,
        HydraulicCommand("force", Hold(axial, duration), "axial_load"),
        MotorCommand("position", motion, "speed", travel_parameter="stroke"),
        cycles_channel="transverse_deflection",
        cycle_period_s=period,
        cycle_start_s=timing.half_travel_s,  # the strokes centre on the start: half out first
    )
    steps = (
        set_device("side load", side_load_n=params["side_load"], parameter="side_load"),
        ramp("axial load", CYLINDER, "force", 0.0, axial, params["load_rate"], "axial_load"),
        hold("settle", CYLINDER, "force", axial, 1.0, "axial_load"),
        cycling,
        ramp("unload", CYLINDER, "force", axial, 0.0, params["load_rate"], "axial_load"),
        set_device("release side load", side_load_n=0.0),
    )
    return Plan(
        "transverse",
        steps,
        scan_rate_hz=2000.0,
        summary=f"{params['cycles']} round trips at {params['speed'] / IN_M:.3g} in/s",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
    )


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """Axial load must be a push the cylinder can hold; report the side-load share."""
    violations = []
    if params["axial_load"] <= 0:
        violations.append(Violation("axial_load", "the axial load must push (positive)"))
    if params["stroke"] > stand.screw.travel_m:
        violations.append(Violation("stroke", "the section is longer than the screw's travel"))
    cycle_s = 2 * (params["stroke"] / params["speed"] + params["dwell"])
    if not math.isfinite(cycle_s):
        violations.append(Violation("speed", "speed and stroke give no finite cycle"))
    speeding_up_m = params["speed"] ** 2 / params["acceleration"]  # up to speed and back down
    if speeding_up_m > params["stroke"] / 2:
        violations.append(
            Violation(
                "acceleration",
                f"at {params['acceleration'] / IN_M:.4g} in/s^2 the nut needs"
                f" {speeding_up_m / IN_M:.3g} in to reach {params['speed'] / IN_M:.3g} in/s and"
                f" stop again, more than the half section ({params['stroke'] / 2 / IN_M:.3g} in)"
                " it first moves",
            )
        )
    return violations


def side_load_percent(params: ParameterSet) -> float:
    """Side load as a percentage of the axial load."""
    return 100.0 * params["side_load"] / params["axial_load"] if params["axial_load"] else math.inf


EXPERIMENT = ExperimentDefinition(
    name="transverse",
    summary="side load on the nut while the motor strokes it against 30 kip for many cycles",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=(
        ("Axial load: command vs feedback", ("control/force_command", "control/force_feedback")),
        (
            "Side load and transverse deflection",
            ("channels/side_load", "channels/transverse_deflection"),
        ),
        ("Nut torque arms", ("channels/torque_arm_1", "channels/torque_arm_2")),
        ("Nut position", ("channels/axial_position",)),
        ("Motor", ("channels/motor_torque", "channels/drive_current", "channels/screw_speed")),
        (
            "Pressures",
            ("channels/pressure_supply", "channels/pressure_cap", "channels/pressure_rod"),
        ),
    ),
    headline=(
        ("cycles analysed", "cycles_completed", ""),
        ("axial load", "axial_load_lbf", "lbf"),
        ("lowest axial load", "axial_load_min_lbf", "lbf"),
        ("highest axial load", "axial_load_max_lbf", "lbf"),
        ("side load", "side_load_percent_of_axial", "% of axial"),
        ("nut torque", "nut_torque_mean_in_lbf", "in*lbf"),
        ("transverse deflection", "transverse_deflection_mean_in", "in"),
        ("nut torque growth over the run", "wear_trend.nut_torque.growth", "%", 100.0),
        (
            "deflection growth over the run",
            "wear_trend.transverse_deflection.growth",
            "%",
            100.0,
        ),
    ),
)
