"""transient: escalating axial shock and oscillatory loads on the 8 in cylinder.

A campaign: each low-energy level (static hold, oscillation, small ringing
transient) runs in quick succession and must pass its checks — no back-drive
runaway, the spherical bearing still preloaded, no limit trip — before the
next, stronger one. Then the stiff-arm startup transient (a decaying
oscillation, 80 kip near 6 Hz by default, or a load profile measured in the
stiff-arm tests, played as recorded) and, after an operator gate, the
100 kip design shock. The motor holds the nut's position throughout with its
torque limited to `holding_torque`, so the screw back-drives once the load
overcomes what the motor may hold. A screw seized in its bearings shows as
load torque that no longer reaches the holding motor, and trips the stand.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from itertools import pairwise
from pathlib import Path
from typing import Any

from experiments.common import (
    BRIDGE_CHANNELS,
    IN_M,
    LBF_N,
    MAX_COMMAND_HZ,
    STANDARD_PANELS,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    kip,
)
from experiments.transient_analysis import analyze, level_check, oscillation_frequencies_hz
from rig.config import StandConfig
from rig.errors import RigInputError
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import (
    DerivedSignal,
    HydraulicCommand,
    MotorCommand,
    Plan,
    Step,
    StepKind,
    StepLimit,
    check,
    gate,
    preflight,
)
from rig.waveforms import (
    DecayingOscillation,
    Hold,
    Profile,
    Pulse,
    Ramp,
    Sequence,
    Sine,
    Waveform,
    load_profile,
    split_profile_source,
)

CYLINDER = "large"

PARAMETERS = (
    Parameter(
        "levels",
        "quantity_list",
        ["10 kip", "25 kip", "50 kip"],
        "peak loads of the low-energy levels (static hold, oscillation, small transient each)",
        unit="N",
        minimum=0.0,
    ),
    Parameter(
        "peak_force", "quantity", "80 kip", "peak of the startup transient", unit="N", minimum=0.0
    ),
    Parameter(
        "startup_profile",
        "text",
        "synthetic",
        "startup transient: 'synthetic' (the ringing at peak_force) or a measured load played as"
        " recorded, a CSV (t_s, force_lbf) or FILE.h5:/dataset in lbf",
    ),
    Parameter(
        "frequency",
        "quantity",
        "6 Hz",
        "ringing frequency of the transients",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.1,
    ),
    Parameter(
        "oscillation_frequencies",
        "quantity_list",
        [],
        "further frequencies each level oscillates at, besides `frequency`, rising",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.1,
        empty_allowed=True,
    ),
    Parameter(
        "decay_time", "quantity", "0.25 s", "e-folding time of the ringing", unit="s", minimum=0.01
    ),
    Parameter(
        "design_shock",
        "quantity",
        "100 kip",
        "peak of the design shock pulse",
        unit="N",
        minimum=0.0,
    ),
    Parameter(
        "shock_width",
        "quantity",
        "80 ms",
        "duration of the half-sine shock pulse (about half a 6 Hz cycle, 83 ms)",
        unit="s",
        minimum=0.005,
    ),
    Parameter("hold_time", "quantity", "1 s", "static hold at each level", unit="s", minimum=0.1),
    Parameter(
        "oscillation_cycles", "integer", 5, "cycles of the oscillatory load per level", minimum=1
    ),
    Parameter(
        "load_rate",
        "quantity",
        "100 kip/s",
        "ramp rate of the static loads",
        unit="N/s",
        minimum=1.0,
    ),
    Parameter(
        "holding_torque",
        "quantity",
        "750 N*m",
        "motor torque limit while it holds the nut (the back-drive threshold); default the peak",
        unit="N*m",
        minimum=0.0,
    ),
    Parameter(
        "backdrive_limit",
        "quantity",
        "0.5 in",
        "largest nut excursion a level may show before the campaign stops",
        unit="m",
        minimum=0.0,
    ),
    Parameter(
        "residual_limit",
        "quantity",
        "0.02 in",
        "largest nut offset left after a level once the motor has recovered it",
        unit="m",
        minimum=0.0,
    ),
    Parameter(
        "settle_time", "quantity", "1 s", "quiet time after each transient", unit="s", minimum=0.1
    ),
    Parameter(
        "include_shock", "choice", "yes", "run the destructive design shock", choices=("yes", "no")
    ),
)


#: Axial load below which the torque check says nothing (friction dominates there).
JAM_CHECK_MIN_LOAD_LBF = 10_000.0
#: Share of the expected holding torque below which the screw counts as jammed.
JAM_RATIO = 0.3
#: Time constant that keeps one noisy tick from looking like a jam.
JAM_FILTER_S = 0.03


class TorqueTransmission:
    """How much of the torque the axial load should put on the holding motor reaches it.

    Holding the nut against an axial load F, the motor must resist about
    F·L·η′/(2π) through the in-line torque sensor, with the sign of F (less or
    more what static friction takes). A screw seized in its bearings passes
    none of the load's torque: the signed ratio of measured to expected falls
    toward zero, or below it as the load reverses. Filtered; 1 while the load
    is too small to judge.
    """

    def __init__(self, stand: StandConfig, dt_s: float) -> None:
        lead_in = stand.screw.lead_m / IN_M
        self._torque_per_lbf = lead_in * stand.screw.efficiency_backdriving / (2 * math.pi)
        self._alpha = 1 - math.exp(-dt_s / JAM_FILTER_S)
        self._ratio = 1.0

    def __call__(self, values: Mapping[str, float]) -> float:
        load_lbf = values["thrust_bearing"]
        raw = 1.0
        if abs(load_lbf) > JAM_CHECK_MIN_LOAD_LBF:
            raw = -values["shaft_torque"] / (load_lbf * self._torque_per_lbf)
        self._ratio += self._alpha * (raw - self._ratio)
        return self._ratio


def _hold_motor(duration_s: float, params: ParameterSet) -> MotorCommand:
    """The motor holds the nut where it was armed, with its torque limited."""
    return MotorCommand(
        "position",
        Hold(0.0, duration_s),
        parameter="holding_torque",
        torque_limit_nm=params["holding_torque"],
        torque_limit_parameter="holding_torque",
        relative=False,
    )


def _load_step(
    name: str,
    kind: StepKind,
    waveform: Any,
    level: str,
    params: ParameterSet,
    parameter: str,
    cycle_frequency_hz: float | None = None,
) -> Step:
    return Step(
        name,
        kind,
        hydraulic=HydraulicCommand("force", waveform, parameter),
        motor=_hold_motor(waveform.duration_s, params),
        cylinder=CYLINDER,
        level=level,
        cycles_channel="thrust_rod" if kind is StepKind.CYCLE else None,
        limits=(StepLimit("screw jam", "torque_transmission", low=JAM_RATIO, action="interlock"),),
        cycle_period_s=1.0 / cycle_frequency_hz if cycle_frequency_hz else None,
    )


def _transient(peak_n: float, params: ParameterSet) -> Sequence:
    """The ringing for five decay times, ended at its next zero so the hold after it is joined."""
    half_period_s = 0.5 / params["frequency"]
    duration_s = math.ceil(5 * params["decay_time"] / half_period_s - 1e-9) * half_period_s
    ringing = DecayingOscillation.with_peak(
        peak_n, params["frequency"], params["decay_time"], duration_s
    )
    return Sequence((ringing, Hold(0.0, params["settle_time"])))


def _measured_startup(params: ParameterSet) -> Profile | None:
    """The measured startup load `startup_profile` names (newtons), or None for the ringing."""
    if params["startup_profile"] == "synthetic":
        return None
    path, dataset = split_profile_source(params["startup_profile"])
    try:
        return load_profile(path, dataset or "force_lbf", LBF_N, "lbf")
    except RigInputError as exc:
        raise RigInputError(f"parameter 'startup_profile': {exc}") from None


def _peak_n(profile: Profile) -> float:
    """The largest load of a profile, either way."""
    low, high = profile.extremes()
    return max(abs(low), abs(high))


def _played_as_recorded(profile: Profile, params: ParameterSet) -> Waveform:
    """From rest to the profile's first load and back at `load_rate`, then `settle_time`."""
    first, last = float(profile.values[0]), float(profile.values[-1])
    rate = params["load_rate"]
    parts: list[Waveform] = []
    if first != 0.0:
        parts.append(Ramp.at_rate(0.0, first, rate))
    parts.append(profile)
    if last != 0.0:
        parts.append(Ramp.at_rate(last, 0.0, rate))
    parts.append(Hold(0.0, params["settle_time"]))
    return Sequence(tuple(parts))


