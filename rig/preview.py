"""Check a plan against the stand before anything moves, and describe it step by step.

Every hydraulic and motor command is held against the stand's ratings: frame
load, cylinder force at relief pressure, stroke, flow against the pump, motor
speed and torque, screw travel, side load, and the DAQ's aggregate scan rate.
A violation names the experiment parameter it came from, so the operator
knows what to change; `rig run` refuses exactly what this refuses.

A force command also asks for flow: the load path gives way and the oil in
the loaded chamber compresses as the force rises. Where that flow is more
than the servo valve can pass at the pressure drop left to it, the step is
not refused but warned about: the force will fall short of its command.

A command that jumps (changes in no time, inside a step or from what the
loop holds since the step before) is warned about in force and refused in
displacement or motor position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from rig.config import Das16Device, StandConfig, scan_rate_problem, whole_scans_rate_hz
from rig.disk_springs import stack_compliance_m_per_n
from rig.sequence import DEVICE_SETTINGS, HydraulicCommand, MotorCommand, Plan, Step, StepKind
from rig.units import convert
from rig.waveforms import JOIN_TOLERANCE, Hold, Jump, Ramp, jumps, peak

#: Relative margin allowed over a rating before it counts as exceeded (rounding of inputs).
RATING_TOLERANCE = 1e-6

#: The longest plan accepted: a month of cycling. Past it a parameter was mistyped.
MAX_PLAN_S = 30 * 86_400.0

#: Samples per second at which a force command's flow is checked against the valve,
#: and the most samples one command may take (long commands are checked more coarsely).
FLOW_CHECK_RATE_HZ = 10_000.0
FLOW_CHECK_MAX_SAMPLES = 2_000_000

#: Samples per second at which the nut's motion under a held force is checked against
#: the valve (its speeds change no faster than the drive's position loop follows).
MOTION_CHECK_RATE_HZ = 1_000.0


@dataclass(frozen=True)
class Violation:
    """A reason the plan may not run."""

    parameter: str
    message: str
    step: str | None = None


@dataclass(frozen=True)
class StepRow:
    """One line of the preview table, in the stand's units."""

    index: int
    name: str
    kind: str
    duration_s: float
    cylinder: str | None
    command: str
    peak: str
    flow_gal_min: float | None
    destructive: bool

    def as_json(self) -> dict[str, Any]:
        """The row as the JSON contract gives it."""
        return {
            "index": self.index,
            "name": self.name,
            "kind": self.kind,
            "duration_s": self.duration_s,
            "cylinder": self.cylinder,
            "command": self.command,
            "peak": self.peak,
            "flow_gal_min": self.flow_gal_min,
            "destructive": self.destructive,
        }


@dataclass
class PlanCheck:
    """The preview of a plan: its rows and every violation found."""

    plan: Plan
    rows: list[StepRow] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    #: What may run but will not do all it asks (a force the valve cannot follow).
    warnings: list[Violation] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when nothing stands in the plan's way."""
        return not self.violations


def check_plan(plan: Plan, stand: StandConfig, scan_rate_hz: float) -> PlanCheck:
    """Check every step of `plan` against `stand`; collect rows and violations."""
    result = PlanCheck(plan)
    if not plan.duration_s <= MAX_PLAN_S:
        days = plan.duration_s / 86_400
        result.violations.append(
            Violation(
                "plan",
                f"it would run {days:.3g} days; a plan may last at most"
                f" {MAX_PLAN_S / 86_400:g} days (fewer cycles or a shorter hold?)",
            )
        )
        return result
    _check_scan_rate(stand, scan_rate_hz, result)
    numbered = [(-1 - index, step) for index, step in enumerate(plan.preflight)]
    numbered += list(enumerate(plan.steps))
    held = _HeldCommands()
    for index, step in numbered:
        before = len(result.violations), len(result.warnings)
        flow = _check_step(step, stand, result, plan.article)
        _check_jumps(step, held, result)
        for violation in result.violations[before[0] :] + result.warnings[before[1] :]:
            object.__setattr__(violation, "step", step.name)
        result.rows.append(_row(index, step, flow))
    return result


