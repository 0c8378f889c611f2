"""One linear Kalman filter on the SEDM, with its gain recursion: the seed's first demonstration.

Seed section III.2.2 runs a single filter (eqs. III.5–III.11) on the
nominal machine from start-up, with no process noise, and it tracks the
armature current and the speed through the measurement noise (its Figs.
III.2, III.3). Section III.3 then weakens the field and the same filter
keeps following the machine it was built for (Fig. III.4): with no process
noise its gain decays towards zero, so it trusts its own model over the
measurements, and nothing in it says a fault has occurred. That is why the
monitor runs a bank of filters and an EKF (rig.health.bank, rig.health.ekf)
instead; this module exists to show the reason, in docs/health.md and its
tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.health.machine import MachineParameters, discretize
from rig.health.settings import MeasurementNoise
from rig.health.types import FloatArray


@dataclass(frozen=True, slots=True)
class FilterTrack:
    """What one filter made of a run, per sample."""

    #: (n, 2) a-posteriori estimates of [i_a (A), ω (rad/s)].
    estimates: FloatArray
    #: (n, 2) the diagonal of the gain K_k: how much of each measurement it took.
    gains: FloatArray


def track(
    machine: MachineParameters,
    measurements: FloatArray,
    inputs: FloatArray,
    dt_s: float,
    noise: MeasurementNoise,
    initial_state: tuple[float, float],
    initial_variance: tuple[float, float],
    process_variance: tuple[float, float] = (0.0, 0.0),
) -> FilterTrack:
    """Run the filter of `machine` over measured [i_a, ω] with known inputs [V, T_L].

    The recursion, per sample k: predict x⁻ = Φ x + Γ u_(k-1) and
    P⁻ = Φ P Φᵀ + Q; gain K = P⁻ (P⁻ + R)⁻¹ (H = I, both states measured);
    update x = x⁻ + K (z_k − x⁻), P = (I − K) P⁻. The first sample is only
    updated, from `initial_state` and `initial_variance`. Q is diagonal in
    the states (`process_variance`, zero in the seed's runs), R is the
    measurement noise.
    """
    transition, input_matrix = discretize(machine, dt_s)
    noise_cov = np.diag([noise.current_a**2, noise.speed_rad_s**2])
    process_cov = np.diag(process_variance)
    identity = np.eye(2)
    state = np.array(initial_state, dtype=np.float64)
    covariance = np.diag(np.asarray(initial_variance, dtype=np.float64))
    samples = measurements.shape[0]
    estimates = np.empty((samples, 2))
    gains = np.empty((samples, 2))
    for sample in range(samples):
        if sample > 0:
            state = transition @ state + input_matrix @ inputs[sample - 1]
            covariance = transition @ covariance @ transition.T + process_cov
        gain = covariance @ np.linalg.inv(covariance + noise_cov)
        state = state + gain @ (measurements[sample] - state)
        covariance = (identity - gain) @ covariance
        estimates[sample] = state
        gains[sample] = np.diag(gain)
    return FilterTrack(estimates, gains)
