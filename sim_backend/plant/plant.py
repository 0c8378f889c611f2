"""The physics plant of the simulated stand: inputs, set-up, sensors, faults and truth."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_backend.plant import kernel as k
from sim_backend.plant.motor import (
    drive_command_array,
    drive_parameter_array,
    drive_state_from,
)
from sim_backend.plant.parameters import (
    ARTICLES,
    MEASURE_SI_UNITS,
    STABLE_RATE_STEP,
    CylinderParameters,
    PlantParameters,
)
from sim_backend.ports import DriveCommand, DriveState

#: Plant-level faults of DESIGN section 8 and the arguments each takes.
FAULT_ARGUMENTS: dict[str, tuple[str, ...]] = {
    "sensor-open": ("sensor",),
    "sensor-stuck": ("sensor",),
    "sensor-noise": ("sensor", "factor"),
    "valve-stuck": ("position",),
    "pressure-loss": (),
    "screw-jam": (),
    "bearing-wear": ("factor",),
    "flux-weakening": ("fraction",),
}
_REQUIRED_ARGUMENTS: dict[str, tuple[str, ...]] = {
    "sensor-open": ("sensor",),
    "sensor-stuck": ("sensor",),
    "sensor-noise": ("sensor", "factor"),
    "bearing-wear": ("factor",),
    "flux-weakening": ("fraction",),
}
_PSI = 6894.757293168361
#: Sample rows of noise drawn from the generator at a time.
_NOISE_BATCH = 4096


@dataclass(frozen=True)
class EnergyAccount:
    """Energy that crossed the plant's boundaries, was dissipated, and is stored now, J.

    Two boundaries balance: the pump's outlet (`pump_work_j`), against every
    dissipation and every store; and the servo valve's P and T ports
    (`valve_work_j`), against the actuator-side ones (`ACTUATOR_*`). Electrical
    work into the motor enters both.
    """

    pump_work_j: float
    valve_work_j: float
    electrical_work_j: float
    dissipated_j: dict[str, float] = field(default_factory=dict)
    stored_j: dict[str, float] = field(default_factory=dict)

    ACTUATOR_DISSIPATION = (
        "valve",
        "leakage",
        "linear_friction",
        "screw_friction",
        "damping",
        "disk_friction",
        "motor",
    )
    ACTUATOR_STORES = ("chamber_oil", "kinetic", "elastic", "magnetic")

    def residual_j(self, start: EnergyAccount, boundary: str = "pump") -> float:
        """Work in minus (dissipated + stored change) since `start`; ideally zero."""
        if boundary == "pump":
            work = self.pump_work_j - start.pump_work_j
            lost = sum(self.dissipated_j.values()) - sum(start.dissipated_j.values())
            stored = sum(self.stored_j.values()) - sum(start.stored_j.values())
        elif boundary == "valve":
            work = self.valve_work_j - start.valve_work_j
            lost = sum(
                self.dissipated_j[key] - start.dissipated_j[key]
                for key in self.ACTUATOR_DISSIPATION
            )
            stored = sum(self.stored_j[key] - start.stored_j[key] for key in self.ACTUATOR_STORES)
        else:
            raise ValueError(f"boundary is 'pump' or 'valve', not {boundary!r}")
        return work + self.electrical_work_j - start.electrical_work_j - lost - stored

    def work_in_j(self, start: EnergyAccount, boundary: str = "pump") -> float:
        """Work that entered across `boundary` (plus electrical) since `start`."""
        hydraulic = (
            self.pump_work_j - start.pump_work_j
            if boundary == "pump"
            else self.valve_work_j - start.valve_work_j
        )
        return hydraulic + self.electrical_work_j - start.electrical_work_j


@dataclass
class _ScheduledFault:
    time_s: float
    order: int
    kind: str
    arguments: dict[str, Any]

    def __lt__(self, other: _ScheduledFault) -> bool:
        return (self.time_s, self.order) < (other.time_s, other.order)


class Plant:
    """The stand's physics, advanced by the world and read through its sensors.

    Construct from `PlantParameters` and a seed; the seed fixes every noise
    source. The stand starts at rest: pump off, valve at null, drive disabled,
    the first cylinder of the parameters fitted, the roller screw in the load
    train, no side load.
    """

    def __init__(self, params: PlantParameters, seed: int = 0) -> None:
        _check_step(params)
        self.params = params
        self._rng = np.random.Generator(np.random.PCG64(seed))
        n_sensors = len(params.sensors)
        self._buffer = np.zeros(k.OFFSET_SY + 2 * n_sensors)
        self._x = self._buffer[: k.N_STATE]
        self._p = self._buffer[k.OFFSET_P : k.OFFSET_DP]
        self._p[:] = _pack(params)
        self._dp = self._buffer[k.OFFSET_DP : k.OFFSET_DS]
        self._dp[:] = drive_parameter_array(params.drive)
        self._ds = self._buffer[k.OFFSET_DS : k.OFFSET_WORK]
        self._sy = self._buffer[k.OFFSET_SY : k.OFFSET_SY + n_sensors]
        self._sensor_index = {sensor.name: j for j, sensor in enumerate(params.sensors)}
        self._sp = _sensor_table(params)
        self._zero_adjust_v = np.zeros(n_sensors)
        self._noise_factor = np.ones(n_sensors)
        self._empty = np.zeros((1, n_sensors))
        self._noise = np.zeros((0, n_sensors))
        self._noise_next = 0
        self._max_step_s = params.max_step_s
        self._faults: list[_ScheduledFault] = []
        self._fault_order = 0
        self.active_faults: dict[str, dict[str, Any]] = {}
        self.time_s = 0.0
        self._cylinder = params.cylinders[0]
        self._cylinder_fitted = True
        self._shaft_coupling = (float(self._p[k.P_K_SHAFT]), float(self._p[k.P_C_SHAFT]))
        self.motor_coupled = True
        self._article = "screw"
        self._side_load_compression_m = 0.0
        self.fit_cylinder(params.cylinders[0].name)
        self.set_article("screw")
        self._refresh_sensors()

    # --- sensors ---------------------------------------------------------------------------

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The analog sensors, in the order of the parameters (one column each)."""
        return tuple(sensor.name for sensor in self.params.sensors)

    def advance_sampled(
        self, n_samples: int, sample_period_s: float, first_s: float | None = None
    ) -> np.ndarray:
        """The sensor volts at t + first + k T, k = 0..n-1, ending there; shape (n, sensors).

        `first_s` is the time to the first sample, one period unless given.
        """
        first = sample_period_s if first_s is None else first_s
        if n_samples < 0 or not sample_period_s > 0 or not first >= 0:
            raise ValueError("need n_samples >= 0, a positive period and first_s >= 0")
        out = np.empty((n_samples, self._sy.shape[0]))
        if n_samples == 0:
            return out
        noise = self._take_noise(n_samples)
        start = self.time_s
        end = start + first + (n_samples - 1) * sample_period_s
        # a fault on a sample's instant (to a millionth of a period) is seen by that sample
        tolerance_s = 1e-6 * sample_period_s
        if not self._faults or self._faults[0].time_s > end + tolerance_s:
            k.run_plant(
                self._buffer,
                self._sp,
                noise,
                out,
                first,
                n_samples,
                sample_period_s,
                self._max_step_s,
            )
            self.time_s = end
            return out
        # sample k (from 1) falls at origin + k T
        origin = start + first - sample_period_s
        done = 0
        now = start
        while done < n_samples:
            fault_time = self._next_fault_time(end + tolerance_s)
            if fault_time is None:
                self._run(
                    origin + (done + 1) * sample_period_s - now,
                    n_samples - done,
                    sample_period_s,
                    noise[done:],
                    out[done:],
                )
                break
            first_after = max(done + 1, math.ceil((fault_time - origin) / sample_period_s - 1e-6))
            before = first_after - 1 - done
            if before > 0:
                self._run(
                    origin + (done + 1) * sample_period_s - now,
                    before,
                    sample_period_s,
                    noise[done:],
                    out[done:],
                )
                done += before
                now = origin + done * sample_period_s
            if fault_time > now:
                self._run(fault_time - now, 0, sample_period_s, self._empty, self._empty)
                now = fault_time
            self.time_s = now
            self._apply_due_faults(now)
        self.time_s = end
        return out

    def advance(self, duration_s: float) -> None:
        """Advance `duration_s` without sampling (the sensors' filters still run)."""
        if duration_s < 0:
            raise ValueError("cannot advance a negative duration")
        end = self.time_s + duration_s
        while True:
            fault_time = self._next_fault_time(end)
            if fault_time is None:
                break
            if fault_time > self.time_s:
                self._run(fault_time - self.time_s, 0, 1.0, self._empty, self._empty)
                self.time_s = fault_time
            self._apply_due_faults(fault_time)
        if end > self.time_s:
            self._run(end - self.time_s, 0, 1.0, self._empty, self._empty)
        self.time_s = end

    def _run(
        self, first_s: float, n_samples: int, period_s: float, noise: np.ndarray, out: np.ndarray
    ) -> None:
        k.run_plant(
            self._buffer, self._sp, noise, out, first_s, n_samples, period_s, self._max_step_s
        )

    def _take_noise(self, n_samples: int) -> np.ndarray:
        """The next `n_samples` rows of standard normals, drawn from the seeded generator in
        large batches; row k always belongs to sample k, however the calls are chunked."""
        if self._noise_next + n_samples > self._noise.shape[0]:
            rows = max(_NOISE_BATCH, n_samples)
            fresh = self._rng.standard_normal((rows, self._sy.shape[0]))
            self._noise = np.concatenate([self._noise[self._noise_next :], fresh])
            self._noise_next = 0
        block = self._noise[self._noise_next : self._noise_next + n_samples]
        self._noise_next += n_samples
        return block

    def set_shunt(self, sensor: str, engaged: bool) -> None:
        """Engage or release the shunt-calibration resistor across one arm of a bridge."""
        j = self._sensor(sensor)
        shunt = self.params.sensors[j].shunt_output_v
        if shunt is None:
            raise ValueError(f"sensor {sensor!r} is not a bridge; it has no shunt calibration")
        self._sp[j, k.SP_SHUNT_V] = shunt if engaged else 0.0

    def auto_zero(self, sensor: str) -> float:
        """Null the conditioner's output at the present load; returns the volts removed."""
        j = self._sensor(sensor)
        if not self.bridge_ok(sensor) or self._sp[j, k.SP_STUCK]:
            return 0.0
        present = self._clean_volts(j) - self._sp[j, k.SP_SHUNT_V]
        self._zero_adjust_v[j] -= present
        self._sp[j, k.SP_OFFSET_V] = self.params.sensors[j].offset_v + self._zero_adjust_v[j]
        return present

    def bridge_ok(self, sensor: str) -> bool:
        """False when the sensor's bridge (or its wiring) is open."""
        return not self._sp[self._sensor(sensor), k.SP_OPEN]

    def _clean_volts(self, j: int) -> float:
        """The noise-free conditioner output of sensor `j` now, V."""
        row = self._sp[j]
        volts = (
            self._sy[j] * row[k.SP_UNITS_PER_SI] * row[k.SP_VOLTS_PER_UNIT]
            + row[k.SP_OFFSET_V]
            + row[k.SP_SHUNT_V]
        )
        return min(max(volts, -row[k.SP_RAIL_V]), row[k.SP_RAIL_V])

    def _sensor(self, name: str) -> int:
        try:
            return self._sensor_index[name]
        except KeyError:
            raise ValueError(
                f"no sensor {name!r}; the plant has {', '.join(self.sensor_names)}"
            ) from None

    def _refresh_sensors(self) -> None:
        """Settle every sensor filter on the present state (after a set-up change)."""
        measured = k.measure(self._x, self._p)
        for j in range(len(self.params.sensors)):
            self._sy[j] = measured[int(self._sp[j, k.SP_MEASURE])]

    # --- inputs ----------------------------------------------------------------------------

    def set_valve_current(self, current_a: float) -> None:
        """Servo-valve coil current from the amplifier, A."""
        self._p[k.P_VALVE_CURRENT] = float(current_a)

    def set_pump(self, running: bool, loaded: bool) -> None:
        """Pump motor on or off; unload valve energised (loaded) or venting the line to tank."""
        self._p[k.P_PUMP_RUNNING] = 1.0 if running else 0.0
        self._p[k.P_PUMP_LOADED] = 1.0 if loaded else 0.0

    def command_drive(self, command: DriveCommand) -> None:
        """Hand the drive firmware a new set-point (mode, target, limits)."""
        drive_command_array(self._dp, command)

    def drive_state(self) -> DriveState:
        """What the drive measures: encoder angle and speed (motor-shaft view), current, torque."""
        ratio = self._p[k.P_GEAR_RATIO]
        return drive_state_from(
            self.time_s,
            ratio * self._x[k.S_TS],
            ratio * self._x[k.S_WS],
            self._x[k.S_IA],
            self._dp,
            self._ds,
        )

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

    @property
    def supply_pressure_pa(self) -> float:
        """Supply pressure at the valve's P port (what the DIO pressure switch reads), Pa."""
        return float(self._x[k.S_PS])

    # --- set-up ----------------------------------------------------------------------------

    def fit_cylinder(self, name: str | None) -> None:
        """Mount cylinder `name`: piston at mid-stroke against the carriage, chambers drained.

        None unbolts the rod from the carriage (the cylinder stays plumbed, pushing
        nothing), for runs of the screw and motor alone.
        """
        if name is None:
            self._cylinder_fitted = False
            self._p[k.P_K_ROD] = 0.0
            self._p[k.P_C_ROD] = 0.0
            self._refresh_sensors()
            return
        cylinder = self.params.cylinder(name)
        self._cylinder = cylinder
        self._cylinder_fitted = True
        _pack_cylinder(self._p, cylinder, self.params)
        x = self._x
        self._p[k.P_MOUNT] = x[k.S_XC]
        x[k.S_XP] = x[k.S_XC]
        x[k.S_VP] = x[k.S_VC]
        x[k.S_PA] = x[k.S_PT]
        x[k.S_PB] = x[k.S_PT]
        x[k.S_ZP] = 0.0
        self._refresh_sensors()

    @property
    def fitted_cylinder(self) -> str | None:
        """Name of the cylinder now mounted, None when the rod is unbolted."""
        return self._cylinder.name if self._cylinder_fitted else None

    @property
    def fitted_cylinder_coding(self) -> int:
        """The value the fitted cylinder's coding plug presents on the DIO board (0: none)."""
        return self._cylinder.coding if self._cylinder_fitted else 0

    def set_article(self, article: str) -> None:
        """Put the roller screw ("screw"), the disk-spring stack ("stiff_arm") or nothing
        ("none") between the carriage and the thrust bearing, unstressed where it is now."""
        if article not in ARTICLES:
            raise ValueError(f"article is one of {', '.join(ARTICLES)}; got {article!r}")
        x = self._x
        self._article = article
        code = ARTICLES.index(article)
        self._p[k.P_ARTICLE] = float(code)
        gap = x[k.S_XC] - x[k.S_XB]
        if code == k.ARTICLE_SCREW:
            self._p[k.P_NUT_OFFSET] = gap - self._p[k.P_LEAD_RAD] * x[k.S_TS]
        elif code == k.ARTICLE_STIFF_ARM:
            self._p[k.P_STACK_MOUNT] = gap
            x[k.S_ZD] = 0.0
        self._refresh_sensors()

    def set_motor_coupling(self, engaged: bool) -> None:
        """Make up or remove the coupling between the motor and the screw shaft.

        Uncoupled, the motor turns alone and the in-line torque sensor reads
        nothing; the drive's position loop still closes on the screw's encoder,
        so run it disabled or in torque or velocity mode. Made up again, the
        coupling takes the shafts as they are, untwisted.
        """
        p, x = self._p, self._x
        if engaged:
            p[k.P_K_SHAFT], p[k.P_C_SHAFT] = self._shaft_coupling
            p[k.P_SHAFT_OFFSET] = x[k.S_TM] / p[k.P_GEAR_RATIO] - x[k.S_TS]
        else:
            p[k.P_K_SHAFT] = 0.0
            p[k.P_C_SHAFT] = 0.0
        self.motor_coupled = engaged
        self._refresh_sensors()

    @property
    def article(self) -> str:
        """What sits in the load train now."""
        return self._article

    def set_side_load_compression(self, compression_m: float) -> None:
        """Turn the loader's threaded rod so its spring is compressed `compression_m`."""
        loader = self.params.transverse
        if not 0 <= compression_m <= loader.max_compression_m:
            raise ValueError(
                f"the side-load spring compresses 0 to {loader.max_compression_m:.4g} m"
                f" before it binds; got {compression_m:.4g} m"
            )
        self._side_load_compression_m = compression_m
        ratio = loader.spring_rate_n_per_m / loader.screw_lateral_stiffness_n_per_m
        self._p[k.P_SIDE_LOAD] = loader.spring_rate_n_per_m * compression_m / (1 + ratio)
        self._refresh_sensors()

    def set_side_load(self, load_n: float) -> None:
        """Turn the threaded rod until the side-load cell reads `load_n` (the spring yields
        against the screw's lateral stiffness, so the rod compresses it a little more)."""
        loader = self.params.transverse
        compliance = 1 / loader.spring_rate_n_per_m + 1 / loader.screw_lateral_stiffness_n_per_m
        self.set_side_load_compression(load_n * compliance)

    # --- faults ----------------------------------------------------------------------------

    def schedule_fault(self, time_s: float, kind: str, **arguments: Any) -> None:
        """Inject fault `kind` when simulated time reaches `time_s` (see FAULT_ARGUMENTS)."""
        self._check_fault(kind, arguments)
        if time_s <= self.time_s:
            self.inject(kind, **arguments)
            return
        self._fault_order += 1
        bisect.insort(self._faults, _ScheduledFault(time_s, self._fault_order, kind, arguments))

    def inject(self, kind: str, **arguments: Any) -> None:
        """Inject fault `kind` now."""
        self._check_fault(kind, arguments)
        p, x = self._p, self._x
        if kind.startswith("sensor-"):
            j = self._sensor(arguments["sensor"])
            if kind == "sensor-open":
                self._sp[j, k.SP_OPEN] = 1.0
            elif kind == "sensor-stuck":
                self._sp[j, k.SP_STUCK_V] = self._clean_volts(j)
                self._sp[j, k.SP_STUCK] = 1.0
            else:
                self._noise_factor[j] = float(arguments["factor"])
                self._sp[j, k.SP_NOISE_V] = self._noise_volts(j)
        elif kind == "valve-stuck":
            position = arguments.get("position")
            p[k.P_VALVE_STUCK] = 1.0
            if position is not None:
                x[k.S_XV] = float(position)
            x[k.S_VV] = 0.0
        elif kind == "pressure-loss":
            p[k.P_PRESSURE_LOSS] = 1.0
        elif kind == "screw-jam":
            p[k.P_JAMMED] = 1.0
            p[k.P_JAM_ANGLE] = x[k.S_TS]
        elif kind == "bearing-wear":
            p[k.P_WEAR_FACTOR] = float(arguments["factor"])
        else:
            p[k.P_FLUX_FRACTION] = float(arguments["fraction"])
        key = f"{kind}:{arguments['sensor']}" if "sensor" in arguments else kind
        self.active_faults[key] = {"kind": kind, "time_s": self.time_s, **arguments}

    def clear_fault(self, kind: str, sensor: str | None = None) -> None:
        """Repair fault `kind` (on `sensor` for sensor faults)."""
        p = self._p
        if kind not in FAULT_ARGUMENTS:
            raise ValueError(f"unknown plant fault {kind!r}")
        if kind.startswith("sensor-"):
            if sensor is None:
                raise ValueError(f"{kind} needs the sensor it applies to")
            j = self._sensor(sensor)
            if kind == "sensor-open":
                self._sp[j, k.SP_OPEN] = 0.0
            elif kind == "sensor-stuck":
                self._sp[j, k.SP_STUCK] = 0.0
            else:
                self._noise_factor[j] = 1.0
                self._sp[j, k.SP_NOISE_V] = self._noise_volts(j)
        elif kind == "valve-stuck":
            p[k.P_VALVE_STUCK] = 0.0
        elif kind == "pressure-loss":
            p[k.P_PRESSURE_LOSS] = 0.0
        elif kind == "screw-jam":
            p[k.P_JAMMED] = 0.0
        elif kind == "bearing-wear":
            p[k.P_WEAR_FACTOR] = 1.0
        else:
            p[k.P_FLUX_FRACTION] = 1.0
        self.active_faults.pop(f"{kind}:{sensor}" if sensor else kind, None)

    def _noise_volts(self, j: int) -> float:
        sensor = self.params.sensors[j]
        return sensor.noise_units * sensor.volts_per_unit * self._noise_factor[j]

    def _check_fault(self, kind: str, arguments: dict[str, Any]) -> None:
        allowed = FAULT_ARGUMENTS.get(kind)
        if allowed is None:
            raise ValueError(
                f"unknown plant fault {kind!r}; the plant knows {', '.join(FAULT_ARGUMENTS)}"
            )
        unknown = set(arguments) - set(allowed)
        given = {name for name, value in arguments.items() if value is not None}
        missing = set(_REQUIRED_ARGUMENTS.get(kind, ())) - given
        if unknown or missing:
            raise ValueError(
                f"fault {kind} takes {', '.join(allowed) or 'no arguments'}"
                f"{'; missing ' + ', '.join(sorted(missing)) if missing else ''}"
                f"{'; unknown ' + ', '.join(sorted(unknown)) if unknown else ''}"
            )
        if "sensor" in arguments:
            self._sensor(arguments["sensor"])

    def _next_fault_time(self, until_s: float) -> float | None:
        if self._faults and self._faults[0].time_s <= until_s:
            return self._faults[0].time_s
        return None

    def _apply_due_faults(self, now_s: float) -> None:
        while self._faults and self._faults[0].time_s <= now_s:
            fault = self._faults.pop(0)
            self.inject(fault.kind, **fault.arguments)

    # --- truth and energy ------------------------------------------------------------------

    def truth(self) -> dict[str, float]:
        """Every physical signal now, SI (see docs/plant.md for the list)."""
        x, p = self._x, self._p
        m = k.measure(x, p)
        bearing = float(m[k.M_BEARING_FORCE])
        preload = self.params.screw.locknut_preload_n
        # the locknut preloads the spherical and tapered bearings against each other
        spherical = bearing if bearing >= 2 * preload else max(0.0, preload + bearing / 2)
        values = {
            "time_s": self.time_s,
            "supply_pressure_pa": x[k.S_PS],
            "return_pressure_pa": x[k.S_PT],
            "cap_pressure_pa": x[k.S_PA],
            "rod_pressure_pa": x[k.S_PB],
            "spool_position": x[k.S_XV],
            "pump_run_up": x[k.S_QP],
            "piston_stroke_position_m": x[k.S_XP] - p[k.P_MOUNT],
            "piston_velocity_m_s": x[k.S_VP],
            "nut_position_m": x[k.S_XC],
            "nut_velocity_m_s": x[k.S_VC],
            "bearing_node_position_m": x[k.S_XB],
            "bearing_node_velocity_m_s": x[k.S_VB],
            "screw_angle_rad": x[k.S_TS],
            "screw_speed_rad_s": x[k.S_WS],
            "motor_angle_rad": x[k.S_TM],
            "motor_speed_rad_s": x[k.S_WM],
            "armature_current_a": x[k.S_IA],
            "armature_voltage_v": p[k.P_VOLTAGE] * p[k.P_DRIVE_ON],
            "motor_torque_nm": m[k.X_MOTOR_TORQUE],
            "rod_force_n": m[k.M_ROD_FORCE],
            "bearing_force_n": bearing,
            "spherical_bearing_axial_load_n": spherical,
            "article_force_n": m[k.X_ARTICLE_FORCE],
            "stack_deflection_m": m[k.X_STACK_DEFLECTION],
            "shaft_torque_nm": m[k.M_SHAFT_TORQUE],
            "screw_load_torque_nm": m[k.X_LOAD_TORQUE],
            "screw_friction_torque_nm": m[k.X_FRICTION_TORQUE],
            "screw_lock_torque_nm": m[k.X_LOCK_TORQUE],
            "nut_torque_nm": m[k.X_NUT_TORQUE],
            "torque_arm_force_n": m[k.M_TORQUE_ARM_1],
            "seal_friction_n": m[k.X_SEAL_FRICTION],
            "carriage_friction_n": m[k.X_CARRIAGE_FRICTION],
            "end_stop_force_n": m[k.X_STOP_FORCE],
            "side_load_n": m[k.M_SIDE_LOAD],
            "side_load_compression_m": self._side_load_compression_m,
            "transverse_deflection_m": m[k.M_TRANSVERSE],
            "nut_play_m": x[k.S_PLAY],
            "valve_current_a": p[k.P_VALVE_CURRENT],
            "valve_supply_flow_m3_s": m[k.X_Q_PA] + m[k.X_Q_PB],
            "valve_return_flow_m3_s": m[k.X_Q_AT] + m[k.X_Q_BT],
            "cap_flow_m3_s": m[k.X_Q_PA] - m[k.X_Q_AT],
            "rod_flow_m3_s": m[k.X_Q_PB] - m[k.X_Q_BT],
            "pump_flow_m3_s": m[k.X_Q_PUMP],
            "relief_flow_m3_s": m[k.X_Q_RELIEF],
            "vent_flow_m3_s": m[k.X_Q_VENT],
            "leakage_flow_m3_s": m[k.X_Q_LEAKAGE],
            "friction_factor": p[k.P_WEAR_FACTOR],
            "flux_fraction": p[k.P_FLUX_FRACTION],
        }
        return {name: float(value) for name, value in values.items()}

    def energy(self) -> EnergyAccount:
        """The energy account now (integrals since the plant was built, and present stores)."""
        x, p = self._x, self._p
        dissipated = {
            "supply": x[k.S_D_SUPPLY],
            "valve": x[k.S_D_VALVE],
            "leakage": x[k.S_D_LEAKAGE],
            "linear_friction": x[k.S_D_LINEAR_FRICTION],
            "screw_friction": x[k.S_D_SCREW_FRICTION],
            "damping": x[k.S_D_DAMPING],
            "disk_friction": x[k.S_D_DISK_FRICTION],
            "motor": x[k.S_D_MOTOR],
        }
        return EnergyAccount(
            pump_work_j=float(x[k.S_E_PUMP]),
            valve_work_j=float(x[k.S_E_VALVE]),
            electrical_work_j=float(x[k.S_E_ELECTRIC]),
            dissipated_j={name: float(value) for name, value in dissipated.items()},
            stored_j=_stored_energy(x, p),
        )


