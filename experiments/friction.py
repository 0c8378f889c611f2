"""friction: identify the roller screw's friction for angular and linear drive.

Angular drive: at each axial load in `axial_loads` (held by the 4¼ in cylinder
under force control) the motor turns the screw at each speed in `speeds`, in
both directions, long enough to reach steady sliding. Linear drive: the
cylinder, under displacement control, pushes the nut at `backdrive_speed`
while the motor, in torque mode, resists with each torque in
`backdrive_torques`, so the screw is back-driven under mild load. The
analysis fits Coulomb, Stribeck, viscous, load-dependent friction and the
driving and back-driving efficiencies to the steady parts of both.
"""

from __future__ import annotations

from experiments.common import (
    BRIDGE_CHANNELS,
    IN_M,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    kip,
    nut_to_screw_rad,
)
from experiments.friction_analysis import analyze
from rig.config import StandConfig
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import HydraulicCommand, MotorCommand, Plan, Step, hold, preflight, profile, ramp
from rig.waveforms import Hold, Ramp

CYLINDER = "medium"
#: Shortest and longest time at one speed: long enough to settle, short enough to stay in stroke.
STEP_MIN_S, STEP_MAX_S = 1.5, 6.0
#: Nut travel aimed for at each speed step, and the most any step may travel.
STEP_TRAVEL_M = 0.3 * IN_M
STEP_MAX_TRAVEL_M = 4.0 * IN_M

PARAMETERS = (
    Parameter(
        "axial_loads",
        "quantity_list",
        ["2 kip", "6 kip", "12 kip"],
        "axial loads for the motor-driven steps",
        unit="N",
    ),
    Parameter(
        "speeds",
        "quantity_list",
        [
            "0.02 in/s",
            "0.05 in/s",
            "0.1 in/s",
            "0.2 in/s",
            "0.5 in/s",
            "1 in/s",
            "2 in/s",
            "5 in/s",
        ],
        "nut speeds of the motor-driven steps (each run both ways)",
        unit="m/s",
        minimum=1e-6,
    ),
    Parameter(
        "backdrive_torques",
        "quantity_list",
        ["0 N*m", "15 N*m", "40 N*m"],
        "motor torques resisting the hydraulic back-drive",
        unit="N*m",
        minimum=0.0,
    ),
    Parameter(
        "backdrive_speed",
        "quantity",
        "0.3 in/s",
        "nut speed when back-driven",
        unit="m/s",
        minimum=1e-4,
    ),
    Parameter(
        "backdrive_travel",
        "quantity",
        "1 in",
        "nut travel of each back-drive stroke",
        unit="m",
        minimum=1e-3,
    ),
    Parameter("load_rate", "quantity", "10 kip/s", "axial load ramp rate", unit="N/s", minimum=1.0),
)


def _speed_step(
    load_label: str, load_n: float, speed: float, sign: int, stand: StandConfig
) -> Step:
    duration = min(max(STEP_TRAVEL_M / speed, STEP_MIN_S), STEP_MAX_S, STEP_MAX_TRAVEL_M / speed)
    omega = sign * nut_to_screw_rad(speed, stand)
    direction = "out" if sign > 0 else "back"
    return profile(
        f"drive {load_label} {speed / IN_M:.3g} in/s {direction}",
        CYLINDER,
        HydraulicCommand("force", Hold(load_n, duration), "axial_loads"),
        MotorCommand("velocity", Hold(omega, duration), "speeds"),
    )


def _backdrive_step(torque_nm: float, sign: int, params: ParameterSet) -> Step:
    travel = params["backdrive_travel"]
    duration = travel / params["backdrive_speed"]
    direction = "out" if sign > 0 else "back"
    return profile(
        f"backdrive {torque_nm:.3g} N*m {direction}",
        CYLINDER,
        HydraulicCommand(
            "displacement", Ramp(0.0, sign * travel, duration), "backdrive_speed", absolute=False
        ),
        MotorCommand("torque", Hold(-sign * torque_nm, duration), "backdrive_torques"),
    )


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Speed steps at each load, then back-drive strokes against each resisting torque."""
    steps: list[Step] = []
    previous = 0.0
    for load_n in params["axial_loads"]:
        label = f"{kip(load_n):.3g} kip"
        steps.append(
            ramp(
                f"load {label}",
                CYLINDER,
                "force",
                previous,
                load_n,
                params["load_rate"],
                "axial_loads",
            )
        )
        steps.append(hold(f"settle {label}", CYLINDER, "force", load_n, 0.5, "axial_loads"))
        for speed in params["speeds"]:
            steps.append(_speed_step(label, load_n, speed, +1, stand))
            steps.append(_speed_step(label, load_n, speed, -1, stand))
        previous = load_n
    steps.append(
        ramp("unload", CYLINDER, "force", previous, 0.0, params["load_rate"], "axial_loads")
    )
    for torque_nm in params["backdrive_torques"]:
        steps.append(_backdrive_step(torque_nm, +1, params))
        steps.append(_backdrive_step(torque_nm, -1, params))
    return Plan(
        "friction",
        tuple(steps),
        scan_rate_hz=2000.0,
        summary="velocity steps at several axial loads, then hydraulic back-driving",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
    )


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """Loads must push, and each back-drive stroke must fit the cylinder."""
    violations = []
    if any(load <= 0 for load in params["axial_loads"]):
        violations.append(Violation("axial_loads", "every axial load must be a push (positive)"))
    stroke = stand.cylinders[CYLINDER].stroke_m
    if params["backdrive_travel"] > stroke / 2:
        violations.append(
            Violation("backdrive_travel", f"more than half the {CYLINDER} cylinder's stroke")
        )
    if len(params["speeds"]) < 3:
        violations.append(Violation("speeds", "the fit needs at least three speeds"))
    if len(set(params["axial_loads"])) < 2:
        violations.append(
            Violation(
                "axial_loads",
                "the fit needs at least two different loads: at one load the load-dependent"
                " torque cannot be told from the Coulomb torque",
            )
        )
    return violations


EXPERIMENT = ExperimentDefinition(
    name="friction",
    summary="identify Coulomb, Stribeck, viscous and load-dependent screw friction",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=(
        ("Torque: shaft and motor", ("channels/shaft_torque", "channels/motor_torque")),
        ("Screw speed", ("channels/screw_speed", "control/motor_speed_command")),
        ("Axial load", ("control/force_command", "channels/thrust_bearing", "channels/thrust_rod")),
        ("Nut position", ("channels/axial_position", "control/displacement_command")),
        ("Motor current", ("channels/drive_current", "channels/motor_current")),
    ),
    headline=(
        ("Coulomb torque", "stand_units.coulomb_torque_in_lbf", "in*lbf"),
        ("Stribeck torque", "stand_units.stribeck_torque_in_lbf", "in*lbf"),
        ("viscous", "stand_units.viscous_in_lbf_s_per_rad", "in*lbf*s/rad"),
        ("apparent efficiency, driving", "apparent_efficiency_driving", ""),
        ("apparent efficiency, back-driving", "apparent_efficiency_backdriving", ""),
        ("fit rms residual", "rms_residual_nm", "N*m"),
    ),
)