def _startup_peak_n(params: ParameterSet) -> float:
    """The startup transient's peak: `peak_force`, or the measured profile's largest load."""
    measured = _measured_startup(params)
    return params["peak_force"] if measured is None else _peak_n(measured)


def _level_steps(index: int, peak_n: float, params: ParameterSet, stand: StandConfig) -> list[Step]:
    level = f"L{index + 1}"
    label = f"{level} ({kip(peak_n):.0f} kip)"
    rate = params["load_rate"]
    static = Sequence(
        (
            Ramp.at_rate(0.0, peak_n, rate),
            Hold(peak_n, params["hold_time"]),
            Ramp.at_rate(peak_n, 0.0, rate),
            Hold(0.0, 0.2),
        )
    )
    frequencies_hz = oscillation_frequencies_hz(params)
    oscillations = [
        _load_step(
            f"{label} oscillation" + (f" {frequency_hz:g} Hz" if len(frequencies_hz) > 1 else ""),
            StepKind.CYCLE,
            Sequence(
                (
                    Sine(0.0, peak_n, frequency_hz, params["oscillation_cycles"]),
                    Hold(0.0, 0.3),
                )
            ),
            level,
            params,
            "levels",
            cycle_frequency_hz=frequency_hz,
        )
        for frequency_hz in frequencies_hz
    ]
    return [
        _load_step(f"{label} static", StepKind.HOLD, static, level, params, "levels"),
        *oscillations,
        _load_step(
            f"{label} transient",
            StepKind.PROFILE,
            _transient(peak_n, params),
            level,
            params,
            "levels",
        ),
        check(f"{label} check", _gate(level, params, stand), level=level),
    ]


