"""The motor drive's firmware loops, shared by the full plant and the motor standing alone.

The loops themselves are compiled in `kernel.drive_update`: a PI current loop
with back-EMF feed-forward and the bus-voltage limit, a PI velocity loop on the
motor's speed, a proportional position loop with a trapezoidal profile, and a
quick stop that ramps the speed reference down at the commanded deceleration
and then holds the angle it stopped at. This module packs commands for them
and offers `UnloadedMotor`, the `DriveActuator` for a drive twin on its own.
"""

from __future__ import annotations

import math

import numpy as np

from sim_backend.plant import kernel as k
from sim_backend.plant.parameters import DriveParameters, MotorParameters
from sim_backend.ports import DriveCommand, DriveMode, DriveState

_MODE_CODES = {
    DriveMode.DISABLED: k.MODE_DISABLED,
    DriveMode.TORQUE: k.MODE_TORQUE,
    DriveMode.VELOCITY: k.MODE_VELOCITY,
    DriveMode.POSITION: k.MODE_POSITION,
    DriveMode.QUICK_STOP: k.MODE_QUICK_STOP,
}


def drive_parameter_array(drive: DriveParameters) -> np.ndarray:
    """The firmware's parameter vector, its command slots set to DISABLED."""
    dp = np.zeros(k.N_DRIVE_PARAM)
    bandwidth = 2 * math.pi * drive.current_loop_bandwidth_hz
    dp[k.DP_KP_VELOCITY] = drive.velocity_kp_nm_s_per_rad
    dp[k.DP_KI_VELOCITY] = drive.velocity_ki_nm_per_rad
    dp[k.DP_KP_POSITION] = drive.position_kp_per_s
    dp[k.DP_KP_CURRENT] = drive.inductance_h * bandwidth
    dp[k.DP_KI_CURRENT] = drive.resistance_ohm * bandwidth
    dp[k.DP_KM] = drive.torque_constant_nm_per_a
    dp[k.DP_PEAK_CURRENT] = drive.peak_current_a
    dp[k.DP_BUS_VOLTAGE] = drive.bus_voltage_v
    dp[k.DP_MAX_SPEED] = drive.max_speed_rad_s
    drive_command_array(dp, DriveCommand(DriveMode.DISABLED))
    return dp


def drive_command_array(dp: np.ndarray, command: DriveCommand) -> None:
    """Write `command` into the firmware's command slots (and its loop gains, if it carries any)."""
    if not command.torque_limit_nm >= 0:  # 0 is a drive's legal "no torque"
        raise ValueError(
            f"drive command torque_limit_nm must not be negative, got {command.torque_limit_nm!r}"
        )
    for value, name in (
        (command.quick_stop_deceleration_rad_s2, "quick_stop_deceleration_rad_s2"),
        (command.profile_velocity_rad_s, "profile_velocity_rad_s"),
        (command.profile_acceleration_rad_s2, "profile_acceleration_rad_s2"),
    ):
        if not value > 0:
            raise ValueError(f"drive command {name} must be positive, got {value!r}")
    if not math.isfinite(command.target):
        raise ValueError(f"drive command target must be finite, got {command.target!r}")
    dp[k.DP_MODE] = _MODE_CODES[command.mode]
    dp[k.DP_TARGET] = command.target
    dp[k.DP_TORQUE_LIMIT] = command.torque_limit_nm
    dp[k.DP_QS_DECELERATION] = command.quick_stop_deceleration_rad_s2
    dp[k.DP_PROFILE_VELOCITY] = command.profile_velocity_rad_s
    dp[k.DP_PROFILE_ACCELERATION] = command.profile_acceleration_rad_s2
    gains = command.gains
    if gains is not None:
        dp[k.DP_KP_VELOCITY] = gains.velocity_kp_nm_s_per_rad
        dp[k.DP_KI_VELOCITY] = gains.velocity_ki_nm_per_rad
        dp[k.DP_KP_POSITION] = gains.position_kp_per_s


