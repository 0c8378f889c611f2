"""The simulated world: the plant, its clock, and what every device twin is wired to.

The world implements the seams of `sim_backend.ports` over the plant: the
DAQ twin's inputs (`acquire`/`idle`, the only calls that advance simulated
time — the pacer is the clock), the D/A outputs into the valve amplifier, the
8255's relay outputs and switch inputs, the drive's motor, and the
conditioners' analog hooks, and the watchdog relay that powers the pump and
unload-valve relays only while the controller pulses its line (when the
wiring has one: `controller_watchdog_s`). It also plays the operator's hands on the
simulated stand (fitting a cylinder, turning the side-load rod), injects the
device-level faults at their simulated times, and in real-time mode holds
simulated time back to the wall clock.

The wiring (which input sees which sensor, which bit is which relay) comes in
as plain data (`WorldWiring`), so this package never reads rig's config.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numba import njit

from sim_backend.plant import Plant
from sim_backend.ports import DriveCommand, DriveState

#: Device-level faults the world injects itself (the plant takes the others).
DEVICE_FAULTS = (
    "estop",
    "gate-open",
    "drive-fault",
    "can-silence",
    "conditioner-silence",
    "tick-overrun",
)
#: EMCY error code a drive fault reports: 0x2310, continuous over-current (CiA 301 generic table).
DRIVE_FAULT_CODE = 0x2310


@dataclass(frozen=True)
class Line:
    """A bit field on one 8255 port."""

    port: str
    bit: int
    width: int = 1


@dataclass(frozen=True)
class WorldWiring:
    """How the stand's devices are wired to the plant.

    `analog_inputs` maps DAQ input numbers to plant sensor names;
    `valve_channel` is the D/A channel of the servo-valve amplifier, whose
    gain turns volts into coil amperes; `outputs` and `inputs` name the
    8255 lines; `conditioner_slots` lists, per conditioner, the sensor in
    each slot; `pressure_switch_pa` is the supply pressure switch's set point;
    `controller_watchdog_s` is the drop-out time of the watchdog relay that
    the `controller_ok` output pulses (None: no such relay).
    Inputs wired to nothing read 0 V (tied to ground on the terminal board).
    """

    analog_inputs: Mapping[int, str]
    n_inputs: int
    valve_channel: int
    valve_amps_per_volt: float
    outputs: Mapping[str, Line]
    inputs: Mapping[str, Line]
    conditioner_slots: Mapping[str, Sequence[str]]
    pressure_switch_pa: float
    controller_watchdog_s: float | None = None


class FaultableDrive(Protocol):
    """What the world needs of the drive twin to fault it."""

    def inject_fault(self, code: int) -> None: ...

    def set_silent(self, silent: bool) -> None: ...

    def link_loss_detection_s(self) -> float: ...

    def lose_link(self) -> None: ...

    def run_unattended(self) -> None: ...


class FaultableConditioner(Protocol):
    """What the world needs of a conditioner twin to silence it."""

    silent: bool


@njit(cache=True)
def _wire_inputs(
    volts: np.ndarray, columns: np.ndarray, inputs: np.ndarray, n_inputs: int
) -> np.ndarray:
    """Each wired input's sensor column of `volts` into an (n, n_inputs) block; others read 0 V.

    A compiled loop, not numpy's 2-D fancy indexing: that releases the GIL on
    every call, however small, and at each tick a busy recorder or live-view
    thread would take it and keep the loop waiting (docs/decisions/0012).
    """
    out = np.zeros((volts.shape[0], n_inputs))
    for row in range(volts.shape[0]):
        for k in range(columns.shape[0]):
            out[row, inputs[k]] = volts[row, columns[k]]
    return out


@dataclass(order=True)
class _DeviceFault:
    time_s: float
    kind: str = field(compare=False)
    value: float | None = field(default=None, compare=False)


class World:
    """The plant, its clock, and the wiring; see the module docstring."""

    def __init__(self, plant: Plant, wiring: WorldWiring, *, realtime: bool = False) -> None:
        self.plant = plant
        self.wiring = wiring
        self.n_inputs = wiring.n_inputs
        self._columns = np.array(
            [plant.sensor_names.index(name) for name in wiring.analog_inputs.values()],
            dtype=np.intp,
        )
        self._inputs = np.array(list(wiring.analog_inputs), dtype=np.intp)
        if np.any((self._inputs < 0) | (self._inputs >= self.n_inputs)):
            raise ValueError(
                f"analog inputs {list(wiring.analog_inputs)} beyond 0..{self.n_inputs - 1}"
            )
        if wiring.controller_watchdog_s is not None and "controller_ok" not in wiring.outputs:
            raise ValueError("a watchdog relay needs its controller_ok output line in the wiring")
        self._port_latches = {"A": 0, "B": 0, "C": 0}
        #: When the controller last changed its watchdog line (the relay's pulse), s.
        self._last_pulse_s: float | None = None
        self._relay_closed = wiring.controller_watchdog_s is None
        self._estop_open = False
        self._gate_open = False
        self._faults: list[_DeviceFault] = []
        self._drive_twin: FaultableDrive | None = None
        self._drive_unattended = False
        self._conditioners: dict[str, FaultableConditioner] = {}
        self.tick_overrun_s = 0.0
        self._realtime = realtime
        self._paced_for_prompt = False
        self._wall_start: float | None = None
        self._sim_start = 0.0
        self._lock = threading.Lock()
        self.drive = _PlantDrive(plant)

    # --- time ---------------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulated time."""
        return self.plant.time_s

    def acquire(self, n_scans: int, scan_period_s: float, first_s: float) -> np.ndarray:
        """Each input's voltage `first_s` from now and every period after (n_scans, n_inputs).

        Simulated time ends at the last scan.
        """
        with self._lock:
            until_s = self.time_s + (first_s + (n_scans - 1) * scan_period_s if n_scans else 0.0)
            self._apply_device_faults(until_s)
            drop_s = self._relay_drop_s()
            if drop_s is None or drop_s >= until_s:
                volts = self.plant.advance_sampled(n_scans, scan_period_s, first_s)
            else:  # the relay drops out during this block, at its own time
                start_s = self.time_s
                ahead = (drop_s - start_s - first_s) / scan_period_s
                before = min(n_scans, max(0, math.ceil(ahead - 1e-6)))  # scans ahead of it
                first = self.plant.advance_sampled(before, scan_period_s, first_s)
                self.plant.advance(max(0.0, drop_s - self.plant.time_s))
                self._drop_relay()
                next_scan_s = start_s + first_s + before * scan_period_s
                rest = self.plant.advance_sampled(
                    n_scans - before, scan_period_s, max(0.0, next_scan_s - self.plant.time_s)
                )
                volts = np.concatenate((first, rest))
        out = _wire_inputs(volts, self._columns, self._inputs, self.n_inputs)
        self._drive_on_its_own()
        self._pace()
        return out

    def idle(self, duration_s: float) -> None:
        """Let time pass with no scan."""
        with self._lock:
            until_s = self.time_s + duration_s
            self._apply_device_faults(until_s)
            drop_s = self._relay_drop_s()
            if drop_s is not None and drop_s < until_s:
                self.plant.advance(max(0.0, drop_s - self.time_s))
                self._drop_relay()
            self.plant.advance(until_s - self.time_s)
        self._drive_on_its_own()
        self._pace()

    def _drive_on_its_own(self) -> None:
        """A drive cut off from its master still finishes its own reaction as time passes."""
        if self._drive_unattended and self._drive_twin is not None:
            self._drive_twin.run_unattended()

    def pace_realtime(self, on: bool) -> None:
        """Hold simulated time to the wall clock while `on` (a run waiting for its operator).

        Off returns to the run's own pacing; a run started in real time stays
        in it, on the same anchor.
        """
        was_paced = self._paced()
        self._paced_for_prompt = on
        if self._paced() and not was_paced:
            self._wall_start = None

    def _paced(self) -> bool:
        return self._realtime or self._paced_for_prompt

    def _pace(self) -> None:
        if not self._paced():
            return
        now = time.perf_counter()
        if self._wall_start is None:
            self._wall_start, self._sim_start = now, self.time_s
            return
        ahead_s = (self.time_s - self._sim_start) - (now - self._wall_start)
        if ahead_s > 0:
            time.sleep(ahead_s)

    # --- outputs and inputs -------------------------------------------------------------------

    def set_output_volts(self, channel: int, volts: float) -> None:
        """A D/A channel's output; the valve amplifier turns its channel into coil current."""
        if channel == self.wiring.valve_channel:
            with self._lock:
                self.plant.set_valve_current(volts * self.wiring.valve_amps_per_volt)

    def set_output_bits(self, port: str, value: int) -> None:
        """An 8255 port's output latch drives the pump relays, the beacon and the watchdog."""
        with self._lock:
            pulsed_before = self._line_on("controller_ok")
            self._port_latches[port] = value
            if self._line_on("controller_ok") != pulsed_before:
                self._last_pulse_s = self.time_s
                self._relay_closed = True
            self._power_pump()

    @property
    def relay_closed(self) -> bool:
        """Whether the watchdog relay powers the pump and unload-valve relays."""
        return self._relay_closed

    def _power_pump(self) -> None:
        running = self._relay_closed and self._line_on("pump_run")
        self.plant.set_pump(running, running and self._line_on("unload_valve"))

    def _relay_drop_s(self) -> float | None:
        """When the closed watchdog relay drops out if no pulse comes first (None: it is open)."""
        timeout_s = self.wiring.controller_watchdog_s
        if timeout_s is None or not self._relay_closed or self._last_pulse_s is None:
            return None
        return self._last_pulse_s + timeout_s

    def _drop_relay(self) -> None:
        self._relay_closed = False
        self._power_pump()

    def beacon_on(self) -> bool:
        """Whether the warning beacon is lit."""
        return self._line_on("beacon")

    def _line_on(self, name: str) -> bool:
        line = self.wiring.outputs.get(name)
        return line is not None and bool(self._port_latches[line.port] >> line.bit & 1)

    def read_input_bits(self, port: str) -> int:
        """The switches on an 8255 input port: safety chain, pressure switch, coding plug."""
        value = 0
        states = {
            "estop_chain": not self._estop_open,
            "fence_gate": not self._gate_open,
            "pressure_switch": self.plant.supply_pressure_pa >= self.wiring.pressure_switch_pa,
        }
        for name, line in self.wiring.inputs.items():
            if line.port != port:
                continue
            if name == "cylinder_code":
                code = self.plant.fitted_cylinder_coding
                value |= (code & ((1 << line.width) - 1)) << line.bit
            elif states.get(name, False):
                value |= 1 << line.bit
        return value

    # --- conditioners -------------------------------------------------------------------------

    def conditioner_hooks(self, device: str) -> ConditionerSlots:
        """The analog side of one conditioner, its slots mapped to the plant's sensors."""
        return ConditionerSlots(self, self.wiring.conditioner_slots[device])

    def attach_drive_twin(self, twin: FaultableDrive) -> None:
        """The drive twin the drive faults act on."""
        self._drive_twin = twin

    def attach_conditioner(self, name: str, twin: FaultableConditioner) -> None:
        """A conditioner twin the conditioner-silence fault acts on."""
        self._conditioners[name] = twin

    # --- the operator's hands -----------------------------------------------------------------

    def fit_cylinder(self, name: str) -> None:
        """Mount a cylinder and its coding plug."""
        with self._lock:
            self.plant.fit_cylinder(name)

    def set_article(self, article: str) -> None:
        """Mount the roller screw or the stiff arm."""
        with self._lock:
            self.plant.set_article(article)

    def set_motor_coupling(self, engaged: bool) -> None:
        """Fit or remove the coupling between motor and screw."""
        with self._lock:
            self.plant.set_motor_coupling(engaged)

    def set_side_load(self, load_n: float) -> None:
        """Turn the threaded rod until the side-load cell reads `load_n`."""
        with self._lock:
            self.plant.set_side_load(load_n)

    # --- faults -------------------------------------------------------------------------------

    def schedule_fault(
        self, time_s: float, kind: str, channel: str | None, value: float | None
    ) -> None:
        """A fault at a simulated time: device-level ones here, the rest in the plant."""
        if kind in DEVICE_FAULTS:
            self._faults.append(_DeviceFault(time_s, kind, value))
            self._faults.sort()
            return
        arguments: dict[str, Any] = {}
        if kind.startswith("sensor-"):
            arguments["sensor"] = channel
        if kind in {"sensor-noise", "bearing-wear"}:
            arguments["factor"] = value
        elif kind == "valve-stuck":
            arguments["position"] = value
        elif kind == "flux-weakening":
            arguments["fraction"] = value
        with self._lock:
            self.plant.schedule_fault(time_s, kind, **arguments)

    def _apply_device_faults(self, until_s: float) -> None:
        while self._faults and self._faults[0].time_s <= until_s:
            fault = self._faults.pop(0)
            self._device_fault(fault)

    def _device_fault(self, fault: _DeviceFault) -> None:
        actions: dict[str, Callable[[], None]] = {
            "estop": lambda: setattr(self, "_estop_open", True),
            "gate-open": lambda: setattr(self, "_gate_open", True),
            "drive-fault": lambda: (
                self._drive_twin.inject_fault(DRIVE_FAULT_CODE) if self._drive_twin else None
            ),
            "can-silence": lambda: self._silence_drive(fault.time_s),
            "drive-link-lost": self._drive_loses_master,
            "conditioner-silence": self._silence_conditioners,
            "tick-overrun": lambda: setattr(self, "tick_overrun_s", fault.value or 0.005),
        }
        actions[fault.kind]()

    def _silence_drive(self, time_s: float) -> None:
        """The drive drops off the bus; it notices the lost master a few SYNC periods later."""
        if self._drive_twin is None:
            return
        self._drive_twin.set_silent(True)
        noticed_s = time_s + self._drive_twin.link_loss_detection_s()
        self._faults.append(_DeviceFault(noticed_s, "drive-link-lost"))
        self._faults.sort()

    def _drive_loses_master(self) -> None:
        if self._drive_twin is not None:
            self._drive_twin.lose_link()
            self._drive_unattended = True

    def _silence_conditioners(self) -> None:
        first = next(iter(self._conditioners.values()), None)
        if first is not None:
            first.silent = True


