"""The passive-damping analysis: achieved amplitude, back-drive impedance, flow-limited roll-off.

At each frequency, sine fits over the sine's cycles but its first and last
(settling in, and the step to rest that follows) give the commanded and
achieved nut amplitude (the displacement loop's command and
feedback) and the rod force. The back-drive impedance is force amplitude
over velocity amplitude, |F| / (2πf·|x|), with its phase; the flow demand is
the piston area times the peak commanded speed, set against the pump. The
roll-off frequency is the first at which the achieved amplitude falls below
90 % of the command.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from experiments.common import IN_M
from experiments.logdata import LogData, sine_fit, wrap_phase
from rig.config import StandConfig
from rig.params import ParameterSet
from rig.units import convert

CYLINDER = "small"
ROLLOFF_RATIO = 0.9


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Per-frequency amplitude, impedance and flow, and the roll-off frequency."""
    area_in2 = stand.cylinders[CYLINDER].cap_area_m2 / IN_M**2
    pump_gpm = convert(stand.hydraulics.pump.flow_m3_s, "m^3/s", "gal/min")
    rows = []
    with LogData(log_path) as data:
        for step in data.steps:
            name = str(step["name"])
            if not name.endswith(" Hz") or not data.completed(step):
                continue
            rows.append(
                _frequency_result(
                    data, step, float(name[:-3]), params["cycles"], area_in2, pump_gpm
                )
            )
    rolloff = next(
        (row["frequency_hz"] for row in rows if row["amplitude_ratio"] < ROLLOFF_RATIO), None
    )
    at_test = [row for row in rows if math.isclose(row["frequency_hz"], params["frequency"])]
    return {
        "frequencies": rows,
        "rolloff_frequency_hz": rolloff,
        "pump_flow_gal_min": pump_gpm,
        "test_frequency_hz": params["frequency"],
        "test_amplitude_ratio": at_test[0]["amplitude_ratio"] if at_test else None,
        "test_impedance_lbf_s_per_in": at_test[0]["impedance_lbf_s_per_in"] if at_test else None,
        "verdict": _verdict(at_test, rolloff),
    }


def _frequency_result(
    data: LogData,
    step: dict[str, Any],
    frequency_hz: float,
    sine_cycles: int,
    area_in2: float,
    pump_gpm: float,
) -> dict[str, Any]:
    t0, t1 = data.span(step)
    period = 1.0 / frequency_hz
    # The step ends with a rest after its sine: fit only the sine's own cycles, on the
    # plan's clock (a hold would put the sine out of phase with itself).
    cycles = min(math.floor(data.plan_duration(t0, t1) / period), sine_cycles) - 2
    window = (period, period * (1 + max(cycles, 1)))
    t_cmd, command = data.plan_series("displacement_command", t0, *window)
    t_fb, feedback = data.plan_series("displacement_feedback", t0, *window)
    t_force, force = data.plan_series("thrust_rod", t0, *window)
    command_fit = sine_fit(t_cmd, command, frequency_hz)
    feedback_fit = sine_fit(t_fb, feedback, frequency_hz)
    force_fit = sine_fit(t_force, force, frequency_hz)
    velocity_amplitude = 2 * math.pi * frequency_hz * feedback_fit.amplitude
    demand_gpm = 2 * math.pi * frequency_hz * command_fit.amplitude * area_in2 * 60 / 231
    return {
        "frequency_hz": frequency_hz,
        "command_amplitude_in": command_fit.amplitude,
        "achieved_amplitude_in": feedback_fit.amplitude,
        "amplitude_ratio": feedback_fit.amplitude / command_fit.amplitude
        if command_fit.amplitude
        else math.nan,
        "lag_deg": -math.degrees(wrap_phase(feedback_fit.phase_rad - command_fit.phase_rad)),
        "force_amplitude_lbf": force_fit.amplitude,
        "impedance_lbf_s_per_in": force_fit.amplitude / velocity_amplitude
        if velocity_amplitude
        else math.nan,
        "impedance_phase_deg": math.degrees(
            wrap_phase(force_fit.phase_rad - feedback_fit.phase_rad - math.pi / 2)
        ),
        "flow_demand_gal_min": demand_gpm,
        "flow_limited": bool(demand_gpm > pump_gpm),
    }


def _verdict(at_test: list[dict[str, Any]], rolloff: float | None) -> str:
    if not at_test:
        return "the test frequency did not run to completion"
    ratio = at_test[0]["amplitude_ratio"]
    reached = "reached" if ratio >= ROLLOFF_RATIO else "fell short of"
    tail = f"; rolls off from {rolloff:g} Hz" if rolloff is not None else "; no roll-off seen"
    return f"{reached} the test amplitude ({ratio:.0%}){tail}"
