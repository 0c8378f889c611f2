"""The runner's view of the stand (`rig.stand.StandIO`) over the device drivers.

One adapter for both backends: the drivers are the same, only their
transports differ (port I/O, CAN bus, serial lines — real, or the twins').
Here the config's channels, lines and calibrations meet the drivers' plain
parameters, and the drivers' errors become the runner's.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from drivers.conditioner import ConditionerDriver
from drivers.das16_330 import Das16Driver, gain_code_for_range
from drivers.dda06 import Dda06Driver
from drivers.drive402 import Cia402Driver, OperatingMode
from drivers.errors import DeviceError, DriveFaultError
from drivers.errors import DeviceSilentError as DriverSilentError
from drivers.sensors import AnalogScaling, ChannelScale, bridge_scale, linear_scale
from rig import terminal
from rig.config import (
    AnalogChannel,
    BridgeCalibration,
    Das16Device,
    DigitalLine,
    StandConfig,
)
from rig.safety import InterlockInputs
from rig.stand import (
    AnalogBlock,
    AnalogChannelInfo,
    DeviceFaultError,
    DeviceSilentError,
    DriveReading,
    MotorMode,
    ShuntResult,
)
from rig.units import conversion_factor

_MODES = {
    "velocity": OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY,
    "position": OperatingMode.CYCLIC_SYNCHRONOUS_POSITION,
    "torque": OperatingMode.CYCLIC_SYNCHRONOUS_TORQUE,
}
TWO_PI = 2 * math.pi
#: CiA 402 states with the power stage off.
POWER_STAGE_OFF = ("SWITCH ON DISABLED", "NOT READY TO SWITCH ON", "FAULT")


def channel_scale(channel: AnalogChannel) -> ChannelScale:
    """The driver's scale for one configured channel."""
    calibration = channel.calibration
    if isinstance(calibration, BridgeCalibration):
        return bridge_scale(
            calibration.sensitivity_v_per_v,
            calibration.excitation_v,
            calibration.gain,
            channel.range,
            calibration.offset_v,
        )
    return linear_scale(calibration.scale_v_per_unit, calibration.offset_v)


def channel_info(channel: AnalogChannel) -> AnalogChannelInfo:
    """The recorder's description of one channel."""
    return AnalogChannelInfo(
        name=channel.name,
        units=channel.units,
        source=f"{channel.device}:{channel.input}",
        sensor=channel.sensor,
        full_scale=f"{channel.range:g} {channel.units}",
        calibration_json=channel.calibration.model_dump_json(by_alias=True),
    )


