"""The friction experiment's analysis: a steady-state friction law fitted to its own log.

Angular drive (the motor turns the screw) and linear drive (the hydraulics
push the nut and back-drive the screw) are fitted separately. Each speed or
back-drive step gives one steady point, averaged late in the step once the
force loop has caught up: screw speed ω (rad/s), the axial force on the screw
F (thrust-bearing load cell, N) and the shaft torque T (in-line sensor, N*m).
In steady sliding
the screw's torque balance is

    T = s·[C + S·exp(-(ω/ω_s)²) + k_d·|F|] + b·ω   while the motor drives the load,
    T = s·[C + S·exp(-(ω/ω_s)²) - k_b·|F|] + b·ω   while the load back-drives the screw,

with s = sign(ω), "driving" meaning the load opposes the motion (F·ω < 0).
C is the Coulomb torque (with the nut's preload drag), S and ω_s the
Stribeck excess and speed, b the viscous coefficient, and k_d, k_b the load
slopes: k_d = L/η + c_L and k_b = L·η′ - c_L for the lead L per radian, the
efficiencies η, η′ and the load-dependent friction c_L. A log determines these
six; c_L can be told apart from the efficiencies only by assuming one of
them, so the apparent efficiencies L/k_d and k_b/L are reported as such.
scipy.optimize.least_squares fits the six; their 95 % intervals come from
the Jacobian at the optimum (residual variance times (JᵀJ)⁻¹).

The same motor-driven points are read twice more, with the torque measured
the other ways the stand allows: the motor's (the drive's torque, from its
current: what a controller without a torque sensor knows) and the nut's
reaction on the torque arms (the two cells' forces times the arm radius).
Each is fitted with the same law and compared with the in-line sensor at
every point; the motor's reading differs from it by the motor's own losses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from experiments.common import LBF_N
from experiments.logdata import LogData
from rig.config import StandConfig
from rig.params import ParameterSet
from rig.units import conversion_factor

IN_LBF_NM = conversion_factor("in*lbf", "N*m")
#: The part of each step averaged as its steady point (fractions of the step): late
#: enough for the force loop to have caught up with the nut, clear of the stop.
STEADY_WINDOW = (0.55, 0.95)
#: Two-sided 95 % normal quantile for the parameter intervals.
Z_95 = 1.959964
PARAMETER_NAMES = (
    "coulomb_torque_nm",
    "stribeck_torque_nm",
    "stribeck_speed_rad_s",
    "viscous_nm_s_per_rad",
    "driving_slope_m",
    "backdriving_slope_m",
)


@dataclass(frozen=True)
class SteadyPoint:
    """One step's steady state."""

    step: str
    speed_rad_s: float
    force_n: float
    torque_nm: float


def friction_torque(params: np.ndarray, speed: np.ndarray, force: np.ndarray) -> np.ndarray:
    """The model's shaft torque for given speeds and axial forces (see the module docstring)."""
    coulomb, stribeck, stribeck_speed, viscous, driving_slope, backdriving_slope = params
    sign = np.sign(speed)
    back_driven = force * sign > 0
    load_term = np.where(back_driven, -backdriving_slope, driving_slope) * np.abs(force)
    capacity = coulomb + stribeck * np.exp(-((speed / stribeck_speed) ** 2)) + load_term
    return sign * capacity + viscous * speed


#: Reads a step window's torque, N*m, from the log (empty when the log has none there).
TorqueReading = Callable[[LogData, float, float], np.ndarray]


def inline_torque_nm(data: LogData, t0_s: float, t1_s: float) -> np.ndarray:
    """The in-line torque sensor."""
    return data.series("shaft_torque", t0_s, t1_s)[1] * IN_LBF_NM


def motor_torque_at_screw(gear_ratio: float) -> TorqueReading:
    """The drive's own torque reading (from its current) taken to the screw through the gear."""

    def reading(data: LogData, t0_s: float, t1_s: float) -> np.ndarray:
        return data.read_series("motor_torque", t0_s, t1_s)[1] * gear_ratio

    return reading


def nut_reaction_torque(radius_m: float) -> TorqueReading:
    """The nut's reaction: the two torque-arm cells' forces at `radius_m` from the screw axis."""

    def reading(data: LogData, t0_s: float, t1_s: float) -> np.ndarray:
        _, first = data.series("torque_arm_1", t0_s, t1_s)
        _, second = data.series("torque_arm_2", t0_s, t1_s)
        size = min(first.size, second.size)
        return (first[:size] + second[:size]) * LBF_N * radius_m

    return reading


