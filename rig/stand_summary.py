"""What `rig check-config` reports: channels, devices, limits, and the DAQ requirement.

The summary is plain data in the stand's own units (lbf, in, psi, gal/min) so
that the table an operator reads and the JSON a script reads say the same.
"""

from __future__ import annotations

from typing import Any

from drivers.das16_pacer import MAX_CONVERSION_RATE_HZ
from rig.config import (
    DDA06_CHANNELS,
    BridgeCalibration,
    Cia402Device,
    ConditionerDevice,
    Das16Device,
    Dda06Device,
    StandConfig,
    scan_rate_problem,
)
from rig.units import convert

DDA06_DIGITAL_PORTS = 3


def _to(value: float, si_unit: str, unit: str) -> float:
    return round(convert(value, si_unit, unit), 6)


def channel_rows(stand: StandConfig) -> list[dict[str, Any]]:
    """One row per analog and drive channel."""
    rows: list[dict[str, Any]] = []
    for channel in stand.channels.values():
        calibration = channel.calibration
        if isinstance(calibration, BridgeCalibration):
            scaling = (
                f"bridge {calibration.sensitivity_v_per_v * 1e3:.4g} mV/V x"
                f" {calibration.excitation_v:g} V x {calibration.gain:g}"
            )
        else:
            scaling = f"{calibration.scale_v_per_unit:.5g} V/{channel.units}"
        rows.append(
            {
                "name": channel.name,
                "source": f"{channel.device}:{channel.input}",
                "measures": channel.measures,
                "sensor": channel.sensor,
                "units": channel.units,
                "range": channel.range,
                "unipolar": channel.unipolar,
                "scaling": scaling,
                "conditioner": (
                    f"{channel.conditioner}:{channel.conditioner_channel}"
                    if channel.conditioner
                    else None
                ),
            }
        )
    for drive_channel in stand.drive_channels.values():
        rows.append(
            {
                "name": drive_channel.name,
                "source": f"drive:{drive_channel.object}",
                "measures": drive_channel.object,
                "sensor": "motor drive (CANopen)",
                "units": drive_channel.units,
                "range": None,
                "unipolar": False,
                "scaling": drive_channel.calibration.kind,
                "conditioner": None,
            }
        )
    return rows


def device_rows(stand: StandConfig) -> list[dict[str, Any]]:
    """One row per device with its address and its transport on each backend."""
    rows = []
    for name, device in stand.devices.items():
        if isinstance(device, Das16Device | Dda06Device):
            address = f"0x{device.base_address:03X}"
        elif isinstance(device, Cia402Device):
            address = f"node {device.node_id}"
        else:
            address = f"{device.channels} slots"
        rows.append(
            {
                "name": name,
                "kind": device.kind,
                "address": address,
                "hardware": _transport_text(device.transport.hardware),
                "sim": _transport_text(device.transport.sim),
            }
        )
    return rows


def _transport_text(transport: Any) -> str:
    details = {
        key: value
        for key, value in transport.model_dump(by_alias=True).items()
        if key != "kind" and value is not None
    }
    inner = ", ".join(f"{key}={value}" for key, value in details.items())
    return f"{transport.kind}({inner})" if inner else transport.kind


def limits(stand: StandConfig) -> dict[str, Any]:
    """Ratings and limits in the stand's units, with what they imply per cylinder."""
    pump = stand.hydraulics.pump
    cylinders = {}
    for name, cylinder in stand.cylinders.items():
        cylinders[name] = {
            "bore_in": _to(cylinder.bore_m, "m", "in"),
            "rod_in": _to(cylinder.rod_m, "m", "in"),
            "stroke_in": _to(cylinder.stroke_m, "m", "in"),
            "max_push_lbf": _to(cylinder.cap_area_m2 * pump.relief_pressure_pa, "N", "lbf"),
            "max_pull_lbf": _to(cylinder.annulus_area_m2 * pump.relief_pressure_pa, "N", "lbf"),
            "max_extend_speed_in_s": _to(pump.flow_m3_s / cylinder.cap_area_m2, "m/s", "in/s"),
            "max_retract_speed_in_s": _to(pump.flow_m3_s / cylinder.annulus_area_m2, "m/s", "in/s"),
        }
    detectors = [
        {
            "name": detector.name,
            "channel": detector.channel,
            "low": detector.low,
            "high": detector.high,
            "units": _channel_units(stand, detector.channel),
            "action": detector.action,
        }
        for detector in stand.safety.limits.values()
    ]
    return {
        "frame_transient_rating_lbf": _to(stand.frame.transient_rating_n, "N", "lbf"),
        "frame_static_design_rating_lbf": _to(stand.frame.static_design_rating_n, "N", "lbf"),
        "supply_pressure_max_psi": _to(pump.relief_pressure_pa, "Pa", "psi"),
        "pump_flow_gal_min": _to(pump.flow_m3_s, "m^3/s", "gal/min"),
        "bearing_min_axial_load_lbf": _to(stand.bearings.min_axial_load_n, "N", "lbf"),
        "screw_travel_in": _to(stand.screw.travel_m, "m", "in"),
        "side_load_max_lbf": _to(stand.transverse_loader.max_side_load_n, "N", "lbf"),
        "motor_max_speed_rpm": _to(stand.motor.max_speed_rad_s, "rad/s", "rpm"),
        "motor_peak_current_a": stand.motor.peak_current_a,
        "das16_max_aggregate_rate_s_per_s": MAX_CONVERSION_RATE_HZ,
        "cylinders": cylinders,
        "detectors": detectors,
        "unload_rate_lbf_s": _to(stand.safety.unload_rate_n_per_s, "N/s", "lbf/s"),
        "safe_state_timeout_s": stand.safety.safe_state_timeout_s,
    }


