"""duty_cycle: a TVC motion profile on the motor while the hydraulics vary the load.

The motor follows a position profile (nut travel) in cyclic synchronous
position mode; the 4¼ in cylinder applies a force profile under force
control at the same time; the health monitor runs on line from the drive's
current, speed and voltage and the in-line torque.

The standard test position sequence (nut travel from where the run starts):

| segment | t (s) | command |
|---|---|---|
| rest | 0-1 | hold 0 |
| step | 1-3 | +0.5 in in 0.1 s, hold (integral square error is taken here) |
| return | 3-5 | back to 0 in 0.1 s, hold |
| ramp | 5-8 | ramp to -1 in over 1 s, hold 1 s, ramp back over 1 s |
| sine 1 Hz | 8-13 | 0.5 in amplitude, 5 cycles (phase lag is taken here; target < 20°) |
| sine 3 Hz | 13-14.67 | 0.2 in amplitude, 5 cycles |
| settle | 14.67-15.67 | hold 0 |

The standard load profile: 5 kip, rising to 15 kip over 4-5 s, held to 12 s,
back to 5 kip by 13 s. `profile` and `load_profile` may instead name CSV
files (columns `t_s,position_in` and `t_s,force_lbf`).
"""

from __future__ import annotations

from typing import Any

from experiments.common import (
    BRIDGE_CHANNELS,
    IN_M,
    LBF_N,
    STANDARD_PANELS,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    nut_to_screw_rad,
)
from experiments.duty_cycle_analysis import analyze
from rig.config import StandConfig
from rig.errors import RigInputError
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import HydraulicCommand, MotorCommand, Plan, Step, preflight, profile, ramp
from rig.waveforms import (
    Hold,
    Ramp,
    Scaled,
    Sequence,
    Sine,
    Waveform,
    Window,
    at,
    load_profile,
    split_profile_source,
)

CYLINDER = "medium"
#: The standard sequence's segments: (name, start s, duration s).
SEGMENTS = (
    ("rest", 0.0, 1.0),
    ("step", 1.0, 2.0),
    ("return", 3.0, 2.0),
    ("ramp", 5.0, 3.0),
    ("sine 1 Hz", 8.0, 5.0),
    ("sine 3 Hz", 13.0, 5.0 / 3.0),
    ("settle", 13.0 + 5.0 / 3.0, 1.0),
)
STEP_EDGE_S = 0.1

PARAMETERS = (
    Parameter(
        "profile",
        "text",
        "standard",
        "position profile: 'standard', a CSV (t_s, position_in) or FILE.h5:/dataset in inches",
    ),
    Parameter(
        "load_profile",
        "text",
        "standard",
        "force profile: 'standard', a CSV (t_s, force_lbf) or FILE.h5:/dataset in lbf",
    ),
    Parameter(
        "phase_target",
        "quantity",
        "20 deg",
        "largest phase lag allowed at 1 Hz",
        unit="deg",
        minimum=0.0,
        maximum=180.0,
    ),
    Parameter(
        "load_rate",
        "quantity",
        "10 kip/s",
        "ramp rate to and from the base load",
        unit="N/s",
        minimum=1.0,
    ),
)


def standard_position() -> Waveform:
    """The standard test position sequence, nut travel in metres."""
    step = 0.5 * IN_M
    edge = STEP_EDGE_S
    return Sequence(
        (
            Hold(0.0, 1.0),
            Ramp(0.0, step, edge),
            Hold(step, 2.0 - edge),
            Ramp(step, 0.0, edge),
            Hold(0.0, 2.0 - edge),
            Ramp(0.0, -1.0 * IN_M, 1.0),
            Hold(-1.0 * IN_M, 1.0),
            Ramp(-1.0 * IN_M, 0.0, 1.0),
            Sine(0.0, 0.5 * IN_M, 1.0, 5),
            Sine(0.0, 0.2 * IN_M, 3.0, 5),
            Hold(0.0, 1.0),
        )
    )