class ConditionerSlots:
    """ConditionerHooks of one conditioner: slot numbers mapped to plant sensors."""

    def __init__(self, world: World, sensors: Sequence[str]) -> None:
        self._world = world
        self._sensors = list(sensors)

    def _sensor(self, slot: int) -> str:
        if not 0 <= slot < len(self._sensors):
            raise IndexError(f"no sensor in slot {slot}")
        return self._sensors[slot]

    def set_shunt(self, slot: int, engaged: bool) -> None:
        with self._world._lock:
            self._world.plant.set_shunt(self._sensor(slot), engaged)

    def auto_zero(self, slot: int) -> float:
        with self._world._lock:
            return self._world.plant.auto_zero(self._sensor(slot))

    def bridge_ok(self, slot: int) -> bool:
        return self._world.plant.bridge_ok(self._sensor(slot))


class _PlantDrive:
    """The plant's motor and drive firmware as the drive twin's DriveActuator.

    Time is kept by the DAQ pacer, so `advance` does nothing here.
    """

    def __init__(self, plant: Plant) -> None:
        self._plant = plant

    def command(self, command: DriveCommand) -> None:
        self._plant.command_drive(command)

    def state(self) -> DriveState:
        return self._plant.drive_state()

    def advance(self, duration_s: float) -> None:
        if duration_s < 0 or not math.isfinite(duration_s):
            raise ValueError(f"cannot advance by {duration_s}")