def _check_scan_rate(stand: StandConfig, scan_rate_hz: float, result: PlanCheck) -> None:
    for name, device in stand.devices.items():
        channels = stand.scan_channels(name)
        if not channels or not isinstance(device, Das16Device):
            continue
        scanned = channels[-1].input - channels[0].input + 1
        paced_hz = whole_scans_rate_hz(scan_rate_hz, stand.acquisition.control_rate_hz)
        problem = scan_rate_problem(device.clock_hz, paced_hz, scanned)
        if problem is not None:
            result.violations.append(Violation("scan_rate", f"{problem} (devices.{name})"))


def _check_step(step: Step, stand: StandConfig, result: PlanCheck, article: str) -> float | None:
    add = result.violations.append
    warn = result.warnings.append
    if step.cylinder is not None and step.cylinder not in stand.cylinders:
        add(Violation("cylinder", f"the stand has no cylinder {step.cylinder!r}"))
        return None
    if step.hydraulic is not None and step.cylinder is None:
        add(
            Violation(
                "cylinder", f"step {step.name!r} commands the hydraulics but names no cylinder"
            )
        )
        return None
    flow = None
    if step.hydraulic is not None and step.cylinder is not None:
        flow = _check_hydraulic(step, step.hydraulic, step.cylinder, stand, add, warn)
        if step.hydraulic.mode == "force":
            flow = _check_force_flow(step, step.hydraulic, step.cylinder, stand, article, warn)
    if step.motor is not None:
        motor_flow = _check_motor(step, step.motor, stand, add)
        if motor_flow is not None:
            flow = max(flow or 0.0, motor_flow)
        if step.hydraulic is not None and step.hydraulic.mode == "force" and step.cylinder:
            _check_motion_flow(step, step.hydraulic, step.motor, step.cylinder, stand, warn)
    if article == "screw":
        _check_holding_torque(step, stand, add, warn)
    if step.kind is StepKind.SET_DEVICE:
        _check_settings(step, stand, add)
    side_load = step.settings.get("side_load_n")
    if side_load is not None:
        limit = stand.transverse_loader.max_side_load_n
        if abs(side_load) > limit * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    step.settings.get("parameter", "side_load"),
                    f"{_lbf(side_load)} is beyond what the transverse spring can reach"
                    f" ({_lbf(limit)} at {_inches(stand.transverse_loader.max_compression_m)}"
                    " compression)",
                )
            )
    return flow


def _check_holding_torque(step: Step, stand: StandConfig, add: Any, warn: Any) -> None:
    """The motor's torque against the axial load the step puts on the nut.

    Holding a load F on a screw of lead L takes F L / 2π at rest (no
    friction counted on its side) and F L / (2π η) to move the nut against
    it. At the stall detector's fraction of the torque limit that is a trip,
    not a test; above the rated torque the motor draws more than its rated
    current for as long as the step lasts. A step that limits the motor's
    torque means the load to back-drive it, and is left alone.
    """
    hydraulic, motor = step.hydraulic, step.motor
    if (
        hydraulic is None
        or motor is None
        or hydraulic.mode != "force"
        or not hydraulic.absolute
        or motor.mode == "torque"
        or motor.torque_limit_nm is not None
    ):
        return
    low, high = hydraulic.waveform.extremes()
    load_n = max(abs(low), abs(high))
    moves = peak(motor.waveform) > 0 if motor.mode == "velocity" else motor.waveform.max_rate() > 0
    efficiency = stand.screw.efficiency_driving if moves else 1.0
    needed_nm = load_n * stand.screw.lead_m / (2 * math.pi * efficiency) / stand.gear.ratio
    how = f"F L / (2π · {efficiency:g})" if moves else "F L / 2π"
    what = f"{'moving' if moves else 'holding'} the nut against {_lbf(load_n)}"
    torque_constant = stand.motor.torque_constant_nm_per_a
    peak_nm = torque_constant * stand.motor.peak_current_a
    stall = stand.safety.stall
    trips_nm = stall.torque_fraction * peak_nm
    rated_nm = torque_constant * stand.motor.rated_current_a
    parameter = hydraulic.parameter or step.name
    if needed_nm >= trips_nm:
        add(
            Violation(
                parameter,
                f"{what} on the screw's {_inches(stand.screw.lead_m)} lead takes"
                f" {needed_nm:.0f} N*m of the motor ({how}); its stall detector trips at"
                f" {trips_nm:.0f} N*m ({stall.torque_fraction:.0%} of its {peak_nm:.0f} N*m"
                " peak)",
            )
        )
    elif needed_nm > rated_nm * (1 + RATING_TOLERANCE):
        warn(
            Violation(
                parameter,
                f"{what} takes {needed_nm:.0f} N*m of the motor ({how}), above its rated"
                f" {rated_nm:.0f} N*m: it draws {needed_nm / torque_constant:.0f} A against a"
                f" rated {stand.motor.rated_current_a:.0f} A for up to"
                f" {step.planned_duration_s:.3g} s",
            )
        )