def _check_step(params: PlantParameters) -> None:
    """Refuse a step the explicit integrator could not keep stable for these parameters."""
    step = params.max_step_s
    for cause, rate in params.fastest_rates_per_s().items():
        if rate * step > STABLE_RATE_STEP:
            raise ValueError(
                f"max_step_s = {step:.3g} s is too long for the {cause}"
                f" ({rate:.4g} /s); use at most {STABLE_RATE_STEP / rate:.3g} s"
            )


def _stored_energy(x: np.ndarray, p: np.ndarray) -> dict[str, float]:
    """Energy held in oil, gas, masses, springs and the armature inductance, J."""
    beta = p[k.P_BETA]
    stroke_pos = x[k.S_XP] - p[k.P_MOUNT]
    half = 0.5 * p[k.P_STROKE]
    vol_a = p[k.P_V_DEAD] + p[k.P_AREA_CAP] * (half + stroke_pos)
    vol_b = p[k.P_V_DEAD] + p[k.P_AREA_ROD] * (half - stroke_pos)
    chambers = (x[k.S_PA] ** 2 * vol_a + x[k.S_PB] ** 2 * vol_b) / (2 * beta)
    lines = (x[k.S_PS] ** 2 * p[k.P_V_SUPPLY] + x[k.S_PT] ** 2 * p[k.P_V_RETURN]) / (2 * beta)
    kinetic = 0.5 * (
        p[k.P_M_PISTON] * x[k.S_VP] ** 2
        + p[k.P_M_CARRIAGE] * x[k.S_VC] ** 2
        + p[k.P_M_BEARING] * x[k.S_VB] ** 2
        + p[k.P_J_SCREW] * x[k.S_WS] ** 2
        + p[k.P_J_MOTOR] * x[k.S_WM] ** 2
    )
    elastic = 0.5 * (
        p[k.P_K_ROD] * (x[k.S_XP] - x[k.S_XC]) ** 2
        + p[k.P_K_FRAME] * x[k.S_XB] ** 2
        + p[k.P_K_SHAFT] * (x[k.S_TM] / p[k.P_GEAR_RATIO] - x[k.S_TS] - p[k.P_SHAFT_OFFSET]) ** 2
    )
    for beyond in (stroke_pos - half, -half - stroke_pos):
        if beyond > 0:
            elastic += 0.5 * p[k.P_STOP_K] * beyond**2
    article = int(p[k.P_ARTICLE])
    if article == k.ARTICLE_SCREW:
        stretch = x[k.S_XC] - x[k.S_XB] - p[k.P_LEAD_RAD] * x[k.S_TS] - p[k.P_NUT_OFFSET]
        elastic += 0.5 * p[k.P_K_SCREW] * stretch**2
    elif article == k.ARTICLE_STIFF_ARM:
        squeeze = x[k.S_XC] - x[k.S_XB] - p[k.P_STACK_MOUNT]
        elastic += k.disk_energy(squeeze, p)
        flat = squeeze - p[k.P_DISK_SERIES] * p[k.P_DISK_H0]
        if flat > 0:
            elastic += 0.5 * p[k.P_DISK_SOLID_K] * flat**2
    if p[k.P_JAMMED]:
        elastic += 0.5 * p[k.P_ROT_STOP_K] * (x[k.S_TS] - p[k.P_JAM_ANGLE]) ** 2
    elif article == k.ARTICLE_SCREW:
        beyond = abs(x[k.S_TS]) - p[k.P_TRAVEL_ANGLE]
        if beyond > 0:
            elastic += 0.5 * p[k.P_ROT_STOP_K] * beyond**2
    return {
        "chamber_oil": float(chambers),
        "line_oil": float(lines),
        "accumulator_gas": _gas_energy(x[k.S_PS], p),
        "kinetic": float(kinetic),
        "elastic": float(elastic),
        "magnetic": float(0.5 * p[k.P_L] * x[k.S_IA] ** 2),
    }