def steady_points(
    data: LogData,
    prefixes: Sequence[str] = ("drive ", "backdrive "),
    torque: TorqueReading = inline_torque_nm,
) -> list[SteadyPoint]:
    """The steady middle of every completed speed and back-drive step, torque as `torque` reads."""
    points = []
    rev_to_rad = 2 * math.pi
    for row in data.steps:
        name = str(row["name"])
        if not name.startswith(tuple(prefixes)) or not data.completed(row):
            continue
        t0, t1 = data.span(row)
        window = (t0 + STEADY_WINDOW[0] * (t1 - t0), t0 + STEADY_WINDOW[1] * (t1 - t0))
        _, speed = data.series("screw_speed", *window)
        _, force = data.series("thrust_bearing", *window)
        torque_nm = torque(data, *window)
        if min(speed.size, force.size, torque_nm.size) == 0:
            continue
        points.append(
            SteadyPoint(
                name,
                float(np.mean(speed)) * rev_to_rad,
                float(np.mean(force)) * LBF_N,
                float(np.mean(torque_nm)),
            )
        )
    return points


def fit(points: Sequence[SteadyPoint], lead_m_per_rad: float) -> dict[str, Any]:
    """Least-squares fit of the friction law, with 95 % intervals."""
    speed = np.array([p.speed_rad_s for p in points])
    force = np.array([p.force_n for p in points])
    torque = np.array([p.torque_nm for p in points])
    if speed.size < len(PARAMETER_NAMES) + 1:
        raise ValueError(f"{speed.size} steady points cannot fit {len(PARAMETER_NAMES)} parameters")
    moving = np.abs(speed) > 0
    scale_speed = float(np.median(np.abs(speed[moving]))) if moving.any() else 1.0
    start = np.array([0.5, 0.5, scale_speed, 0.01, lead_m_per_rad, lead_m_per_rad])
    lower = np.array([0.0, 0.0, 1e-3, 0.0, 0.0, 0.0])
    upper = np.full(start.size, np.inf)

    def residual(params: np.ndarray) -> np.ndarray:
        return friction_torque(params, speed, force) - torque

    solution = least_squares(residual, start, bounds=(lower, upper), x_scale="jac", method="trf")
    dof = max(1, speed.size - len(start))
    sigma2 = float(np.sum(solution.fun**2)) / dof
    jacobian = solution.jac
    try:
        covariance = np.linalg.inv(jacobian.T @ jacobian) * sigma2
        half_width = Z_95 * np.sqrt(np.clip(np.diag(covariance), 0, None))
    except np.linalg.LinAlgError:
        half_width = np.full(len(start), np.inf)
    parameters = {
        name: {"value": float(value), "ci95": [float(value - width), float(value + width)]}
        for name, value, width in zip(PARAMETER_NAMES, solution.x, half_width, strict=True)
    }
    return {
        "parameters": parameters,
        "rms_residual_nm": math.sqrt(sigma2),
        "points": int(speed.size),
        "converged": bool(solution.success),
    }


def fit_linear(points: Sequence[SteadyPoint]) -> dict[str, Any]:
    """The linear-drive law from the back-drive strokes: T = s·[C_lin - k_lin·|F|] + b·ω.

    The strokes run at one speed, so Stribeck and viscous terms fold into C_lin.
    """
    speed = np.array([p.speed_rad_s for p in points])
    force = np.abs(np.array([p.force_n for p in points]))
    torque = np.array([p.torque_nm for p in points])
    if speed.size < 3:
        raise ValueError(f"{speed.size} back-drive points cannot fit the linear-drive law")
    sign = np.sign(speed)
    design = np.column_stack([sign, -sign * force])
    (coulomb, slope), residual, *_ = np.linalg.lstsq(design, torque, rcond=None)
    dof = max(1, speed.size - 2)
    sigma2 = float(residual[0]) / dof if residual.size else 0.0
    covariance = np.linalg.inv(design.T @ design) * sigma2
    half = Z_95 * np.sqrt(np.clip(np.diag(covariance), 0, None))
    return {
        "parameters": {
            "coulomb_torque_nm": {
                "value": float(coulomb),
                "ci95": [float(coulomb - half[0]), float(coulomb + half[0])],
            },
            "backdriving_slope_m": {
                "value": float(slope),
                "ci95": [float(slope - half[1]), float(slope + half[1])],
            },
        },
        "rms_residual_nm": math.sqrt(sigma2),
        "points": int(speed.size),
    }