def _check_settings(step: Step, stand: StandConfig, add: Any) -> None:
    """A set-device step changes only what the runner can change, on channels that exist."""
    unknown = sorted(set(step.settings) - set(DEVICE_SETTINGS))
    if unknown:
        add(
            Violation(
                "plan",
                f"step {step.name!r} sets {', '.join(unknown)}; a set-device step may set"
                f" {', '.join(key for key in DEVICE_SETTINGS if key != 'parameter')}",
            )
        )
    conditioned = [channel.name for channel in stand.conditioned_channels()]
    for action in ("zero", "shunt_check"):
        missing = [name for name in step.settings.get(action, ()) if name not in conditioned]
        if missing:
            add(
                Violation(
                    "plan",
                    f"step {step.name!r} would {action.replace('_', '-')} {', '.join(missing)},"
                    f" not on a signal conditioner; conditioned channels: {', '.join(conditioned)}",
                )
            )


@dataclass
class _HeldCommands:
    """What the loops hold between steps, as far as the plan alone tells.

    `load` is the load loop's set-point (cylinder and mode, value). `motor`
    is the motor's position target as an offset from the angle at arming;
    at arming the motor stands there. None is unknown: a step that may end
    early, a relative step, a mode the motor moved in.
    """

    load: tuple[tuple[str, str], float] | None = None
    motor: float | None = 0.0


def _check_jumps(step: Step, held: _HeldCommands, result: PlanCheck) -> None:
    """Where a step's command changes in no time; updates `held` to what the step leaves.

    The runner holds the load set-point and the motor's position target
    between steps. So an absolute command that starts away from what is
    held jumps, and a relative one (added to where the load or the motor
    stands) jumps unless it starts at zero. A jump in force is a warning:
    the load rises only as fast as the valve passes oil. A jump in
    displacement or motor position is a violation: the cylinder or the
    drive would chase it flat out.
    """
    ends_early = bool(step.end_on)
    hydraulic, motor = step.hydraulic, step.motor
    if hydraulic is not None and step.cylinder is not None:
        key = (step.cylinder, hydraulic.mode)
        origin: float | None = None
        if not hydraulic.absolute:
            origin = 0.0
        elif held.load is not None and held.load[0] == key:
            origin = held.load[1]
        for jump in _jumps_from(hydraulic.waveform, origin):
            _report_jump(
                step, hydraulic.mode, hydraulic.parameter, jump, result, hydraulic.absolute
            )
        end = hydraulic.waveform.sample(hydraulic.waveform.duration_s)
        held.load = None if ends_early or not hydraulic.absolute else (key, end)
    if motor is None:
        return
    if motor.mode != "position":
        held.motor = None
        return
    origin = 0.0 if motor.relative else held.motor
    for jump in _jumps_from(motor.waveform, origin):
        _report_jump(step, "motor position", motor.parameter, jump, result, not motor.relative)
    end = motor.waveform.sample(motor.waveform.duration_s)
    held.motor = None if ends_early or motor.relative else end


def _jumps_from(waveform: Any, origin: float | None) -> list[Jump]:
    """The jumps inside `waveform`, and one at its start if it starts away from `origin`."""
    found = list(jumps(waveform))
    start = waveform.sample(0.0)
    if origin is not None:
        low, high = waveform.extremes()
        if abs(start - origin) > JOIN_TOLERANCE * max(abs(low), abs(high), abs(origin)):
            found.insert(0, Jump(0.0, origin, start))
    return found