def _gas_energy(pressure_pa: float, p: np.ndarray) -> float:
    """Work done compressing the accumulator gas from precharge to `pressure_pa`, J."""
    p0, v0, n = p[k.P_ACC_P0], p[k.P_ACC_V0], p[k.P_ACC_N]
    if not p[k.P_ACC_FITTED] or pressure_pa <= p0:
        return 0.0
    if abs(n - 1.0) < 1e-9:
        return float(v0 * p0 * math.log(pressure_pa / p0))
    exponent = (n - 1) / n
    return float(v0 * p0 ** (1 / n) / (n - 1) * (pressure_pa**exponent - p0**exponent))


def _pack(params: PlantParameters) -> np.ndarray:
    """The kernel's parameter vector from the dataclasses (cylinder slots filled at fit time)."""
    p = np.zeros(k.N_PARAM)
    supply, valve, train, screw = params.supply, params.valve, params.load_train, params.screw
    motor, line, loader, stack = (
        params.motor,
        params.driveline,
        params.transverse,
        params.disk_stack,
    )
    beta = supply.bulk_modulus_pa
    p[k.P_BETA] = beta
    displacement = supply.rated_flow_m3_s / supply.volumetric_efficiency
    p[k.P_Q_DISPLACEMENT] = displacement
    p[k.P_SLIP_CONDUCTANCE] = (displacement - supply.rated_flow_m3_s) / supply.relief_pressure_pa
    p[k.P_RELIEF_CRACK] = supply.relief_pressure_pa - supply.relief_override_pa
    p[k.P_RELIEF_GAIN] = supply.rated_flow_m3_s / supply.relief_override_pa
    p[k.P_UNLOAD_K] = displacement / math.sqrt(supply.unload_pressure_drop_pa)
    p[k.P_BURST_K] = supply.burst_flow_factor * supply.rated_flow_m3_s / math.sqrt(500 * _PSI)
    p[k.P_INV_RUN_UP_TAU] = 3 / supply.run_up_time_s
    p[k.P_V_SUPPLY] = supply.supply_line_volume_m3
    p[k.P_V_RETURN] = supply.return_line_volume_m3
    p[k.P_BETA_OVER_V_RETURN] = beta / supply.return_line_volume_m3
    p[k.P_LINE_CAPACITANCE] = supply.supply_line_volume_m3 / beta
    p[k.P_RETURN_CONDUCTANCE] = supply.rated_flow_m3_s / supply.return_pressure_pa
    p[k.P_ACC_FITTED] = 1.0 if supply.accumulator_fitted else 0.0
    p[k.P_ACC_V0] = supply.accumulator_gas_volume_m3
    p[k.P_ACC_P0] = supply.accumulator_precharge_pa
    p[k.P_ACC_N] = supply.polytropic_index
    p[k.P_VALVE_K] = valve.land_coefficient
    p[k.P_VALVE_NULL4] = (2 * valve.null_opening) ** 2
    p[k.P_LAMINAR] = valve.laminar_pressure_pa
    p[k.P_INV_LAMINAR] = 1 / valve.laminar_pressure_pa
    p[k.P_ROOT_LAMINAR] = math.sqrt(valve.laminar_pressure_pa)
    p[k.P_VALVE_WN] = 2 * math.pi * valve.natural_frequency_hz
    p[k.P_VALVE_ZETA] = valve.damping_ratio
    p[k.P_SPOOL_STOP_WN] = valve.stop_frequency_ratio * 2 * math.pi * valve.natural_frequency_hz
    p[k.P_INV_VALVE_I_RATED] = 1 / valve.rated_current_a
    p[k.P_M_CARRIAGE] = train.carriage_mass_kg
    p[k.P_CARRIAGE_COULOMB] = train.carriage_friction_n
    p[k.P_CARRIAGE_VISCOUS] = train.carriage_viscous_n_s_per_m
    p[k.P_K_FRAME] = train.frame_stiffness_n_per_m
    p[k.P_K_SCREW] = train.screw_stiffness_n_per_m
    p[k.P_M_BEARING] = train.bearing_mass_kg
    zeta = train.structural_damping_ratio
    p[k.P_C_FRAME] = 2 * zeta * math.sqrt(train.frame_stiffness_n_per_m * train.bearing_mass_kg)
    p[k.P_C_SCREW] = (
        2
        * zeta
        * math.sqrt(
            train.screw_stiffness_n_per_m * _reduced(train.carriage_mass_kg, train.bearing_mass_kg)
        )
    )
    p[k.P_INV_PRESLIDE_LINEAR] = 1 / train.presliding_m
    p[k.P_INV_M_CARRIAGE] = 1 / train.carriage_mass_kg
    p[k.P_INV_M_BEARING] = 1 / train.bearing_mass_kg
    lead = screw.lead_per_rad_m
    p[k.P_LEAD_RAD] = lead
    p[k.P_DRIVING_LOSS] = 1 / screw.efficiency_driving - 1
    p[k.P_BACKDRIVING_LOSS] = 1 - screw.efficiency_backdriving
    p[k.P_J_SCREW] = screw.inertia_kg_m2
    p[k.P_INV_J_SCREW] = 1 / screw.inertia_kg_m2
    p[k.P_SCREW_COULOMB] = screw.coulomb_torque_nm + screw.preload_drag_torque_nm
    p[k.P_SCREW_STRIBECK] = screw.stribeck_torque_nm
    p[k.P_INV_STRIBECK_SPEED] = 1 / screw.stribeck_speed_rad_s
    p[k.P_SCREW_VISCOUS] = screw.viscous_nm_s_per_rad
    p[k.P_LOAD_COEFFICIENT] = screw.load_coefficient_m
    p[k.P_INV_PRESLIDE_ANGLE] = lead / screw.presliding_m
    p[k.P_TRAVEL_ANGLE] = 0.5 * screw.travel_m / lead
    p[k.P_ROT_STOP_K] = screw.stop_stiffness_nm_per_rad
    p[k.P_ROT_STOP_C] = (
        2
        * screw.stop_damping_ratio
        * math.sqrt(screw.stop_stiffness_nm_per_rad * screw.inertia_kg_m2)
    )
    p[k.P_WEAR_FACTOR] = 1.0
    p[k.P_WEAR_COEFFICIENT] = screw.wear_coefficient_per_n
    ratio = line.gear_ratio
    p[k.P_GEAR_RATIO] = ratio
    p[k.P_INV_GEAR_RATIO] = 1 / ratio
    p[k.P_GEAR_DRIVING] = 1 / (ratio * line.gear_efficiency)
    p[k.P_GEAR_BRAKING] = line.gear_efficiency / ratio
    p[k.P_K_SHAFT] = line.shaft_torsional_stiffness_nm_per_rad
    motor_on_screw_side = motor.inertia_kg_m2 * ratio**2
    p[k.P_C_SHAFT] = (
        2
        * zeta
        * math.sqrt(
            line.shaft_torsional_stiffness_nm_per_rad
            * _reduced(motor_on_screw_side, screw.inertia_kg_m2)
        )
    )
    p[k.P_KM] = motor.torque_constant_nm_per_a
    p[k.P_R] = motor.resistance_ohm
    p[k.P_L] = motor.inductance_h
    p[k.P_INV_L] = 1 / motor.inductance_h
    p[k.P_J_MOTOR] = motor.inertia_kg_m2
    p[k.P_INV_J_MOTOR] = 1 / motor.inertia_kg_m2
    p[k.P_B_MOTOR] = motor.damping_nm_s_per_rad
    p[k.P_FLUX_FRACTION] = 1.0
    p[k.P_K_LATERAL] = loader.screw_lateral_stiffness_n_per_m
    modulus = 4 * stack.youngs_modulus_pa / (1 - stack.poisson_ratio**2)
    p[k.P_DISK_C] = (
        stack.in_parallel
        * modulus
        * stack.thickness_m
        / (stack.almen_laszlo_k1 * stack.outer_diameter_m**2)
    )
    p[k.P_DISK_H0] = stack.cone_height_m
    p[k.P_DISK_T2] = stack.thickness_m**2
    p[k.P_DISK_SERIES] = float(stack.in_series)
    p[k.P_DISK_FRICTION] = stack.friction_factor
    p[k.P_INV_DISK_TRANSITION] = 1 / stack.transition_m
    p[k.P_INV_DISK_SERIES] = 1 / stack.in_series
    p[k.P_DISK_SOLID_K] = stack.solid_stiffness_n_per_m
    p[k.P_ARM_RADIUS] = line.torque_arm_radius_m
    p[k.P_VAPOUR] = params.vapour_pressure_pa
    return p