class DriveAdapter:
    """`rig.stand.DriveIO` over the CiA 402 driver; targets arrive screw side, SI."""

    def __init__(
        self, driver: Cia402Driver, gear_ratio: float, rated_torque_nm: float, peak_torque_nm: float
    ):
        self.driver = driver
        self._gear = gear_ratio
        self._rated_torque_nm = rated_torque_nm
        self._peak_torque_nm = peak_torque_nm
        self._mode: MotorMode = "velocity"
        self._emergencies_taken = 0
        self._started = False

    def start(self) -> None:
        self._call(self.driver.start)
        self._started = True

    def enable(self, mode: MotorMode) -> None:
        self.set_mode(mode)
        self._call(self.driver.enable)

    def set_mode(self, mode: MotorMode) -> None:
        self._mode = mode
        self.driver.set_mode(_MODES[mode])

    def sync(self) -> DriveReading:
        feedback = self._call(self.driver.sync)
        motor_rev = feedback.angle_rad / TWO_PI
        return DriveReading(
            state=feedback.state,
            fault=feedback.fault,
            error_code=feedback.error_code,
            screw_angle_rev=motor_rev / self._gear,
            screw_speed_rev_s=feedback.speed_rad_s / TWO_PI / self._gear,
            motor_torque_nm=feedback.torque_nm,
            current_a=feedback.current_a,
            armature_voltage_v=feedback.armature_voltage_v,
            motor_speed_rad_s=feedback.speed_rad_s,
        )

    def send(self, target: float) -> None:
        if self._mode == "velocity":
            self.driver.set_velocity_rad_s(target * self._gear)
        elif self._mode == "position":
            self.driver.set_position_rad(target * self._gear)
        else:
            self.driver.set_torque_nm(target / self._gear)
        self._call(self.driver.transmit)

    def set_torque_limit(self, limit_nm: float | None) -> None:
        torque = (
            self._peak_torque_nm
            if limit_nm is None
            else min(limit_nm / self._gear, self._peak_torque_nm)
        )
        per_mille = max(0, round(1000.0 * torque / self._rated_torque_nm))
        self._call(lambda: setattr(self.driver.node.sdo[0x6072], "raw", per_mille))

    def take_emergencies(self) -> tuple[str, ...]:
        received = self.driver.emergencies
        if len(received) == self._emergencies_taken:
            return ()
        new = received[self._emergencies_taken :]
        self._emergencies_taken += len(new)
        return tuple(
            f"EMCY 0x{record.code:04X} {record.description}"
            f" (error register 0x{record.register:02X})"
            for record in new
        )

    def quick_stop(self) -> None:
        self.driver.quick_stop()

    def resume(self, mode: MotorMode) -> None:
        self.set_mode(mode)
        self.driver.request_state("OPERATION ENABLED")

    def disable(self) -> None:
        """Power stage off: through the cyclic exchange, or over SDO where that fails.

        Without PDOs (a start-up that failed), or when the cyclic disable
        itself fails (a bug, a bus error), the controlword is written over SDO:
        a path of its own to the drive, confirmed by the statusword it reads.
        """
        why = "the start-up failed"
        if self._started:
            try:
                self._call(self.driver.disable)
                return
            except Exception as exc:
                why = f"the cyclic disable failed ({exc})"
        state = self._call(self.driver.disable_over_sdo)
        if state not in POWER_STAGE_OFF:
            raise DeviceFaultError("drive", f"drive still {state} after a disable over SDO ({why})")

    def close(self) -> None:
        self.driver.close()

    def _call(self, action: Callable[[], Any]) -> Any:
        try:
            return action()
        except DriveFaultError as exc:
            raise DeviceFaultError("drive", str(exc)) from exc
        except DriverSilentError as exc:
            raise DeviceSilentError("drive", str(exc)) from exc
        except DeviceError as exc:
            raise DeviceFaultError("drive", str(exc)) from exc
        except can.CanError as exc:  # the bus refused a frame: the drive cannot be reached
            raise DeviceSilentError("drive", f"CAN: {exc}") from exc
        except Exception as exc:
            if type(exc).__name__.startswith("Sdo"):
                raise DeviceSilentError("drive", f"SDO: {exc}") from exc
            raise


@dataclass(frozen=True)
class _Slot:
    conditioner: str
    slot: int
    expected_change: float
    volts_per_unit: float
    units: str


