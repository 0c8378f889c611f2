"""load_tracking: a ramp, hold and sine under force control, to check the load loop.

The commissioning check of the servo-hydraulic force loop on one cylinder:
ramp to `mean_force`, hold, then `cycles` of a sine of `amplitude` at
`frequency` about it, with the motor holding the nut. The analysis reports
the peak tracking error, the amplitude ratio and the phase lag at the test
frequency — what an operator looks at after retuning the gains in the stand
config.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import (
    BRIDGE_CHANNELS,
    MAX_COMMAND_HZ,
    STANDARD_PANELS,
    ZEROED_CHANNELS,
    ExperimentDefinition,
    kip,
)
from experiments.logdata import LogData, sine_fit, wrap_phase
from rig.config import StandConfig
from rig.params import Parameter, ParameterSet
from rig.preview import Violation
from rig.sequence import HydraulicCommand, MotorCommand, Plan, Step, StepKind, preflight
from rig.waveforms import Hold, Ramp, Sine

PARAMETERS = (
    Parameter(
        "cylinder", "choice", "medium", "cylinder to check", choices=("large", "medium", "small")
    ),
    Parameter("mean_force", "quantity", "30 kip", "level ramped to and held", unit="N"),
    Parameter("amplitude", "quantity", "5 kip", "sine amplitude about the level", unit="N"),
    Parameter(
        "frequency",
        "quantity",
        "1 Hz",
        "sine frequency",
        unit="Hz",
        maximum=MAX_COMMAND_HZ,
        minimum=0.01,
    ),
    Parameter("cycles", "integer", 10, "sine cycles", minimum=2),
    Parameter("hold_time", "quantity", "2 s", "hold before the sine", unit="s", minimum=0.1),
    Parameter("load_rate", "quantity", "20 kip/s", "ramp rate", unit="N/s", minimum=1.0),
    Parameter(
        "peak_error_limit",
        "quantity",
        "2 %",
        "largest peak error that passes",
        unit="",
        minimum=0.0,
        maximum=1.0,
    ),
)


def _step(
    name: str, kind: StepKind, waveform: Any, params: ParameterSet, parameter: str = "mean_force"
) -> Step:
    return Step(
        name,
        kind,
        hydraulic=HydraulicCommand("force", waveform, parameter),
        motor=MotorCommand("position", Hold(0.0, waveform.duration_s), relative=False),
        cylinder=params["cylinder"],
    )


def build_plan(params: ParameterSet, stand: StandConfig) -> Plan:
    """Ramp, hold, sine, ramp back."""
    mean, rate = params["mean_force"], params["load_rate"]
    sine = Sine(mean, params["amplitude"], params["frequency"], params["cycles"])
    steps = (
        _step("ramp", StepKind.RAMP, Ramp.at_rate(0.0, mean, rate), params),
        _step("hold", StepKind.HOLD, Hold(mean, params["hold_time"]), params),
        _step("sine", StepKind.CYCLE, sine, params, parameter="amplitude"),
        _step("unload", StepKind.RAMP, Ramp.at_rate(mean, 0.0, rate), params),
    )
    return Plan(
        "load_tracking",
        steps,
        scan_rate_hz=2000.0,
        summary=(
            f"{kip(mean):.0f} kip ± {kip(params['amplitude']):.0f} kip"
            f" at {params['frequency']:g} Hz"
        ),
        preflight=preflight(zero=ZEROED_CHANNELS, shunt_check=BRIDGE_CHANNELS),
    )


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Peak error, amplitude ratio and phase lag over the sine's whole cycles after the first."""
    frequency = params["frequency"]
    with LogData(log_path) as data:
        sine = data.find_step("sine")
        if sine is None:
            return {"verdict": _verdict(completed=False, worst=math.nan, limit=math.nan)}
        t0, t1 = data.span(sine)
        period = 1.0 / frequency
        # on the plan's clock: a hold would put the sine out of phase with itself
        window = (period, period * math.floor(data.plan_duration(t0, t1) / period))
        t, command = data.plan_series("force_command", t0, *window)
        _, feedback = data.plan_series("force_feedback", t0, *window)
        completed = data.completed(sine)
    if t.size < 2:  # the run ended within the sine's first period
        return {"verdict": _verdict(completed=False, worst=math.nan, limit=math.nan)}
    command_fit = sine_fit(t, command, frequency)
    feedback_fit = sine_fit(t, feedback, frequency)
    peak_error = (float(np.max(feedback)) - float(np.max(command))) / float(np.max(command))
    valley_error = (float(np.min(feedback)) - float(np.min(command))) / float(np.max(command))
    worst = max(abs(peak_error), abs(valley_error))
    lag = -math.degrees(wrap_phase(feedback_fit.phase_rad - command_fit.phase_rad))
    limit = params["peak_error_limit"]
    return {
        "peak_error_percent": 100 * peak_error,
        "valley_error_percent": 100 * valley_error,
        "amplitude_ratio": feedback_fit.amplitude / command_fit.amplitude,
        "phase_lag_deg": lag,
        "tracking_rms_lbf": float(np.sqrt(np.mean((feedback - command) ** 2))),
        "verdict": _verdict(completed, worst, limit),
    }


def _verdict(completed: bool, worst: float, limit: float) -> str:
    if not completed:
        return "incomplete: the sine did not finish"
    if worst <= limit:
        return "pass"
    return f"peak error {100 * worst:.2f} % above {100 * limit:g} %"


def validate(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """The sine must stay a push (the loop is checked in compression)."""
    if params["amplitude"] >= params["mean_force"]:
        return [Violation("amplitude", "must be smaller than mean_force (the sine stays a push)")]
    return []


EXPERIMENT = ExperimentDefinition(
    name="load_tracking",
    summary="ramp-hold-sine under force control: peak error and phase lag of the load loop",
    parameters=PARAMETERS,
    build_plan=build_plan,
    analysis=analyze,
    checks=validate,
    view=STANDARD_PANELS,
    headline=(
        ("peak error", "peak_error_percent", "%"),
        ("valley error", "valley_error_percent", "%"),
        ("phase lag", "phase_lag_deg", "deg"),
        ("amplitude ratio", "amplitude_ratio", ""),
        ("tracking rms", "tracking_rms_lbf", "lbf"),
    ),
)
