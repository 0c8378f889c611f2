"""The stand configuration: load `stand.toml`, validate it, return typed immutable objects.

Every physical quantity in the file is text with a unit ("8 in", "2500 psi");
pint converts it once, here, to SI (field names end in the SI unit: `bore_m`,
`relief_pressure_pa`). Channel quantities (ranges, noise, limit levels) stay
in the channel's own declared units, because that is what operators, logs and
screens use. Anything wrong gives one `ConfigError` naming the file, the key
path and what was expected.
"""

from __future__ import annotations

import difflib
import logging
import math
import tomllib
import warnings
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    field_validator,
    model_validator,
)

from drivers.das16_pacer import PACER_CLOCKS_HZ, scan_timing
from drivers.errors import ParameterError
from drivers.heartbeat_time import heartbeat_time_problem
from rig.errors import RigInputError
from rig.units import (
    QuantityError,
    conversion_factor,
    describe,
    dimension_name,
    is_unit,
    parse_quantity,
)

#: Input ranges the DAS16/330 gain register offers, as (low, high) volts.
DAS16_INPUT_RANGES_V: dict[str, tuple[float, float]] = {
    "±10 V": (-10.0, 10.0),
    "±5 V": (-5.0, 5.0),
    "±2.5 V": (-2.5, 2.5),
    "±1.25 V": (-1.25, 1.25),
    "±0.625 V": (-0.625, 0.625),
    "0-10 V": (0.0, 10.0),
    "0-5 V": (0.0, 5.0),
    "0-2.5 V": (0.0, 2.5),
    "0-1.25 V": (0.0, 1.25),
}
#: Output ranges of the D/A board.
DDA06_OUTPUT_RANGES_V: dict[str, tuple[float, float]] = {
    "±10 V": (-10.0, 10.0),
    "±5 V": (-5.0, 5.0),
    "±2.5 V": (-2.5, 2.5),
    "0-10 V": (0.0, 10.0),
    "0-5 V": (0.0, 5.0),
}
DDA06_CHANNELS = 6
#: Per-channel gains the CIO-SSH16 offers by jumper.
SSH16_GAINS = (1, 10, 100, 200, 500, 1000)
#: Largest relative mismatch tolerated between a stated and a computed shunt-cal output.
SHUNT_TOLERANCE = 0.02


class ConfigError(RigInputError):
    """A stand config that cannot be used; the message names file, key and expectation."""


# --- quantity fields -----------------------------------------------------------


def _quantity(
    unit: str, example: str, sign: Literal["positive", "non-negative"] | None = None
) -> Callable[[Any], float]:
    """A pydantic before-validator turning quantity text into a float in `unit`.

    `sign` refuses zero and negative values ("positive") or negative ones,
    quoting the text as written, in the operator's unit.
    """

    def parse(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, str):
            raise ValueError(
                f"expected {describe(unit).split(' such as')[0]} as text with its unit,"
                f" such as '{example}', got {value!r}"
            )
        try:
            number = parse_quantity(value, unit)
        except QuantityError as exc:
            raise ValueError(f"{exc}; for example '{example}'") from None
        if sign == "positive" and not number > 0:
            raise ValueError(f"must be positive, got {value!r}")
        if sign == "non-negative" and number < 0:
            raise ValueError(f"must not be negative, got {value!r}")
        return number

    return parse


def _check_positive(value: float) -> float:
    if not value > 0 or not math.isfinite(value):
        raise ValueError(f"must be a positive rating, got {value:g}")
    return value


