"""The health monitor behind the runner's per-tick interface: five scalars in, one row out.

The runner (rig.runner.Monitor) calls ``update(t_s, current_a, speed_rad_s,
voltage_v, load_nm)`` once per control tick while the motor is enabled and
records the returned row in the log's /health group, whose columns and units
`units()` names. Ticks it skips (motor disabled) leave a gap in time; the
filters cannot bridge it, so the monitor restarts at the first tick after a
gap, warm-up included.
"""

from __future__ import annotations

import math

import numpy as np

from rig.health import kernels
from rig.health.machine import MachineParameters
from rig.health.monitor import HealthMonitor
from rig.health.settings import (
    BankConfig,
    DetectionConfig,
    MeasurementNoise,
    default_input_noise,
)
from rig.health.types import FloatArray

#: The seed's bank: k_m at 20 … 100 % of nominal.
DEFAULT_KM_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
#: Measurement noise the on-line monitor assumes for the drive's current (A) and speed (rad/s).
DRIVE_NOISE = MeasurementNoise(current_a=0.5, speed_rad_s=0.5)


class TickMonitor:
    """A HealthMonitor fed one sample per call, returning one row of floats per call.

    Columns: every record of `HealthMonitor.record_units` that has one value
    per sample (flags as 0/1), and with `per_filter=True` also each filter's
    MMAE probability as ``probability_<j>`` in `filter_parameters` order.
    """

    def __init__(self, monitor: HealthMonitor, *, per_filter: bool = False) -> None:
        self.monitor = monitor
        self._per_filter = per_filter
        self._names = [
            name
            for name in monitor.record_units
            if name not in ("t", "seed_weights", "probabilities")
        ]
        row_of = {name: index for index, name in enumerate(kernels.SERIES_COLUMNS)}
        row_of["km_raw"] = row_of[f"{monitor.primary}_raw"]
        row_of["km"] = row_of[monitor.primary]
        from_values = [i for i, name in enumerate(self._names) if name in row_of]
        self._value_positions = np.array(from_values, dtype=np.int64)
        self._value_rows = np.array([row_of[self._names[i]] for i in from_values], dtype=np.int64)
        self._km_position = self._names.index("km")
        self._fraction_position = self._names.index("km_fraction")
        self._fault_position = self._names.index("fault")
        self._alarm_positions = np.array(
            [self._names.index(f"alarm_{name}") for name in monitor.monitored], dtype=np.int64
        )
        self._expected_t_s = math.nan
        self._block = np.empty((4, 1))
        self._load_kernels()

    def _load_kernels(self) -> None:
        """Run one sample through the monitor now, then start it afresh.

        The numba kernels load (or, on a fresh install, compile) on their first
        call: tens of milliseconds even from the cache. Here that is before the
        run, not in the tick's first hand-off with the motor on, where it would
        outlast what the DAQ's FIFO holds (8 ms at the stand's scan).
        """
        zero = np.zeros(1)
        self.update_block(0.0, zero, zero, zero, zero)
        self.monitor.restart(0.0)
        self._expected_t_s = math.nan

    @classmethod
    def for_machine(
        cls,
        machine: MachineParameters,
        *,
        dt_s: float,
        noise: MeasurementNoise,
        rated_speed_rad_s: float,
        rated_current_a: float,
        km_fractions: tuple[float, ...] = DEFAULT_KM_FRACTIONS,
        detection: DetectionConfig | None = None,
        per_filter: bool = False,
    ) -> TickMonitor:
        """The seed's bank on `machine`, its input uncertainty sized from the motor's ratings.

        The voltage scale is the back-emf at rated speed and the torque scale
        the torque at rated current (rig.health.settings.default_input_noise).
        """
        voltage_noise_v, load_torque_noise_nm = default_input_noise(
            machine.km_nm_per_a * rated_speed_rad_s, machine.km_nm_per_a * rated_current_a
        )
        bank = BankConfig(
            km_fractions=km_fractions,
            voltage_noise_v=voltage_noise_v,
            load_torque_noise_nm=load_torque_noise_nm,
        )
        return cls(HealthMonitor(machine, bank, dt_s, noise, detection), per_filter=per_filter)

    def units(self) -> list[tuple[str, str]]:
        """(column name, unit) of every value in the row `update` returns."""
        units = self.monitor.record_units
        columns = [(name, units[name]) for name in self._names]
        if self._per_filter:
            columns += [(f"probability_{j}", "1") for j in range(self.monitor.design.size)]
        return columns

    def update_block(
        self,
        t0_s: float,
        current_a: FloatArray,
        speed_rad_s: FloatArray,
        voltage_v: FloatArray,
        load_nm: FloatArray,
    ) -> tuple[FloatArray, list[tuple[float, str, str, str]]]:
        """Assimilate consecutive ticks from `t0_s` on; one row per tick, and the events.

        The runner hands ticks over in batches, off the per-tick path: the
        estimate then lags the tick by at most one batch.
        """
        if not abs(t0_s - self._expected_t_s) <= 0.5 * self.monitor.dt_s:
            self.monitor.restart(t0_s)
        count = len(current_a)
        self._expected_t_s = t0_s + count * self.monitor.dt_s
        update = self.monitor.update(
            np.asarray(current_a, float),
            np.asarray(speed_rad_s, float),
            np.asarray(voltage_v, float),
            np.asarray(load_nm, float),
        )
        extra = self.monitor.design.size if self._per_filter else 0
        rows = np.empty((count, len(self._names) + extra))
        rows[:, self._value_positions] = update.values[self._value_rows, :].T
        rows[:, self._fraction_position] = (
            rows[:, self._km_position] / self.monitor.machine.km_nm_per_a
        )
        rows[:, self._alarm_positions] = update.flags
        rows[:, self._fault_position] = update.flags.any(axis=1)
        if extra:
            rows[:, len(self._names) :] = update.probabilities
        events = [(event.t_s, event.severity, event.kind, event.message) for event in update.events]
        return rows, events

    def update(
        self, t_s: float, current_a: float, speed_rad_s: float, voltage_v: float, load_nm: float
    ) -> tuple[FloatArray, list[tuple[float, str, str, str]]]:
        """Assimilate one tick; the row of outputs and the health events it raised."""
        if not abs(t_s - self._expected_t_s) <= 0.5 * self.monitor.dt_s:
            self.monitor.restart(t_s)
        self._expected_t_s = t_s + self.monitor.dt_s
        block = self._block
        block[0, 0] = current_a
        block[1, 0] = speed_rad_s
        block[2, 0] = voltage_v
        block[3, 0] = load_nm
        update = self.monitor.update(block[0], block[1], block[2], block[3])
        extra = self.monitor.design.size if self._per_filter else 0
        row = np.empty(len(self._names) + extra)
        row[self._value_positions] = update.values[self._value_rows, 0]
        row[self._fraction_position] = row[self._km_position] / self.monitor.machine.km_nm_per_a
        flags = update.flags[0]
        row[self._alarm_positions] = flags
        row[self._fault_position] = float(flags.any())
        if extra:
            row[len(self._names) :] = update.probabilities[0]
        events = [(event.t_s, event.severity, event.kind, event.message) for event in update.events]
        return row, events