def _report_jump(
    step: Step, loop: str, parameter: str | None, jump: Jump, result: PlanCheck, absolute: bool
) -> None:
    """One jump as a warning (force) or a violation (displacement, motor position)."""
    if jump.time_s > 0:
        where = f"at {jump.time_s:.4g} s into the step"
    elif absolute:
        where = "at its start, away from where the step before left the command"
    else:
        where = "at its start: the command is added to where the axis stands, so it must start at 0"
    formats = {"force": _lbf, "displacement": _inches, "motor position": _screw_revolutions}
    show = formats[loop]
    change = (
        f"from {show(jump.before)} to {show(jump.after)}"
        if absolute and loop != "motor position"
        else f"by {show(jump.after - jump.before)}"
    )
    if loop == "force":
        message = (
            f"the force command jumps {change} {where}: the load follows only as fast as the"
            " valve passes oil (a ramp sets the rate)"
        )
        result.warnings.append(Violation(parameter or step.name, message))
        return
    message = (
        f"the {loop} command jumps {change} {where}; it would be chased at full speed:"
        " join the two with a ramp"
    )
    if loop == "displacement" and step.settings.get("flow_limited_ok"):
        result.warnings.append(Violation(parameter or step.name, message))
    else:
        result.violations.append(Violation(parameter or step.name, message))


def _check_hydraulic(
    step: Step,
    command: HydraulicCommand,
    cylinder_name: str,
    stand: StandConfig,
    add: Any,
    warn: Any,
) -> float:
    cylinder = stand.cylinders[cylinder_name]
    relief = stand.hydraulics.pump.relief_pressure_pa
    parameter = command.parameter or step.name
    low, high = command.waveform.extremes()
    pump_flow = stand.hydraulics.pump.flow_m3_s
    if command.mode == "force":
        rating = stand.frame.transient_rating_n
        magnitude = max(abs(low), abs(high))
        if magnitude > rating * (1 + RATING_TOLERANCE):
            add(
                Violation(parameter, f"{_lbf(magnitude)} exceeds the frame's {_lbf(rating)} rating")
            )
        push_limit = cylinder.cap_area_m2 * relief
        pull_limit = cylinder.annulus_area_m2 * relief
        if high > push_limit * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    parameter,
                    f"{_lbf(high)} needs {_psi(high / cylinder.cap_area_m2)}"
                    f" on the {cylinder_name} cylinder, above the"
                    f" {_psi(relief)} relief",
                )
            )
        else:
            # The rod side never drains below the return line's back-pressure.
            back_pressure = stand.hydraulics.pump.return_pressure_pa
            net_push = push_limit - cylinder.annulus_area_m2 * back_pressure
            if high > net_push * (1 + RATING_TOLERANCE):
                warn(
                    Violation(
                        parameter,
                        f"{_lbf(high)} is more than the {_lbf(net_push)} the {cylinder_name}"
                        f" cylinder pushes at the {_psi(relief)} relief against"
                        f" {_psi(back_pressure)} of return back-pressure: the peak will flatten",
                    )
                )
        if -low > pull_limit * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    parameter,
                    f"{_lbf(-low)} pull needs more than the {cylinder_name} cylinder's"
                    f" {_lbf(pull_limit)} at relief",
                )
            )
        return 0.0
    stroke = cylinder.stroke_m
    if high - low > stroke * (1 + RATING_TOLERANCE) or max(abs(low), abs(high)) > stroke / 2 * (
        1 + RATING_TOLERANCE
    ):
        add(
            Violation(
                parameter,
                f"moves {_inches(high - low)} (to ±{_inches(max(abs(low), abs(high)))} about"
                f" mid-stroke) on the {cylinder_name} cylinder's {_inches(stroke)} stroke",
            )
        )
    speed = command.waveform.max_rate()
    flow = speed * cylinder.cap_area_m2
    if flow > pump_flow * (1 + RATING_TOLERANCE):
        needs = (
            f"{convert(speed, 'm/s', 'in/s'):.3g} in/s on the {cylinder_name} cylinder needs"
            f" {_gal_min(flow)}, more than the pump's {_gal_min(pump_flow)}"
        )
        if step.settings.get("flow_limited_ok"):
            warn(
                Violation(parameter, f"{needs}: the plan means to find where the motion rolls off")
            )
        else:
            add(Violation(parameter, needs))
    return flow