def _pack_cylinder(p: np.ndarray, cylinder: CylinderParameters, params: PlantParameters) -> None:
    """Fill the cylinder slots of the parameter vector, with the damping the masses imply."""
    train = params.load_train
    zeta = train.structural_damping_ratio
    p[k.P_AREA_CAP] = cylinder.cap_area_m2
    p[k.P_AREA_ROD] = cylinder.annulus_area_m2
    p[k.P_STROKE] = cylinder.stroke_m
    p[k.P_V_DEAD] = cylinder.dead_volume_m3
    p[k.P_M_PISTON] = cylinder.piston_mass_kg
    p[k.P_INV_M_PISTON] = 1 / cylinder.piston_mass_kg
    p[k.P_SEAL_COULOMB] = cylinder.seal_friction_n
    p[k.P_SEAL_VISCOUS] = cylinder.seal_viscous_n_s_per_m
    p[k.P_LEAKAGE] = cylinder.leakage_m3_s_per_pa
    p[k.P_K_ROD] = train.rod_stiffness_n_per_m
    p[k.P_STOP_K] = train.end_stop_stiffness_n_per_m
    p[k.P_STOP_C] = (
        2
        * train.end_stop_damping_ratio
        * math.sqrt(train.end_stop_stiffness_n_per_m * cylinder.piston_mass_kg)
    )
    p[k.P_C_ROD] = (
        2
        * zeta
        * math.sqrt(
            train.rod_stiffness_n_per_m * _reduced(cylinder.piston_mass_kg, train.carriage_mass_kg)
        )
    )


