"""The duty cycle's analysis: tracking, 1 Hz phase lag, step ISE, motor energy, health verdict.

Tracking compares the position the runner commanded the drive
(`control/motor_position_command`, screw revolutions) with the encoder
(`screw_angle`), as nut travel through the lead. The phase lag at 1 Hz comes
from sine fits of both over the whole cycles of the "sine 1 Hz" segment; the
integral square error of the step is taken over the "step" segment. Motor
energy is the integral of the drive's armature voltage times its current.
The drive's samples from after it was disabled at the end of the run are NaN
(not read) and are left out of every figure.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import IN_M
from experiments.logdata import LogData, sine_fit, wrap_phase
from rig.config import StandConfig
from rig.params import ParameterSet

SINE_FREQUENCY_HZ = 1.0


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Results of a duty-cycle run from its log."""
    lead_in = stand.screw.lead_m / IN_M
    with LogData(log_path) as data:
        t_cmd, command_rev = data.read_series("motor_position_command")
        t_act, actual_rev = data.read_series("screw_angle")
        # only where the encoder was read on both sides of the command's time
        followed = (
            (t_cmd >= t_act[0]) & (t_cmd <= t_act[-1])
            if t_act.size
            else np.zeros(t_cmd.shape, bool)
        )
        error_in = (command_rev[followed] - np.interp(t_cmd[followed], t_act, actual_rev)) * lead_in
        results: dict[str, Any] = {
            "tracking_rms_in": float(np.sqrt(np.mean(error_in**2))) if error_in.size else math.nan,
            "tracking_max_in": float(np.max(np.abs(error_in))) if error_in.size else math.nan,
        }
        names = {str(row["name"]) for row in data.steps}
        sine = data.find_step("sine 1 Hz")
        if sine is not None and data.completed(sine):
            results |= _phase_lag(data, lead_in)
            target = params["phase_target"]
            results["phase_target_deg"] = target
            results["phase_lag_ok"] = bool(results["phase_lag_deg"] < target)
        if "step" in names:
            results["step_ise_in2_s"] = _step_ise(data, lead_in)
        results |= _motor_energy(data)
        results |= _health(data)
        ended_early = data.ended_early("unload")
    verdicts = [f"incomplete: {ended_early}"] if ended_early else []
    if not math.isfinite(results["tracking_rms_in"]):
        verdicts.append("tracking not measured: no position command met an encoder reading")
    if results.get("phase_lag_ok") is False:
        verdicts.append(f"phase lag {results['phase_lag_deg']:.1f} deg at 1 Hz above target")
    if results.get("health_fault"):
        verdicts.append(f"health: {results['health_message']}")
    results["verdict"] = "; ".join(verdicts) if verdicts else "pass"
    return results


def _segment(data: LogData, name: str, series: str) -> tuple[np.ndarray, np.ndarray]:
    """The samples of `series` read within step `name`."""
    return data.read_series(series, *data.span(data.step(name)))


def _phase_lag(data: LogData, lead_in: float) -> dict[str, Any]:
    t0, t1 = data.span(data.step("sine 1 Hz"))
    plan_s = data.plan_duration(t0, t1)  # a hold would put the sine out of phase with itself
    whole = math.floor((plan_s - 1.0) * SINE_FREQUENCY_HZ) / SINE_FREQUENCY_HZ
    window = (1.0, 1.0 + whole)
    t_cmd, command = data.plan_series("motor_position_command", t0, *window, read_only=True)
    t_act, actual = data.plan_series("screw_angle", t0, *window, read_only=True)
    command_fit = sine_fit(t_cmd, command, SINE_FREQUENCY_HZ)
    actual_fit = sine_fit(t_act, actual, SINE_FREQUENCY_HZ)
    lag = -math.degrees(wrap_phase(actual_fit.phase_rad - command_fit.phase_rad))
    return {
        "phase_lag_deg": lag,
        "amplitude_ratio_1hz": actual_fit.amplitude / command_fit.amplitude
        if command_fit.amplitude
        else math.nan,
        "sine_amplitude_in": actual_fit.amplitude * lead_in,
    }


def _step_ise(data: LogData, lead_in: float) -> float:
    t_cmd, command = _segment(data, "step", "motor_position_command")
    t_act, actual = _segment(data, "step", "screw_angle")
    if t_cmd.size < 2 or t_act.size < 2:
        return math.nan
    error = (command - np.interp(t_cmd, t_act, actual)) * lead_in
    return float(np.trapezoid(error**2, t_cmd))


def _motor_energy(data: LogData) -> dict[str, Any]:
    t, current = data.series("control/motor_current")
    _, voltage = data.series("control/motor_voltage")
    read = np.isfinite(current) & np.isfinite(voltage)
    t, current, voltage = t[read], current[read], voltage[read]
    if t.size < 2:
        return {}
    power = voltage * current
    return {
        "motor_current_rms_a": float(np.sqrt(np.mean(current**2))),
        "motor_current_peak_a": float(np.max(np.abs(current))),
        "motor_energy_j": float(np.trapezoid(power, t)),
        "motor_peak_power_w": float(np.max(power)),
    }


def _health(data: LogData) -> dict[str, Any]:
    events = [event for event in data.events if event["source"] == "health"]
    alarms = [event for event in events if event["severity"] in ("warning", "error", "trip")]
    result: dict[str, Any] = {"health_events": [event["message"] for event in events]}
    if data.has("km_fraction"):
        _, fraction = data.series("km_fraction")
        finite = np.isfinite(fraction)
        if finite.any():
            result["km_fraction_final"] = float(fraction[finite][-1])
    result["health_fault"] = bool(alarms)
    result["health_message"] = alarms[0]["message"] if alarms else "no fault detected"
    if alarms:
        result["health_detection_time_s"] = float(alarms[0]["t_s"])
    return result