def _check_fraction(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected a plain number in (0, 1], such as 0.85, got {value!r}")
    if not 0 < value <= 1:
        raise ValueError(f"must lie in (0, 1], got {value:g}")
    return float(value)


#: The largest gear or encoder ratio (or other plain ratio) a stand config may give.
MAX_RATIO = 1000.0


def _positive_number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected a plain positive number, got {value!r}")
    return _check_positive(float(value))


def _ratio(value: Any) -> float:
    ratio = _positive_number(value)
    if ratio > MAX_RATIO:
        raise ValueError(f"expected a ratio of at most {MAX_RATIO:g}, got {ratio:g}")
    return ratio


# Quantity types: text with its unit, converted to SI, with the sign each must have.
Length = Annotated[float, BeforeValidator(_quantity("m", "8 in", "positive"))]
LengthAny = Annotated[float, BeforeValidator(_quantity("m", "0.5 in"))]
Mass = Annotated[float, BeforeValidator(_quantity("kg", "60 lb", "positive"))]
Force = Annotated[float, BeforeValidator(_quantity("N", "100 kip", "positive"))]
ForceNonNeg = Annotated[float, BeforeValidator(_quantity("N", "10 lbf", "non-negative"))]
Pressure = Annotated[float, BeforeValidator(_quantity("Pa", "2500 psi", "positive"))]
PressureNonNeg = Annotated[float, BeforeValidator(_quantity("Pa", "50 psi", "non-negative"))]
Flow = Annotated[float, BeforeValidator(_quantity("m^3/s", "26 gal/min", "positive"))]
FlowNonNeg = Annotated[float, BeforeValidator(_quantity("m^3/s", "0.3 gal/min", "non-negative"))]
Volume = Annotated[float, BeforeValidator(_quantity("m^3", "10 in^3", "positive"))]
Power = Annotated[float, BeforeValidator(_quantity("W", "40 hp", "positive"))]
Duration = Annotated[float, BeforeValidator(_quantity("s", "0.3 s", "positive"))]
DurationNonNeg = Annotated[float, BeforeValidator(_quantity("s", "100 ms", "non-negative"))]
Frequency = Annotated[float, BeforeValidator(_quantity("Hz", "1 kHz", "positive"))]
Current = Annotated[float, BeforeValidator(_quantity("A", "15 mA", "positive"))]
Voltage = Annotated[float, BeforeValidator(_quantity("V", "10 V", "positive"))]
VoltageAny = Annotated[float, BeforeValidator(_quantity("V", "0 V"))]
Resistance = Annotated[float, BeforeValidator(_quantity("ohm", "350 ohm", "positive"))]
Inductance = Annotated[float, BeforeValidator(_quantity("H", "1.5 mH", "positive"))]
Inertia = Annotated[float, BeforeValidator(_quantity("kg*m^2", "0.035 kg*m^2", "positive"))]
Torque = Annotated[float, BeforeValidator(_quantity("N*m", "4 in*lbf", "non-negative"))]
RotaryDamping = Annotated[
    float, BeforeValidator(_quantity("N*m*s/rad", "0.01 N*m*s/rad", "non-negative"))
]
AngularSpeed = Annotated[float, BeforeValidator(_quantity("rad/s", "3000 rpm", "positive"))]
AngularAcceleration = Annotated[
    float, BeforeValidator(_quantity("rad/s^2", "2000 rev/s^2", "positive"))
]
Stiffness = Annotated[float, BeforeValidator(_quantity("N/m", "1650 lbf/in", "positive"))]
LinearDamping = Annotated[float, BeforeValidator(_quantity("N*s/m", "20 lbf*s/in", "non-negative"))]
Leakage = Annotated[
    float, BeforeValidator(_quantity("m^3/s/Pa", "1e-4 gal/min/psi", "non-negative"))
]
Density = Annotated[float, BeforeValidator(_quantity("kg/m^3", "870 kg/m^3", "positive"))]
Modulus = Annotated[float, BeforeValidator(_quantity("Pa", "206 GPa", "positive"))]
TorqueConstant = Annotated[float, BeforeValidator(_quantity("N*m/A", "1.8 N*m/A", "positive"))]
Ratio = Annotated[float, BeforeValidator(_ratio)]
#: An amplifier's gain: positive, and a bridge conditioner's may be thousands.
Gain = Annotated[float, BeforeValidator(_positive_number)]
Efficiency = Annotated[float, BeforeValidator(_check_fraction)]
VoltageRate = Annotated[float, BeforeValidator(_quantity("V/s", "0.01 V/s", "non-negative"))]
ForceRate = Annotated[float, BeforeValidator(_quantity("N/s", "200 kip/s", "positive"))]
AmpsPerVolt = Annotated[float, BeforeValidator(_quantity("A/V", "1.5 mA/V", "positive"))]
LoadCoefficient = Annotated[float, BeforeValidator(_quantity("m", "2e-5 in", "non-negative"))]
TorsionalStiffness = Annotated[
    float, BeforeValidator(_quantity("N*m/rad", "5e4 N*m/rad", "positive"))
]
WearCoefficient = Annotated[float, BeforeValidator(_quantity("1/N", "1e-9 /lbf", "non-negative"))]


class _Model(BaseModel):
    """Base of every config section: immutable, unknown keys rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=False, strict=True)


# --- mechanical and hydraulic sections ------------------------------------------


class StandInfo(_Model):
    """Name of the stand and whether it may run destructive steps on hardware."""

    name: str
    description: str = ""
    allow_destructive: StrictBool = False


class Frame(_Model):
    """The load frame and its ratings."""

    transient_rating_n: Force = Field(alias="transient_rating")
    static_design_rating_n: Force = Field(alias="static_design_rating")
    bed_width_m: Length = Field(alias="bed_width")
    span_min_m: Length = Field(alias="span_min")
    span_max_m: Length = Field(alias="span_max")


class Pump(_Model):
    """Gear pump with relief valve."""

    model: str
    flow_m3_s: Flow = Field(alias="flow")
    relief_pressure_pa: Pressure = Field(alias="relief_pressure")
    motor_power_w: Power = Field(alias="motor_power")
    pressure_rise_time_s: Duration = Field(alias="pressure_rise_time")
    return_pressure_pa: PressureNonNeg = Field(alias="return_pressure")
    pressure_switch_pa: Pressure = Field(alias="pressure_switch")
    volumetric_efficiency: Efficiency
    relief_override_pa: Pressure = Field(alias="relief_override")
    unload_pressure_drop_pa: Pressure = Field(alias="unload_pressure_drop")


class Lines(_Model):
    """Oil volumes of the pressure and return lines between the power unit and the valve."""

    supply_volume_m3: Volume = Field(alias="supply_volume")
    return_volume_m3: Volume = Field(alias="return_volume")


class Accumulator(_Model):
    """Gas-charged accumulator on the supply line."""

    fitted: StrictBool
    gas_volume_m3: Volume = Field(alias="gas_volume")
    precharge_pa: Pressure = Field(alias="precharge")
    polytropic_index: Ratio


class Oil(_Model):
    """Hydraulic oil properties."""

    bulk_modulus_pa: Pressure = Field(alias="bulk_modulus")
    density_kg_m3: Density = Field(alias="density")


class ServoValve(_Model):
    """Flow-control servo valve and its amplifier."""

    model: str
    rated_flow_m3_s: Flow = Field(alias="rated_flow")
    rated_pressure_drop_pa: Pressure = Field(alias="rated_pressure_drop")
    rated_current_a: Current = Field(alias="rated_current")
    natural_frequency_hz: Frequency = Field(alias="natural_frequency")
    damping_ratio: Ratio
    null_leakage_m3_s: FlowNonNeg = Field(alias="null_leakage")
    amplifier_gain_a_per_v: AmpsPerVolt = Field(alias="amplifier_gain")


class Hydraulics(_Model):
    """The hydraulic supply and servo valve."""

    pump: Pump
    lines: Lines
    accumulator: Accumulator
    oil: Oil
    servo_valve: ServoValve


class Cylinder(_Model):
    """One of the interchangeable double-acting cylinders."""

    bore_m: Length = Field(alias="bore")
    rod_m: Length = Field(alias="rod")
    stroke_m: Length = Field(alias="stroke")
    coding: int = Field(ge=0)
    dead_volume_m3: Volume = Field(alias="dead_volume")
    piston_mass_kg: Mass = Field(alias="piston_mass")
    seal_friction_n: ForceNonNeg = Field(alias="seal_friction")
    seal_viscous_n_s_per_m: LinearDamping = Field(alias="seal_viscous")
    leakage_m3_s_per_pa: Leakage = Field(alias="leakage")
    purpose: str = ""

    @property
    def cap_area_m2(self) -> float:
        """Piston area on the cap (blind) end."""
        return math.pi * self.bore_m**2 / 4

    @property
    def annulus_area_m2(self) -> float:
        """Piston area on the rod end."""
        return math.pi * (self.bore_m**2 - self.rod_m**2) / 4


class LoadTrain(_Model):
    """Nut carriage and the series compliances between cylinder, nut and frame."""

    carriage_mass_kg: Mass = Field(alias="carriage_mass")
    carriage_friction_n: ForceNonNeg = Field(alias="carriage_friction")
    carriage_viscous_n_s_per_m: LinearDamping = Field(alias="carriage_viscous")
    rod_stiffness_n_per_m: Stiffness = Field(alias="rod_stiffness")
    frame_stiffness_n_per_m: Stiffness = Field(alias="frame_stiffness")
    screw_stiffness_n_per_m: Stiffness = Field(alias="screw_stiffness")
    bearing_mass_kg: Mass = Field(alias="bearing_mass")
    structural_damping_ratio: Ratio


class ScrewFriction(_Model):
    """Friction torque of the roller screw: Coulomb, Stribeck, viscous and load-dependent."""

    coulomb_torque_nm: Torque = Field(alias="coulomb_torque")
    stribeck_torque_nm: Torque = Field(alias="stribeck_torque")
    stribeck_speed_rad_s: AngularSpeed = Field(alias="stribeck_speed")
    viscous_nm_s_per_rad: RotaryDamping = Field(alias="viscous")
    load_coefficient_m: LoadCoefficient = Field(alias="load_coefficient")


class Screw(_Model):
    """The planetary roller screw under test."""

    model: str
    lead_m: Length = Field(alias="lead")
    efficiency_driving: Efficiency
    efficiency_backdriving: Efficiency
    travel_m: Length = Field(alias="travel")
    inertia_kg_m2: Inertia = Field(alias="inertia")
    preload_n: ForceNonNeg = Field(alias="preload")
    wear_coefficient_per_n: WearCoefficient = Field(alias="wear_coefficient")
    friction: ScrewFriction


class Bearings(_Model):
    """Support bearings of the screw shaft."""

    model: str
    min_axial_load_n: Force = Field(alias="min_axial_load")
    locknut_preload_n: ForceNonNeg = Field(alias="locknut_preload")


class Motor(_Model):
    """The servo motor as an equivalent DC machine, and its drive's ratings."""

    model: str
    power_w: Power = Field(alias="power")
    torque_constant_nm_per_a: TorqueConstant = Field(alias="torque_constant")
    resistance_ohm: Resistance = Field(alias="resistance")
    inductance_h: Inductance = Field(alias="inductance")
    inertia_kg_m2: Inertia = Field(alias="inertia")
    damping_nm_s_per_rad: RotaryDamping = Field(alias="damping")
    rated_speed_rad_s: AngularSpeed = Field(alias="rated_speed")
    max_speed_rad_s: AngularSpeed = Field(alias="max_speed")
    rated_current_a: Current = Field(alias="rated_current")
    peak_current_a: Current = Field(alias="peak_current")
    bus_voltage_v: Voltage = Field(alias="bus_voltage")
    current_loop_bandwidth_hz: Frequency = Field(alias="current_loop_bandwidth")

    @property
    def rated_torque_nm(self) -> float:
        """Torque at rated current."""
        return self.torque_constant_nm_per_a * self.rated_current_a


class Gear(_Model):
    """Reduction between motor and screw (motor turns per screw turn)."""

    ratio: Ratio
    efficiency: Efficiency
    shaft_torsional_stiffness_nm_per_rad: TorsionalStiffness = Field(
        alias="shaft_torsional_stiffness"
    )


class Encoder(_Model):
    """Incremental encoder geared from the screw shaft."""

    model: str
    lines_per_rev: int = Field(gt=0)
    quadrature: Literal[1, 2, 4]
    gear_ratio: Ratio

    @property
    def counts_per_screw_rev(self) -> float:
        """Encoder counts per revolution of the screw."""
        return self.lines_per_rev * self.quadrature * self.gear_ratio


class TorqueArm(_Model):
    """Torque-arm dynamometer on the nut carrier."""

    radius_m: Length = Field(alias="radius")


class TransverseLoader(_Model):
    """Spring side loader riding with the nut."""

    spring_rate_n_per_m: Stiffness = Field(alias="spring_rate")
    max_compression_m: Length = Field(alias="max_compression")
    rod_pitch_m: Length = Field(alias="rod_pitch")
    screw_lateral_stiffness_n_per_m: Stiffness = Field(alias="screw_lateral_stiffness")

    @property
    def max_side_load_n(self) -> float:
        """The largest side load the spring can reach before it binds."""
        return self.spring_rate_n_per_m * self.max_compression_m


class StiffArm(_Model):
    """Disk-spring stack of the stiff arm (DIN 2092 geometry and stacking)."""

    outer_diameter_m: Length = Field(alias="outer_diameter")
    inner_diameter_m: Length = Field(alias="inner_diameter")
    thickness_m: Length = Field(alias="thickness")
    cone_height_m: Length = Field(alias="cone_height")
    youngs_modulus_pa: Modulus = Field(alias="youngs_modulus")
    poisson_ratio: float = Field(gt=0, lt=0.5)
    in_parallel: int = Field(ge=1)
    in_series: int = Field(ge=1)
    surface_friction: float = Field(ge=0, lt=0.5)
    edge_friction: float = Field(ge=0, lt=0.5)


# --- acquisition and devices ------------------------------------------------------


class Acquisition(_Model):
    """Default rates of the analog scan, the control tick and the CAN cycle."""

    scan_rate_hz: Frequency = Field(alias="scan_rate")
    control_rate_hz: Frequency = Field(alias="control_rate")
    can_cycle_rate_hz: Frequency = Field(alias="can_cycle_rate")
    late_tick_threshold: int = Field(ge=1)
    device_silence_timeout_s: Duration = Field(alias="device_silence_timeout")


class Requirement(_Model):
    """What the stand's specification asks of the data-acquisition system."""

    differential_inputs: int = Field(ge=0)
    fast_channels: int = Field(ge=0)
    fast_channel_rate_hz: Frequency = Field(alias="fast_channel_rate")
    simultaneous_channels: int = Field(ge=0)
    preferred_simultaneous_channels: int = Field(ge=0)
    analog_outputs: int = Field(ge=0)
    digital_ports: int = Field(ge=0)


class PortIoTransport(_Model):
    """Port I/O at the device's base address (hardware)."""

    kind: Literal["port-io"]
    path: str = "/dev/port"


class TwinTransport(_Model):
    """The device's register-file twin in the simulated world."""

    kind: Literal["twin"]


class CanTransport(_Model):
    """A python-can bus."""

    kind: Literal["can"]
    interface: str
    channel: str
    bitrate: int = Field(default=1_000_000, gt=0)


class SerialTransport(_Model):
    """A serial line (a tty path or any pyserial URL)."""

    kind: Literal["serial"]
    port: str
    baudrate: int = Field(default=9600, gt=0)


class PtyTransport(_Model):
    """A pseudo-terminal pair with the device twin on the other end."""

    kind: Literal["pty"]


Transport = Annotated[
    PortIoTransport | TwinTransport | CanTransport | SerialTransport | PtyTransport,
    Field(discriminator="kind"),
]


class Transports(_Model):
    """How a device is reached on each backend."""

    hardware: Transport
    sim: Transport


def _voltage_range(
    table: Mapping[str, tuple[float, float]],
) -> Callable[[Any], tuple[float, float]]:
    """A validator mapping range text ("±10 V") to (low, high) volts from `table`."""

    def parse(value: Any) -> tuple[float, float]:
        key = str(value).replace("+-", "±").replace("+/-", "±").strip()
        if key not in table:
            raise ValueError(f"expected one of {', '.join(table)}; got {value!r}")
        return table[key]

    return parse


class Das16Device(_Model):
    """A CIO-DAS16/330 analog-input card, optionally behind a CIO-SSH16 sample & hold."""

    kind: Literal["das16_330"]
    base_address: int = Field(ge=0x100, le=0x3F0)
    clock_hz: Frequency = Field(alias="clock")
    mux: Literal["single-ended", "differential"]
    input_range_v: Annotated[
        tuple[float, float], BeforeValidator(_voltage_range(DAS16_INPUT_RANGES_V))
    ] = Field(alias="input_range")
    sample_hold: Literal["CIO-SSH16"] | None = None
    sample_hold_droop_v_per_s: VoltageRate = Field(default=0.0, alias="sample_hold_droop")
    transport: Transports

    @field_validator("clock_hz")
    @classmethod
    def _clock_offered(cls, value: float) -> float:
        if not any(math.isclose(value, clock) for clock in PACER_CLOCKS_HZ):
            raise ValueError(f"the pacer clock is 1 MHz or 10 MHz, got {value:g} Hz")
        return value

    @property
    def inputs(self) -> int:
        """Number of analog inputs in the selected multiplexer mode."""
        return 16 if self.mux == "single-ended" else 8


class Dda06Device(_Model):
    """A CIO-DDA06/12-class board: 12-bit D/A channels and an 8255 with ports A, B, C."""

    kind: Literal["dda06"]
    base_address: int = Field(ge=0x100, le=0x3F0)
    output_range_v: Annotated[
        tuple[float, float], BeforeValidator(_voltage_range(DDA06_OUTPUT_RANGES_V))
    ] = Field(alias="output_range")
    transport: Transports


#: The output line that pulses the watchdog relay of the pump and unload-valve supply.
CONTROLLER_OK_LINE = "controller_ok"
#: Abort connection option codes (0x6007) by the name the stand config gives them.
LOST_MASTER_REACTIONS = {"none": 0, "fault": 1, "disable": 2, "quick-stop": 3}
#: Quick stop option codes (0x605A) by the name the stand config gives them: after the ramp
#: the drive switches off (2) or holds the motor at rest in QUICK STOP ACTIVE (6).
QUICK_STOP_ENDS = {"disable": 2, "hold": 6}


class Cia402Device(_Model):
    """A motor drive speaking CANopen CiA 402.

    `lost_master_reaction` is what the drive does by itself when it stops
    hearing the controller (0x6007, written at start-up); "keep" leaves the
    drive's own setting, for a drive without the object. While its power
    stage may be on, the drive watches the heartbeat the controller sends as
    node `controller_node_id`, and reacts so when none comes for
    `lost_master_timeout_s` (0x1016); 0 s leaves it unwatched, for a drive
    without the object. `quick_stop_deceleration_rad_s2` (of the motor
    shaft) is written to 0x6085 at start-up; without it the drive keeps its
    own. A quick stop on an interlock stops the nut against a cylinder the
    nulled valve has locked: the farther the nut runs on, the more load the
    trapped oil takes. `quick_stop_end` is what the drive does once the
    ramp has stopped the motor (0x605A): "hold" keeps it at rest under
    power, so that the safe-state procedure can let a trapped load off
    through the motor's torque before it switches the drive off; "disable"
    switches off at once, and the load back-drives the screw; "keep" leaves
    the drive's own setting (decision 0026).
    """

    kind: Literal["cia402"]
    node_id: int = Field(ge=1, le=127)
    eds: str
    transport: Transports
    lost_master_reaction: Literal["quick-stop", "disable", "fault", "none", "keep"] = "quick-stop"
    lost_master_timeout_s: DurationNonNeg = Field(0.1, alias="lost_master_timeout")
    controller_node_id: int = Field(127, ge=1, le=127)
    quick_stop_deceleration_rad_s2: AngularAcceleration | None = Field(
        None, alias="quick_stop_deceleration"
    )
    quick_stop_end: Literal["hold", "disable", "keep"] = "keep"


class ConditionerDevice(_Model):
    """A signal-conditioner rack reached over a serial line."""

    kind: Literal["conditioner"]
    model: str
    channels: int = Field(ge=1, le=16)
    transport: Transports


Device = Annotated[
    Das16Device | Dda06Device | Cia402Device | ConditionerDevice, Field(discriminator="kind")
]

_TRANSPORT_KINDS: dict[str, dict[str, set[str]]] = {
    "das16_330": {"hardware": {"port-io"}, "sim": {"twin"}},
    "dda06": {"hardware": {"port-io"}, "sim": {"twin"}},
    "cia402": {"hardware": {"can"}, "sim": {"can"}},
    "conditioner": {"hardware": {"serial"}, "sim": {"pty", "serial"}},
}


# --- channels -----------------------------------------------------------------------


class BridgeCalibration(_Model):
    """A strain-gauge bridge behind a conditioner of fixed gain."""

    kind: Literal["bridge"]
    sensitivity_v_per_v: Annotated[
        float, BeforeValidator(_quantity("V/V", "2 mV/V", "positive"))
    ] = Field(alias="sensitivity")
    excitation_v: Voltage = Field(alias="excitation")
    gain: Gain
    offset_v: VoltageAny = Field(alias="offset")
    bridge_resistance_ohm: Resistance = Field(alias="bridge_resistance")
    shunt_resistor_ohm: Resistance = Field(alias="shunt_resistor")
    expected_shunt_output_v: Voltage = Field(alias="expected_shunt_output")

    @property
    def full_scale_output_v(self) -> float:
        """Conditioner output at the sensor's rated capacity."""
        return self.sensitivity_v_per_v * self.excitation_v * self.gain

    @property
    def computed_shunt_output_v(self) -> float:
        """Output with the shunt across one arm: R/(2R+4Rs) x excitation x gain."""
        r, rs = self.bridge_resistance_ohm, self.shunt_resistor_ohm
        return r / (2 * r + 4 * rs) * self.excitation_v * self.gain


class LinearCalibration(_Model):
    """A sensor whose conditioned output is `scale` volts per channel unit plus an offset.

    `scale_v_per_unit` is in volts per the channel's own unit (e.g. V/in).
    """

    kind: Literal["linear"]
    scale_v_per_unit: float = Field(alias="scale", allow_inf_nan=False)
    offset_v: VoltageAny = Field(alias="offset")

    @field_validator("scale_v_per_unit")
    @classmethod
    def _not_zero(cls, value: float) -> float:
        if value == 0:
            raise ValueError("must not be zero: the channel could not be read back in its units")
        return value


Calibration = Annotated[BridgeCalibration | LinearCalibration, Field(discriminator="kind")]


class AnalogChannel(_Model):
    """An analog input on a DAS16/330 card; quantities in the channel's own `units`.

    `measures` names the physical quantity the sensor is attached to (for
    example "rod_force"); the simulated stand uses it to wire the sensor.
    """

    name: str
    measures: str
    device: str
    input: int = Field(ge=0)
    sensor: str
    units: str
    range: float = Field(gt=0)
    unipolar: StrictBool = False
    conditioner: str | None = None
    conditioner_channel: int | None = Field(default=None, ge=0)
    ssh_gain: int = 1
    noise: float = Field(default=0.0, ge=0)
    bandwidth_hz: Frequency = Field(alias="bandwidth")
    calibration: Calibration

    @field_validator("ssh_gain")
    @classmethod
    def _gain_offered(cls, value: int) -> int:
        if value not in SSH16_GAINS:
            raise ValueError(f"the CIO-SSH16 offers gains {SSH16_GAINS}, got {value}")
        return value

    @property
    def volts_per_unit(self) -> float:
        """Conditioner output volts per channel unit (the scale the driver inverts)."""
        calibration = self.calibration
        if isinstance(calibration, BridgeCalibration):
            return calibration.full_scale_output_v / self.range
        return calibration.scale_v_per_unit

    @property
    def output_span_v(self) -> tuple[float, float]:
        """Lowest and highest conditioner output over the sensor's range."""
        offset = self.calibration.offset_v
        top = self.volts_per_unit * self.range
        low = 0.0 if self.unipolar else -top
        return (min(low, top) + offset, max(low, top) + offset)


class EncoderScaling(_Model):
    """Drive position/velocity in encoder counts, scaled by the stand's encoder."""

    kind: Literal["encoder"]


class PerMilleScaling(_Model):
    """Drive value in thousandths of a rated value (CiA 402 torque and current)."""

    kind: Literal["per_mille"]
    rated: float = Field(gt=0)


class DriveChannel(_Model):
    """A value the motor drive reports over CANopen, in the channel's own units."""

    name: str
    object: Literal["position_actual", "velocity_actual", "torque_actual", "current_actual"]
    units: str
    calibration: Annotated[EncoderScaling | PerMilleScaling, Field(discriminator="kind")]


class AnalogOutput(_Model):
    """A D/A channel; `scale` is channel units per volt (e.g. mA/V through an amplifier)."""

    name: str
    device: str
    channel: int = Field(ge=0)
    units: str
    range: float = Field(gt=0)
    scale: float = Field(gt=0)


class DigitalLine(_Model):
    """A bit (or a few bits) on an 8255 port of the D/A board."""

    name: str
    device: str
    port: Literal["A", "B", "C"]
    bit: int = Field(ge=0, le=7)
    width: int = Field(default=1, ge=1, le=8)
    direction: Literal["in", "out"]
    active: Literal["high", "low"] = "high"
    description: str = ""


# --- control and safety --------------------------------------------------------------


class LoopGains(_Model):
    """PIDF gains of one hydraulic loop, in SI (valve current per unit error).

    Force loops: A/N, A/(N*s), A*s/N, and feed-forward A per N/s of command rate.
    Displacement loops: A/m, A/(m*s), A*s/m, and feed-forward A per m/s.
    """

    kp: float
    ki: float
    kd: float
    kff: float
    output_limit_a: Current = Field(alias="output_limit")
    rate_limit_a_per_s: Annotated[
        float, BeforeValidator(_quantity("A/s", "3000 mA/s", "positive"))
    ] = Field(alias="rate_limit")


#: The most of its reckoned valve opening the motion compensation may give: all of it.
MAX_MOTION_COMPENSATION = 1.0


class ForceLoopGains(LoopGains):
    """A force loop's gains, and its compensation for motion imposed on the piston.

    `motion_compensation` is the share of the valve opening the nut's
    speed needs, reckoned from the valve's rating, the cylinder's area and
    the load (rig.control.MotionCompensation), that the loop gives while the
    motor strokes the nut under load, before the force error asks for it.
    1 gives all of it; 0 (the default) leaves it out. More than 1 would
    have the cylinder push the nut along its own motion, so it is refused.
    """

    motion_compensation: float = 0.0


class Feedback(_Model):
    """Which channels close the hydraulic loops and feed the runtime's derived values."""

    force: str
    displacement: str
    bearing_load: str
    load_torque: str


class CylinderGains(_Model):
    """Gains of the force and displacement loops for one cylinder."""

    force: ForceLoopGains
    displacement: LoopGains


class LimitDetector(_Model):
    """A limit on a channel, in the channel's units, and what crossing it does."""

    name: str
    channel: str
    low: float | None = None
    high: float | None = None
    action: Literal["indicate", "hold", "stop", "interlock"]

    @model_validator(mode="after")
    def _low_below_high(self) -> LimitDetector:
        if self.low is not None and self.high is not None and self.low >= self.high:
            raise ValueError(f"low ({self.low:g}) must be below high ({self.high:g})")
        return self


class ErrorDetector(_Model):
    """A loop's command-minus-feedback limit, held for a time before it trips.

    `limit` is in the loop's own terms, converted to SI: N for the force loop,
    m for displacement, rad and rad/s for the motor's position and speed, N
    for the difference of the two load cells.
    """

    limit: float
    duration_s: Duration = Field(alias="duration")
    action: Literal["indicate", "hold", "stop", "interlock"]


class ErrorDetectors(_Model):
    """The error detectors of the hydraulic loops and the motor position.

    `load_cells`, when given, watches the two load cells in series in the
    axial load path (`feedback.force` and `feedback.bearing_load`): they carry
    the same load, so a difference beyond its limit is a stuck or drifting
    cell, which the force loop, closed on one of them, cannot see.
    """

    force: ErrorDetector
    displacement: ErrorDetector
    motor_position: ErrorDetector
    motor_velocity: ErrorDetector
    load_cells: ErrorDetector | None = None


class StallDetector(_Model):
    """The motor held at `torque_fraction` of its torque limit for `duration` has stalled."""

    torque_fraction: float = Field(gt=0, le=1)
    duration_s: Duration = Field(alias="duration")
    action: Literal["indicate", "hold", "stop", "interlock"]


class Safety(_Model):
    """Limit, error and stall detectors and the safe-state procedure's bounds.

    `controller_watchdog_timeout_s` is the drop-out time of the watchdog relay
    that the `controller_ok` line pulses, when the stand has that line.
    """

    limits: dict[str, LimitDetector]
    errors: ErrorDetectors
    stall: StallDetector
    unload_rate_n_per_s: ForceRate = Field(alias="unload_rate")
    safe_state_timeout_s: Duration = Field(alias="safe_state_timeout")
    saturation_action: Literal["indicate", "hold", "stop", "interlock"] = "interlock"
    conditioner_poll_period_s: Duration = Field(alias="conditioner_poll_period")
    controller_watchdog_timeout_s: Duration = Field(0.05, alias="controller_watchdog_timeout")


# --- the whole stand ------------------------------------------------------------------


class StandConfig(_Model):
    """The stand, validated: every section typed, every quantity converted."""

    source: str = Field(default="<memory>", exclude=True)
    text: str = Field(default="", exclude=True, repr=False)
    stand: StandInfo
    frame: Frame
    hydraulics: Hydraulics
    cylinders: dict[str, Cylinder]
    load_train: LoadTrain
    screw: Screw
    bearings: Bearings
    motor: Motor
    gear: Gear
    encoder: Encoder
    torque_arm: TorqueArm
    transverse_loader: TransverseLoader
    stiff_arm: StiffArm
    acquisition: Acquisition
    requirement: Requirement
    devices: dict[str, Device]
    channels: dict[str, AnalogChannel]
    drive_channels: dict[str, DriveChannel] = Field(default_factory=dict)
    outputs: dict[str, AnalogOutput]
    digital: dict[str, DigitalLine]
    feedback: Feedback
    control: dict[str, CylinderGains]
    safety: Safety

    @cached_property
    def base_dir(self) -> Path:
        """Folder of the config file; relative paths inside it (EDS files) start here."""
        return Path(self.source).parent

    def device(self, name: str) -> Device:
        """The device called `name`."""
        return self.devices[name]

    def cylinder_by_coding(self, coding: int) -> tuple[str, Cylinder] | None:
        """The cylinder whose coding plug reads `coding`, if any."""
        for name, cylinder in self.cylinders.items():
            if cylinder.coding == coding:
                return name, cylinder
        return None

    def scan_channels(self, device: str) -> list[AnalogChannel]:
        """The analog channels of one DAQ card, in input order."""
        return sorted(
            (channel for channel in self.channels.values() if channel.device == device),
            key=lambda channel: channel.input,
        )

    def conditioned_channels(self) -> list[AnalogChannel]:
        """The analog channels wired through a signal conditioner's slot (zero, shunt check)."""
        return [
            channel
            for channel in self.channels.values()
            if channel.conditioner is not None and channel.conditioner_channel is not None
        ]

    def eds_path(self, device: str) -> Path:
        """Absolute path of a CiA 402 device's EDS file."""
        entry = self.devices[device]
        assert isinstance(entry, Cia402Device)
        return (self.base_dir / entry.eds).resolve()


# --- loading ---------------------------------------------------------------------------


def load_stand(path: str | Path) -> StandConfig:
    """Read, validate and convert a stand config file."""
    path = Path(path)
    try:
        # "-sig": past a byte-order mark, as some editors save one
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file (expected a stand config in TOML)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read as UTF-8 text: {exc}") from None
    return parse_stand(text, str(path))


def parse_stand(text: str, source: str = "<memory>", recorded: bool = False) -> StandConfig:
    """Validate stand config `text`; `source` names it in messages and anchors relative paths.

    `recorded` is a config read back from a log, to analyse the run it ran:
    the files it names are not looked for (the log may be read elsewhere),
    and the rules a config must meet before it runs (limits that can trip,
    gains that push the right way, a sample & hold's scan) are not applied
    again, so a log stays analysable when a rule is added.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: TOML syntax error: {exc}") from None
    prepared = _prepare(raw, source)
    try:
        config = StandConfig.model_validate({**prepared, "source": source, "text": text})
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(source, exc, prepared)) from None
    _check_consistency(config, recorded)
    return config


class _KeyError(Exception):
    """A problem found while preparing the raw tables, tied to a key path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path
        self.message = message


def _prepare(raw: dict[str, Any], source: str) -> dict[str, Any]:
    """Convert the quantities whose unit is the channel's own, and name table entries.

    Ranges, noise, calibration scales and limit levels are read in the units the
    channel declares, which the generic field types cannot know.
    """
    try:
        return _prepare_tables(raw)
    except _KeyError as exc:
        raise ConfigError(f"{source}: {exc.path}: {exc.message}") from None


def _prepare_tables(raw: dict[str, Any]) -> dict[str, Any]:
    data = dict(raw)
    channels = _named_tables(data, "channels")
    for name, table in channels.items():
        units = _units_of(f"channels.{name}", table)
        for key in ("range", "noise"):
            if key in table:
                table[key] = _in_units(f"channels.{name}.{key}", table[key], units)
        calibration = table.get("calibration")
        if isinstance(calibration, dict) and calibration.get("kind") == "linear":
            calibration = dict(calibration)
            if "scale" in calibration:
                calibration["scale"] = _in_units(
                    f"channels.{name}.calibration.scale", calibration["scale"], f"V/({units})"
                )
            table["calibration"] = calibration
    drive_channels = _named_tables(data, "drive_channels")
    for name, table in drive_channels.items():
        if name in channels:  # before anything reads a channel's units by its name
            raise _KeyError(
                f"drive_channels.{name}",
                "has the name of an analog channel; expected a name of its own",
            )
        units = _units_of(f"drive_channels.{name}", table)
        calibration = table.get("calibration")
        if isinstance(calibration, dict) and "rated" in calibration:
            calibration = dict(calibration)
            calibration["rated"] = _in_units(
                f"drive_channels.{name}.calibration.rated", calibration["rated"], units
            )
            table["calibration"] = calibration
    for name, table in _named_tables(data, "outputs").items():
        units = _units_of(f"outputs.{name}", table)
        if "range" in table:
            table["range"] = _in_units(f"outputs.{name}.range", table["range"], units)
        if "scale" in table:
            table["scale"] = _in_units(f"outputs.{name}.scale", table["scale"], f"({units})/V")
    _named_tables(data, "digital")
    _prepare_gains(data)
    safety = data.get("safety")
    if isinstance(safety, dict):
        safety = dict(safety)
        data["safety"] = safety
        limits = _named_tables(safety, "limits", prefix="safety.")
        all_units = {
            name: table.get("units")
            for name, table in {**channels, **drive_channels}.items()
            if isinstance(table, dict)
        }
        errors = safety.get("errors")
        if isinstance(errors, dict):
            errors = {
                key: dict(value) if isinstance(value, dict) else value
                for key, value in errors.items()
            }
            safety["errors"] = errors
            for key, unit in (
                ("force", "N"),
                ("displacement", "m"),
                ("motor_position", "rad"),
                ("motor_velocity", "rad/s"),
                ("load_cells", "N"),
            ):
                detector = errors.get(key)
                if isinstance(detector, dict) and "limit" in detector:
                    where = f"safety.errors.{key}.limit"
                    detector["limit"] = _in_units(where, detector["limit"], unit)
                    if not detector["limit"] > 0:
                        raise _KeyError(
                            where,
                            "must be above zero: the detector trips when its error stays"
                            " beyond it, and no error is below zero",
                        )
        for name, table in limits.items():
            channel = table.get("channel")
            if not isinstance(channel, str) or channel not in all_units:
                known = ", ".join(sorted(all_units))
                raise _KeyError(
                    f"safety.limits.{name}.channel",
                    f"names no channel ({channel!r}); expected one of: {known}",
                )
            for key in ("low", "high"):
                if key in table:
                    table[key] = _in_units(
                        f"safety.limits.{name}.{key}", table[key], str(all_units[channel])
                    )
    return data


_GAIN_UNITS = {
    "force": {"kp": "A/N", "ki": "A/(N*s)", "kd": "A*s/N", "kff": "A*s/N"},
    "displacement": {"kp": "A/m", "ki": "A/(m*s)", "kd": "A*s/m", "kff": "A*s/m"},
}


def _prepare_gains(data: dict[str, Any]) -> None:
    """Convert loop gains, whose units depend on the loop (force or displacement)."""
    control = data.get("control")
    if not isinstance(control, dict):
        return
    converted: dict[str, Any] = {}
    for cylinder, modes in control.items():
        if not isinstance(modes, dict):
            raise _KeyError(f"control.{cylinder}", "expected a table of loops")
        converted[cylinder] = {}
        for mode, gains in modes.items():
            units = _GAIN_UNITS.get(mode)
            if units is None or not isinstance(gains, dict):
                converted[cylinder][mode] = gains
                continue
            table = dict(gains)
            if mode == "displacement" and "motion_compensation" in table:
                raise _KeyError(
                    f"control.{cylinder}.displacement.motion_compensation",
                    "only a force loop compensates for the nut's motion (a displacement loop"
                    f" moves the piston itself); expected it in [control.{cylinder}.force]",
                )
            for key, unit in units.items():
                if key in table:
                    table[key] = _in_units(f"control.{cylinder}.{mode}.{key}", table[key], unit)
            converted[cylinder][mode] = table
    data["control"] = converted


def _named_tables(data: dict[str, Any], key: str, prefix: str = "") -> dict[str, dict[str, Any]]:
    """Copy the sub-tables of `data[key]` and give each its own name as `name`."""
    section = data.get(key)
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise _KeyError(f"{prefix}{key}", "expected a table of named entries")
    named: dict[str, dict[str, Any]] = {}
    for name, table in section.items():
        if not isinstance(table, dict):
            raise _KeyError(f"{prefix}{key}.{name}", "expected a table")
        if "name" in table:
            raise _KeyError(
                f"{prefix}{key}.{name}.name", "unknown key (the table name is the name)"
            )
        named[name] = {**table, "name": name}
    data[key] = named
    return named


def _units_of(path: str, table: dict[str, Any]) -> str:
    if "units" not in table:
        raise _KeyError(f"{path}.units", "missing key (expected the channel's unit, e.g. 'lbf')")
    units = table["units"]
    if not isinstance(units, str) or not units.strip():
        raise _KeyError(
            f"{path}.units", f"expected the channel's unit as text (e.g. 'lbf'), got {units!r}"
        )
    if not is_unit(units):
        raise _KeyError(f"{path}.units", f"{units!r} is not a unit pint knows")
    return units


def _in_units(path: str, value: Any, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, str):
        raise _KeyError(path, f"expected a quantity with its unit as text, got {value!r}")
    try:
        return parse_quantity(value, unit)
    except QuantityError as exc:
        raise _KeyError(path, str(exc)) from None


def _key_path(loc: tuple[int | str, ...], data: Any) -> str:
    """The TOML key path of a pydantic error location, without union tags.

    Pydantic puts the chosen member of a tagged union (the table's `kind`) into
    the location; the operator's file has no such key, so it is left out.
    """
    keys: list[str] = []
    table = data
    for part in loc:
        if isinstance(table, dict) and part not in table and table.get("kind") == part:
            continue
        keys.append(str(part))
        table = table.get(part) if isinstance(table, dict) else None
    return ".".join(keys)


def _format_validation_error(source: str, exc: ValidationError, data: dict[str, Any]) -> str:
    """One line for the first problem pydantic found (and a count of the others).

    An unknown key comes first: it is most often a misspelt one, which is then
    also reported missing; the missing key it resembles is named with it.
    """
    errors = sorted(exc.errors(), key=lambda error: error["type"] != "extra_forbidden")
    first = errors[0]
    location = _key_path(first["loc"], data)
    kind = first["type"]
    if kind == "extra_forbidden":
        message = "unknown key"
        missing_beside = [
            str(error["loc"][-1])
            for error in errors
            if error["type"] == "missing" and error["loc"][:-1] == first["loc"][:-1]
        ]
        close = difflib.get_close_matches(str(first["loc"][-1]), missing_beside, n=1)
        if close:
            message += f" (a misspelt {close[0]!r}? that key is missing)"
    elif kind == "missing":
        message = "missing key"
    elif kind == "union_tag_invalid":
        context = first.get("ctx", {})
        message = (
            f"unknown kind {context.get('tag')!r}; expected one of {context.get('expected_tags')}"
        )
    elif kind == "union_tag_not_found":
        message = "missing key 'kind'"
    else:
        message = first["msg"].removeprefix("Value error, ")
        if kind not in {"value_error", "assertion_error"} and "input" in first:
            message += f" (got {first['input']!r})"
    more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
    return f"{source}: {location}: {message}{more}"


# --- cross-checks that span sections ---------------------------------------------------


def whole_scans_rate_hz(scan_rate_hz: float, control_rate_hz: float) -> float:
    """The scan rate the runner asks the card for: a whole number of scans per control tick."""
    return max(1, round(scan_rate_hz / control_rate_hz)) * control_rate_hz


def scan_rate_problem(clock_hz: float, scan_rate_hz: float, scanned: int) -> str | None:
    """Why the DAS16/330's pacer cannot scan `scanned` inputs at this rate, or None."""
    try:
        scan_timing(clock_hz, scan_rate_hz, scanned)
    except ParameterError as exc:
        return str(exc).removeprefix(f"{exc.parameter}: ")
    return None


def _check_consistency(config: StandConfig, recorded: bool) -> None:
    """Checks across sections: references, shared inputs, ranges, rates, ratings."""
    problems = _consistency_problems(config, recorded)
    if problems:
        path, message = problems[0]
        more = f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""
        raise ConfigError(f"{config.source}: {path}: {message}{more}")


def _consistency_problems(config: StandConfig, recorded: bool) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []

    def add(path: str, message: str) -> None:
        problems.append((path, message))

    frame = config.frame
    if frame.static_design_rating_n < frame.transient_rating_n:
        add("frame.static_design_rating", "must be at least the transient rating")
    if frame.span_min_m > frame.span_max_m:
        add("frame.span_min", "must not exceed frame.span_max")
    for name, cylinder in config.cylinders.items():
        if cylinder.rod_m >= cylinder.bore_m:
            add(f"cylinders.{name}.rod", "must be smaller than the bore")
    codings = [cylinder.coding for cylinder in config.cylinders.values()]
    if len(set(codings)) != len(codings):
        add("cylinders", "two cylinders share one coding value")
    if config.motor.rated_current_a > config.motor.peak_current_a:
        add("motor.rated_current", "must not exceed motor.peak_current")
    if config.motor.rated_speed_rad_s > config.motor.max_speed_rad_s:
        add("motor.rated_speed", "must not exceed motor.max_speed")
    stiff = config.stiff_arm
    if stiff.inner_diameter_m >= stiff.outer_diameter_m:
        add("stiff_arm.inner_diameter", "must be smaller than the outer diameter")
    if stiff.cone_height_m / stiff.thickness_m >= math.sqrt(2):
        add(
            "stiff_arm.cone_height",
            f"is {stiff.cone_height_m / stiff.thickness_m:.3g} times the thickness; below"
            " √2 (1.414) a disc's force rises with its deflection all the way to flat, as a"
            " stack loaded under force control must",
        )
    pump = config.hydraulics.pump
    if pump.pressure_switch_pa >= pump.relief_pressure_pa:
        add("hydraulics.pump.pressure_switch", "must be below the relief pressure")
    if config.hydraulics.accumulator.precharge_pa >= pump.relief_pressure_pa:
        add("hydraulics.accumulator.precharge", "must be below the pump's relief pressure")
    _check_devices(config, add, with_files=not recorded)
    _check_channels(config, add)
    _check_outputs_and_digital(config, add)
    for gains_name in config.control:
        if gains_name not in config.cylinders:
            add(
                f"control.{gains_name}",
                f"names no cylinder; expected one of {list(config.cylinders)}",
            )
    for role, channel_name in config.feedback.model_dump().items():
        if channel_name not in config.channels:
            add(f"feedback.{role}", f"names no analog channel ({channel_name!r})")
            continue
        units, example = _FEEDBACK_UNITS[role]
        channel_units = config.channels[channel_name].units
        try:
            conversion_factor(channel_units, units)
        except Exception:
            add(
                f"feedback.{role}",
                f"names {channel_name!r}, which reads {channel_units!r}; the"
                f" {role.replace('_', ' ')} feedback must read {dimension_name(units)}"
                f" (such as {example})",
            )
    for name in config.cylinders:
        if name not in config.control:
            add(f"control.{name}", "missing: every cylinder needs force and displacement gains")
    if not recorded:
        _check_gains(config, add)
        _check_limits_usable(config, add)
        _check_sample_hold_scans(config, add)
    return problems


def _check_gains(config: StandConfig, add: Callable[[str, str], None]) -> None:
    """Gains that push the valve the right way, clamped to a current the valve takes."""
    rated_a = config.hydraulics.servo_valve.rated_current_a
    for cylinder, loops in config.control.items():
        for mode in ("force", "displacement"):
            gains: LoopGains = getattr(loops, mode)
            path = f"control.{cylinder}.{mode}"
            for key in ("kp", "ki", "kd", "kff"):
                if getattr(gains, key) < 0:
                    add(
                        f"{path}.{key}",
                        "is negative: the loop would drive the valve away from its command;"
                        " expected 0 or more",
                    )
            if isinstance(gains, ForceLoopGains):
                _check_motion_compensation(
                    gains.motion_compensation, f"{path}.motion_compensation", add
                )
            if gains.output_limit_a > rated_a * (1 + 1e-9):
                add(
                    f"{path}.output_limit",
                    f"{gains.output_limit_a * 1e3:.4g} mA is more than the servo valve's rated"
                    f" {rated_a * 1e3:.4g} mA: the loop would wind up asking for current the"
                    " valve does not take; expected at most the rated current",
                )


def _check_motion_compensation(share: float, path: str, add: Callable[[str, str], None]) -> None:
    """A share of the reckoned valve opening, from 0 (off) to all of it."""
    expected = f"expected 0 (off) to {MAX_MOTION_COMPENSATION:g} (all of it)"
    if not math.isfinite(share) or share < 0:
        add(
            path,
            f"is {share:g}: it is the share of the valve opening the nut's motion needs, and a"
            f" negative one would close the valve against the motion; {expected}",
        )
    elif share > MAX_MOTION_COMPENSATION:
        add(
            path,
            f"is {share:g}: it is the share of the valve opening the nut's motion needs, and"
            f" more than all of it would have the cylinder push the nut along; {expected}",
        )


def _check_limits_usable(config: StandConfig, add: Callable[[str, str], None]) -> None:
    """A limit needs a bound, and on an analog channel one inside what its input can read.

    One beyond the input range could only be crossed by a reading at the
    rail, which is a sensor fault and never a load (decision 0021): such a
    limit would never trip.
    """
    for name, limit in config.safety.limits.items():
        if limit.low is None and limit.high is None:
            add(
                f"safety.limits.{name}",
                "needs low, high or both: a limit with neither would watch nothing",
            )
        channel = config.channels.get(limit.channel)
        device = None if channel is None else config.devices.get(channel.device)
        if channel is None or not isinstance(device, Das16Device):
            continue
        relief = config.hydraulics.pump.relief_pressure_pa
        if channel.measures == "supply_pressure" and limit.high is not None:
            relief_in_units = relief * conversion_factor("Pa", channel.units)
            if limit.high <= relief_in_units and limit.action != "indicate":
                add(
                    f"safety.limits.{name}.high",
                    f"{limit.high:g} {channel.units} is not above the pump's relief pressure"
                    f" ({relief_in_units:g} {channel.units}): the supply stands at relief"
                    " whenever the pump is loaded, so every run would trip; expected a limit"
                    " above it",
                )
        volts = [bound / channel.ssh_gain for bound in device.input_range_v]
        offset_v, per_unit = channel.calibration.offset_v, channel.volts_per_unit
        lowest, highest = sorted((volt - offset_v) / per_unit for volt in volts)
        readable = f"{lowest:.6g} to {highest:.6g} {channel.units}"
        if limit.high is not None and limit.high >= highest:
            add(
                f"safety.limits.{name}.high",
                f"{limit.high:g} {channel.units} can never be crossed: {limit.channel} reads"
                f" {readable}; expected a limit inside that",
            )
        if limit.low is not None and limit.low <= lowest:
            add(
                f"safety.limits.{name}.low",
                f"{limit.low:g} {channel.units} can never be crossed: {limit.channel} reads"
                f" {readable}; expected a limit inside that",
            )


#: What each feedback role must measure: its SI unit, and a unit a channel might read.
_FEEDBACK_UNITS = {
    "force": ("N", "lbf"),
    "displacement": ("m", "in"),
    "bearing_load": ("N", "lbf"),
    "load_torque": ("N*m", "in*lbf"),
}


def eds_problems(config: StandConfig) -> list[str]:
    """Each drive EDS that the CANopen library cannot read as an object dictionary.

    The config itself checks only that the file exists; reading it takes the
    CANopen library, which only the commands that talk to the drive load.
    """
    import canopen  # noqa: PLC0415 (loads only for the commands that read the EDS)

    problems = []
    for name, device in config.devices.items():
        if isinstance(device, Cia402Device):
            path = config.eds_path(name)
            try:
                with _library_quiet("canopen"):
                    dictionary = canopen.import_od(str(path), device.node_id)
            except Exception as exc:
                problems.append(
                    f"devices.{name}.eds: {path} cannot be read as an EDS"
                    f" ({type(exc).__name__}: {exc})".replace("\n", " ")
                )
                continue
            missing = [
                f"0x{index:04X} {what}"
                for index, what in _CIA402_OBJECTS.items()
                if index not in dictionary
            ]
            if missing:
                problems.append(
                    f"devices.{name}.eds: {path} cannot be read as an EDS of a CiA 402 drive"
                    f" (it has no {', '.join(missing)})"
                )
    return problems


@contextmanager
def _library_quiet(logger_name: str) -> Iterator[None]:
    """A library's own warnings held back: what it found is reported in this program's words."""
    logger = logging.getLogger(logger_name)
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            yield
    finally:
        logger.setLevel(level)


#: Objects every CiA 402 drive's dictionary holds, which the driver and the twin use.
_CIA402_OBJECTS = {
    0x6040: "controlword",
    0x6041: "statusword",
    0x6060: "modes of operation",
    0x6064: "position actual value",
}


def _check_devices(config: StandConfig, add: Callable[[str, str], None], with_files: bool) -> None:
    addresses: dict[int, str] = {}
    for name, device in config.devices.items():
        allowed = _TRANSPORT_KINDS[device.kind]
        for backend in ("hardware", "sim"):
            kind = getattr(device.transport, backend).kind
            if kind not in allowed[backend]:
                add(
                    f"devices.{name}.transport.{backend}.kind",
                    f"a {device.kind} device is reached by {sorted(allowed[backend])},"
                    f" not {kind!r}",
                )
        if isinstance(device, Das16Device | Dda06Device):
            other = addresses.get(device.base_address)
            if other is not None:
                add(f"devices.{name}.base_address", f"same port address as devices.{other}")
            addresses[device.base_address] = name
        if isinstance(device, Cia402Device):
            eds = (config.base_dir / device.eds).resolve()
            if with_files and not eds.is_file():
                where = "" if Path(device.eds).is_absolute() else ", from the config's folder"
                add(f"devices.{name}.eds", f"no EDS file at {eds} ({device.eds!r}{where})")
            if device.controller_node_id == device.node_id:
                add(
                    f"devices.{name}.controller_node_id",
                    f"the controller needs a node ID of its own, not the drive's {device.node_id}",
                )
            _check_lost_master_timeout(config, name, device, add)
            _check_quick_stop(config, name, device, add)


def _check_quick_stop(
    config: StandConfig, name: str, device: Cia402Device, add: Callable[[str, str], None]
) -> None:
    """No faster than the motor's peak torque stops the rotor and the screw with nothing on it.

    Past that the drive runs at its torque limit whatever 0x6085 says, and
    the setting would promise a stop the motor cannot make.
    """
    wanted = device.quick_stop_deceleration_rad_s2
    if wanted is None:
        return
    gear = config.gear.ratio
    inertia_kg_m2 = config.motor.inertia_kg_m2 + config.screw.inertia_kg_m2 / gear**2
    peak_nm = config.motor.torque_constant_nm_per_a * config.motor.peak_current_a
    reachable = peak_nm / inertia_kg_m2
    if wanted > reachable:
        add(
            f"devices.{name}.quick_stop_deceleration",
            f"{wanted / (2 * math.pi):.5g} rev/s^2 is more than the motor's"
            f" {peak_nm:.4g} N*m peak gives the rotor and the screw"
            f" ({reachable / (2 * math.pi):.5g} rev/s^2 of the motor shaft)",
        )


def _check_lost_master_timeout(
    config: StandConfig, name: str, device: Cia402Device, add: Callable[[str, str], None]
) -> None:
    """By the driver's rule: 0 s, or whole ms from two CAN cycles up to 16 bits of ms."""
    problem = heartbeat_time_problem(
        device.lost_master_timeout_s, 1.0 / config.acquisition.can_cycle_rate_hz, "CAN cycles"
    )
    if problem is not None:
        add(f"devices.{name}.lost_master_timeout", problem)


def _check_sample_hold_scans(config: StandConfig, add: Callable[[str, str], None]) -> None:
    """A card behind a CIO-SSH16 must scan from input 0.

    The sample & hold lets go of its held inputs only when the card samples
    input 0 again (the card's own hold): a scan that starts above it reads
    values held since the scan before, not taken together.
    """
    for name, device in config.devices.items():
        if not isinstance(device, Das16Device) or device.sample_hold != "CIO-SSH16":
            continue
        inputs = [channel.input for channel in config.scan_channels(name)]
        if inputs and min(inputs) != 0:
            add(
                f"devices.{name}.sample_hold",
                f"the CIO-SSH16 holds its inputs until the card samples input 0, but the"
                f" channels on {name} start at input {min(inputs)}; expected a channel on"
                " input 0",
            )


def _check_channels(config: StandConfig, add: Callable[[str, str], None]) -> None:
    used_inputs: dict[tuple[str, int], str] = {}
    used_conditioner: dict[tuple[str, int], str] = {}
    for name, channel in config.channels.items():
        path = f"channels.{name}"
        device = config.devices.get(channel.device)
        if not isinstance(device, Das16Device):
            add(f"{path}.device", f"names no DAS16/330 card ({channel.device!r})")
            continue
        if channel.input >= device.inputs:
            add(
                f"{path}.input",
                f"input {channel.input} does not exist: the card has {device.inputs}"
                f" inputs in {device.mux} mode",
            )
        key = (channel.device, channel.input)
        if key in used_inputs:
            add(
                f"{path}.input",
                f"input {channel.input} is already used by channels.{used_inputs[key]}",
            )
        used_inputs[key] = name
        low_v, high_v = device.input_range_v
        low_v, high_v = low_v / channel.ssh_gain, high_v / channel.ssh_gain
        span_low, span_high = channel.output_span_v
        if span_low < low_v - 1e-9 or span_high > high_v + 1e-9:
            add(
                f"{path}.range",
                f"the sensor's output over its range ({span_low:.4g} V to {span_high:.4g} V)"
                f" exceeds the channel's input range ({low_v:.4g} V to {high_v:.4g} V)",
            )
        calibration = channel.calibration
        if isinstance(calibration, BridgeCalibration):
            computed = calibration.computed_shunt_output_v
            stated = calibration.expected_shunt_output_v
            if abs(stated - computed) > SHUNT_TOLERANCE * computed:
                add(
                    f"{path}.calibration.expected_shunt_output",
                    f"{stated:.4g} V disagrees with R/(2R+4Rs) x excitation x gain ="
                    f" {computed:.4g} V",
                )
        if channel.conditioner is not None:
            conditioner = config.devices.get(channel.conditioner)
            if not isinstance(conditioner, ConditionerDevice):
                add(f"{path}.conditioner", f"names no conditioner device ({channel.conditioner!r})")
            elif channel.conditioner_channel is None:
                add(
                    f"{path}.conditioner_channel",
                    "missing key (the channel's slot on the conditioner)",
                )
            elif channel.conditioner_channel >= conditioner.channels:
                add(
                    f"{path}.conditioner_channel",
                    f"{channel.conditioner}.{channel.conditioner_channel} does not exist"
                    f" (it has {conditioner.channels})",
                )
            else:
                slot = (channel.conditioner, channel.conditioner_channel)
                if slot in used_conditioner:
                    add(
                        f"{path}.conditioner_channel",
                        f"already used by channels.{used_conditioner[slot]}",
                    )
                used_conditioner[slot] = name
    asked_hz, control_hz = config.acquisition.scan_rate_hz, config.acquisition.control_rate_hz
    rate = whole_scans_rate_hz(asked_hz, control_hz)
    rounded = (
        ""
        if math.isclose(rate, asked_hz)
        else f"{asked_hz:g} Hz is scanned as {rate:g} Hz ({round(rate / control_hz)} scans per"
        f" {1e3 / control_hz:g} ms control tick), and "
    )
    for name, device in config.devices.items():
        if not isinstance(device, Das16Device):
            continue
        inputs = [channel.input for channel in config.channels.values() if channel.device == name]
        if not inputs:
            continue
        scanned = max(inputs) - min(inputs) + 1
        problem = scan_rate_problem(device.clock_hz, rate, scanned)
        if problem is not None:
            add("acquisition.scan_rate", f"{rounded}{problem} on devices.{name}")
    for name, drive_channel in config.drive_channels.items():
        if not is_unit(drive_channel.units):
            add(f"drive_channels.{name}.units", f"{drive_channel.units!r} is not a unit")
    objects = [channel.object for channel in config.drive_channels.values()]
    if len(set(objects)) != len(objects):
        add("drive_channels", "two drive channels read the same object")


#: The lines the safety chain and the interlocks need, with the direction each must have.
_SAFETY_LINES = {
    "pump_run": "out",
    "unload_valve": "out",
    "beacon": "out",
    "estop_chain": "in",
    "fence_gate": "in",
    "pressure_switch": "in",
    "cylinder_code": "in",
}


def _check_port_directions(config: StandConfig, add: Callable[[str, str], None]) -> None:
    """An 8255 port is all inputs or all outputs; port C in two halves of four bits."""
    directions: dict[tuple[str, str, int], tuple[str, str]] = {}
    for name, line in config.digital.items():
        for bit in range(line.bit, min(8, line.bit + line.width)):
            group = (line.device, line.port, bit // 4 if line.port == "C" else 0)
            earlier = directions.setdefault(group, (line.direction, name))
            if earlier[0] != line.direction:
                where = f"port {line.port}" + (" bits 4-7" if group[2] else "") * (line.port == "C")
                add(
                    f"digital.{name}.direction",
                    f"{line.direction!r} on {where}, where digital.{earlier[1]} is"
                    f" {earlier[0]!r}: an 8255 port (port C, each half) is all in or all out",
                )
                break


def _check_outputs_and_digital(config: StandConfig, add: Callable[[str, str], None]) -> None:
    used_outputs: dict[tuple[str, int], str] = {}
    for name, output in config.outputs.items():
        path = f"outputs.{name}"
        device = config.devices.get(output.device)
        if not isinstance(device, Dda06Device):
            add(f"{path}.device", f"names no D/A board ({output.device!r})")
            continue
        if output.channel >= DDA06_CHANNELS:
            add(f"{path}.channel", f"the board has D/A channels 0-{DDA06_CHANNELS - 1}")
        key = (output.device, output.channel)
        if key in used_outputs:
            add(f"{path}.channel", f"already used by outputs.{used_outputs[key]}")
        used_outputs[key] = name
        volts = output.range / output.scale
        if volts > max(abs(v) for v in device.output_range_v) + 1e-9:
            add(f"{path}.range", f"needs {volts:.4g} V, beyond the board's output range")
    used_bits: dict[tuple[str, str, int], str] = {}
    for name, line in config.digital.items():
        path = f"digital.{name}"
        if not isinstance(config.devices.get(line.device), Dda06Device):
            add(f"{path}.device", f"names no D/A + DIO board ({line.device!r})")
            continue
        if line.bit + line.width > 8:
            add(f"{path}.width", "the bits run past the end of the 8-bit port")
        for bit in range(line.bit, min(8, line.bit + line.width)):
            bit_key = (line.device, line.port, bit)
            if bit_key in used_bits:
                add(
                    f"{path}.bit",
                    f"port {line.port} bit {bit} is already used by digital.{used_bits[bit_key]}",
                )
            used_bits[bit_key] = name
    for missing in sorted(set(_SAFETY_LINES) - set(config.digital)):
        add(f"digital.{missing}", "missing: the safety chain needs this line")
    for name, direction in _SAFETY_LINES.items():
        needed = config.digital.get(name)
        if needed is not None and needed.direction != direction:
            add(
                f"digital.{name}.direction",
                f"expected {direction!r}: the runner {'reads' if direction == 'in' else 'sets'}"
                " this line",
            )
    watchdog = config.digital.get(CONTROLLER_OK_LINE)
    if watchdog is not None:
        if watchdog.direction != "out" or watchdog.width != 1:
            add(
                f"digital.{CONTROLLER_OK_LINE}",
                "expected one output bit that pulses the relay, got direction"
                f" {watchdog.direction!r}, width {watchdog.width}",
            )
        shortest_s = 2.0 / config.acquisition.control_rate_hz
        if config.safety.controller_watchdog_timeout_s < shortest_s:
            add(
                "safety.controller_watchdog_timeout",
                f"expected at least two control ticks ({shortest_s * 1e3:g} ms): the line"
                " changes once a tick at most",
            )
    _check_port_directions(config, add)
    coding = config.digital.get("cylinder_code")
    if coding is not None:
        largest = max(cylinder.coding for cylinder in config.cylinders.values())
        if largest >= 2**coding.width:
            add("digital.cylinder_code.width", f"too narrow for cylinder coding {largest}")
    if "valve_command" not in config.outputs:
        add("outputs.valve_command", "missing: the servo valve needs a D/A channel")