def _reduced(first: float, second: float) -> float:
    """Reduced mass (or inertia) of two bodies on either side of one spring."""
    return first * second / (first + second)


def _sensor_table(params: PlantParameters) -> np.ndarray:
    """The kernel's sensor rows: measured quantity, scaling, offset, noise, bandwidth, rail."""
    order = list(MEASURE_SI_UNITS)
    table = np.zeros((len(params.sensors), k.N_SENSOR_COLUMN))
    for j, sensor in enumerate(params.sensors):
        if sensor.measures not in MEASURE_SI_UNITS:
            raise ValueError(
                f"sensor {sensor.name!r} measures {sensor.measures!r}, which the plant"
                f" does not compute; it knows {', '.join(order)}"
            )
        table[j, k.SP_MEASURE] = order.index(sensor.measures)
        table[j, k.SP_UNITS_PER_SI] = sensor.units_per_si
        table[j, k.SP_VOLTS_PER_UNIT] = sensor.volts_per_unit
        table[j, k.SP_OFFSET_V] = sensor.offset_v
        table[j, k.SP_NOISE_V] = sensor.noise_units * sensor.volts_per_unit
        table[j, k.SP_OMEGA] = 2 * math.pi * sensor.bandwidth_hz
        table[j, k.SP_RAIL_V] = sensor.rail_v
    return table
