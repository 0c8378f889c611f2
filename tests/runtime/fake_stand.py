"""A small stand double for runner tests: a force integrator, a first-order drive, a safety chain.

It implements `rig.stand.StandIO` with a few lines of physics so the runner's
logic (steps, trips, holds, safing) can be tested quickly and exactly; the
full simulated stand is exercised by the end-to-end tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rig.config import StandConfig
from rig.runner import RunOptions
from rig.safety import InterlockInputs
from rig.stand import (
    AnalogBlock,
    AnalogChannelInfo,
    DeviceSilentError,
    DriveReading,
    ShuntResult,
)
from rig.units import conversion_factor

#: Force rate per ampere of valve current when the pump is loaded (a stiff, blocked cylinder).
FORCE_RATE_N_PER_S_PER_A = 2e8


@dataclass
class FakeDrive:
    mode: str = "velocity"
    target: float = 0.0
    speed_rad_s: float = 0.0
    angle_rad: float = 0.0
    enabled: bool = False
    quick_stopping: bool = False
    fault_at_s: float | None = None
    silent_at_s: float | None = None
    #: When the drive quick-stops by itself (as on a lost master), sending EMCY 0x8130.
    own_stop_at_s: float | None = None
    emergencies: list[str] = field(default_factory=list)
    speed_at_disable_rad_s: float | None = None
    #: The torque the motor reports, N*m screw side.
    torque_nm: float = 0.0
    #: Whether a quick stop ends held at rest under power (0x605A = 6), not switched off.
    holds_quick_stop: bool = False
    #: (stand time, mode, target) of every target sent.
    sent: list[tuple[float, str, float]] = field(default_factory=list)
    clock: list[float] = field(default_factory=lambda: [0.0])

    def start(self) -> None:
        pass

    def enable(self, mode: str) -> None:
        self.enabled, self.mode = True, mode

    def set_mode(self, mode: str) -> None:
        self.mode = mode

    def sync(self) -> DriveReading:
        now = self.clock[0]
        if self.silent_at_s is not None and now >= self.silent_at_s:
            raise DeviceSilentError("drive", "no TPDO within 20 ms")
        fault = self.fault_at_s is not None and now >= self.fault_at_s
        own_stop = self.own_stop_at_s is not None and now >= self.own_stop_at_s
        if own_stop and not self.quick_stopping:
            self.quick_stopping = True
            self.emergencies.append("EMCY 0x8130 heartbeat (error register 0x11)")
        state = "OPERATION ENABLED" if self.enabled else "SWITCH ON DISABLED"
        if self.enabled and self.quick_stopping and self.holds_quick_stop:
            state = "QUICK STOP ACTIVE"
        if fault:
            state = "FAULT"
        elif own_stop:
            stopping = abs(self.speed_rad_s) > 0.01 or (self.holds_quick_stop and self.enabled)
            state = "QUICK STOP ACTIVE" if stopping else "SWITCH ON DISABLED"
        return DriveReading(
            state,
            fault,
            0x2310 if fault else 0,
            self.angle_rad / (2 * math.pi),
            self.speed_rad_s / (2 * math.pi),
            self.torque_nm,
            0.0,
            0.0,
            self.speed_rad_s,
        )

    def send(self, target: float) -> None:
        self.target = target
        self.sent.append((self.clock[0], self.mode, target))

    def take_emergencies(self) -> tuple[str, ...]:
        taken = tuple(self.emergencies)
        self.emergencies.clear()
        return taken

    def set_torque_limit(self, limit_nm: float | None) -> None:
        self.torque_limit_nm = limit_nm

    def quick_stop(self) -> None:
        self.quick_stopping = True

    def resume(self, mode: str) -> None:
        self.quick_stopping, self.mode = False, mode
        self.own_stop_at_s = None  # a stop of its own, held at rest, is over too

    def disable(self) -> None:
        if self.silent_at_s is not None and self.clock[0] >= self.silent_at_s:
            raise DeviceSilentError("drive", "no TPDO within 20 ms")
        if self.enabled:
            self.speed_at_disable_rad_s = self.speed_rad_s
        self.enabled = False

    def close(self) -> None:
        pass

    def advance(self, dt_s: float) -> None:
        goal = 0.0 if (self.quick_stopping or not self.enabled) else self.target
        if self.mode == "velocity" or self.quick_stopping:
            self.speed_rad_s += (goal - self.speed_rad_s) * min(1.0, dt_s / 0.01)
        self.angle_rad += self.speed_rad_s * dt_s


class FakeConditioners:
    def __init__(self, clock: list[float]) -> None:
        self.clock = clock
        self.silent_at_s: float | None = None
        self.broken: set[str] = set()
        self.zeroed: list[str] = []

    def zero(self, channel: str) -> float:
        self.zeroed.append(channel)
        return 0.001

    def shunt_check(self, channel: str, measure: Callable[[], float]) -> ShuntResult:
        measure()
        passed = channel not in self.broken
        return ShuntResult(channel, 73_870.0, 73_850.0 if passed else 100_000.0, "lbf", passed)

    def poll(self) -> list[str]:
        now = self.clock[0]
        return (
            ["bridge_conditioner"]
            if self.silent_at_s is not None and now >= self.silent_at_s
            else []
        )


class FakeOperator:
    def __init__(self) -> None:
        self.answers: list[bool | str] = []
        self.asked: list[str] = []
        self.cylinder: str | None = None
        self.side_load_n = 0.0

    def confirm(self, prompt: str) -> bool:
        self.asked.append(prompt)
        return bool(self.answers.pop(0)) if self.answers else False

    def decide(self, prompt: str) -> str:
        """The next answer: True goes on, False declines, a text ("end") is given as it is."""
        self.asked.append(prompt)
        answer = self.answers.pop(0) if self.answers else False
        return answer if isinstance(answer, str) else ("go" if answer else "decline")

    def fit_cylinder(self, name: str) -> None:
        self.cylinder = name

    def set_article(self, article: str) -> None:
        pass

    def set_motor_coupling(self, engaged: bool) -> None:
        self.coupled = engaged

    def set_side_load(self, load_n: float) -> None:
        self.side_load_n = load_n


class FakeStand:
    """StandIO over a few lines of physics."""

    backend = "sim"

    def __init__(self, stand: StandConfig) -> None:
        self.stand = stand
        self.analog = tuple(
            AnalogChannelInfo(
                c.name, c.units, f"fake:{c.input}", c.sensor, f"{c.range} {c.units}", "{}"
            )
            for c in stand.scan_channels("daq1")
        )
        self._index = {info.name: index for index, info in enumerate(self.analog)}
        self._to_lbf = conversion_factor("N", "lbf")
        self.clock = [0.0]
        holds = any(getattr(d, "quick_stop_end", None) == "hold" for d in stand.devices.values())
        self.drive = FakeDrive(clock=self.clock, holds_quick_stop=holds)
        self.conditioners = FakeConditioners(self.clock)
        self.operator = FakeOperator()
        self.force_n = 0.0
        self.valve_current_a = 0.0
        self.lines = {"pump_run": False, "unload_valve": False, "beacon": False}
        self.pressure_psi = 0.0
        self.estop_open_at_s: float | None = None
        self.read_error_at_s: float | None = None
        self.extra_force_at: tuple[float, float] | None = None
        self.saturate_at_s: float | None = None
        self.valve_stuck_at_s: float | None = None
        self.scan_rate_hz = 1000.0
        self.scans_per_tick = 1
        self.scans = 0
        self.valve_history: list[float] = []
        self.force_history: list[tuple[float, float]] = []

    #: No FIFO to overrun unless a test gives it one.
    buffered_s: float | None = None

    def configure_acquisition(self, scan_rate_hz: float, scans_per_tick: int) -> float:
        self.scan_rate_hz, self.scans_per_tick = scan_rate_hz, scans_per_tick
        return scan_rate_hz

    def start_acquisition(self) -> None:
        pass

    def stop_acquisition(self) -> None:
        pass

    def read_block(self) -> AnalogBlock:
        now = self.clock[0]
        if self.read_error_at_s is not None and now >= self.read_error_at_s:
            raise RuntimeError("simulated bug in the acquisition path")
        n = self.scans_per_tick
        dt_s = 1.0 / self.scan_rate_hz
        rows = np.zeros((n, len(self.analog)), dtype=np.float32)
        for row in range(n):
            self._advance(dt_s)
            rows[row] = self._sample()
        saturated = np.zeros(rows.shape[1], dtype=bool)
        if self.saturate_at_s is not None and now >= self.saturate_at_s:
            saturated[0] = True
        block = AnalogBlock(self.scans, np.zeros(rows.shape, np.uint16), rows, 0, saturated)
        self.scans += n
        return block

    def _advance(self, dt_s: float) -> None:
        self.clock[0] += dt_s
        loaded = self.lines["pump_run"] and self.lines["unload_valve"]
        self.pressure_psi += ((2500.0 if loaded else 0.0) - self.pressure_psi) * min(
            1.0, dt_s / 0.05
        )
        stuck = self.valve_stuck_at_s is not None and self.clock[0] >= self.valve_stuck_at_s
        if loaded and not stuck:
            self.force_n += FORCE_RATE_N_PER_S_PER_A * self.valve_current_a * dt_s
        self.drive.advance(dt_s)
        self.force_history.append((self.clock[0], self.force_n))

    def _sample(self) -> np.ndarray:
        values = np.zeros(len(self.analog))
        force_lbf = self.force_n * self._to_lbf
        if self.extra_force_at is not None and self.clock[0] >= self.extra_force_at[0]:
            force_lbf += self.extra_force_at[1]
        values[self._index["thrust_rod"]] = force_lbf
        values[self._index["thrust_bearing"]] = 60.0 + force_lbf
        values[self._index["pressure_supply"]] = self.pressure_psi
        values[self._index["valve_current"]] = self.valve_current_a * 1e3
        return values

    def set_valve_current(self, current_a: float) -> None:
        self.valve_current_a = current_a
        self.valve_history.append(current_a)

    def set_lines(self, **states: bool) -> None:
        self.lines.update(states)

    def pace_realtime(self, on: bool) -> None:
        self.paced = on

    def wait_s(self, duration_s: float) -> float:
        self._advance(duration_s)
        return duration_s

    def read_interlocks(self) -> InterlockInputs:
        estop_open = self.estop_open_at_s is not None and self.clock[0] >= self.estop_open_at_s
        code = self.stand.cylinders[self.operator.cylinder].coding if self.operator.cylinder else 0
        return InterlockInputs(not estop_open, True, self.pressure_psi > 1500.0, code)

    def close(self) -> None:
        pass


def sim_run_options(**overrides: object) -> RunOptions:
    """Run options for a runner over the fake: 1 kHz control and CAN, 2 kHz scan, gates answered."""
    base: dict[str, object] = {
        "backend": "sim",
        "scan_rate_hz": 2000.0,
        "control_rate_hz": 1000.0,
        "can_cycle_rate_hz": 1000.0,
        "late_tick_threshold": 50,
        "yes": True,
    }
    base.update(overrides)
    return RunOptions(**base)  # type: ignore[arg-type]
