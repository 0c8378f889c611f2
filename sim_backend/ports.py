"""The seams between the device twins and the simulated world.

A twin implements a device's wire protocol (registers, CAN frames, serial
lines); what the device would sense or actuate comes through these small
protocols, which the world implements over the physics plant. Tests can
implement them with a few lines of numpy.

All quantities here are SI and volts, in the device's own terms: a DAQ input
sees conditioner output volts, a D/A channel drives volts, the drive commands
motor-shaft torque, speed or angle.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np


class AnalogSource(Protocol):
    """What a DAQ card's inputs are wired to.

    `acquire` returns the voltage present on every input `first_s` from now
    and every `scan_period_s` after, `n_scans` times (the instants a
    simultaneous sample & hold freezes them), shape (n_scans, n_inputs).
    Simulated time ends at the last of those instants.
    """

    n_inputs: int

    def acquire(self, n_scans: int, scan_period_s: float, first_s: float) -> np.ndarray: ...

    def idle(self, duration_s: float) -> None:
        """Let simulated time pass with no scan running."""


class AnalogSink(Protocol):
    """What a D/A board's outputs drive (the valve amplifier, spares)."""

    def set_output_volts(self, channel: int, volts: float) -> None: ...


class DigitalWorld(Protocol):
    """What an 8255's lines connect to: output bits drive relays, input bits read switches."""

    def set_output_bits(self, port: str, value: int) -> None: ...

    def read_input_bits(self, port: str) -> int: ...


class DriveMode(Enum):
    """What the drive's inner loops regulate."""

    DISABLED = "disabled"  # power stage off, motor coasts
    TORQUE = "torque"
    VELOCITY = "velocity"
    POSITION = "position"
    QUICK_STOP = "quick_stop"  # decelerate to rest at the quick-stop deceleration, then hold


@dataclass(frozen=True)
class DriveLoopGains:
    """The drive firmware's velocity and position loop gains (object 0x2010 of its EDS)."""

    velocity_kp_nm_s_per_rad: float
    velocity_ki_nm_per_rad: float
    position_kp_per_s: float


@dataclass(frozen=True)
class DriveCommand:
    """The set-point the drive's firmware loops act on, motor-shaft side, SI.

    `gains` carries the loop gains the master set in the drive; None leaves
    the actuator's own.
    """

    mode: DriveMode
    target: float = 0.0  # N*m, rad/s or rad depending on mode
    torque_limit_nm: float = float("inf")
    quick_stop_deceleration_rad_s2: float = 1000.0
    profile_velocity_rad_s: float = float("inf")  # profile-position moves
    profile_acceleration_rad_s2: float = float("inf")
    gains: DriveLoopGains | None = None


@dataclass(frozen=True)
class DriveState:
    """What the drive measures of its motor, motor-shaft side, SI."""

    time_s: float
    angle_rad: float  # the encoder's view, motor shaft
    speed_rad_s: float
    current_a: float
    torque_nm: float
    armature_voltage_v: float


class DriveActuator(Protocol):
    """The motor and power stage behind a drive twin.

    The world implements it over the full plant; standing alone it is an
    unloaded motor. `advance` is used only when the twin runs on its own
    clock (no world pacing it).
    """

    def command(self, command: DriveCommand) -> None: ...

    def state(self) -> DriveState: ...

    def advance(self, duration_s: float) -> None: ...


class ConditionerHooks(Protocol):
    """The analog side of a signal-conditioner rack, one slot per sensor."""

    def set_shunt(self, slot: int, engaged: bool) -> None: ...

    def auto_zero(self, slot: int) -> float:
        """Null the slot's output at the present load; returns the offset removed, volts."""
        ...

    def bridge_ok(self, slot: int) -> bool: ...
