"""The stiff-arm analysis: stack stiffness, hysteresis loop area, and the Almen–László curve.

The stack's frictionless curve is the Almen–László law (rig.disk_springs).
Friction between nested discs and at the edges raises the loading branch
and lowers the unloading one, so a cycle encloses a loop. Deflection is
the nut carriage's travel (Temposonics) from the preload point, less the
frame's own give (load over frame stiffness). The loss ratio is the mean loop
area over the work of loading, ½(F_peak + F_preload)·peak deflection; below
`HYSTERESIS_MIN_LOSS` a loop is measurement noise, not friction.
"""

from __future__ import annotations

import math
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import IN_M, LBF_N
from experiments.logdata import LogData
from rig.config import StandConfig, StiffArm
from rig.disk_springs import stack_deflection_m, stack_force_n
from rig.params import ParameterSet

#: Loss ratio below which the loop is noise: sensor noise alone encloses some area.
HYSTERESIS_MIN_LOSS = 0.01
#: The verdict of a run that ended before its load cycles did; the loops are its whole cycles.
INCOMPLETE = "incomplete: the load cycles did not finish"
#: Fraction of a period a recorded loop may fall short by and still count as a whole cycle.
LOOP_SAMPLES_SHORT = 0.02
#: Fraction of the commanded peak force the cycles must reach for their loops to be the test's.
PEAK_REACHED = 0.95


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Stiffness, loop area per cycle, and the comparison with the disk-spring law."""
    arm = stand.stiff_arm
    frame_in_per_lbf = 1 / (stand.load_train.frame_stiffness_n_per_m * IN_M / LBF_N)
    with LogData(log_path) as data:
        cycles_row = data.find_step("load cycles")
        if cycles_row is None:
            return {"verdict": INCOMPLETE, "hysteresis_loop_area_in_lbf": []}
        completed = data.completed(cycles_row)
        t0, t1 = data.span(cycles_row)
        # the loops counted on the plan's clock: a hold's samples are not part of a cycle
        _, force = data.unheld(*data.series("thrust_rod", t0, t1), since_s=t0)
        _, position = data.unheld(*data.series("axial_position", t0, t1), since_s=t0)
        period_samples = data.rate_hz("thrust_rod") / params["frequency"]
        settle_force = data.step_series("thrust_rod", "settle")[1]
        settle_position = data.step_series("axial_position", "settle")[1]
    if force.size < 2:  # the run ended as the load cycles began
        return {"verdict": INCOMPLETE, "hysteresis_loop_area_in_lbf": []}
    preload_force = float(np.mean(settle_force[-50:])) if settle_force.size else float(force[0])
    preload_position = (
        float(np.mean(settle_position[-50:])) if settle_position.size else float(position[0])
    )
    deflection = (position - preload_position) - (force - preload_force) * frame_in_per_lbf
    # Periods of a whole but not integral number of samples (the pacer's rate is rarely
    # round): each loop starts at its own rounded sample, and the last may be a sample short.
    whole_loops = int(force.size / period_samples + LOOP_SAMPLES_SHORT)
    starts = [min(force.size, round(index * period_samples)) for index in range(whole_loops + 1)]
    loops = [_loop_area(deflection[start:end], force[start:end]) for start, end in pairwise(starts)]
    rising = np.gradient(force) > 0
    slope, _intercept = (
        np.polyfit(deflection[rising], force[rising], 1)
        if rising.sum() > 2
        else (math.nan, math.nan)
    )
    predicted = _law_curve(deflection, preload_force, arm)
    error = force - predicted
    peak_deflection_in = float(np.max(deflection)) if deflection.size else math.nan
    mean_loop = float(np.mean(loops)) if loops else math.nan
    loading_work = (float(np.max(force)) + preload_force) / 2 * peak_deflection_in
    loss_ratio = mean_loop / loading_work if loading_work > 0 else math.nan
    return {
        "stiffness_lbf_per_in": float(slope),
        "secant_stiffness_lbf_per_in": float((np.max(force) - preload_force) / peak_deflection_in)
        if peak_deflection_in > 0
        else math.nan,
        "peak_force_lbf": float(np.max(force)) if force.size else math.nan,
        "peak_deflection_in": peak_deflection_in,
        "hysteresis_loop_area_in_lbf": loops,
        "hysteresis_loop_area_mean_in_lbf": mean_loop,
        "hysteresis_loss_ratio": loss_ratio,
        "law_rms_difference_lbf": float(np.sqrt(np.mean(error**2))) if error.size else math.nan,
        "law_rms_difference_percent": float(
            100 * np.sqrt(np.mean(error**2)) / np.max(np.abs(force))
        )
        if force.size
        else math.nan,
        "loading_above_law": bool(np.mean(error[rising]) > 0) if rising.any() else None,
        "unloading_below_law": bool(np.mean(error[~rising]) < 0) if (~rising).any() else None,
        "commanded_peak_force_lbf": params["peak_force"] / LBF_N,
        "verdict": _verdict(completed, loss_ratio, float(np.max(force)), params["peak_force"]),
    }


def _verdict(completed: bool, loss_ratio: float, peak_lbf: float, commanded_n: float) -> str:
    if not completed:
        return INCOMPLETE
    found = "hysteresis shown" if loss_ratio > HYSTERESIS_MIN_LOSS else "no hysteresis measured"
    commanded_lbf = commanded_n / LBF_N
    if peak_lbf < PEAK_REACHED * commanded_lbf:
        return (
            f"{found}, but short of the test load: the cycles reached {peak_lbf / 1e3:.1f} kip"
            f" of the {commanded_lbf / 1e3:.1f} kip commanded (too fast for the valve's flow?)"
        )
    return found


def _law_curve(deflection_in: np.ndarray, preload_lbf: float, arm: StiffArm) -> np.ndarray:
    """The law's force at the measured deflections, the stack's preload squeeze added back."""
    preload_squeeze_m = float(stack_deflection_m(preload_lbf * LBF_N, arm))
    return stack_force_n(preload_squeeze_m + deflection_in * IN_M, arm) / LBF_N


def _loop_area(deflection: np.ndarray, force: np.ndarray) -> float:
    """Magnitude of ∮F dx over one cycle (energy lost to friction), in·lbf."""
    if deflection.size < 3:
        return math.nan
    closed_x = np.append(deflection, deflection[0])
    closed_f = np.append(force, force[0])
    return float(abs(np.trapezoid(closed_f, closed_x)))