def force_command_flow(
    waveform: Any, cylinder_name: str, stand: StandConfig, article: str = "screw"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force, flow asked of the valve, and flow the valve can pass, over a force command.

    The force path (rod, article and frame in series, compliance C: the
    article is the screw, or the stiff arm's disk-spring stack with the
    compliance of its Almen–László curve at the load) gives way by
    F C, and the oil in the loaded chamber (volume V at mid-stroke, bulk
    modulus beta) compresses by V p / beta, so following dF/dt takes
    Q = |dF/dt| (A C + V / (beta A)) through the valve. A valve rated Q_r at a
    total drop dp_r passes Q_r sqrt(dp / dp_r), dp = p_s - p_L while the load
    rises and p_s + p_L while it falls, with p_L = |F| / A and the supply at
    relief. A is the loaded side's area: the cap end pushing, the annulus
    pulling. Returns (force N, demand m^3/s, capacity m^3/s) sampled in time.

    A command too long to sample at FLOW_CHECK_RATE_HZ is bounded instead:
    its fastest rate, rising, at its largest load (one sample, which may warn
    where sampling would not, never the other way round).
    """
    duration_s = waveform.duration_s
    if duration_s * FLOW_CHECK_RATE_HZ > FLOW_CHECK_MAX_SAMPLES:
        low, high = waveform.extremes()
        peak_n = high if abs(high) >= abs(low) else low
        force_n = np.array([peak_n])
        rate_n_per_s = np.array([math.copysign(waveform.max_rate(), peak_n)])
    else:
        samples = max(3, math.ceil(duration_s * FLOW_CHECK_RATE_HZ))
        t_s = np.linspace(0.0, duration_s, samples)
        force_n = np.asarray(waveform.value(t_s), dtype=float)
        rate_n_per_s = np.gradient(force_n, t_s) if duration_s > 0 else np.zeros_like(force_n)
    demand_m3_s, capacity_m3_s = _valve_flows(force_n, rate_n_per_s, cylinder_name, stand, article)
    return force_n, demand_m3_s, capacity_m3_s


def _valve_flows(
    force_n: np.ndarray,
    rate_n_per_s: np.ndarray,
    cylinder_name: str,
    stand: StandConfig,
    article: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Flow asked of the valve and flow it can pass at each (force, rate): see above."""
    cylinder = stand.cylinders[cylinder_name]
    train = stand.load_train
    hydraulics = stand.hydraulics
    article_m_per_n = (
        stack_compliance_m_per_n(force_n, stand.stiff_arm)
        if article == "stiff_arm"
        else 1 / train.screw_stiffness_n_per_m
    )
    compliance_m_per_n = (
        1 / train.rod_stiffness_n_per_m + article_m_per_n + 1 / train.frame_stiffness_n_per_m
    )
    area_m2 = np.where(force_n >= 0, cylinder.cap_area_m2, cylinder.annulus_area_m2)
    oil_m3 = area_m2 * cylinder.stroke_m / 2 + cylinder.dead_volume_m3
    bulk_pa = hydraulics.oil.bulk_modulus_pa
    demand_m3_s = np.abs(rate_n_per_s) * (
        area_m2 * compliance_m_per_n + oil_m3 / (bulk_pa * area_m2)
    )
    load_pa = np.abs(force_n) / area_m2
    rising = force_n * rate_n_per_s >= 0
    supply_pa = hydraulics.pump.relief_pressure_pa
    drop_pa = np.where(rising, supply_pa - load_pa, supply_pa + load_pa)
    return demand_m3_s, valve_capacity_m3_s(drop_pa, stand)


def valve_capacity_m3_s(drop_pa: np.ndarray, stand: StandConfig) -> np.ndarray:
    """What the servo valve passes fully open across a total drop: Q_r sqrt(dp / dp_r)."""
    valve = stand.hydraulics.servo_valve
    return valve.rated_flow_m3_s * np.sqrt(
        np.clip(drop_pa, 0.0, None) / valve.rated_pressure_drop_pa
    )


def _check_force_flow(
    step: Step,
    command: HydraulicCommand,
    cylinder_name: str,
    stand: StandConfig,
    article: str,
    warn: Any,
) -> float:
    """Peak flow a force command asks for; a warning where the valve cannot pass it."""
    force_n, demand, capacity = force_command_flow(command.waveform, cylinder_name, stand, article)
    # where the valve passes nothing the load is beyond what relief pressure pushes: that
    # is refused on its own, and the flow there says nothing more
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where((demand > 0) & (capacity > 0), demand / capacity, 0.0)
    worst = int(np.argmax(share))
    if share[worst] > 1 + RATING_TOLERANCE:
        warn(
            Violation(
                command.parameter or step.name,
                f"following it needs {_gal_min(float(demand[worst]))}"
                f" at {_lbf(abs(float(force_n[worst])))}; the"
                f" {stand.hydraulics.servo_valve.model} passes"
                f" {_gal_min(float(capacity[worst]))} there:"
                " expect the force to fall short of its command",
            )
        )
    return float(np.max(demand))


class MotionFlow(NamedTuple):
    """The nut's motion under a held force, sampled together: SI, speeds along +x."""

    force_n: np.ndarray
    speed_m_s: np.ndarray
    demand_m3_s: np.ndarray
    capacity_m3_s: np.ndarray
    drop_pa: np.ndarray


def motion_flow(
    hydraulic: HydraulicCommand, motor: MotorCommand, cylinder_name: str, stand: StandConfig
) -> MotionFlow:
    """Force, nut speed, flow the nut's motion asks of the valve, what it passes, and its drop.

    The piston rides with the nut, so the nut moving at v under a held force
    F takes Q = |v| A through the valve, A the loaded side's area (the cap
    end pushing, the annulus pulling). The valve passes Q_r sqrt(dp / dp_r)
    with dp = p_s - p_L where the cylinder drives the motion (F v > 0: the
    nut moves the way the load pushes) and p_s + p_L where the motion drives
    the cylinder, p_L = |F| / A and the supply at relief. Both commands start
    with the step and are sampled together at MOTION_CHECK_RATE_HZ; a step
    too long for that is bounded by its peak load and peak speed each way.
    Speeds are along +x (toward the thrust bearing, the cylinder extending).
    """
    lead_per_rad_m = stand.screw.lead_m / (2 * math.pi)
    duration_s = max(hydraulic.waveform.duration_s, motor.waveform.duration_s)
    if duration_s * MOTION_CHECK_RATE_HZ > FLOW_CHECK_MAX_SAMPLES:
        low, high = hydraulic.waveform.extremes()
        load_n = high if abs(high) >= abs(low) else low
        top_speed_m_s = (
            peak(motor.waveform) if motor.mode == "velocity" else motor.waveform.max_rate()
        ) * lead_per_rad_m
        force_n = np.array([load_n, load_n])
        speed_m_s = np.array([top_speed_m_s, -top_speed_m_s])
    else:
        samples = max(3, math.ceil(duration_s * MOTION_CHECK_RATE_HZ))
        t_s = np.linspace(0.0, duration_s, samples)
        force_n = np.asarray(hydraulic.waveform.value(t_s), dtype=float)
        motion = np.asarray(motor.waveform.value(t_s), dtype=float)
        screw_speed = motion if motor.mode == "velocity" else np.gradient(motion, t_s)
        speed_m_s = screw_speed * lead_per_rad_m
    cylinder = stand.cylinders[cylinder_name]
    area_m2 = np.where(force_n >= 0, cylinder.cap_area_m2, cylinder.annulus_area_m2)
    demand_m3_s = np.abs(speed_m_s) * area_m2
    supply_pa = stand.hydraulics.pump.relief_pressure_pa
    load_pa = np.abs(force_n) / area_m2
    drop_pa = np.where(force_n * speed_m_s > 0, supply_pa - load_pa, supply_pa + load_pa)
    capacity_m3_s = valve_capacity_m3_s(drop_pa, stand)
    return MotionFlow(force_n, speed_m_s, demand_m3_s, capacity_m3_s, drop_pa)


def _check_motion_flow(
    step: Step,
    hydraulic: HydraulicCommand,
    motor: MotorCommand,
    cylinder_name: str,
    stand: StandConfig,
    warn: Any,
) -> None:
    """A warning where the nut's motion under a held force needs more than the valve passes."""
    if motor.mode == "torque":
        return
    flows = motion_flow(hydraulic, motor, cylinder_name, stand)
    force_n, speed_m_s, demand, capacity, drop_pa = flows
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where((demand > 0) & (capacity > 0), demand / capacity, 0.0)
    worst = int(np.argmax(share))
    if share[worst] <= 1 + RATING_TOLERANCE:
        return
    speed_in_s = convert(abs(float(speed_m_s[worst])), "m/s", "in/s")
    moves = "extends" if speed_m_s[worst] > 0 else "retracts"
    warn(
        Violation(
            motor.parameter or step.name,
            f"the nut at {speed_in_s:.3g} in/s {moves} the {cylinder_name} cylinder under"
            f" {_lbf(abs(float(force_n[worst])))}, which needs {_gal_min(float(demand[worst]))};"
            f" the {stand.hydraulics.servo_valve.model} passes"
            f" {_gal_min(float(capacity[worst]))} across the {_psi(float(drop_pa[worst]))} the"
            f" load leaves it: expect the load to fall short of its command while the cylinder"
            f" {moves} (up to {speed_in_s / share[worst]:.3g} in/s keeps up)",
        )
    )


def _check_motor(step: Step, command: MotorCommand, stand: StandConfig, add: Any) -> float | None:
    parameter = command.parameter or step.name
    lead = stand.screw.lead_m
    if command.torque_limit_nm is not None:
        peak_nm = stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
        limit_parameter = command.torque_limit_parameter or parameter
        if not command.torque_limit_nm > 0:
            add(
                Violation(
                    limit_parameter,
                    f"a torque limit of {command.torque_limit_nm:.4g} N*m leaves the motor no"
                    " torque to hold the nut with; expected above 0 N*m",
                )
            )
        elif command.torque_limit_nm > peak_nm * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    limit_parameter,
                    f"a torque limit of {command.torque_limit_nm:.4g} N*m exceeds the motor's"
                    f" peak {peak_nm:.4g} N*m",
                )
            )
    if command.mode == "torque":
        torque_limit = stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
        needed = peak(command.waveform) / stand.gear.ratio
        if needed > torque_limit * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    parameter, f"{needed:.4g} N*m exceeds the motor's peak {torque_limit:.4g} N*m"
                )
            )
        return None
    if command.mode == "velocity":
        screw_speed = peak(command.waveform)
        if step.cylinder is not None and step.hydraulic is not None:
            travel = _travel_of(command.waveform) * lead / (2 * math.pi)
            half_stroke = stand.cylinders[step.cylinder].stroke_m / 2
            if travel > half_stroke * (1 + RATING_TOLERANCE):
                add(
                    Violation(
                        parameter,
                        f"drives the nut {_inches(travel)} in one step, more than half the"
                        f" {step.cylinder} cylinder's {_inches(2 * half_stroke)} stroke",
                    )
                )
    else:
        screw_speed = command.waveform.max_rate()
        travel = stand.screw.travel_m
        low, high = command.waveform.extremes()
        nut_span = (high - low) * lead / (2 * math.pi)
        travel_parameter = command.travel_parameter or parameter
        if nut_span > travel * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    travel_parameter,
                    f"moves the nut {convert(nut_span, 'm', 'in'):.3g} in, beyond the screw's"
                    f" {convert(travel, 'm', 'in'):g} in travel",
                )
            )
        if step.cylinder is not None and step.hydraulic is not None:
            stroke = stand.cylinders[step.cylinder].stroke_m
            reach = max(abs(low), abs(high)) * lead / (2 * math.pi)
            if reach > stroke / 2 * (1 + RATING_TOLERANCE):
                add(
                    Violation(
                        travel_parameter,
                        f"moves the nut {_inches(reach)} from where it starts, more than half"
                        f" the {step.cylinder} cylinder's {_inches(stroke)} stroke that rides"
                        " with it",
                    )
                )
    motor_speed = screw_speed * stand.gear.ratio
    if motor_speed > stand.motor.max_speed_rad_s * (1 + RATING_TOLERANCE):
        add(
            Violation(
                parameter,
                f"needs {convert(motor_speed, 'rad/s', 'rpm'):,.0f} rpm of the motor, above its"
                f" {convert(stand.motor.max_speed_rad_s, 'rad/s', 'rpm'):,.0f} rpm",
            )
        )
    nut_speed = screw_speed * lead / (2 * math.pi)
    if step.cylinder is None or step.hydraulic is None:
        return None
    cylinder = stand.cylinders[step.cylinder]
    flow = nut_speed * cylinder.cap_area_m2
    pump_flow = stand.hydraulics.pump.flow_m3_s
    if flow > pump_flow * (1 + RATING_TOLERANCE):
        add(
            Violation(
                parameter,
                f"{convert(nut_speed, 'm/s', 'in/s'):.3g} in/s of the nut makes the {step.cylinder}"
                f" cylinder swallow {_gal_min(flow)}, more than the pump's {_gal_min(pump_flow)}",
            )
        )
    if step.hydraulic.mode == "force" and nut_speed > 0:
        load = peak(step.hydraulic.waveform)
        torque = load * lead / (2 * math.pi * stand.screw.efficiency_driving) / stand.gear.ratio
        torque_limit = stand.motor.torque_constant_nm_per_a * stand.motor.peak_current_a
        if torque > torque_limit * (1 + RATING_TOLERANCE):
            add(
                Violation(
                    step.hydraulic.parameter or parameter,
                    f"driving the nut against {_lbf(load)} needs {torque:.4g} N*m, above the"
                    f" motor's peak {torque_limit:.4g} N*m",
                )
            )
    return flow


