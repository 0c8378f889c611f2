"""The health monitor run over a whole recorded run, as `rig health estimate` does.

The record goes through the same HealthMonitor the runtime uses, in blocks,
so the verdict is the one the on-line monitor would have reached. What the
machine file does not say is taken from the data and reported as such:
measurement noise from the second differences of current and speed, and
the input uncertainty from the size of the voltage and torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.errors import RigInputError
from rig.health import kernels
from rig.health.machine import MachineParameters
from rig.health.machine_file import DEFAULT_KM_FRACTIONS, HealthSetup
from rig.health.monitor import HealthEvent, HealthMonitor
from rig.health.records import MotorRecord, estimate_noise_sigma
from rig.health.settings import (
    ESTIMATORS,
    BankConfig,
    DetectionConfig,
    MeasurementNoise,
    default_input_noise,
)
from rig.health.tick import DRIVE_NOISE
from rig.health.types import BoolArray, FloatArray

#: Samples per call to the monitor: bounds memory for long logs and big banks.
BLOCK_SAMPLES = 16384
#: The estimate counts as settled once it stays within this fraction of its final value.
SETTLE_TOLERANCE = 0.03
#: Points kept of each trajectory for the summary.
TRAJECTORY_POINTS = 200


@dataclass(frozen=True, slots=True)
class Assessment:
    """The outcome of a run through the monitor."""

    source: str
    monitor: HealthMonitor
    noise: MeasurementNoise
    noise_estimated: bool
    t_s: FloatArray
    #: Low-passed k_m per estimator (N·m/A), full length.
    km: dict[str, FloatArray]
    #: Debounced out-of-band flags of k_m per estimator, full length.
    km_alarm: dict[str, BoolArray]
    #: Final low-passed value of every trajectory the monitor records.
    final_values: dict[str, float]
    events: list[HealthEvent]
    notes: list[str]

    def summary(self) -> dict[str, Any]:
        """The JSON object of `rig health estimate --json`."""
        monitor = self.monitor
        km_nominal = monitor.machine.km_nm_per_a
        primary = monitor.detection.estimator
        estimators = {name: self._estimator_summary(name) for name in ESTIMATORS}
        decided = estimators[primary]
        return {
            "source": self.source,
            "samples": int(self.t_s.shape[0]),
            "sample_rate_hz": 1.0 / monitor.dt_s,
            "duration_s": float(self.t_s.shape[0] * monitor.dt_s),
            "method": primary,
            "km_nominal": km_nominal,
            "km_final": decided["km_final"],
            "km_final_fraction": decided["km_final_fraction"],
            "fault_detected": decided["fault_detected"],
            "detection_time_s": decided["detection_time_s"],
            "settle_time_s": decided["settle_time_s"],
            "estimators": estimators,
            "parameters": self._parameter_summary(),
            "machine": {
                "armature_resistance_ohm": monitor.machine.armature_resistance_ohm,
                "armature_inductance_h": monitor.machine.armature_inductance_h,
                "inertia_kg_m2": monitor.machine.inertia_kg_m2,
                "damping_nm_s_per_rad": monitor.machine.damping_nm_s_per_rad,
                "km_nm_per_a": km_nominal,
            },
            "bank": {
                "filters": monitor.design.size,
                "shape": [int(n) for n in monitor.design.grid_shape],
                "km_fractions": list(monitor.bank_config.km_fractions),
                "voltage_noise_v": monitor.bank_config.voltage_noise_v,
                "load_torque_noise_nm": monitor.bank_config.load_torque_noise_nm,
                "parameter_cutoff_hz": monitor.bank_config.parameter_cutoff_hz,
                "state_cutoff_hz": monitor.state_cutoff_hz,
            },
            "noise": {
                "current_a": self.noise.current_a,
                "speed_rad_s": self.noise.speed_rad_s,
                "estimated_from_data": self.noise_estimated,
            },
            "detection": {
                "km_band_fraction": list(monitor.detection.km_band_fraction),
                "hold_s": monitor.detection.hold_s,
                "warmup_s": monitor.detection.warmup_s,
            },
            "events": [
                {"t_s": e.t_s, "severity": e.severity, "kind": e.kind, "message": e.message}
                for e in self.events
            ],
            "trajectory": self._trajectory(),
            "notes": self.notes,
        }

    def _estimator_summary(self, estimator: str) -> dict[str, Any]:
        """Final value, verdict and timing of one estimator's k_m."""
        km = self.km[estimator]
        alarm = self.km_alarm[estimator]
        km_final = float(km[-1])
        raised = np.flatnonzero(alarm)
        return {
            "km_final": km_final,
            "km_final_fraction": km_final / self.monitor.machine.km_nm_per_a,
            "fault_detected": bool(raised.size),
            "detection_time_s": float(self.t_s[raised[0]]) if raised.size else None,
            "settle_time_s": _settle_time(self.t_s, km, km_final),
        }

    def _parameter_summary(self) -> dict[str, float]:
        """Final low-passed value of every parameter trajectory the bank varies."""
        return {
            name: value
            for name, value in self.final_values.items()
            if name in kernels.PARAMETER_SERIES
        }

    def _trajectory(self) -> dict[str, list[float]]:
        """Every estimator's k_m fraction, decimated to about TRAJECTORY_POINTS points."""
        step = max(1, math.ceil(self.t_s.shape[0] / TRAJECTORY_POINTS))
        km_nominal = self.monitor.machine.km_nm_per_a
        trajectory = {"t_s": self.t_s[::step].tolist()}
        for name in ESTIMATORS:
            trajectory[f"km_fraction_{name}"] = (self.km[name][::step] / km_nominal).tolist()
        return trajectory


