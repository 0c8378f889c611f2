"""Small stand-ins for the world behind the twins: analog sources and sinks, digital lines."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class FunctionSource:
    """An `AnalogSource` whose input volts are `volts_at(t_s)` -> (n_inputs,) volts."""

    def __init__(self, volts_at: Callable[[np.ndarray], np.ndarray], n_inputs: int = 16) -> None:
        self.volts_at = volts_at
        self.n_inputs = n_inputs
        self.time_s = 0.0
        self.acquired_scans = 0

    def acquire(self, n_scans: int, scan_period_s: float, first_s: float) -> np.ndarray:
        times = self.time_s + first_s + np.arange(n_scans) * scan_period_s
        if n_scans:
            self.time_s = float(times[-1])
        self.acquired_scans += n_scans
        return np.asarray(self.volts_at(times), dtype=np.float64).reshape(n_scans, self.n_inputs)

    def idle(self, duration_s: float) -> None:
        self.time_s += duration_s


def constant_source(volts: list[float] | np.ndarray) -> FunctionSource:
    """Every input holds its value in `volts` forever."""
    row = np.asarray(volts, dtype=np.float64)
    return FunctionSource(lambda times: np.tile(row, (times.size, 1)), n_inputs=row.size)


class RecordingSink:
    """An `AnalogSink` that remembers every D/A update."""

    def __init__(self) -> None:
        self.volts: dict[int, float] = {}
        self.updates: list[tuple[int, float]] = []

    def set_output_volts(self, channel: int, volts: float) -> None:
        self.volts[channel] = volts
        self.updates.append((channel, volts))


class DigitalLines:
    """A `DigitalWorld`: output bits land in `outputs`, input bits are read from `inputs`."""

    def __init__(self) -> None:
        self.outputs: dict[str, int] = {}
        self.inputs: dict[str, int] = {"A": 0, "B": 0, "C": 0}

    def set_output_bits(self, port: str, value: int) -> None:
        self.outputs[port] = value

    def read_input_bits(self, port: str) -> int:
        return self.inputs[port]