def _channel_units(stand: StandConfig, name: str) -> str:
    if name in stand.channels:
        return stand.channels[name].units
    return stand.drive_channels[name].units


def _inputs_at(clock_hz: float, scan_rate_hz: float, inputs: int) -> int:
    """How many inputs one card's pacer scans together at `scan_rate_hz` (0 if none)."""
    return next(
        (n for n in range(inputs, 0, -1) if scan_rate_problem(clock_hz, scan_rate_hz, n) is None),
        0,
    )


def requirement_rows(stand: StandConfig) -> list[dict[str, Any]]:
    """How the configured DAQ measures up to the specification's requirement."""
    requirement = stand.requirement
    cards = [device for device in stand.devices.values() if isinstance(device, Das16Device)]
    boards = [device for device in stand.devices.values() if isinstance(device, Dda06Device)]
    differential = sum(card.inputs for card in cards if card.mux == "differential")
    single_ended = sum(card.inputs for card in cards if card.mux == "single-ended")
    held = sum(card.inputs for card in cards if card.sample_hold)
    fast_capacity = sum(
        _inputs_at(card.clock_hz, requirement.fast_channel_rate_hz, card.inputs) for card in cards
    )
    inputs_text = f"{differential} differential"
    if single_ended:
        inputs_text += f" + {single_ended} single-ended"
    return [
        _requirement(
            "analog inputs",
            f"{requirement.differential_inputs} differential",
            inputs_text,
            differential >= requirement.differential_inputs,
            "one DAS16/330 gives 16 single-ended or 8 differential; add cards to meet it",
        ),
        _requirement(
            f"channels at {requirement.fast_channel_rate_hz / 1e3:g} kHz",
            str(requirement.fast_channels),
            f"{fast_capacity} that the pacer scans at that rate",
            fast_capacity >= requirement.fast_channels,
            "",
        ),
        _requirement(
            "simultaneous sampling",
            f">= {requirement.simultaneous_channels}"
            f" (better {requirement.preferred_simultaneous_channels})",
            f"{held} held by CIO-SSH16" if held else "none",
            held >= requirement.simultaneous_channels,
            "",
        ),
        _requirement(
            "simultaneous analog outputs",
            str(requirement.analog_outputs),
            f"{DDA06_CHANNELS * len(boards)} on D/A board(s)",
            DDA06_CHANNELS * len(boards) >= requirement.analog_outputs,
            "the DAS16/330 has no D/A: a DDA06-class board supplies them",
        ),
        _requirement(
            "digital parallel ports",
            str(requirement.digital_ports),
            f"{DDA06_DIGITAL_PORTS * len(boards)} (8255 on the D/A board)",
            DDA06_DIGITAL_PORTS * len(boards) >= requirement.digital_ports,
            "",
        ),
        _requirement(
            "selectable sampling period",
            "yes",
            "8254 pacer, 1 or 10 MHz clock",
            bool(cards),
            "",
        ),
    ]


def _requirement(item: str, asked: str, configured: str, met: bool, note: str) -> dict[str, Any]:
    return {"item": item, "required": asked, "configured": configured, "met": met, "note": note}


def conditioner_names(stand: StandConfig) -> list[str]:
    """Names of the serial signal-conditioner devices."""
    return [name for name, device in stand.devices.items() if isinstance(device, ConditionerDevice)]


def summary(stand: StandConfig) -> dict[str, Any]:
    """The whole check-config report as plain data."""
    return {
        "ok": True,
        "config": stand.source,
        "stand": stand.stand.name,
        "channels": channel_rows(stand),
        "devices": device_rows(stand),
        "limits": limits(stand),
        "requirement": requirement_rows(stand),
    }