def _gate(level: str, params: ParameterSet, stand: StandConfig) -> Any:
    return level_check(level, params, stand.screw.lead_m, stand.bearings.min_axial_load_n / LBF_N)


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """The levels (rising, as `validate` requires), the startup transient, then the gated shock."""
    steps: list[Step] = []
    for index, peak_n in enumerate(params["levels"]):
        steps += _level_steps(index, peak_n, params, stand)
    startup = "startup"
    measured = _measured_startup(params)
    if measured is None:
        startup_step = _load_step(
            f"startup transient ({kip(params['peak_force']):.0f} kip)",
            StepKind.PROFILE,
            _transient(params["peak_force"], params),
            startup,
            params,
            "peak_force",
        )
    else:
        startup_step = _load_step(
            f"startup transient ({kip(_peak_n(measured)):.0f} kip measured,"
            f" {Path(measured.source).name})",
            StepKind.PROFILE,
            _played_as_recorded(measured, params),
            startup,
            params,
            "startup_profile",
        )
    steps.append(startup_step)
    steps.append(check("startup transient check", _gate(startup, params, stand), level=startup))
    if params["include_shock"] == "yes":
        shock = Sequence(
            (Pulse(params["design_shock"], params["shock_width"]), Hold(0.0, params["settle_time"]))
        )
        steps.append(
            gate(
                "design shock gate",
                f"Apply the {kip(params['design_shock']):.0f} kip design shock?"
                " It may damage the screw.",
                destructive=True,
            )
        )
        step = _load_step(
            f"design shock ({kip(params['design_shock']):.0f} kip)",
            StepKind.PROFILE,
            shock,
            "shock",
            params,
            "design_shock",
        )
        steps.append(replace(step, destructive=True))
        steps.append(check("design shock check", _gate("shock", params, stand), level="shock"))
    return Plan(
        "transient",
        tuple(steps),
        derived=(
            DerivedSignal(
                "torque_transmission",
                "",
                TorqueTransmission(stand, 1.0 / stand.acquisition.control_rate_hz),
            ),
        ),
        scan_rate_hz=5000.0,
        summary="escalating axial shock campaign on the 8 in cylinder",
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
    )


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """The levels must escalate below the startup transient, and that below the shock."""
    violations = []
    levels = params["levels"]
    if any(later <= earlier for earlier, later in pairwise(levels)):
        written = ", ".join(f"{kip(level):g} kip" for level in levels)
        violations.append(
            Violation("levels", f"must rise from one level to the next, got {written}")
        )
    top_level = max(levels)
    startup_n = _startup_peak_n(params)
    startup = "peak_force" if params["startup_profile"] == "synthetic" else "the measured startup"
    if top_level >= startup_n:
        violations.append(
            Violation(
                "levels",
                f"the highest level ({kip(top_level):.0f} kip) must stay below {startup}"
                f" ({kip(startup_n):.0f} kip): the campaign escalates",
            )
        )
    if params["include_shock"] == "yes" and params["design_shock"] < startup_n:
        violations.append(
            Violation(
                "design_shock", "the design shock must not be smaller than the startup transient"
            )
        )
    stroke_m = stand.cylinders[CYLINDER].stroke_m
    if params["backdrive_limit"] > stroke_m / 2:
        violations.append(
            Violation(
                "backdrive_limit",
                f"{params['backdrive_limit'] / IN_M:.3g} in is more than the half-stroke"
                f" ({stroke_m / 2 / IN_M:.3g} in) the cylinder can follow",
            )
        )
    return violations


EXPERIMENT = ExperimentDefinition(
    name="transient",
    summary="escalating shock campaign: levels, 80 kip startup transient, 100 kip design shock",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=STANDARD_PANELS,
    headline=(
        ("levels passed", "levels_passed", ""),
        ("largest back-drive", "max_backdrive_in", "in"),
        ("peak rod force", "peak_rod_force_lbf", "lbf"),
        ("peak bearing force", "peak_bearing_force_lbf", "lbf"),
    ),
)
