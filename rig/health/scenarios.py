"""The seed's 200 hp test case (section III.2.2) and a simulator of the SEDM to run it.

The machine: R_a = 0.012 Ω, L_aa = 0.35 mH, L_af = 0.18 H, R_f = 12 Ω, field
and terminal voltage 250 V (so i_f = 250/12 A and k_m = L_af·i_f = 3.75 N·m/A),
J = 30 kg·m², b neglected, load torque 2375 N·m. It starts in steady state;
at 0.25 s the field weakens and k_m drops to 70 %. Noise σ: 75 A and 5 rad/s.
The seed gives no sampling rate; 1 kHz (the stand's control rate) is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.health.machine import MachineParameters, discretize, steady_state
from rig.health.settings import BankConfig, MeasurementNoise, default_input_noise
from rig.health.types import FloatArray

FIELD_VOLTAGE_V = 250.0
FIELD_RESISTANCE_OHM = 12.0
MUTUAL_INDUCTANCE_H = 0.18
TERMINAL_VOLTAGE_V = 250.0
LOAD_TORQUE_NM = 2375.0
FAULT_TIME_S = 0.25
FAULT_KM_FRACTION = 0.7
SAMPLE_RATE_HZ = 1000.0

SEED_MACHINE = MachineParameters(
    armature_resistance_ohm=0.012,
    armature_inductance_h=0.35e-3,
    inertia_kg_m2=30.0,
    damping_nm_s_per_rad=0.0,
    km_nm_per_a=MUTUAL_INDUCTANCE_H * FIELD_VOLTAGE_V / FIELD_RESISTANCE_OHM,
)
SEED_NOISE = MeasurementNoise(current_a=75.0, speed_rad_s=5.0)
#: The noise of the seed's single-filter runs (section III.2.2, Figs. III.2–III.4).
SINGLE_FILTER_NOISE = MeasurementNoise(current_a=125.0, speed_rad_s=6.25)


def seed_bank(**changes: object) -> BankConfig:
    """The seed's bank at 20 … 100 % of k_m, with the default input-noise tuning."""
    voltage_noise_v, load_torque_noise_nm = default_input_noise(TERMINAL_VOLTAGE_V, LOAD_TORQUE_NM)
    settings: dict[str, object] = {
        "km_fractions": (0.2, 0.4, 0.6, 0.8, 1.0),
        "voltage_noise_v": voltage_noise_v,
        "load_torque_noise_nm": load_torque_noise_nm,
    }
    settings.update(changes)
    return BankConfig(**settings)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class Scenario:
    """A simulated run: truth, noisy measurements and the known inputs, per sample."""

    machine: MachineParameters
    dt_s: float
    t_s: FloatArray
    true_state: FloatArray
    #: (n, 3) k_m, R_a, b in force at each sample.
    true_parameters: FloatArray
    measurements: FloatArray
    inputs: FloatArray
    fault_time_s: float | None

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])

    @property
    def true_km(self) -> FloatArray:
        """k_m in force at each sample (N·m/A)."""
        return self.true_parameters[:, 0]


def simulate(
    machine: MachineParameters,
    inputs: FloatArray,
    dt_s: float,
    parameters: FloatArray,
    initial_state: tuple[float, float],
) -> FloatArray:
    """True [i_a, ω] per sample with piecewise-constant inputs and parameters (exact ZOH).

    parameters[k] = (k_m, R_a, b) in force from sample k to k+1; the model is
    rediscretized only where they change.
    """
    n_samples = inputs.shape[0]
    states = np.empty((n_samples, 2))
    state = np.array(initial_state, dtype=np.float64)
    in_force = np.full(3, math.nan)
    transition: FloatArray = np.eye(2)
    input_matrix: FloatArray = np.zeros((2, 2))
    for sample in range(n_samples):
        states[sample] = state
        if not np.array_equal(parameters[sample], in_force):
            in_force = parameters[sample].copy()
            km, resistance, damping = in_force
            variant = machine.with_changes(
                km_nm_per_a=km, armature_resistance_ohm=resistance, damping_nm_s_per_rad=damping
            )
            transition, input_matrix = discretize(variant, dt_s)
        state = transition @ state + input_matrix @ inputs[sample]
    return states


