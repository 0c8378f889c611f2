"""The transient campaign's gate checks (on line) and its analysis (from the log).

Back-drive is the screw turning under the axial load, read from the encoder
(`screw_angle`, revolutions) and turned into nut travel by the lead; the
Temposonics `axial_position` also holds the elastic give of the load train.
The impedance to the disturbance is the ratio of force to nut motion at the
oscillation frequency, from sine fits of `thrust_rod` and `axial_position`.
The bearing margin is the lowest axial load the spherical roller bearing saw
during the level (the runtime's `control/spherical_bearing_load`) less its
20 lbf minimum: negative when tension half-cycles unloaded it. A level
whose measured rod force peaks below 95 % of its commanded peak was tested
at less than the plan asked: the campaign's verdict says it was
under-loaded.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import IN_M, LBF_N
from experiments.logdata import LogData, sine_fit, wrap_phase
from rig.config import StandConfig
from rig.params import ParameterSet
from rig.sequence import CheckResult

#: Share of its commanded peak a level's measured rod force must reach for the level to
#: count as loaded: below it the screw was tested at less than the plan asked.
LOADED_RATIO = 0.95


#: Frequencies closer than this share of each other are one frequency, run once.
SAME_FREQUENCY = 1e-6


def oscillation_frequencies_hz(params: ParameterSet) -> list[float]:
    """What each level oscillates at, rising: `frequency` and `oscillation_frequencies`.

    One given twice, or within rounding of another, runs once (as `frequency` if it is).
    """
    frequencies: list[float] = []
    for frequency_hz in sorted([params["frequency"], *params["oscillation_frequencies"]]):
        if frequencies and frequency_hz - frequencies[-1] <= SAME_FREQUENCY * frequency_hz:
            if frequency_hz == params["frequency"]:
                frequencies[-1] = frequency_hz
            continue
        frequencies.append(frequency_hz)
    return frequencies


def level_check(
    level: str, params: ParameterSet, lead_m: float, bearing_min_lbf: float
) -> Callable[[Any], CheckResult]:
    """The gate after one level: no back-drive runaway, bearing preload held, no trip."""
    limit_in = params["backdrive_limit"] / IN_M
    residual_limit_in = params["residual_limit"] / IN_M
    lead_in = lead_m / IN_M

    def verdict(context: Any) -> CheckResult:
        records = context.level_records(level)
        angle = context.column("screw_angle")
        bearing = context.column("spherical_bearing")
        motion = [r for r in records if r.minimum.size]
        if not motion:
            return CheckResult(False, f"{level}: no data recorded")
        excursion_in = (
            max(r.maximum[angle] for r in motion) - min(r.minimum[angle] for r in motion)
        ) * lead_in
        residual_in = abs(motion[-1].last[angle] - motion[0].first[angle]) * lead_in
        bearing_end_lbf = float(motion[-1].settled[bearing])
        bearing_min_seen_lbf = min(float(r.minimum[bearing]) for r in motion)
        values = {
            "backdrive_in": excursion_in,
            "residual_in": residual_in,
            "bearing_lbf": bearing_end_lbf,
            "bearing_min_lbf": bearing_min_seen_lbf,
        }
        problems = []
        if excursion_in > limit_in:
            problems.append(f"back-drove {excursion_in:.3f} in (limit {limit_in:.3g} in)")
        if residual_in > residual_limit_in:
            problems.append(
                f"left the nut {residual_in:.3f} in off (limit {residual_limit_in:.3g} in)"
            )
        if bearing_end_lbf < bearing_min_lbf:
            problems.append(
                f"the spherical bearing is left with {bearing_end_lbf:.1f} lbf at rest"
                f" (needs {bearing_min_lbf:g} lbf)"
            )
        if context.trips():
            problems.append("a limit tripped")
        if problems:
            return CheckResult(False, f"{level}: " + "; ".join(problems), values)
        return CheckResult(
            True,
            f"{level}: back-drive {excursion_in:.3f} in, residual {residual_in:.4f} in,"
            f" bearing {bearing_end_lbf:.0f} lbf",
            values,
        )

    return verdict


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Peak loads, back-drive, impedance, bearing margin and a verdict, per level."""
    lead_in = stand.screw.lead_m / IN_M
    bearing_min_lbf = stand.bearings.min_axial_load_n / LBF_N
    with LogData(log_path) as data:
        groups = _levels(data)
        levels = [
            _level_result(data, label, rows, lead_in, bearing_min_lbf, params)
            for label, rows in groups.items()
        ]
        trips = [event["message"] for event in data.trips()]
    ran = [level for level in levels if level["ran"]]
    failed = [level for level in levels if level["verdict"] == "fail"]
    max_backdrive = max((level["backdrive_in"] for level in ran), default=0.0)
    if failed:
        verdict = f"stopped at {failed[0]['level']}: {failed[0]['reason']}"
    elif trips:
        verdict = f"tripped: {trips[0]}"
    elif not ran:
        verdict = "no level ran"
    elif underloaded := [level for level in ran if level["peak_ratio"] < LOADED_RATIO]:
        verdict = "under-loaded: " + ", ".join(
            f"{level['level']} reached {level['peak_ratio']:.0%}"
            f" of its {level['commanded_peak_lbf'] / 1000:.1f} kip"
            for level in underloaded
        )
    else:
        verdict = "pass"
    return {
        "verdict": verdict,
        "levels": levels,
        "levels_passed": sum(1 for level in levels if level["verdict"] == "pass"),
        "backdrove": bool(max_backdrive > 0.01),
        "max_backdrive_in": max_backdrive,
        "peak_rod_force_lbf": max((level["peak_rod_force_lbf"] for level in ran), default=0.0),
        "peak_bearing_force_lbf": max(
            (level["peak_bearing_force_lbf"] for level in ran), default=0.0
        ),
        "trips": trips,
    }