def _settle_time(t_s: FloatArray, values: FloatArray, final: float) -> float | None:
    """Time from which `values` stays within SETTLE_TOLERANCE of `final`."""
    outside = np.flatnonzero(np.abs(values - final) > SETTLE_TOLERANCE * abs(final))
    if not outside.size:
        return float(t_s[0])
    if outside[-1] + 1 >= t_s.shape[0]:
        return None
    return float(t_s[outside[-1] + 1])


def machine_noise(
    record: MotorRecord, setup_noise: MeasurementNoise | None
) -> tuple[MeasurementNoise, bool]:
    """The machine file's noise, or an estimate from the data (and whether it was estimated)."""
    if setup_noise is not None:
        return setup_noise, False
    return (
        MeasurementNoise(
            current_a=estimate_noise_sigma(record.current_a),
            speed_rad_s=estimate_noise_sigma(record.speed_rad_s),
        ),
        True,
    )


def bank_for(record: MotorRecord, setup: HealthSetup) -> BankConfig:
    """The bank of the setup, with the input uncertainty sized from the data when not given."""
    options = dict(setup.bank_options)
    km = setup.machine.km_nm_per_a
    voltage_scale = max(_rms(record.voltage_v), km * _rms(record.speed_rad_s), 1e-6)
    torque_scale = max(_rms(record.load_torque_nm), km * _rms(record.current_a), 1e-6)
    voltage_noise_v, load_torque_noise_nm = default_input_noise(voltage_scale, torque_scale)
    options.setdefault("voltage_noise_v", voltage_noise_v)
    options.setdefault("load_torque_noise_nm", load_torque_noise_nm)
    return BankConfig(km_fractions=setup.km_fractions, **options)


def setup_from_machine(machine: MachineParameters, source: str) -> HealthSetup:
    """The setup used when only a machine is known (a stand config's [motor])."""
    return HealthSetup(
        machine=machine,
        km_fractions=DEFAULT_KM_FRACTIONS,
        noise=None,
        detection=DetectionConfig(),
        source=source,
    )