def _travel_of(waveform: Any) -> float:
    """The largest excursion the integral of a speed waveform reaches (rad for rad/s)."""
    count = max(2, int(waveform.duration_s * 2000))
    times = np.linspace(0.0, waveform.duration_s, count)
    excursion = np.cumsum(waveform.value(times)) * (times[1] - times[0])
    return float(np.max(np.abs(excursion)))


def _row(index: int, step: Step, flow_m3_s: float | None) -> StepRow:
    command, peak_text = "", ""
    if step.hydraulic is not None:
        command, peak_text = _describe_hydraulic(step.hydraulic)
    if step.motor is not None:
        motor_text, motor_peak = _describe_motor(step.motor)
        command = f"{command}; {motor_text}" if command else motor_text
        peak_text = f"{peak_text}; {motor_peak}" if peak_text else motor_peak
    if step.kind is StepKind.SET_DEVICE:
        command = "; ".join(
            _setting_text(key, value) for key, value in step.settings.items() if key != "parameter"
        )
    if step.kind is StepKind.GATE:
        command = step.prompt
    return StepRow(
        index=index,
        name=step.name,
        kind=step.kind.value,
        duration_s=round(step.planned_duration_s, 6),
        cylinder=step.cylinder,
        command=command,
        peak=peak_text,
        flow_gal_min=None
        if flow_m3_s is None
        else round(convert(flow_m3_s, "m^3/s", "gal/min"), 3),
        destructive=step.destructive,
    )