def _levels(data: LogData) -> dict[str, list[dict[str, Any]]]:
    """Step rows grouped by campaign level, from the step names ("L1 (10 kip) static", ...)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in data.steps:
        name = str(row["name"])
        if name.startswith("L") and " (" in name:
            key = name.split(" ", maxsplit=1)[0]
        elif name.startswith("startup transient"):
            key = "startup"
        elif name.startswith("design shock"):
            key = "shock"
        else:
            continue
        groups.setdefault(key, []).append(row)
    return groups


def _level_result(
    data: LogData,
    label: str,
    rows: list[dict[str, Any]],
    lead_in: float,
    bearing_min_lbf: float,
    params: ParameterSet,
) -> dict[str, Any]:
    loading = [row for row in rows if not str(row["name"]).endswith(("check", "gate"))]
    check_rows = [row for row in rows if str(row["name"]).endswith("check")]
    ran = bool(loading) and all(data.completed(row) for row in loading)
    result: dict[str, Any] = {"level": label, "ran": ran, "steps": [row["name"] for row in rows]}
    if not loading:
        return {**result, "verdict": "not run", "reason": "no load step ran"}
    t0, _ = data.span(loading[0])
    _, t1 = data.span(loading[-1])
    _, rod = data.series("thrust_rod", t0, t1)
    _, bearing = data.series("thrust_bearing", t0, t1)
    _, spherical = data.series("spherical_bearing_load", t0, t1)
    _, command = data.series("force_command", t0, t1)
    _, angle = data.series("screw_angle", t0, t1)
    _, position = data.series("axial_position", t0, t1)
    backdrive_in = float(np.ptp(angle)) * lead_in if angle.size else 0.0
    residual_in = abs(float(angle[-1] - angle[0])) * lead_in if angle.size else 0.0
    result |= {
        "peak_rod_force_lbf": float(np.max(np.abs(rod))) if rod.size else 0.0,
        "peak_bearing_force_lbf": float(np.max(np.abs(bearing))) if bearing.size else 0.0,
        "backdrive_in": backdrive_in,
        "residual_in": residual_in,
        "axial_excursion_in": float(np.ptp(position)) if position.size else 0.0,
        "spherical_bearing_min_lbf": float(np.min(spherical)) if spherical.size else math.nan,
        "spherical_bearing_end_lbf": float(spherical[-1]) if spherical.size else math.nan,
    }
    commanded = np.abs(command[np.isfinite(command)])
    result["commanded_peak_lbf"] = float(np.max(commanded)) if commanded.size else math.nan
    result["peak_ratio"] = (
        result["peak_rod_force_lbf"] / result["commanded_peak_lbf"]
        if commanded.size and result["commanded_peak_lbf"] > 0
        else math.nan
    )
    result["bearing_margin_lbf"] = result["spherical_bearing_min_lbf"] - bearing_min_lbf
    result["bearing_unloaded"] = bool(result["bearing_margin_lbf"] < 0)
    result |= _impedances(data, loading, params)
    if check_rows and str(check_rows[-1]["outcome"]) == "passed":
        result["verdict"], result["reason"] = "pass", ""
    elif check_rows and check_rows[-1]["outcome"] not in ("passed", "running"):
        result["verdict"] = "fail"
        result["reason"] = _check_message(data, str(check_rows[-1]["name"])) or str(
            check_rows[-1]["outcome"]
        )
    elif not ran:
        result["verdict"], result["reason"] = "fail", "the level did not finish (trip or abort)"
    else:
        result["verdict"], result["reason"] = "pass", ""
    return result


def _impedances(
    data: LogData, loading: list[dict[str, Any]], params: ParameterSet
) -> dict[str, Any]:
    """The impedance at each frequency the level oscillated at; flat keys at `frequency`.

    The oscillation steps run in the rising order of `oscillation_frequencies_hz`;
    a level cut short has the first few.
    """
    rows = [row for row in loading if " oscillation" in str(row["name"])]
    by_frequency = []
    for row, frequency_hz in zip(rows, oscillation_frequencies_hz(params), strict=False):
        fitted = _impedance(data, row, frequency_hz, params["oscillation_cycles"])
        if fitted:
            by_frequency.append({"frequency_hz": frequency_hz, **fitted})
    if not by_frequency:
        return {}
    at_frequency = [entry for entry in by_frequency if entry["frequency_hz"] == params["frequency"]]
    if not at_frequency:  # cut short before its oscillation at `frequency`
        return {"impedance_by_frequency": by_frequency}
    flat = {key: value for key, value in at_frequency[0].items() if key != "frequency_hz"}
    return {**flat, "impedance_by_frequency": by_frequency}


def _impedance(
    data: LogData, row: dict[str, Any], frequency_hz: float, sine_cycles: int
) -> dict[str, Any]:
    """Force per nut displacement at the oscillation frequency (dynamic stiffness).

    The fit covers the sine's own cycles, not the rest that follows it in the step.
    """
    t0, t1 = data.span(row)
    plan_s = data.plan_duration(t0, t1)  # on the plan's clock: a hold would break the sine
    cycles_s = min(math.floor(plan_s * frequency_hz), sine_cycles) / frequency_hz
    t_force, force = data.plan_series("thrust_rod", t0, 0.0, cycles_s)
    t_position, position = data.plan_series("axial_position", t0, 0.0, cycles_s)
    t_command, command = data.plan_series("force_command", t0, 0.0, cycles_s)
    if force.size < 10 or position.size < 10:
        return {}
    force_fit = sine_fit(t_force, force, frequency_hz)
    position_fit = sine_fit(t_position, position, frequency_hz)
    stiffness = (
        force_fit.amplitude / position_fit.amplitude if position_fit.amplitude > 0 else math.inf
    )
    commanded = sine_fit(t_command, command, frequency_hz).amplitude if command.size >= 10 else 0.0
    return {
        "oscillation_force_amplitude_lbf": force_fit.amplitude,
        "oscillation_force_ratio": force_fit.amplitude / commanded if commanded > 0 else math.nan,
        "oscillation_nut_amplitude_in": position_fit.amplitude,
        "impedance_lbf_per_in": stiffness,
        "impedance_phase_deg": math.degrees(
            wrap_phase(force_fit.phase_rad - position_fit.phase_rad)
        ),
    }


def _check_message(data: LogData, step_name: str) -> str:
    for event in reversed(data.events):
        if event["kind"] == "check" and event["source"] == step_name:
            return str(event["message"])
    return ""