def setup_as_on_line(
    machine: MachineParameters, rated_speed_rad_s: float, rated_current_a: float, source: str
) -> HealthSetup:
    """The setup the runtime's monitor ran with on this machine (rig.session.health_monitor).

    Its measurement noise, and its input uncertainty sized from the motor's
    ratings rather than from the data, so an off-line estimate of a run's
    log repeats the run's own verdict.
    """
    back_emf_v = machine.km_nm_per_a * rated_speed_rad_s
    torque_nm = machine.km_nm_per_a * rated_current_a
    if not (math.isfinite(back_emf_v) and math.isfinite(torque_nm)):
        raise RigInputError(
            f"{source}: k_m times the rated speed or current is not a finite number;"
            " expected the motor's real ratings"
        )
    voltage_noise_v, load_torque_noise_nm = default_input_noise(back_emf_v, torque_nm)
    return HealthSetup(
        machine=machine,
        km_fractions=DEFAULT_KM_FRACTIONS,
        noise=DRIVE_NOISE,
        bank_options={
            "voltage_noise_v": voltage_noise_v,
            "load_torque_noise_nm": load_torque_noise_nm,
        },
        detection=DetectionConfig(),
        source=source,
    )


def assess(record: MotorRecord, setup: HealthSetup) -> Assessment:
    """Run the monitor over the whole record."""
    noise, estimated = machine_noise(record, setup.noise)
    bank = bank_for(record, setup)
    monitor = HealthMonitor(
        setup.machine, bank, record.dt_s, noise, setup.detection, t0_s=record.t0_s
    )
    n_samples = record.samples
    km: dict[str, FloatArray] = {name: np.empty(n_samples) for name in ESTIMATORS}
    events: list[HealthEvent] = []
    final_values: dict[str, float] = {}
    for start in range(0, n_samples, BLOCK_SAMPLES):
        stop = min(start + BLOCK_SAMPLES, n_samples)
        update = monitor.update(
            record.current_a[start:stop],
            record.speed_rad_s[start:stop],
            record.voltage_v[start:stop],
            record.load_torque_nm[start:stop],
        )
        for name in ESTIMATORS:
            km[name][start:stop] = update.series(f"km_{name}")
        events.extend(update.events)
        final_values = {name: float(update.series(name)[-1]) for name in update.series_names}
    t_s = record.t0_s + np.arange(n_samples) * record.dt_s
    alarms: dict[str, BoolArray] = {name: km_alarm(monitor, km[name]) for name in ESTIMATORS}
    notes = list(record.notes)
    if estimated:
        notes.append(
            f"measurement noise estimated from the data: current {noise.current_a:.4g} A, "
            f"speed {noise.speed_rad_s:.4g} rad/s"
        )
    return Assessment(
        source=record.source,
        monitor=monitor,
        noise=noise,
        noise_estimated=estimated,
        t_s=t_s,
        km=km,
        km_alarm=alarms,
        final_values=final_values,
        events=events,
        notes=notes,
    )


def km_alarm(monitor: HealthMonitor, km: FloatArray) -> BoolArray:
    """The k_m band check the monitor applies, replayed on one estimator's trajectory."""
    detection = monitor.detection
    km_nominal = monitor.machine.km_nm_per_a
    flags = np.empty((km.shape[0], 1), dtype=np.bool_)
    counters = np.zeros(kernels.COUNTERS_WIDTH, dtype=np.int64)
    counters[kernels.SAMPLES_UNTIL_ARMED] = math.ceil(detection.warmup_s / monitor.dt_s)
    kernels.run_band_check(
        np.ascontiguousarray(km[:, np.newaxis]),
        np.array([detection.km_band_fraction[0] * km_nominal]),
        np.array([detection.km_band_fraction[1] * km_nominal]),
        max(1, math.ceil(detection.hold_s / monitor.dt_s)),
        counters,
        np.zeros(1, dtype=np.int64),
        np.zeros(1, dtype=np.bool_),
        flags,
    )
    return flags[:, 0]


def _rms(signal: FloatArray) -> float:
    """Root mean square."""
    return float(np.sqrt(np.mean(np.square(signal))))