def drive_state_from(
    time_s: float,
    angle_rad: float,
    speed_rad_s: float,
    current_a: float,
    dp: np.ndarray,
    ds: np.ndarray,
) -> DriveState:
    """The drive's view: torque is what it computes from current with its own k_m.

    The voltage is the mean the power stage applied since the last report, as
    a drive's averaged armature-voltage monitor gives it: a model with the
    voltage held over the sample interval needs that mean, not the last
    value of a current loop far faster than the reports.
    """
    enabled = dp[k.DP_MODE] != k.MODE_DISABLED
    covered_s = ds[k.DS_AREA_TIME]
    voltage = ds[k.DS_VOLTAGE_AREA] / covered_s if covered_s > 0 else ds[k.DS_VOLTAGE]
    ds[k.DS_VOLTAGE_AREA] = 0.0
    ds[k.DS_AREA_TIME] = 0.0
    return DriveState(
        time_s=time_s,
        angle_rad=float(angle_rad),
        speed_rad_s=float(speed_rad_s),
        current_a=float(current_a),
        torque_nm=float(dp[k.DP_KM] * current_a),
        armature_voltage_v=float(voltage) if enabled else 0.0,
    )


class UnloadedMotor:
    """The motor and its drive loops with nothing on the shaft: a `DriveActuator`.

    For a drive twin running standalone (`rig sim drive`): the same firmware
    and machine equations as the plant's, integrated at `max_step_s`.
    """

    def __init__(
        self, motor: MotorParameters, drive: DriveParameters, max_step_s: float = 20e-6
    ) -> None:
        self.time_s = 0.0
        self.max_step_s = max_step_s
        self._y = np.zeros(k.N_UNLOADED)
        self._q = np.zeros(k.N_UNLOADED_PARAM)
        self._q[k.UP_KM] = motor.torque_constant_nm_per_a
        self._q[k.UP_R] = motor.resistance_ohm
        self._q[k.UP_L] = motor.inductance_h
        self._q[k.UP_J] = motor.inertia_kg_m2
        self._q[k.UP_B] = motor.damping_nm_s_per_rad
        self._q[k.UP_FLUX_FRACTION] = 1.0
        self._dp = drive_parameter_array(drive)
        self._ds = np.zeros(k.N_DRIVE_STATE)
        # Compiled (or loaded from its cache) now, not on the twin's first SYNC,
        # where a cold compile outlasts the master's wait for the drive's answer.
        self.advance(0.0)

    def command(self, command: DriveCommand) -> None:
        """Hand the firmware a new set-point."""
        drive_command_array(self._dp, command)

    def state(self) -> DriveState:
        """What the drive measures of its motor now."""
        y = self._y
        return drive_state_from(
            self.time_s, y[k.U_ANGLE], y[k.U_SPEED], y[k.U_CURRENT], self._dp, self._ds
        )

    def advance(self, duration_s: float) -> None:
        """Let `duration_s` of simulated time pass."""
        if duration_s < 0:
            raise ValueError("cannot advance a negative duration")
        k.run_unloaded(self._y, self._q, self._dp, self._ds, duration_s, self.max_step_s)
        self.time_s += duration_s

    def set_flux_fraction(self, fraction: float) -> None:
        """Weaken the rotor flux: the true k_m becomes `fraction` of nominal."""
        self._q[k.UP_FLUX_FRACTION] = fraction

    def set_drive_gains(
        self,
        velocity_kp: float | None = None,
        velocity_ki: float | None = None,
        position_kp: float | None = None,
    ) -> None:
        """Retune the drive's loops (the EDS object 0x2010), N*m*s/rad, N*m/rad, 1/s."""
        if velocity_kp is not None:
            self._dp[k.DP_KP_VELOCITY] = velocity_kp
        if velocity_ki is not None:
            self._dp[k.DP_KI_VELOCITY] = velocity_ki
        if position_kp is not None:
            self._dp[k.DP_KP_POSITION] = position_kp