def standard_load() -> Waveform:
    """The standard load profile, newtons."""
    base, high = 5_000 * LBF_N, 15_000 * LBF_N
    total = SEGMENTS[-1][1] + SEGMENTS[-1][2]
    return Sequence(
        (
            Hold(base, 4.0),
            Ramp(base, high, 1.0),
            Hold(high, 7.0),
            Ramp(high, base, 1.0),
            Hold(base, total - 13.0),
        )
    )


def _profiles(params: ParameterSet) -> tuple[Waveform, Waveform]:
    return (
        _profile(params, "profile", standard_position, "position_in", "in", IN_M),
        _profile(params, "load_profile", standard_load, "force_lbf", "lbf", LBF_N),
    )


def _profile(
    params: ParameterSet, name: str, standard: Any, column: str, units: str, scale: float
) -> Waveform:
    """The standard profile, a CSV column, or a dataset of an HDF5 file (`FILE.h5:/path`)."""
    if params[name] == "standard":
        return standard()
    path, dataset = split_profile_source(params[name])
    try:
        return load_profile(path, dataset or column, scale, units)
    except RigInputError as exc:
        raise RigInputError(f"parameter {name!r}: {exc}") from None


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Load to the profile's first value, play both profiles together, unload."""
    position, load = _profiles(params)
    to_screw = nut_to_screw_rad(1.0, stand)
    segments: tuple[tuple[str, float, float], ...] = (
        SEGMENTS if params["profile"] == "standard" else (("profile", 0.0, position.duration_s),)
    )
    if load.duration_s + 1e-9 < position.duration_s:
        raise RigInputError(
            f"parameter 'load_profile': it lasts {load.duration_s:.3g} s, shorter than the"
            f" position profile's {position.duration_s:.3g} s"
        )
    first_load = at(load, 0.0)
    steps: list[Step] = [
        ramp("load", CYLINDER, "force", 0.0, first_load, params["load_rate"], "load_profile")
    ]
    for name, start, duration in segments:
        steps.append(
            profile(
                name,
                CYLINDER,
                HydraulicCommand("force", Window(load, start, duration), "load_profile"),
                MotorCommand(
                    "position",
                    Window(Scaled(position, to_screw), start, duration),
                    "profile",
                    relative=False,
                ),
            )
        )
    last_load = at(load, position.duration_s)
    steps.append(
        ramp("unload", CYLINDER, "force", last_load, 0.0, params["load_rate"], "load_profile")
    )
    return Plan(
        "duty_cycle",
        tuple(steps),
        scan_rate_hz=2000.0,
        summary="TVC position profile under a varying hydraulic load, health monitor on line",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
    )


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """Profile files must exist and be readable (their content is checked by the plan)."""
    violations = []
    for name in ("profile", "load_profile"):
        value = params[name]
        if value != "standard" and not split_profile_source(value)[0].is_file():
            violations.append(Violation(name, f"no such profile file {value!r} (or 'standard')"))
    return violations


EXPERIMENT = ExperimentDefinition(
    name="duty_cycle",
    summary="TVC motion profile on the motor under a hydraulic load profile, health monitored",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=(
        (
            "Position: command vs feedback",
            ("control/motor_position_command", "channels/screw_angle"),
        ),
        *STANDARD_PANELS[:1],
        ("Motor", ("control/motor_current", "control/motor_voltage", "control/motor_speed")),
        ("Health: k_m estimate", ("health/km_fraction",)),
        *STANDARD_PANELS[1:],  # forces, positions, torque, pressures, valve: as every run has
    ),
    headline=(
        ("tracking rms", "tracking_rms_in", "in"),
        ("phase lag at 1 Hz", "phase_lag_deg", "deg"),
        ("motor energy", "motor_energy_j", "J"),
        ("k_m at the end", "km_fraction_final", "of nominal"),
    ),
)
