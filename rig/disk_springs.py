"""The stiff arm's disk-spring stack by the Almen–László law (DIN 2092), frictionless.

One disc's force at deflection s:

    F(s) = 4E/(1-ν²) · t⁴/(K1·De²) · (s/t) · [(h0/t - s/t)(h0/t - s/(2t)) + 1]

with K1 = (1/π)·((δ-1)/δ)² / ((δ+1)/(δ-1) - 2/ln δ), δ = De/Di. A stack of
`in_series` groups of `in_parallel` nested discs deflects in_series·s under
in_parallel·F. The preview sizes the valve flow a force command needs from
the stack's give, and the stiff-arm analysis compares the measured curve
with the law.
"""

from __future__ import annotations

import math

import numpy as np

from rig.config import StiffArm

#: Deflection steps per disc, from flat-free to flat, over which the law is inverted.
_INVERSION_POINTS = 2001


def disc_force_n(deflection_m: np.ndarray, arm: StiffArm) -> np.ndarray:
    """Almen–László force of one disc at `deflection_m`."""
    t, h0 = arm.thickness_m, arm.cone_height_m
    ratio = arm.outer_diameter_m / arm.inner_diameter_m
    k1 = (
        (1 / math.pi)
        * ((ratio - 1) / ratio) ** 2
        / ((ratio + 1) / (ratio - 1) - 2 / math.log(ratio))
    )
    stiffness = (
        4
        * arm.youngs_modulus_pa
        / (1 - arm.poisson_ratio**2)
        * t**4
        / (k1 * arm.outer_diameter_m**2)
    )
    s = np.asarray(deflection_m, float) / t
    return stiffness * s * ((h0 / t - s) * (h0 / t - s / 2) + 1)


def stack_force_n(deflection_m: np.ndarray, arm: StiffArm) -> np.ndarray:
    """Frictionless force of the whole stack at its total deflection."""
    return arm.in_parallel * disc_force_n(np.asarray(deflection_m) / arm.in_series, arm)


def _curve(arm: StiffArm) -> tuple[np.ndarray, np.ndarray]:
    """(deflection m, force N) of the stack on a grid up to every disc pressed flat."""
    deflection_m = np.linspace(0.0, arm.cone_height_m * arm.in_series, _INVERSION_POINTS)
    return deflection_m, stack_force_n(deflection_m, arm)


def stack_deflection_m(force_n: np.ndarray | float, arm: StiffArm) -> np.ndarray:
    """The stack's deflection under each load |force_n| (the law inverted; flat at most)."""
    deflection_m, force_at_n = _curve(arm)
    return np.interp(np.abs(np.asarray(force_n, float)), force_at_n, deflection_m)


def stack_compliance_m_per_n(force_n: np.ndarray, arm: StiffArm) -> np.ndarray:
    """How far the stack gives per newton more, at each load |force_n| (m/N).

    The law is inverted on a grid of deflections up to every disc pressed
    flat; past flat the stack is taken as no softer than at flat.
    """
    deflection_m, force_at_n = _curve(arm)
    stiffness_n_per_m = np.gradient(force_at_n, deflection_m)
    at_load = np.interp(np.abs(np.asarray(force_n, float)), force_at_n, stiffness_n_per_m)
    return 1.0 / at_load