def _stand_units(parameters: dict[str, Any]) -> dict[str, float]:
    """The fitted law in the stand's units (in*lbf, rad/s, in*lbf per lbf)."""
    values = {name: entry["value"] for name, entry in parameters.items()}
    return {
        "coulomb_torque_in_lbf": values["coulomb_torque_nm"] / IN_LBF_NM,
        "stribeck_torque_in_lbf": values["stribeck_torque_nm"] / IN_LBF_NM,
        "stribeck_speed_rad_s": values["stribeck_speed_rad_s"],
        "viscous_in_lbf_s_per_rad": values["viscous_nm_s_per_rad"] / IN_LBF_NM,
        "driving_slope_in_lbf_per_lbf": values["driving_slope_m"] / 0.0254,
        "backdriving_slope_in_lbf_per_lbf": values["backdriving_slope_m"] / 0.0254,
    }


def compare_torque_source(
    reference: Sequence[SteadyPoint], other: Sequence[SteadyPoint], lead_m_per_rad: float
) -> dict[str, Any]:
    """Another torque reading of the same steps: its difference from the in-line one, and its fit.

    Only steps both readings have are compared; a fit the points cannot carry
    is reported as not fitted rather than raised.
    """
    by_step = {point.step: point for point in reference}
    shared = [point for point in other if point.step in by_step]
    difference_in_lbf = np.array(
        [(point.torque_nm - by_step[point.step].torque_nm) / IN_LBF_NM for point in shared]
    )
    result: dict[str, Any] = {"points": len(shared)}
    if not shared:
        return result | {"verdict": "not measured"}
    result["mean_difference_in_lbf"] = float(np.mean(difference_in_lbf))
    result["rms_difference_in_lbf"] = float(np.sqrt(np.mean(difference_in_lbf**2)))
    try:
        fitted = fit(shared, lead_m_per_rad)
    except ValueError as exc:
        return result | {"verdict": f"not fitted: {exc}"}
    result["stand_units"] = _stand_units(fitted["parameters"])
    result["rms_residual_nm"] = fitted["rms_residual_nm"]
    result["verdict"] = "fitted" if fitted["converged"] else "fit did not converge"
    return result


def analyze(log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
    """Fit the angular-drive law (motor-driven steps) and the linear-drive law (back-driving)."""
    lead_m_per_rad = stand.screw.lead_m / (2 * math.pi)
    with LogData(log_path) as data:
        angular = steady_points(data, ("drive ",))
        linear = steady_points(data, ("backdrive ",))
        by_motor = steady_points(data, ("drive ",), motor_torque_at_screw(stand.gear.ratio))
        by_nut = steady_points(data, ("drive ",), nut_reaction_torque(stand.torque_arm.radius_m))
    result = fit(angular, lead_m_per_rad)
    values = {name: entry["value"] for name, entry in result["parameters"].items()}
    result["stand_units"] = _stand_units(result["parameters"])
    result["torque_sources"] = {
        "motor_current": compare_torque_source(angular, by_motor, lead_m_per_rad),
        "nut_reaction": compare_torque_source(angular, by_nut, lead_m_per_rad),
    }
    result["apparent_efficiency_driving"] = lead_m_per_rad / values["driving_slope_m"]
    result["apparent_efficiency_backdriving"] = values["backdriving_slope_m"] / lead_m_per_rad
    result["angular_points"] = len(angular)
    result["linear_points"] = len(linear)
    if len(linear) >= 3:
        linear_fit = fit_linear(linear)
        linear_fit["apparent_efficiency_backdriving"] = (
            linear_fit["parameters"]["backdriving_slope_m"]["value"] / lead_m_per_rad
        )
        result["linear_drive"] = linear_fit
    result["verdict"] = "fitted" if result["converged"] else "fit did not converge"
    result["steady_points"] = [
        {
            "step": p.step,
            "speed_rad_s": p.speed_rad_s,
            "force_n": p.force_n,
            "torque_nm": p.torque_nm,
        }
        for p in [*angular, *linear]
    ]
    return result
