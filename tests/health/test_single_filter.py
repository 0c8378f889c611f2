"""One Kalman filter on the seed's machine (seed III.2.2, III.3): it tracks, then misses the fault.

The machine: 250 V, R_a = 0.012 ohm, k_m = 0.18 H x 250 V / 12 ohm =
3.75 N*m/A, 2375 N*m of load. Its steady state is i = T/k_m = 633.3 A and
omega = (V - R_a i)/k_m = 64.64 rad/s; with the field at 70 % it is
904.8 A and 91.10 rad/s. Noise: 125 A and 6.25 rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest

from rig.health.scenarios import SEED_MACHINE, SINGLE_FILTER_NOISE, seed_case, startup_case
from rig.health.single_filter import FilterTrack, track

VOLTAGE_V, RESISTANCE_OHM, KM, LOAD_NM = 250.0, 0.012, 3.75, 2375.0


def steady(km: float) -> tuple[float, float]:
    current_a = LOAD_NM / km
    return current_a, (VOLTAGE_V - RESISTANCE_OHM * current_a) / km


def nominal_filter(
    measurements: np.ndarray,
    inputs: np.ndarray,
    start: tuple[float, float],
    process_variance: tuple[float, float] = (0.0, 0.0),
) -> FilterTrack:
    return track(
        SEED_MACHINE,
        measurements,
        inputs,
        1e-3,
        SINGLE_FILTER_NOISE,
        start,
        (125.0**2, 6.25**2),
        process_variance,
    )


def test_started_from_rest_the_machine_settles_where_torque_and_voltage_balance() -> None:
    case = startup_case()
    assert case.true_state[-1] == pytest.approx(steady(KM), rel=1e-6)
    assert case.true_state[:, 0].max() < VOLTAGE_V / RESISTANCE_OHM, "below the stall current"


def test_one_filter_tracks_current_and_speed_from_start_up_through_the_noise() -> None:
    """Started from a wrong guess (500 A, 50 rad/s), so the measurements must correct it."""
    case = startup_case()
    estimate = nominal_filter(case.measurements, case.inputs, (500.0, 50.0)).estimates
    settled = case.t_s >= 0.1
    filter_rms = np.sqrt(np.mean((estimate[settled] - case.true_state[settled]) ** 2, axis=0))
    noise_rms = np.sqrt(
        np.mean((case.measurements[settled] - case.true_state[settled]) ** 2, axis=0)
    )
    assert noise_rms == pytest.approx([125.0, 6.25], rel=0.1)
    assert np.all(filter_rms < 0.01 * noise_rms)


def test_after_the_field_weakens_the_filter_keeps_the_machine_it_was_built_for() -> None:
    case = seed_case(noise=SINGLE_FILTER_NOISE)
    start = tuple(case.true_state[0])
    result = nominal_filter(case.measurements, case.inputs, (start[0], start[1]))
    late = case.t_s >= 0.5
    assert case.true_state[late].mean(axis=0) == pytest.approx(steady(0.7 * KM), rel=0.01)
    assert result.estimates[late].mean(axis=0) == pytest.approx(steady(KM), rel=1e-3)
    assert np.all(result.gains[-1] < 1e-6), "no process noise: the gain has died away"


def test_process_noise_lets_it_follow_the_fault_only_by_passing_the_noise_through() -> None:
    """Q = (500 A)^2, (20 rad/s)^2: it finds the new current, and filters nothing any more."""
    case = seed_case(noise=SINGLE_FILTER_NOISE)
    start = tuple(case.true_state[0])
    estimate = nominal_filter(
        case.measurements, case.inputs, (start[0], start[1]), process_variance=(500.0**2, 20.0**2)
    ).estimates
    late = case.t_s >= 0.5
    assert estimate[late, 0].mean() == pytest.approx(steady(0.7 * KM)[0], rel=0.03)
    error_rms = np.sqrt(np.mean((estimate[late] - case.true_state[late]) ** 2, axis=0))
    assert np.all(error_rms > 0.8 * np.array([125.0, 6.25]))