def seed_case(
    *,
    fault_km_fraction: float | None = FAULT_KM_FRACTION,
    fault_resistance_fraction: float | None = None,
    fault_damping_nm_s_per_rad: float | None = None,
    fault_time_s: float = FAULT_TIME_S,
    duration_s: float = 1.0,
    sample_rate_hz: float = SAMPLE_RATE_HZ,
    load_variation_fraction: float = 0.0,
    load_variation_hz: float = 2.0,
    noise: MeasurementNoise = SEED_NOISE,
    seed: int = 0,
    from_rest: bool = False,
) -> Scenario:
    """The seed's case; pass None for all three faults to run it healthy.

    It starts in steady state, or with `from_rest` at standstill with no
    current (the start-up of the seed's single-filter runs).

    load_variation_fraction adds a sinusoidal swing of that size to the load
    torque, which the seed's constant load lacks and a multi-parameter bank
    needs to tell k_m, R_a and b apart.
    """
    dt_s = 1.0 / sample_rate_hz
    n_samples = round(duration_s * sample_rate_hz)
    t_s = np.arange(n_samples) * dt_s
    load_torque_nm = LOAD_TORQUE_NM * (
        1.0 + load_variation_fraction * np.sin(2.0 * math.pi * load_variation_hz * t_s)
    )
    inputs = np.column_stack((np.full(n_samples, TERMINAL_VOLTAGE_V), load_torque_nm))
    nominal = SEED_MACHINE
    parameters = np.tile(
        [nominal.km_nm_per_a, nominal.armature_resistance_ohm, nominal.damping_nm_s_per_rad],
        (n_samples, 1),
    )
    after_fault = t_s >= fault_time_s - 0.5 * dt_s
    if fault_km_fraction is not None:
        parameters[after_fault, 0] = fault_km_fraction * nominal.km_nm_per_a
    if fault_resistance_fraction is not None:
        parameters[after_fault, 1] = fault_resistance_fraction * nominal.armature_resistance_ohm
    if fault_damping_nm_s_per_rad is not None:
        parameters[after_fault, 2] = fault_damping_nm_s_per_rad
    faulted = any(
        value is not None
        for value in (fault_km_fraction, fault_resistance_fraction, fault_damping_nm_s_per_rad)
    )
    initial_state = (
        (0.0, 0.0) if from_rest else steady_state(nominal, TERMINAL_VOLTAGE_V, LOAD_TORQUE_NM)
    )
    true_state = simulate(nominal, inputs, dt_s, parameters, initial_state)
    rng = np.random.default_rng(seed)
    sigma = np.array([noise.current_a, noise.speed_rad_s])
    measurements = true_state + rng.standard_normal(true_state.shape) * sigma
    return Scenario(
        machine=nominal,
        dt_s=dt_s,
        t_s=t_s,
        true_state=true_state,
        true_parameters=parameters,
        measurements=measurements,
        inputs=inputs,
        fault_time_s=fault_time_s if faulted else None,
    )


def startup_case(
    *,
    duration_s: float = 1.0,
    sample_rate_hz: float = SAMPLE_RATE_HZ,
    noise: MeasurementNoise = SINGLE_FILTER_NOISE,
    seed: int = 0,
) -> Scenario:
    """The seed's machine started from rest: full voltage and its load from t = 0, healthy.

    The armature current rises towards V/R_a until the back-EMF builds; the
    machine settles at the steady state of the seed's case (633 A,
    64.6 rad/s) within a few tenths of a second.
    """
    return seed_case(
        fault_km_fraction=None,
        duration_s=duration_s,
        sample_rate_hz=sample_rate_hz,
        noise=noise,
        seed=seed,
        from_rest=True,
    )
