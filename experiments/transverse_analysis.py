"""The transverse experiment's analysis: deflection, nut torque, wear trend, side-load share.

Nut torque is the reaction on the torque-arm dynamometer: the two load cells
at `torque_arm.radius` share it, T = (F1 + F2)·r. The wear trend is the slope,
per 100 cycles, of each cycle's mean nut-torque magnitude and mean transverse
deflection, with its standard error; wear counts as shown when the slope is
more than three standard errors above zero and grows the quantity by more
than 2 % over the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments.common import IN_M, LBF_N
from experiments.logdata import LogData
from rig.config import StandConfig
from rig.params import ParameterSet

#: Standard errors the wear slope must clear to count.
WEAR_SIGNIFICANCE = 3.0
#: Growth over the run the wear trend must show to count.
WEAR_MIN_GROWTH = 0.02


@dataclass(frozen=True)
class StrokeTiming:
    """When the plan's strokes happen: one rule for the plan and for its analysis."""

    #: How long the nut takes to reach `speed` at `acceleration`, and to stop from it.
    blend_s: float
    #: One stroke over the section: the cruise, and the time lost speeding up and down.
    travel_s: float
    #: The move over half the section that centres the strokes on the start.
    half_travel_s: float
    #: One round trip, with a dwell at each end.
    period_s: float


def stroke_timing(params: ParameterSet) -> StrokeTiming:
    """The strokes' timing from `speed`, `acceleration`, `stroke` and `dwell`.

    The blend is at most what the half-section move leaves room for; the
    experiment's checks refuse an acceleration that needs more.
    """
    speed, stroke = params["speed"], params["stroke"]
    blend_s = min(speed / params["acceleration"], stroke / 2 / speed)
    travel_s = stroke / speed + blend_s
    period_s = 2 * (travel_s + max(params["dwell"], 1e-3))
    return StrokeTiming(blend_s, travel_s, stroke / 2 / speed + blend_s, period_s)


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Results of a transverse run from its log."""
    radius_in = stand.torque_arm.radius_m / IN_M
    with LogData(log_path) as data:
        stroking = data.find_step("stroking")
        if stroking is None:
            return {
                "verdict": _verdict(completed=False, wear_shown=False),
                "cycles_completed": 0,
                "cycles_planned": params["cycles"],
            }
        t0, t1 = data.span(stroking)
        timing = stroke_timing(params)
        period_s = timing.period_s
        # The plan centres the strokes on the start: half a travel out before the first cycle.
        first_cycle_s = t0 + timing.half_travel_s
        # on the plan's clock, holds taken out: the strokes stood still while held
        t_arm, arm_1 = data.unheld(*data.series("torque_arm_1", t0, t1), since_s=t0)
        _, arm_2 = data.unheld(*data.series("torque_arm_2", t0, t1), since_s=t0)
        _, side = data.measured_series("side_load", t0, t1)  # a railed sample is no load
        t_deflection, deflection = data.unheld(
            *data.series("transverse_deflection", t0, t1), since_s=t0
        )
        _, axial = data.measured_series("thrust_rod", t0, t1)
        completed = data.completed(stroking)
    torque = (arm_1 + arm_2) * radius_in
    cycles = params["cycles"]
    torque_per_cycle = _per_cycle(t_arm - first_cycle_s, np.abs(torque), period_s, cycles)
    deflection_per_cycle = _per_cycle(
        t_deflection - first_cycle_s, np.abs(deflection), period_s, cycles
    )
    torque_trend = wear_trend(torque_per_cycle)
    deflection_trend = wear_trend(deflection_per_cycle)
    axial_mean = float(np.mean(axial)) if axial.size else math.nan
    side_mean = float(np.mean(side)) if side.size else math.nan
    wear_shown = torque_trend["significant"] or deflection_trend["significant"]
    return {
        "verdict": _verdict(completed, wear_shown),
        "cycles_completed": len(torque_per_cycle),
        "cycles_planned": params["cycles"],
        "side_load_lbf": side_mean,
        "axial_load_lbf": axial_mean,
        "axial_load_min_lbf": float(np.min(axial)) if axial.size else math.nan,
        "axial_load_max_lbf": float(np.max(axial)) if axial.size else math.nan,
        "side_load_percent_of_axial": 100.0 * side_mean / axial_mean if axial_mean else math.nan,
        "transverse_deflection_max_in": float(np.max(np.abs(deflection)))
        if deflection.size
        else math.nan,
        "transverse_deflection_mean_in": float(np.mean(np.abs(deflection)))
        if deflection.size
        else math.nan,
        "nut_torque_mean_in_lbf": float(np.mean(np.abs(torque))) if torque.size else math.nan,
        "nut_torque_max_in_lbf": float(np.max(np.abs(torque))) if torque.size else math.nan,
        "nut_torque_per_cycle_in_lbf": torque_per_cycle.tolist(),
        "deflection_per_cycle_in": deflection_per_cycle.tolist(),
        "wear_trend": {"nut_torque": torque_trend, "transverse_deflection": deflection_trend},
        "wear_shown": bool(wear_shown),
        "side_load_units": "lbf",
        "axial_load_target_lbf": params["axial_load"] / LBF_N,
    }


def _verdict(completed: bool, wear_shown: bool) -> str:
    if not completed:
        return "incomplete: the stroking step did not finish"
    return "wear shown" if wear_shown else "no wear shown"


def _per_cycle(t_s: np.ndarray, values: np.ndarray, period_s: float, cycles: int) -> np.ndarray:
    """Mean of `values` over each whole cycle, `t_s` counted from the first cycle's start.

    A cycle is whole when the samples reach its end (the last one is a sample
    interval short of it); samples before the first cycle or after the last
    planned one are left out.
    """
    if t_s.size < 2:
        return np.zeros(0)
    index = np.floor(t_s / period_s + 1e-9).astype(int)
    sample_s = float(t_s[1] - t_s[0])
    whole = min(cycles, int((t_s[-1] + sample_s) / period_s + 1e-9))
    if whole <= 0:
        return np.zeros(0)
    keep = (index >= 0) & (index < whole)
    sums = np.bincount(index[keep], weights=values[keep], minlength=whole)
    counts = np.bincount(index[keep], minlength=whole)
    return sums / np.maximum(counts, 1)


def wear_trend(per_cycle: np.ndarray) -> dict[str, Any]:
    """Least-squares slope per 100 cycles, its standard error, and whether it counts as wear."""
    n = per_cycle.size
    if n < 3:
        return {
            "slope_per_100_cycles": math.nan,
            "stderr": math.nan,
            "growth": math.nan,
            "significant": False,
        }
    cycles = np.arange(n, dtype=float)
    slope, intercept = np.polyfit(cycles, per_cycle, 1)
    residual = per_cycle - (slope * cycles + intercept)
    spread = np.sum((cycles - cycles.mean()) ** 2)
    stderr = math.sqrt(float(np.sum(residual**2)) / (n - 2) / spread) if spread > 0 else math.inf
    start = float(intercept)
    growth = float(slope * (n - 1) / start) if start else math.inf
    significant = bool(slope > WEAR_SIGNIFICANCE * stderr and growth > WEAR_MIN_GROWTH)
    return {
        "slope_per_100_cycles": float(slope * 100),
        "stderr": float(stderr * 100),
        "growth": growth,
        "significant": significant,
    }
