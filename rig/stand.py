"""The stand as the runner sees it: one object per role, the same for both backends.

The backend factory (`rig.backends`) builds these over the drivers, on real
transports or on the simulated twins; the runner and the experiments use only
what is declared here, so nothing above the factory knows which backend runs.
Quantities are in channel units for analog data (as the stand config declares
them) and SI for drive targets at the screw (rad, rad/s, N*m).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from rig.safety import InterlockInputs

MotorMode = Literal["velocity", "position", "torque"]


def _named(device: str, message: str) -> str:
    """`device: message`, unless the driver's message already starts with the same name."""
    return message if message.startswith(f"{device}: ") else f"{device}: {message}"


class DeviceSilentError(Exception):
    """A device stopped answering within its timeout (the watchdog trips on it)."""

    def __init__(self, device: str, message: str) -> None:
        super().__init__(_named(device, message))
        self.device = device


class DeviceFaultError(Exception):
    """A device reports a fault of its own (a drive fault with its EMCY code, say)."""

    def __init__(self, device: str, message: str) -> None:
        super().__init__(_named(device, message))
        self.device = device


@dataclass(frozen=True)
class AnalogChannelInfo:
    """One column of the analog blocks."""

    name: str
    units: str
    source: str
    sensor: str
    full_scale: str
    calibration_json: str


@dataclass(frozen=True)
class AnalogBlock:
    """One tick's scans: raw codes and engineering values, both (n_scans, n_channels).

    `saturated[i]` is true when channel i read at either end of its input range
    somewhere in the block (an open bridge, an overload: no measurement).
    """

    first_scan: int
    raw: np.ndarray
    values: np.ndarray
    backlog_scans: int
    saturated: np.ndarray


@dataclass(frozen=True)
class DriveReading:
    """What the drive reported in this CAN cycle, screw side, with its state."""

    #: The CiA 402 power state by name, such as "OPERATION ENABLED".
    state: str
    fault: bool
    error_code: int
    screw_angle_rev: float
    screw_speed_rev_s: float
    motor_torque_nm: float
    current_a: float
    armature_voltage_v: float
    motor_speed_rad_s: float


@dataclass(frozen=True)
class ShuntResult:
    """A shunt-calibration check of one bridge channel."""

    channel: str
    expected: float
    measured: float
    units: str
    passed: bool


class DriveIO(Protocol):
    """The motor drive, over CANopen CiA 402."""

    def start(self) -> None:
        """Bring the node up (NMT operational, PDOs mapped); the power stage stays off."""

    def enable(self, mode: MotorMode) -> None:
        """Walk the 402 state machine to operation enabled in `mode`."""

    def set_mode(self, mode: MotorMode) -> None:
        """Change the cyclic mode while enabled."""

    def sync(self) -> DriveReading:
        """One cycle's first half: SYNC, then this cycle's TPDOs (DeviceSilentError on timeout)."""
        ...

    def send(self, target: float) -> None:
        """One cycle's second half: the new target in the present mode (RPDO)."""

    def set_torque_limit(self, limit_nm: float | None) -> None:
        """Limit the motor torque (None: the drive's own peak); 402 object 0x6072."""

    def take_emergencies(self) -> tuple[str, ...]:
        """The drive's emergency messages (EMCY) since the last call, as text naming each code."""
        ...

    def quick_stop(self) -> None:
        """Quick stop: decelerate at the quick-stop rate, then hold at rest or switch off."""

    def resume(self, mode: MotorMode) -> None:
        """From a quick stop held at rest back to operation enabled in `mode`.

        Taken through the cyclic exchange: the next cycles carry it.
        """

    def disable(self) -> None:
        """Power stage off."""

    def close(self) -> None:
        """Leave the bus."""


class ConditionerIO(Protocol):
    """The serial signal conditioners of the bridge and LVDT channels."""

    def zero(self, channel: str) -> float:
        """Auto-zero one channel at the present load; volts removed."""
        ...

    def shunt_check(self, channel: str, measure: Callable[[], float]) -> ShuntResult:
        """Read with `measure` (channel units), shunt in, read, shunt out; compare the change
        with R/(2R+4Rs)·excitation·gain."""
        ...

    def poll(self) -> list[str]:
        """Ask each conditioner for its status; the names of those that did not answer."""
        ...


class OperatorActions(Protocol):
    """What a person does at the stand; on the simulated stand the world does it."""

    def confirm(self, prompt: str) -> bool:
        """Ask the operator; True to go on."""
        ...

    def decide(self, prompt: str) -> str:
        """Ask at a gate: "go" on, "decline" (the run aborts), or "end" the plan here."""
        ...

    def fit_cylinder(self, name: str) -> None:
        """Mount the named cylinder (and its coding plug)."""

    def set_article(self, article: str) -> None:
        """Mount the roller screw or the stiff-arm disk-spring stack."""

    def set_motor_coupling(self, engaged: bool) -> None:
        """Fit or remove the coupling between motor and screw."""

    def set_side_load(self, load_n: float) -> None:
        """Turn the transverse loader's threaded rod until the spring gives `load_n`."""


class StandIO(Protocol):
    """Everything the runner drives."""

    @property
    def backend(self) -> str:
        """ "sim" or "hardware", for the log."""
        ...

    @property
    def analog(self) -> tuple[AnalogChannelInfo, ...]:
        """The analog channels, in the order of a block's columns."""
        ...

    @property
    def drive(self) -> DriveIO:
        """The motor drive."""
        ...

    @property
    def conditioners(self) -> ConditionerIO:
        """The signal conditioners."""
        ...

    @property
    def operator(self) -> OperatorActions:
        """The person at the stand (or the world's hands)."""
        ...

    def configure_acquisition(self, scan_rate_hz: float, scans_per_tick: int) -> float:
        """Set the scan up; returns the scan rate the pacer's integer divisors achieve."""
        ...

    @property
    def buffered_s(self) -> float | None:
        """Seconds of the configured scan the DAQ's FIFO holds between two reads, if known.

        On the card a gap between reads longer than this overruns the FIFO.
        """
        ...

    def start_acquisition(self) -> None:
        """Start the pacer (from here on the FIFO fills and must be read every tick)."""
        ...

    def read_block(self) -> AnalogBlock:
        """The next tick's scans (waits for them: the pacer is the clock)."""
        ...

    def stop_acquisition(self) -> None:
        """Stop the pacer."""

    def set_valve_current(self, current_a: float) -> None:
        """Servo-valve command through the D/A and the valve amplifier."""

    def set_lines(self, **states: bool) -> None:
        """Digital outputs by name: pump_run, unload_valve, beacon."""

    def read_interlocks(self) -> InterlockInputs:
        """The safety chain and the cylinder coding plug."""
        ...

    def wait_s(self, duration_s: float) -> float:
        """Let time pass without reading a block: the safe state's wait when the scan is lost.

        Returns the time that really passed on the stand's clock (a sleep may overshoot).
        """
        ...

    def pace_realtime(self, on: bool) -> None:
        """Run at the wall clock's pace (the real stand always does; a held simulation too)."""

    def close(self) -> None:
        """Release every device."""