class ConditionerAdapter:
    """`rig.stand.ConditionerIO` over the serial conditioner drivers.

    With `background` set (the real stand, where a status exchange at 9600
    baud takes tens of milliseconds, and the simulated one paced by the wall
    clock) the status polls run on their own thread and `poll` only reports
    what that thread found; on the simulated stand run as fast as possible
    they run in the caller, so silence is found at a definite simulated time.
    """

    def __init__(
        self,
        drivers: Mapping[str, ConditionerDriver],
        slots: Mapping[str, _Slot],
        background: bool,
    ) -> None:
        self._drivers = dict(drivers)
        self._slots = dict(slots)
        self._background = background
        self._found_silent: list[str] = []
        self._poll_failure: Exception | None = None
        self._lock = threading.Lock()
        self._busy = False

    def zero(self, channel: str) -> float:
        slot = self._slot(channel)
        return self._talk(slot.conditioner, lambda d: d.auto_zero(slot.slot))

    def shunt_check(self, channel: str, measure: Callable[[], float]) -> ShuntResult:
        slot = self._slot(channel)

        def calibrate(driver: ConditionerDriver) -> Any:
            return driver.shunt_calibration(
                slot.slot,
                channel,
                lambda: measure() * slot.volts_per_unit,
                slot.expected_change * slot.volts_per_unit,
            )

        result = self._talk(slot.conditioner, calibrate)
        return ShuntResult(
            channel=channel,
            expected=slot.expected_change,
            measured=result.measured_change_v / slot.volts_per_unit,
            units=slot.units,
            passed=result.passed,
        )

    def poll(self) -> list[str]:
        """The racks found silent since the last call; a failure of the poll itself is raised."""
        if not self._background:
            return self._poll_all()
        with self._lock:
            found, self._found_silent = self._found_silent, []
            failure, self._poll_failure = self._poll_failure, None
            start = not self._busy and failure is None
            self._busy = self._busy or start
        if failure is not None:
            raise failure
        if start:
            threading.Thread(
                target=self._poll_in_background, name="rig-conditioner-poll", daemon=True
            ).start()
        return found

    def _poll_in_background(self) -> None:
        silent: list[str] = []
        failure: Exception | None = None
        try:
            silent = self._poll_all()
        except Exception as exc:  # handed to the loop's thread: the run ends on it, safely
            failure = exc
        with self._lock:
            self._found_silent += silent
            self._poll_failure = failure
            self._busy = False

    def _poll_all(self) -> list[str]:
        silent = []
        for name, driver in self._drivers.items():
            try:
                driver.status(0)
            except (DeviceError, OSError):  # no answer, a garbled one, or the port itself failed
                silent.append(name)
        return silent

    def close(self) -> None:
        for driver in self._drivers.values():
            driver.line.close()

    def _slot(self, channel: str) -> _Slot:
        if channel not in self._slots:
            raise DeviceFaultError("conditioners", f"{channel} is not on a signal conditioner")
        return self._slots[channel]

    def _talk(self, conditioner: str, action: Callable[[ConditionerDriver], Any]) -> Any:
        try:
            return action(self._drivers[conditioner])
        except DriverSilentError as exc:
            raise DeviceSilentError(conditioner, str(exc)) from exc
        except DeviceError as exc:
            raise DeviceFaultError(conditioner, str(exc)) from exc


def conditioner_slots(stand: StandConfig) -> dict[str, _Slot]:
    """Every conditioned channel: its rack, slot and expected shunt-cal change (channel units)."""
    slots = {}
    for channel in stand.conditioned_channels():
        assert channel.conditioner is not None and channel.conditioner_channel is not None
        calibration = channel.calibration
        expected_v = (
            calibration.computed_shunt_output_v
            if isinstance(calibration, BridgeCalibration)
            else 0.0
        )
        slots[channel.name] = _Slot(
            channel.conditioner,
            channel.conditioner_channel,
            expected_v / channel.volts_per_unit,
            channel.volts_per_unit,
            channel.units,
        )
    return slots


class TerminalOperator:
    """Asks the person at the stand, on the terminal; EOF or anything but yes is a no."""

    def confirm(self, prompt: str) -> bool:
        return self._answer(prompt, "[y/N]") in ("y", "yes")

    def decide(self, prompt: str) -> str:
        """A gate: yes goes on, `e` ends the plan here (the steps after it not run), else no."""
        answer = self._answer(prompt, "[y/N/e = end the plan here]")
        if answer in ("y", "yes"):
            return "go"
        return "end" if answer in ("e", "end") else "decline"

    def _answer(self, prompt: str, choices: str) -> str:
        with terminal.prompting():
            sys.stderr.write(f"\n{prompt} {choices} ")
            sys.stderr.flush()
            answer = sys.stdin.readline()
        return answer.strip().lower()


