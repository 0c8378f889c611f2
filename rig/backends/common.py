"""Driver parameters from the stand config, shared by both backends."""

from __future__ import annotations

import math

from drivers.das16_330 import Das16Params
from drivers.dda06 import Dda06Params
from drivers.drive402 import Cia402Params
from rig.config import (
    LOST_MASTER_REACTIONS,
    QUICK_STOP_ENDS,
    Cia402Device,
    Das16Device,
    Dda06Device,
    StandConfig,
)

#: How long a SYNC may wait for its TPDOs before the drive counts as silent.
DRIVE_RESPONSE_TIMEOUT_S = 0.02


def das16(stand: StandConfig) -> tuple[str, Das16Device, Das16Params]:
    """The DAQ card's name, config and driver parameters (per-input SSH16 gains)."""
    name, device = next(
        (name, d) for name, d in stand.devices.items() if isinstance(d, Das16Device)
    )
    gains = [1] * device.inputs
    for channel in stand.scan_channels(name):
        gains[channel.input] = channel.ssh_gain
    params = Das16Params(
        base_address=device.base_address,
        clock_hz=device.clock_hz,
        mux=device.mux,
        ssh_gains=tuple(gains) if device.sample_hold else (),
        stall_timeout_s=0.5,
    )
    return name, device, params


def dda06(stand: StandConfig) -> tuple[str, Dda06Device, Dda06Params]:
    """The D/A + DIO board's name, config and driver parameters (port directions)."""
    name, device = next(
        (name, d) for name, d in stand.devices.items() if isinstance(d, Dda06Device)
    )
    outputs = [
        line for line in stand.digital.values() if line.device == name and line.direction == "out"
    ]
    ports = {line.port for line in outputs}
    upper_c = any(line.port == "C" and line.bit >= 4 for line in outputs)
    lower_c = any(line.port == "C" and line.bit < 4 for line in outputs)
    params = Dda06Params(
        base_address=device.base_address,
        output_range_v=device.output_range_v,
        port_a_output="A" in ports,
        port_b_output="B" in ports,
        port_c_upper_output=upper_c,
        port_c_lower_output=lower_c,
    )
    return name, device, params


def cia402(stand: StandConfig) -> tuple[str, Cia402Device, Cia402Params]:
    """The drive's name, config and driver parameters (cycle, encoder resolution, torque limit)."""
    name, device = next(
        (name, d) for name, d in stand.devices.items() if isinstance(d, Cia402Device)
    )
    counts_per_motor_rev = stand.encoder.counts_per_screw_rev / stand.gear.ratio
    quick_stop = device.quick_stop_deceleration_rad_s2
    rated = stand.motor.rated_torque_nm
    peak = stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
    params = Cia402Params(
        eds_path=stand.eds_path(name),
        node_id=device.node_id,
        cycle_period_s=1.0 / stand.acquisition.can_cycle_rate_hz,
        response_timeout_s=DRIVE_RESPONSE_TIMEOUT_S,
        encoder_increments_per_rev=round(counts_per_motor_rev),
        max_torque_per_mille=math.floor(1000 * peak / rated),
        abort_connection_option=LOST_MASTER_REACTIONS.get(device.lost_master_reaction),
        quick_stop_option=QUICK_STOP_ENDS.get(device.quick_stop_end),
        controller_node_id=device.controller_node_id,
        controller_heartbeat_timeout_s=device.lost_master_timeout_s,
        quick_stop_deceleration_counts_s2=None
        if quick_stop is None
        else round(quick_stop * counts_per_motor_rev / (2 * math.pi)),
    )
    return name, device, params


def peak_torque_nm(stand: StandConfig) -> float:
    """The motor's peak torque."""
    return stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