def _describe_hydraulic(command: HydraulicCommand) -> tuple[str, str]:
    waveform = command.waveform
    low, high = waveform.extremes()
    show = _lbf if command.mode == "force" else _inches
    kind = type(waveform).__name__.lower()
    if isinstance(waveform, Ramp):
        span = f"{show(waveform.start)} to {show(waveform.end)}"
    elif isinstance(waveform, Hold):
        span = f"at {show(waveform.level)}"
    else:
        span = f"between {show(low)} and {show(high)}"
    if command.mode == "force":
        peak_text = f"{_lbf(max(abs(low), abs(high)))}, {_lbf(waveform.max_rate())}/s"
    else:
        peak_text = f"{convert(waveform.max_rate(), 'm/s', 'in/s'):.3g} in/s"
    return f"{command.mode} {kind} {span}", peak_text


def _describe_motor(command: MotorCommand) -> tuple[str, str]:
    kind = type(command.waveform).__name__.lower()
    if command.mode == "torque":
        return f"motor torque {kind}", f"{peak(command.waveform):.3g} N*m"
    if command.mode == "velocity":
        return (
            f"motor velocity {kind}",
            f"{convert(peak(command.waveform), 'rad/s', 'rpm'):.4g} rpm",
        )
    return (
        f"motor position {kind}",
        f"{convert(command.waveform.max_rate(), 'rad/s', 'rpm'):.4g} rpm",
    )


def _setting_text(key: str, value: Any) -> str:
    """A set-device setting as the table shows it: lists joined, a side load in lbf."""
    if key == "side_load_n":
        return f"side load {_lbf(float(value))}"
    if isinstance(value, list | tuple):
        return f"{key.replace('_', '-')} {', '.join(str(item) for item in value)}"
    return f"{key}={value}"


def _lbf(force_n: float) -> str:
    pounds = convert(force_n, "N", "lbf")
    if abs(pounds) >= 10_000:
        return f"{pounds / 1000:.4g} kip"
    return f"{pounds:.4g} lbf"


def _inches(length_m: float) -> str:
    return f"{convert(length_m, 'm', 'in'):.3g} in"


def _gal_min(flow_m3_s: float) -> str:
    return f"{convert(flow_m3_s, 'm^3/s', 'gal/min'):.3g} gal/min"


def _screw_revolutions(angle_rad: float) -> str:
    return f"{convert(angle_rad, 'rad', 'turn'):.3g} rev of the screw"


def _psi(pressure_pa: float) -> str:
    return f"{convert(pressure_pa, 'Pa', 'psi'):,.0f} psi"