class DriverStand:
    """StandIO over the drivers (either backend)."""

    def __init__(
        self,
        backend: str,
        stand: StandConfig,
        daq: Das16Driver,
        aio: Dda06Driver,
        drive: DriveAdapter,
        conditioners: ConditionerAdapter,
        operator: Any,
        *,
        overrun_s: Callable[[], float] | None = None,
        pace: Callable[[bool], None] | None = None,
        closers: Sequence[Callable[[], None]] = (),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.backend = backend
        self.stand = stand
        device_name = next(name for name, d in stand.devices.items() if isinstance(d, Das16Device))
        device = stand.devices[device_name]
        assert isinstance(device, Das16Device)
        channels = stand.scan_channels(device_name)
        self.analog = tuple(channel_info(channel) for channel in channels)
        self._inputs = [channel.input for channel in channels]
        self._gain_code = gain_code_for_range(*device.input_range_v)
        self._scaling = AnalogScaling([channel_scale(channel) for channel in channels])
        self.daq, self.aio = daq, aio
        self.drive = drive
        self.conditioners = conditioners
        self.operator = operator
        self._overrun_s = overrun_s
        self._pace = pace
        self._closers = list(closers)
        self._clock = clock
        self._scans_per_tick = 1
        self.buffered_s: float | None = None
        self._lines = stand.digital
        self._interlock_ports = sorted(
            {
                self._lines[name].port
                for name in ("estop_chain", "fence_gate", "pressure_switch", "cylinder_code")
                if name in self._lines
            }
        )
        valve = stand.outputs["valve_command"]
        self._valve_channel = valve.channel
        self._valve_units_per_amp = conversion_factor("A", valve.units)
        self._valve_volts_per_unit = 1.0 / valve.scale

    def configure_acquisition(self, scan_rate_hz: float, scans_per_tick: int) -> float:
        timing = self.daq.configure_scan(self._inputs, scan_rate_hz, self._gain_code)
        self._scans_per_tick = scans_per_tick
        # the card converts every input from the lowest to the highest scanned
        self.buffered_s = self.daq.params.fifo_depth / timing.conversion_rate_hz
        return timing.scan_rate_hz

    def start_acquisition(self) -> None:
        self.daq.start()

    def read_block(self) -> AnalogBlock:
        if self._overrun_s is not None:
            extra = self._overrun_s()
            if extra > 0:
                self.daq.port.wait_s(extra)
        try:
            block = self.daq.read_block(self._scans_per_tick)
        except DriverSilentError as exc:
            raise DeviceSilentError("daq", str(exc)) from exc
        except DeviceError as exc:
            raise DeviceFaultError("daq", str(exc)) from exc
        values = self._scaling.to_units(block.volts).astype(np.float32)
        return AnalogBlock(
            block.first_scan, block.codes, values, self.daq.backlog_scans, block.saturated
        )

    def stop_acquisition(self) -> None:
        self.daq.stop()

    def set_valve_current(self, current_a: float) -> None:
        volts = current_a * self._valve_units_per_amp * self._valve_volts_per_unit
        self.aio.write_volts({self._valve_channel: volts})

    def set_lines(self, **states: bool) -> None:
        for name, state in states.items():
            line = self._lines[name]
            self.aio.write_bit(line.port, line.bit, state == (line.active == "high"))

    def read_interlocks(self) -> InterlockInputs:
        ports: dict[str, int] = {port: self.aio.read_port(port) for port in self._interlock_ports}
        return InterlockInputs(
            estop_closed=self._state(ports, self._lines["estop_chain"]),
            gate_closed=self._state(ports, self._lines["fence_gate"]),
            pressure_ok=self._state(ports, self._lines["pressure_switch"]),
            cylinder_code=self._field(ports, self._lines.get("cylinder_code")),
        )

    @staticmethod
    def _field(ports: Mapping[str, int], line: DigitalLine | None) -> int:
        if line is None:
            return 0
        return ports[line.port] >> line.bit & ((1 << line.width) - 1)

    def _state(self, ports: Mapping[str, int], line: DigitalLine) -> bool:
        return bool(self._field(ports, line)) == (line.active == "high")

    def wait_s(self, duration_s: float) -> float:
        before = self._clock()
        self.daq.port.wait_s(duration_s)
        return self._clock() - before

    def pace_realtime(self, on: bool) -> None:
        if self._pace is not None:
            self._pace(on)

    def close(self) -> None:
        for close in [self.daq.stop, self.drive.close, self.conditioners.close, *self._closers]:
            try:
                close()
            except Exception as exc:  # closing is best effort: report, keep closing the rest
                sys.stderr.write(f"rig: closing a device failed: {exc}\n")
