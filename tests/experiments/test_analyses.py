"""Each experiment's analysis on a synthetic log whose answers are known in closed form.

Every log is written by the real recorder with the runtime's groups (see
synthetic_logs), its step table laid out from the experiment's own plan, and
filled with signals built from the physics the analysis assumes. The
assertions are the analytic answers, never the analysis run twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from experiments import (
    duty_cycle,
    friction,
    load_tracking,
    passive_damping,
    stiff_arm,
    transient,
    transient_analysis,
    transverse,
)
from experiments.common import IN_M, nut_to_screw_rad
from rig.params import ParameterSet
from rig.sequence import Plan, StepKind
from rig.waveforms import Waveform
from tests.experiments.synthetic_logs import (
    FIRST_STEP_S,
    Event,
    Signal,
    Signals,
    StepSpan,
    constant,
    hydraulic_command,
    lay_out,
    parameters,
    piecewise,
    span_of,
    stand,
    until,
    write_log,
)

TWO_PI = 2 * math.pi
#: The pump's delivery, 26 gal/min, in in³/s (231 in³ to the US gallon).
PUMP_IN3_S = 26 * 231 / 60
LBF_PER_N = 1 / 4.4482216152605
#: Both torque-arm load cells sit 6 in from the screw axis.
TORQUE_ARM_RADIUS_IN = 6.0


# --- passive damping ------------------------------------------------------------------------

#: The free screw train seen from the nut: reflected inertia and viscous drag.
NUT_MASS_LBF_S2_PER_IN = 6.3
NUT_DAMPING_LBF_S_PER_IN = 20.0
#: Displacement loop delay: the achieved motion lags the command by 2πf·delay.
LOOP_DELAY_S = 0.002
ROD_REST_IN = 0.1
#: The 2¼ in cylinder's cap area, and the fastest it can extend on the whole pump: 25.18 in/s.
SMALL_CAP_AREA_IN2 = math.pi * 2.25**2 / 4
SMALL_MAX_SPEED_IN_S = PUMP_IN3_S / SMALL_CAP_AREA_IN2


def achieved_amplitude_in(frequency_hz: float, command_in: float) -> float:
    """The pump's flow caps the nut's peak speed, so past it the amplitude falls as 1/f."""
    return min(command_in, SMALL_MAX_SPEED_IN_S / (TWO_PI * frequency_hz))


def impedance_lbf_s_per_in(frequency_hz: float) -> float:
    """|F|/|v| of a mass and a dashpot."""
    omega = TWO_PI * frequency_hz
    return math.hypot(NUT_DAMPING_LBF_S_PER_IN, NUT_MASS_LBF_S2_PER_IN * omega)


#: The frequencies the known answers below are worked out for, 1.3 in p-p at 6 Hz.
PASSIVE_DAMPING_OVERRIDES = (
    "frequency=6 Hz",
    "amplitude_pp=1.3 in",
    "sweep_frequencies=1 Hz,2 Hz,3 Hz,4 Hz,5 Hz",
    "rolloff_frequencies=7 Hz,8 Hz,9 Hz",
)


def passive_damping_signals(plan: Plan, spans: list[StepSpan], command_in: float) -> Signals:
    """Each frequency step: the plan's command, the motion achieved, and the force it took.

    The achieved motion is the command scaled by the flow limit and late by
    the loop delay; the rod force is that of the mass and dashpot moved so.
    """
    command, achieved, force = [], [], []
    for span in spans:
        if not span.name.endswith(" Hz"):
            continue
        hydraulic = plan.steps[span.index].hydraulic
        assert hydraulic is not None
        frequency = float(span.name.removesuffix(" Hz"))
        scale = achieved_amplitude_in(frequency, command_in) / command_in

        def commanded(tau: np.ndarray, waveform: Waveform = hydraulic.waveform) -> np.ndarray:
            return waveform.value(tau) / IN_M

        def moved(
            tau: np.ndarray, waveform: Waveform = hydraulic.waveform, scale: float = scale
        ) -> np.ndarray:
            late = np.clip(tau - LOOP_DELAY_S, 0.0, None)
            return scale * waveform.value(late) / IN_M

        def pushed(tau: np.ndarray, moved: Signal = moved) -> np.ndarray:
            step_s = 1e-5
            ahead, here, behind = moved(tau + step_s), moved(tau), moved(tau - step_s)
            velocity = (ahead - behind) / (2 * step_s)
            acceleration = (ahead - 2 * here + behind) / step_s**2
            return NUT_DAMPING_LBF_S_PER_IN * velocity + NUT_MASS_LBF_S2_PER_IN * acceleration

        command.append((span, lambda tau, c=commanded: ROD_REST_IN + c(tau)))
        achieved.append((span, lambda tau, m=moved: ROD_REST_IN + m(tau)))
        force.append((span, pushed))
    return {
        "displacement_command": piecewise(command, ROD_REST_IN),
        "displacement_feedback": piecewise(achieved, ROD_REST_IN),
        "axial_position": piecewise(achieved, ROD_REST_IN),
        "thrust_rod": piecewise(force),
        "thrust_bearing": piecewise(force),
        "pressure_supply": constant(2450.0),
    }


def test_passive_damping_impedance_amplitude_and_rolloff(tmp_path: Path) -> None:
    experiment = passive_damping.EXPERIMENT
    params = parameters(experiment, PASSIVE_DAMPING_OVERRIDES)
    plan = experiment.plan(params, stand())
    spans = lay_out(plan)
    command_in = params["amplitude_pp"] / IN_M / 2
    signals = passive_damping_signals(plan, spans, command_in)
    log = write_log(
        tmp_path / "passive_damping.h5",
        experiment,
        params,
        plan,
        spans,
        signals,
        noise={"thrust_rod": 40.0},
    )

    results = experiment.analyze(log, params, stand())

    rows = {row["frequency_hz"]: row for row in results["frequencies"]}
    assert sorted(rows) == [1, 2, 3, 4, 5, 6, 7, 8, 9]
    for frequency, row in rows.items():
        expected_amplitude = achieved_amplitude_in(frequency, command_in)
        assert row["command_amplitude_in"] == pytest.approx(command_in, rel=2e-3)
        assert row["achieved_amplitude_in"] == pytest.approx(expected_amplitude, rel=3e-3)
        assert row["amplitude_ratio"] == pytest.approx(expected_amplitude / command_in, rel=3e-3)
        assert row["lag_deg"] == pytest.approx(360 * frequency * LOOP_DELAY_S, abs=0.1)
        assert row["impedance_lbf_s_per_in"] == pytest.approx(
            impedance_lbf_s_per_in(frequency), rel=0.01
        )
        expected_phase = math.degrees(
            math.atan2(NUT_MASS_LBF_S2_PER_IN * TWO_PI * frequency, NUT_DAMPING_LBF_S_PER_IN)
        )
        assert row["impedance_phase_deg"] == pytest.approx(expected_phase, abs=0.5)
        demand_gal_min = TWO_PI * frequency * command_in * SMALL_CAP_AREA_IN2 * 60 / 231
        assert row["flow_demand_gal_min"] == pytest.approx(demand_gal_min, rel=1e-3)
        assert row["flow_limited"] is (demand_gal_min > 26)

    # 6 Hz at 1.3 in p-p needs 25.3 gal/min of the pump's 26: the last frequency it reaches.
    assert rows[6]["flow_demand_gal_min"] == pytest.approx(25.3, abs=0.05)
    assert results["pump_flow_gal_min"] == pytest.approx(26.0, rel=1e-6)
    assert results["test_amplitude_ratio"] == pytest.approx(1.0, rel=3e-3)
    assert results["test_impedance_lbf_s_per_in"] == pytest.approx(
        impedance_lbf_s_per_in(6.0), rel=0.01
    )
    # 7 Hz: 25.18 in/s of the 28.59 in/s the command asks for.
    assert rows[7]["amplitude_ratio"] == pytest.approx(0.8807, abs=3e-3)
    assert results["rolloff_frequency_hz"] == 7
    assert results["verdict"] == "reached the test amplitude (100%); rolls off from 7 Hz"


def test_passive_damping_stopped_before_the_test_frequency_says_so(tmp_path: Path) -> None:
    experiment = passive_damping.EXPERIMENT
    params = parameters(experiment, PASSIVE_DAMPING_OVERRIDES)
    plan = experiment.plan(params, stand())
    spans = until(lay_out(plan, {"6 Hz": "tripped"}), "6 Hz")
    tripped = spans[-1]
    spans[-1] = replace(tripped, t_end_s=tripped.t_start_s + 0.4)
    command_in = params["amplitude_pp"] / IN_M / 2
    signals = passive_damping_signals(plan, spans, command_in)
    log = write_log(
        tmp_path / "tripped.h5", experiment, params, plan, spans, signals, status="tripped"
    )

    results = experiment.analyze(log, params, stand())

    assert [row["frequency_hz"] for row in results["frequencies"]] == [1, 2, 3, 4, 5]
    assert results["test_amplitude_ratio"] is None
    assert results["rolloff_frequency_hz"] is None
    assert results["verdict"] == "the test frequency did not run to completion"


# --- stiff arm ------------------------------------------------------------------------------

#: Where the Temposonics reads the carriage with the stack unloaded.
CARRIAGE_REST_IN = 0.25


class DiskStack:
    """The stiff arm's stack after Almen–László (DIN 2092), with the DIN friction factor μ.

    Loading follows F0/(1 - μ), unloading F0/(1 + μ), F0 the frictionless law; in
    between the stack sticks (its deflection holds while the force turns round).
    """

    def __init__(self, friction: float) -> None:
        arm = stand().stiff_arm
        self.arm = arm
        self.friction = friction
        ratio = arm.outer_diameter_m / arm.inner_diameter_m
        k1 = (
            ((ratio - 1) / ratio) ** 2 / ((ratio + 1) / (ratio - 1) - 2 / math.log(ratio)) / math.pi
        )
        self.disc_scale_n = (
            4
            * arm.youngs_modulus_pa
            / (1 - arm.poisson_ratio**2)
            * arm.thickness_m**4
            / (k1 * arm.outer_diameter_m**2)
        )
        self.cone = arm.cone_height_m / arm.thickness_m
        flat_in = arm.in_series * arm.cone_height_m / IN_M
        self._grid_in = np.linspace(0.0, flat_in, 20001)
        self._grid_lbf = self.force_lbf(self._grid_in)

    def disc_force_n(self, squeeze_m: np.ndarray) -> np.ndarray:
        """One disc: F = K·u·[(h0/t - u)(h0/t - u/2) + 1], u = s/t."""
        u = np.asarray(squeeze_m) / self.arm.thickness_m
        return self.disc_scale_n * u * ((self.cone - u) * (self.cone - u / 2) + 1)

    def force_lbf(self, deflection_in: np.ndarray) -> np.ndarray:
        """Frictionless stack force: parallel discs add force, series discs share deflection."""
        squeeze_m = np.asarray(deflection_in) * IN_M / self.arm.in_series
        return self.arm.in_parallel * self.disc_force_n(squeeze_m) * LBF_PER_N

    def energy_in_lbf(self, deflection_in: float) -> float:
        """∫F0 dx from flat-free to `deflection_in`, in closed form."""
        arm = self.arm
        u = deflection_in * IN_M / arm.in_series / arm.thickness_m
        a = self.cone
        per_disc_j = (
            self.disc_scale_n * arm.thickness_m * ((a**2 + 1) * u**2 / 2 - a * u**3 / 2 + u**4 / 8)
        )
        return arm.in_parallel * arm.in_series * per_disc_j * LBF_PER_N / IN_M

    def stiffness_lbf_per_in(self, deflection_in: float) -> float:
        """Tangent stiffness of the frictionless law."""
        arm = self.arm
        u = deflection_in * IN_M / arm.in_series / arm.thickness_m
        a = self.cone
        slope_n_per_m = self.disc_scale_n / arm.thickness_m * ((a**2 + 1) - 3 * a * u + 1.5 * u**2)
        return arm.in_parallel / arm.in_series * slope_n_per_m * LBF_PER_N * IN_M

    def deflection_in(self, frictionless_force_lbf: np.ndarray | float) -> np.ndarray:
        """Inverse of the frictionless law (it rises all the way to flat for h0/t = 0.35)."""
        return np.asarray(np.interp(frictionless_force_lbf, self._grid_lbf, self._grid_in))

    def loading_in(self, force_lbf: float) -> float:
        """Deflection on the loading branch."""
        return float(self.deflection_in(force_lbf * (1 - self.friction)))

    def unloading_in(self, force_lbf: float) -> float:
        """Deflection on the unloading branch."""
        return float(self.deflection_in(force_lbf * (1 + self.friction)))

    def follow(self, force_lbf: np.ndarray) -> np.ndarray:
        """Deflection along a force history: kept between the branches, moved only by them."""
        low = self.deflection_in(force_lbf * (1 - self.friction))
        high = self.deflection_in(force_lbf * (1 + self.friction))
        deflection = np.empty_like(force_lbf)
        now = 0.0
        for i in range(force_lbf.size):
            now = min(max(now, low[i]), high[i])
            deflection[i] = now
        return deflection

    def steady_loop_area_in_lbf(self, preload_lbf: float, peak_lbf: float) -> float:
        """∮F dx of a cycle from the preload to the peak and back, once the stack has turned.

        The loop runs up the loading branch from where unloading left the stack
        and down the unloading branch from where loading left it, so its area is
        (1/(1-μ) - 1/(1+μ))·∫F0 dx between those two deflections.
        """
        mu = self.friction
        bottom, top = self.unloading_in(preload_lbf), self.loading_in(peak_lbf)
        return 2 * mu / (1 - mu**2) * (self.energy_in_lbf(top) - self.energy_in_lbf(bottom))


def stiff_arm_log(
    tmp_path: Path,
    friction: float,
    tripped_after_cycles: float | None = None,
    overrides: tuple[str, ...] = (),
    reached: float = 1.0,
) -> tuple[Path, DiskStack, ParameterSet]:
    """A stiff-arm run of the default plan on a stack with friction factor `friction`.

    With `tripped_after_cycles` the run trips that many load cycles in; the
    rod's force is `reached` times the command's.
    """
    experiment = stiff_arm.EXPERIMENT
    params = parameters(experiment, overrides)
    stand_config = stand()
    plan = experiment.plan(params, stand_config)
    spans = lay_out(plan)
    if tripped_after_cycles is not None:
        spans = until(lay_out(plan, {"load cycles": "tripped"}), "load cycles")
        ended_s = spans[-1].t_start_s + tripped_after_cycles / params["frequency"]
        spans[-1] = replace(spans[-1], t_end_s=ended_s)
    stack = DiskStack(friction)
    command_lbf = hydraulic_command(plan, spans, LBF_PER_N)

    def rod_lbf(t_s: np.ndarray) -> np.ndarray:
        return reached * command_lbf(t_s)

    frame_in_per_lbf = 1 / (stand_config.load_train.frame_stiffness_n_per_m * IN_M * LBF_PER_N)

    def carriage_in(t_s: np.ndarray) -> np.ndarray:
        force = rod_lbf(t_s)
        return CARRIAGE_REST_IN + stack.follow(force) + force * frame_in_per_lbf

    signals: Signals = {
        "thrust_rod": rod_lbf,
        "thrust_bearing": rod_lbf,
        "axial_position": carriage_in,
        "force_command": rod_lbf,
        "force_feedback": rod_lbf,
        "pressure_supply": constant(2450.0),
    }
    log = write_log(
        tmp_path / f"stiff_arm_{friction:g}.h5",
        experiment,
        params,
        plan,
        spans,
        signals,
        noise={"thrust_rod": 40.0, "axial_position": 0.005},
        status="completed" if tripped_after_cycles is None else "tripped",
    )
    return log, stack, params


def test_disk_stack_reference_matches_the_catalogue() -> None:
    """DIN 2093 series A, De = 200 mm: a disc carries 183 kN at three quarters of h0."""
    stack = DiskStack(0.0)
    three_quarters_m = 0.75 * stack.arm.cone_height_m
    assert float(stack.disc_force_n(np.array(three_quarters_m))) == pytest.approx(183e3, rel=0.005)


def test_stiff_arm_stiffness_hysteresis_and_law(tmp_path: Path) -> None:
    arm = stand().stiff_arm
    friction = arm.surface_friction * (arm.in_parallel - 1) + arm.edge_friction
    log, stack, params = stiff_arm_log(tmp_path, friction)

    results = stiff_arm.EXPERIMENT.analyze(log, params, stand())

    preload_lbf, peak_lbf = params["preload"] * LBF_PER_N, params["peak_force"] * LBF_PER_N
    start_in = stack.loading_in(preload_lbf)
    top_in = stack.loading_in(peak_lbf)
    # Maxima of noisy samples sit a few standard deviations (and half a code) high.
    assert peak_lbf <= results["peak_force_lbf"] <= peak_lbf + 4 * 40.0 + 61.0 / 2
    travel_in = top_in - start_in
    assert travel_in <= results["peak_deflection_in"] <= travel_in + 4 * 0.005 + 0.0098 / 2
    assert results["secant_stiffness_lbf_per_in"] == pytest.approx(
        (peak_lbf - preload_lbf) / travel_in, rel=0.03
    )
    # A degressive spring: the fitted stiffness lies between its tangents at the ends.
    stiffest = stack.stiffness_lbf_per_in(start_in) / (1 - friction)
    softest = stack.stiffness_lbf_per_in(top_in) / (1 - friction)
    assert softest < results["stiffness_lbf_per_in"] < stiffest

    loops = results["hysteresis_loop_area_in_lbf"]
    assert len(loops) == params["cycles"]
    steady = stack.steady_loop_area_in_lbf(preload_lbf, peak_lbf)
    for area in loops[1:]:
        assert area == pytest.approx(steady, rel=0.02)
    # The first cycle starts on the loading branch, not where unloading leaves the stack.
    assert loops[0] == pytest.approx(first_loop_area_in_lbf(stack, preload_lbf, peak_lbf), rel=0.02)
    work = (peak_lbf + preload_lbf) / 2 * travel_in
    assert results["hysteresis_loss_ratio"] == pytest.approx(steady / work, rel=0.03)

    assert results["loading_above_law"] is True
    assert results["unloading_below_law"] is True
    assert results["verdict"] == "hysteresis shown"


def test_stiff_arm_tripped_mid_cycles_keeps_its_whole_loops_and_says_incomplete(
    tmp_path: Path,
) -> None:
    arm = stand().stiff_arm
    friction = arm.surface_friction * (arm.in_parallel - 1) + arm.edge_friction
    log, stack, params = stiff_arm_log(tmp_path, friction, tripped_after_cycles=2.5)

    results = stiff_arm.EXPERIMENT.analyze(log, params, stand())

    loops = results["hysteresis_loop_area_in_lbf"]
    assert len(loops) == 2
    preload_lbf, peak_lbf = params["preload"] * LBF_PER_N, params["peak_force"] * LBF_PER_N
    assert loops[1] == pytest.approx(stack.steady_loop_area_in_lbf(preload_lbf, peak_lbf), rel=0.02)
    assert results["verdict"] == "incomplete: the load cycles did not finish"


def test_stiff_arm_counts_every_cycle_when_a_period_is_not_a_whole_number_of_samples(
    tmp_path: Path,
) -> None:
    """0.27 Hz at 1 kHz is 3703.7 samples a cycle: rounded up, five of them overrun the step."""
    log, _, params = stiff_arm_log(tmp_path, 0.05, overrides=("frequency=0.27 Hz",))
    results = stiff_arm.EXPERIMENT.analyze(log, params, stand())
    assert len(results["hysteresis_loop_area_in_lbf"]) == params["cycles"]
    assert results["verdict"] == "hysteresis shown"


def test_stiff_arm_cycles_short_of_their_peak_say_so(tmp_path: Path) -> None:
    log, _, params = stiff_arm_log(tmp_path, 0.05, reached=0.9)
    results = stiff_arm.EXPERIMENT.analyze(log, params, stand())
    assert results["commanded_peak_force_lbf"] == pytest.approx(80e3)
    assert results["verdict"] == (
        "hysteresis shown, but short of the test load: the cycles reached 72.1 kip of the"
        " 80.0 kip commanded (too fast for the valve's flow?)"
    )


def first_loop_area_in_lbf(stack: DiskStack, preload_lbf: float, peak_lbf: float) -> float:
    """The first cycle closed by a straight line back to its start, by the shoelace formula."""
    up = np.linspace(preload_lbf, peak_lbf, 20001)
    down = up[::-1]
    force = np.concatenate([up, down])
    deflection = stack.follow(np.concatenate([np.zeros(1), force]))[1:]
    closed_x, closed_f = np.append(deflection, deflection[0]), np.append(force, force[0])
    return float(0.5 * abs(np.sum(closed_x[:-1] * closed_f[1:] - closed_x[1:] * closed_f[:-1])))


def test_stiff_arm_without_friction_follows_the_law_and_shows_no_loop(tmp_path: Path) -> None:
    log, _, params = stiff_arm_log(tmp_path, 0.0)

    results = stiff_arm.EXPERIMENT.analyze(log, params, stand())

    # Only the position noise through the stiffness: 0.0057 in rms × 83 klbf/in of 80 kip.
    assert results["law_rms_difference_percent"] < 1.0
    assert max(results["hysteresis_loop_area_in_lbf"]) < 40
    assert results["hysteresis_loss_ratio"] < 0.002
    assert results["verdict"] == "no hysteresis measured"


# --- transverse -----------------------------------------------------------------------------

#: Nut torque while the motor drives out against the 30 kip, while the load drives it back, at rest.
NUT_TORQUE_OUT_IN_LBF = 2810.0
NUT_TORQUE_BACK_IN_LBF = 1860.0
NUT_TORQUE_REST_IN_LBF = 2387.0
#: A worn nut: torque up 0.2 % and deflection up 0.0001 in with every cycle.
WEAR_TORQUE_PER_CYCLE = 0.002
WEAR_DEFLECTION_IN_PER_CYCLE = 1e-4
#: How far the held axial load swings about its command over each cycle of strokes.
AXIAL_SWING_LBF = 2000.0
#: The screw's bending stiffness at the nut, which the side load deflects.
SCREW_LATERAL_LBF_PER_IN = 25_000.0
TRANSVERSE_OVERRIDES = ("cycles=20", "stroke=2 in")


@dataclass(frozen=True)
class TransverseRun:
    """A synthetic transverse log and the numbers it was built from."""

    log: Path
    params: ParameterSet
    period_s: float
    stroking_s: float
    first_cycle_s: float
    torque_rate_per_s: float
    deflection_in_per_s: float

    def cycle_torque_in_lbf(self, out_s: float, back_s: float, rest_s: float) -> float:
        """Mean nut torque over a stretch of that much outward, return and resting time."""
        total = (
            NUT_TORQUE_OUT_IN_LBF * out_s
            + NUT_TORQUE_BACK_IN_LBF * back_s
            + NUT_TORQUE_REST_IN_LBF * rest_s
        )
        return total / (out_s + back_s + rest_s)


def stroke_travel_s(params: ParameterSet) -> float:
    """One stroke: the section at `speed`, plus the v/a it loses speeding up and slowing down.

    2 in at 6 in/s is 0.333 s; at 100 in/s^2 the nut takes 60 ms to reach
    speed and 60 ms to stop, covering 0.18 in each time, 0.06 s more in all.
    """
    return params["stroke"] / params["speed"] + params["speed"] / params["acceleration"]


def transverse_run(
    tmp_path: Path, worn: bool, hold: tuple[float, float] | None = None
) -> TransverseRun:
    """Twenty round trips over 2 in against 30 kip with 1000 lbf of side load.

    The nut torque follows the plan's motion (out, back or at rest); a worn
    nut's torque and deflection grow linearly with time from the first cycle.
    `hold` (seconds into the stroking step, seconds held) stops the strokes
    there, as an operator's hold does, and the plan goes on after it.
    """
    experiment = transverse.EXPERIMENT
    params = parameters(experiment, TRANSVERSE_OVERRIDES)
    stand_config = stand()
    plan = experiment.plan(params, stand_config)
    spans = lay_out(plan)
    held_at_s, held_s = hold if hold is not None else (math.inf, 0.0)
    events: list[Event] = []
    if hold is not None:
        stroking_index = span_of(spans, "stroking").index
        spans = [
            span
            if span.index < stroking_index
            else replace(
                span,
                t_start_s=span.t_start_s + (held_s if span.index > stroking_index else 0.0),
                t_end_s=span.t_end_s + held_s,
            )
            for span in spans
        ]
        hold_start_s = span_of(spans, "stroking").t_start_s + held_at_s
        events = [
            Event(hold_start_s, "warning", "hold", "operator", "held by Ctrl-C: commands frozen"),
            Event(hold_start_s + held_s, "info", "resume", "operator", "resumed"),
        ]

    def plan_time(tau: np.ndarray) -> np.ndarray:
        """Time on the plan's clock: it stands still while held."""
        return np.where(tau < held_at_s, tau, np.maximum(tau - held_s, held_at_s))

    stroking = span_of(spans, "stroking")
    motor = plan.steps[stroking.index].motor
    assert motor is not None
    travel_s = stroke_travel_s(params)
    period_s = 2 * (travel_s + params["dwell"])
    # Whatever the plan does before its first whole cycle, it does as much after its last.
    first_cycle_s = (stroking.duration_s - params["cycles"] * period_s) / 2
    torque_rate = WEAR_TORQUE_PER_CYCLE / period_s if worn else 0.0
    deflection_rate = WEAR_DEFLECTION_IN_PER_CYCLE / period_s if worn else 0.0

    def nut_torque(wall_tau: np.ndarray) -> np.ndarray:
        step_s = 1e-4
        tau = plan_time(wall_tau)
        motion = motor.waveform.value(tau + step_s) - motor.waveform.value(tau - step_s)
        held = (wall_tau >= held_at_s) & (wall_tau < held_at_s + held_s)
        motion = np.where(held, 0.0, motion)
        torque = np.select(
            [motion > 1e-9, motion < -1e-9],
            [NUT_TORQUE_OUT_IN_LBF, NUT_TORQUE_BACK_IN_LBF],
            NUT_TORQUE_REST_IN_LBF,
        )
        return torque * (1 + torque_rate * (tau - first_cycle_s))

    arm_lbf = piecewise(
        [(stroking, lambda tau: nut_torque(tau) / 2 / TORQUE_ARM_RADIUS_IN)],
        NUT_TORQUE_REST_IN_LBF / 2 / TORQUE_ARM_RADIUS_IN,
    )
    side_lbf = params["side_load"] * LBF_PER_N
    side_load_on = span_of(spans, "side load").t_start_s
    side_load_off = span_of(spans, "release side load").t_start_s

    def side_load(t_s: np.ndarray) -> np.ndarray:
        return np.where((t_s >= side_load_on) & (t_s < side_load_off), side_lbf, 0.0)

    def deflection(t_s: np.ndarray) -> np.ndarray:
        in_step_s = np.clip(t_s - stroking.t_start_s, 0.0, stroking.duration_s)
        worn_for_s = plan_time(in_step_s) - first_cycle_s
        return side_load(t_s) / SCREW_LATERAL_LBF_PER_IN + deflection_rate * worn_for_s

    axial_lbf = hydraulic_command(plan, spans, LBF_PER_N)
    cycles_s = params["cycles"] * period_s

    def thrust_rod(t_s: np.ndarray) -> np.ndarray:
        """The held load, swinging by AXIAL_SWING_LBF over each whole cycle while the nut moves."""
        wall_tau = t_s - stroking.t_start_s
        in_cycle_s = plan_time(wall_tau) - first_cycle_s
        held = (wall_tau >= held_at_s) & (wall_tau < held_at_s + held_s)
        swinging = (in_cycle_s >= 0) & (in_cycle_s < cycles_s) & ~held
        swing = AXIAL_SWING_LBF * np.sin(2 * np.pi * in_cycle_s / period_s)
        return axial_lbf(t_s) + np.where(swinging, swing, 0.0)

    signals: Signals = {
        "thrust_rod": thrust_rod,
        "thrust_bearing": axial_lbf,
        "force_command": axial_lbf,
        "force_feedback": axial_lbf,
        "side_load": side_load,
        "transverse_deflection": deflection,
        "torque_arm_1": arm_lbf,
        "torque_arm_2": arm_lbf,
    }
    log = write_log(
        tmp_path / f"transverse_{'worn' if worn else 'healthy'}.h5",
        experiment,
        params,
        plan,
        spans,
        signals,
        events=events,
        noise={"torque_arm_1": 0.6, "torque_arm_2": 0.6, "transverse_deflection": 1.2e-4},
    )
    return TransverseRun(
        log,
        params,
        period_s,
        stroking.duration_s - held_s,
        first_cycle_s,
        torque_rate,
        deflection_rate,
    )


@pytest.mark.parametrize("worn", [False, True], ids=["healthy", "worn"])
def test_transverse_side_load_deflection_torque_and_wear(tmp_path: Path, worn: bool) -> None:
    run = transverse_run(tmp_path, worn)
    check_transverse_results(run, worn)


def test_an_operator_s_hold_mid_stroke_leaves_the_cycles_and_the_wear_trend_as_they_were(
    tmp_path: Path,
) -> None:
    """Held 2.3 s in the fifth cycle: the cycles are counted on the plan's clock, hold taken out.

    A cycle lasts 1.187 s (2 in out and back at 6 in/s, 60 ms to reach speed
    and 60 ms to stop each way, 0.2 s at each end), the first starting 0.227 s
    into the step: 5.175 s is 0.2 s into the fifth cycle's outward stroke.
    """
    run = transverse_run(tmp_path, worn=False, hold=(5.175, 2.3))
    check_transverse_results(run, worn=False, whole_step=False)


def check_transverse_results(run: TransverseRun, worn: bool, whole_step: bool = True) -> None:
    """The analysis against the numbers the synthetic run was built from."""
    params = run.params

    results = transverse.EXPERIMENT.analyze(run.log, params, stand())

    cycles = params["cycles"]
    assert results["cycles_planned"] == cycles
    assert results["cycles_completed"] == cycles
    assert results["side_load_lbf"] == pytest.approx(1000.0, abs=0.5)
    assert results["axial_load_lbf"] == pytest.approx(30_000.0, abs=15)
    # within two of the 12-bit codes (49 lbf each) and the cell's noise
    assert results["axial_load_min_lbf"] == pytest.approx(30_000.0 - AXIAL_SWING_LBF, abs=100)
    assert results["axial_load_max_lbf"] == pytest.approx(30_000.0 + AXIAL_SWING_LBF, abs=100)
    assert results["axial_load_target_lbf"] == pytest.approx(30_000.0, rel=1e-9)
    assert results["side_load_percent_of_axial"] == pytest.approx(100 / 30, rel=2e-3)

    # Each whole cycle: one travel out, one back, a dwell at each end.
    travel_s = stroke_travel_s(params)
    cycle_torque = run.cycle_torque_in_lbf(travel_s, travel_s, 2 * params["dwell"])
    torque_rise = cycle_torque * run.torque_rate_per_s * run.period_s
    deflection_rise = run.deflection_in_per_s * run.period_s
    rest_in = 1000.0 / SCREW_LATERAL_LBF_PER_IN
    mid_cycle = np.arange(cycles) + 0.5
    # The mean over a cycle of a quantity growing linearly in time is its value at mid-cycle.
    assert results["nut_torque_per_cycle_in_lbf"] == pytest.approx(
        cycle_torque + torque_rise * mid_cycle, rel=2e-3
    )
    assert results["deflection_per_cycle_in"] == pytest.approx(
        rest_in + deflection_rise * mid_cycle, abs=1e-5
    )
    # Over the whole step, lead-in and lead-out included (a held step's mean holds the hold).
    lead_s = run.first_cycle_s
    if not whole_step:
        return
    mid_step_s = run.stroking_s / 2 - lead_s
    assert results["transverse_deflection_mean_in"] == pytest.approx(
        rest_in + run.deflection_in_per_s * mid_step_s, abs=1e-5
    )
    highest_in = rest_in + run.deflection_in_per_s * (run.stroking_s - lead_s)
    # The largest of 40 000 noisy samples: within 5.5 standard deviations and a code.
    assert (
        highest_in <= results["transverse_deflection_max_in"] <= highest_in + 5.5 * 1.2e-4 + 1.22e-4
    )
    step_torque = run.cycle_torque_in_lbf(
        cycles * travel_s + lead_s, cycles * travel_s + lead_s, cycles * 2 * params["dwell"]
    )
    assert results["nut_torque_mean_in_lbf"] == pytest.approx(
        step_torque * (1 + run.torque_rate_per_s * mid_step_s), rel=2e-3
    )

    trend = results["wear_trend"]
    torque_trend, deflection_trend = trend["nut_torque"], trend["transverse_deflection"]
    if worn:
        assert torque_trend["slope_per_100_cycles"] == pytest.approx(100 * torque_rise, rel=0.03)
        assert deflection_trend["slope_per_100_cycles"] == pytest.approx(
            100 * deflection_rise, rel=0.03
        )
        # Growth over the run, 19 cycles on the first: 3.8 % of torque, 4.7 % of deflection.
        assert torque_trend["growth"] == pytest.approx(19 * torque_rise / cycle_torque, rel=0.05)
        assert deflection_trend["growth"] == pytest.approx(19 * deflection_rise / rest_in, rel=0.05)
        assert torque_trend["significant"] is True
        assert deflection_trend["significant"] is True
        assert results["wear_shown"] is True
        assert results["verdict"] == "wear shown"
    else:
        for flat in (torque_trend, deflection_trend):
            assert abs(flat["slope_per_100_cycles"]) < 3 * flat["stderr"]
            assert abs(flat["growth"]) < 0.002
            assert flat["significant"] is False
        assert results["wear_shown"] is False
        assert results["verdict"] == "no wear shown"


# --- friction -------------------------------------------------------------------------------

IN_LBF_NM = 0.112984829
#: Two-sided normal quantiles of 95 % and 99.9 %.
Z_95, Z_999 = 1.959964, 3.290527
#: Motor rotor and screw together, for the torque that spins them up at each step's start.
SPIN_INERTIA_KG_M2 = 0.0245
SPIN_UP_S = 0.04


#: Viscous coefficient of the synthetic screw. The stand's 0.02 in·lbf·s/rad adds at most
#: 1.3 in·lbf at 5 in/s, a quarter of one code of the 7500 in·lbf torque channel, and with
#: noise that dithers the codes the plan's points pin it to about ±15 % only; five times
#: that they pin to a few per cent.
VISCOUS_NM_S_PER_RAD = 0.1 * IN_LBF_NM
#: The motor's own viscous loss: its torque reading exceeds the shaft's by this times ω.
MOTOR_VISCOUS_NM_S_PER_RAD = 0.05


def friction_truth() -> dict[str, float]:
    """The six parameters of the friction law, from the stand's screw (SI), viscous aside.

    Coulomb includes the preloaded nut's drag, preload·L·(1/η - 1); the load
    slopes are L/η + c_L driving and L·η′ - c_L back-driven, L the lead per radian.
    """
    screw = stand().screw
    lead_per_rad = screw.lead_m / TWO_PI
    law = screw.friction
    preload_drag = screw.preload_n * lead_per_rad * (1 / screw.efficiency_driving - 1)
    return {
        "coulomb_torque_nm": law.coulomb_torque_nm + preload_drag,
        "stribeck_torque_nm": law.stribeck_torque_nm,
        "stribeck_speed_rad_s": law.stribeck_speed_rad_s,
        "viscous_nm_s_per_rad": VISCOUS_NM_S_PER_RAD,
        "driving_slope_m": lead_per_rad / screw.efficiency_driving + law.load_coefficient_m,
        "backdriving_slope_m": lead_per_rad * screw.efficiency_backdriving - law.load_coefficient_m,
    }


def steady_torque_nm(truth: dict[str, float], speed: np.ndarray, force: np.ndarray) -> np.ndarray:
    """T = s·[C + S·exp(-(ω/ω_s)²) ± k·|F|] + b·ω: + k_d driving (F·ω < 0), - k_b back-driven."""
    sign = np.sign(speed)
    stribeck = truth["stribeck_torque_nm"] * np.exp(-((speed / truth["stribeck_speed_rad_s"]) ** 2))
    slope = np.where(force * speed > 0, -truth["backdriving_slope_m"], truth["driving_slope_m"])
    capacity = truth["coulomb_torque_nm"] + stribeck + slope * np.abs(force)
    return sign * capacity + truth["viscous_nm_s_per_rad"] * speed


def backdrive_force_n(truth: dict[str, float], speed: float, motor_torque_nm: float) -> float:
    """The push that back-drives the screw at `speed` against the motor's torque."""
    sign = math.copysign(1.0, speed)
    stribeck = truth["stribeck_torque_nm"] * math.exp(
        -((speed / truth["stribeck_speed_rad_s"]) ** 2)
    )
    linear_coulomb = (
        truth["coulomb_torque_nm"] + stribeck + truth["viscous_nm_s_per_rad"] * abs(speed)
    )
    resisting_nm = -sign * motor_torque_nm
    return sign * (linear_coulomb + resisting_nm) / truth["backdriving_slope_m"]


def friction_signals(plan: Plan, spans: list[StepSpan], truth: dict[str, float]) -> Signals:
    """Speed, axial load and the three torque readings of each step, spun up from rest.

    The motor's reading is the shaft's plus the motor's own viscous loss; the
    torque arms' two cells share the nut's steady reaction, the shaft torque.
    """
    speed_pieces, force_pieces, torque_pieces = [], [], []
    motor_pieces, arm_pieces = [], []
    arm_radius_m = stand().torque_arm.radius_m
    for span in spans:
        if span.index < 0:
            continue
        step = plan.steps[span.index]
        if step.motor is None:
            continue
        target = float(step.motor.waveform.value(np.zeros(1))[0])
        if step.motor.mode == "velocity":
            speed = target
            force = float(step.hydraulic.waveform.value(np.zeros(1))[0]) if step.hydraulic else 0.0
            torque = float(steady_torque_nm(truth, np.array(speed), np.array(force)))
        else:
            speed = nut_to_screw_rad(backdrive_velocity_m_s(plan, span), stand())
            force = backdrive_force_n(truth, speed, target)
            torque = target

        def spin(tau: np.ndarray, speed: float = speed) -> np.ndarray:
            return speed * (1 - np.exp(-tau / SPIN_UP_S)) / TWO_PI

        def push(tau: np.ndarray, force: float = force) -> np.ndarray:
            return np.full(tau.shape, force * LBF_PER_N)

        def twist(tau: np.ndarray, speed: float = speed, torque: float = torque) -> np.ndarray:
            spin_up = SPIN_INERTIA_KG_M2 * speed / SPIN_UP_S * np.exp(-tau / SPIN_UP_S)
            return (torque + spin_up) / IN_LBF_NM

        def motor(tau: np.ndarray, speed: float = speed, torque: float = torque) -> np.ndarray:
            spin_up = SPIN_INERTIA_KG_M2 * speed / SPIN_UP_S * np.exp(-tau / SPIN_UP_S)
            return torque + spin_up + MOTOR_VISCOUS_NM_S_PER_RAD * TWO_PI * spin(tau, speed)

        def arm(tau: np.ndarray, torque: float = torque) -> np.ndarray:
            return np.full(tau.shape, torque / (2 * arm_radius_m) * LBF_PER_N)

        speed_pieces.append((span, spin))
        force_pieces.append((span, push))
        torque_pieces.append((span, twist))
        motor_pieces.append((span, motor))
        arm_pieces.append((span, arm))
    load_lbf = hydraulic_command(plan, spans, LBF_PER_N)
    moving = piecewise(force_pieces, math.nan)

    def axial_lbf(t_s: np.ndarray) -> np.ndarray:
        values = moving(t_s)
        return np.where(np.isnan(values), load_lbf(t_s), values)

    return {
        "screw_speed": piecewise(speed_pieces),
        "thrust_bearing": axial_lbf,
        "thrust_rod": axial_lbf,
        "shaft_torque": piecewise(torque_pieces),
        "motor_torque": piecewise(motor_pieces),
        "torque_arm_1": piecewise(arm_pieces),
        "torque_arm_2": piecewise(arm_pieces),
    }


def backdrive_velocity_m_s(plan: Plan, span: StepSpan) -> float:
    """Nut velocity of a back-drive stroke: its displacement ramp's travel over its time."""
    hydraulic = plan.steps[span.index].hydraulic
    assert hydraulic is not None
    duration_s = hydraulic.waveform.duration_s
    start, end = hydraulic.waveform.value(np.array([0.0, duration_s]))
    return float(end - start) / duration_s


def within_interval(truth: float, fitted: dict[str, Any]) -> bool:
    """True when the truth lies within the fit's interval stretched from 95 % to 99.9 %.

    A 95 % interval misses one draw in twenty and this test checks eight of
    them on one noise draw; at 99.9 % a miss means the interval is too narrow.
    """
    low, high = fitted["ci95"]
    half_width_999 = (high - low) / 2 * Z_999 / Z_95
    return abs(fitted["value"] - truth) <= half_width_999


def test_friction_fit_recovers_the_law(tmp_path: Path) -> None:
    experiment = friction.EXPERIMENT
    params = parameters(experiment)
    stand_config = stand()
    plan = experiment.plan(params, stand_config)
    spans = lay_out(plan)
    truth = friction_truth()
    log = write_log(
        tmp_path / "friction.h5",
        experiment,
        params,
        plan,
        spans,
        friction_signals(plan, spans, truth),
        noise={
            "shaft_torque": 2.5,
            "thrust_bearing": 35.0,
            "torque_arm_1": 0.5,
            "torque_arm_2": 0.5,
        },
    )

    results = experiment.analyze(log, params, stand_config)

    speeds, loads = len(params["speeds"]), len(params["axial_loads"])
    assert results["angular_points"] == 2 * speeds * loads
    assert results["linear_points"] == 2 * len(params["backdrive_torques"])
    assert results["converged"] is True
    assert results["verdict"] == "fitted"
    for name, expected in truth.items():
        fitted = results["parameters"][name]
        assert fitted["value"] == pytest.approx(expected, rel=0.03), name
        assert within_interval(expected, fitted), name
    lead_per_rad = stand_config.screw.lead_m / TWO_PI
    assert results["apparent_efficiency_driving"] == pytest.approx(
        lead_per_rad / truth["driving_slope_m"], rel=0.01
    )
    assert results["apparent_efficiency_backdriving"] == pytest.approx(
        truth["backdriving_slope_m"] / lead_per_rad, rel=0.01
    )

    # One back-drive speed: Stribeck and viscous fold into the linear-drive Coulomb term.
    backdrive_rad_s = nut_to_screw_rad(params["backdrive_speed"], stand_config)
    linear_coulomb = (
        truth["coulomb_torque_nm"]
        + truth["stribeck_torque_nm"]
        * math.exp(-((backdrive_rad_s / truth["stribeck_speed_rad_s"]) ** 2))
        + truth["viscous_nm_s_per_rad"] * backdrive_rad_s
    )
    linear = results["linear_drive"]["parameters"]
    for name, expected in (
        ("coulomb_torque_nm", linear_coulomb),
        ("backdriving_slope_m", truth["backdriving_slope_m"]),
    ):
        assert linear[name]["value"] == pytest.approx(expected, rel=0.03), name
        assert within_interval(expected, linear[name]), name

    # The motor's reading carries its own viscous loss on top of the screw's; the torque
    # arms read the nut's reaction, the same law as the in-line sensor.
    sources = results["torque_sources"]
    motor, nut = sources["motor_current"], sources["nut_reaction"]
    assert motor["points"] == nut["points"] == results["angular_points"]
    assert motor["verdict"] == nut["verdict"] == "fitted"
    viscous_in_lbf = truth["viscous_nm_s_per_rad"] / IN_LBF_NM
    motor_viscous_in_lbf = MOTOR_VISCOUS_NM_S_PER_RAD / IN_LBF_NM
    assert motor["stand_units"]["viscous_in_lbf_s_per_rad"] == pytest.approx(
        viscous_in_lbf + motor_viscous_in_lbf, rel=0.03
    )
    coulomb_in_lbf = truth["coulomb_torque_nm"] / IN_LBF_NM
    for source in (motor, nut):
        assert source["stand_units"]["coulomb_torque_in_lbf"] == pytest.approx(
            coulomb_in_lbf, rel=0.03
        )
    assert nut["stand_units"]["viscous_in_lbf_s_per_rad"] == pytest.approx(viscous_in_lbf, rel=0.05)
    driven = [point for point in results["steady_points"] if point["step"].startswith("drive ")]
    motor_loss_in_lbf = np.array([p["speed_rad_s"] for p in driven]) * motor_viscous_in_lbf
    assert motor["rms_difference_in_lbf"] == pytest.approx(
        float(np.sqrt(np.mean(motor_loss_in_lbf**2))), rel=0.03
    )
    assert nut["rms_difference_in_lbf"] < 0.5


# --- duty cycle -----------------------------------------------------------------------------

#: The drive's armature voltage and current through the profile: 120 V, 10 A ± 6 A at 0.5 Hz.
ARMATURE_V = 120.0
CURRENT_MEAN_A, CURRENT_SWING_A, CURRENT_HZ = 10.0, 6.0, 0.5
#: When the flux-weakening fault strikes (k_m to 70 %) and how fast the estimate follows.
FLUX_FAULT_S = 9.0
KM_SETTLE_S = 0.2
KM_NOMINAL = 3.0


def duty_cycle_log(
    tmp_path: Path, lag_deg: float, flux_weakened: bool
) -> tuple[Path, ParameterSet, Plan, list[StepSpan]]:
    """The standard profile followed late by `lag_deg` at 1 Hz: a pure delay of lag/360 s."""
    experiment = duty_cycle.EXPERIMENT
    params = parameters(experiment)
    plan = experiment.plan(params, stand())
    spans = lay_out(plan)
    delay_s = lag_deg / 360.0
    segments = []
    for span in spans:
        motor = plan.steps[span.index].motor if span.index >= 0 else None
        if motor is not None:
            segments.append((span, motor.waveform))
    profile_start, profile_end = segments[0][0].t_start_s, segments[-1][0].t_end_s

    def position_rev(t_s: np.ndarray) -> np.ndarray:
        """The commanded screw angle; the drive is in velocity mode (no position) before."""
        values = np.where(t_s < profile_start, math.nan, 0.0)
        for span, waveform in segments:
            inside = (t_s >= span.t_start_s) & (t_s < span.t_end_s)
            values[inside] = waveform.value(t_s[inside] - span.t_start_s) / TWO_PI
        return values

    def screw_rev(t_s: np.ndarray) -> np.ndarray:
        return np.nan_to_num(position_rev(t_s - delay_s), nan=0.0)

    def current_a(t_s: np.ndarray) -> np.ndarray:
        inside = (t_s >= profile_start) & (t_s < profile_end)
        swing = CURRENT_SWING_A * np.sin(TWO_PI * CURRENT_HZ * (t_s - profile_start))
        return np.where(inside, CURRENT_MEAN_A + swing, 0.0)

    def km_fraction(t_s: np.ndarray) -> np.ndarray:
        since = np.clip(t_s - FLUX_FAULT_S, 0.0, None) if flux_weakened else np.zeros(t_s.shape)
        fraction = 1.0 - 0.3 * (1.0 - np.exp(-since / KM_SETTLE_S))
        return np.where(t_s < FIRST_STEP_S, math.nan, fraction)

    def read_until_plan_end(signal: Signal) -> Signal:
        """The drive as the runner logs it: disabled after the plan, so NaN (not read)."""
        return lambda t_s: np.where(t_s < spans[-1].t_end_s, signal(t_s), math.nan)

    load_lbf = hydraulic_command(plan, spans, LBF_PER_N)
    signals: Signals = {
        "control/motor_position_command": position_rev,
        "screw_angle": read_until_plan_end(screw_rev),
        "control/motor_current": read_until_plan_end(current_a),
        "control/motor_voltage": read_until_plan_end(constant(ARMATURE_V)),
        "drive_current": read_until_plan_end(current_a),
        "force_command": load_lbf,
        "force_feedback": load_lbf,
        "thrust_rod": load_lbf,
        "thrust_bearing": load_lbf,
        "km_fraction": km_fraction,
        "km": lambda t_s: KM_NOMINAL * km_fraction(t_s),
    }
    events = []
    if flux_weakened:
        # The estimate leaves the 85 % band 0.2 s·ln(0.3/0.15) after the fault.
        crossing_s = FLUX_FAULT_S + KM_SETTLE_S * math.log(2)
        band = "[2.55, 3.45] N*m/A"
        message = f"k_m estimate 2.55 N*m/A left its band {band}"
        events.append(Event(crossing_s, "warning", "km-out-of-band", "health", message))
    log = write_log(
        tmp_path / f"duty_cycle_{lag_deg:g}_{flux_weakened}.h5",
        experiment,
        params,
        plan,
        spans,
        signals,
        events=events,
        health_columns=[("km", "N*m/A"), ("km_fraction", "1"), ("fault", "1")],
    )
    return log, params, plan, spans


def step_ise_in2_s(step_in: float, edge_s: float, delay_s: float) -> float:
    """∫e² of a ramped step followed late: m²τ²(T - τ) on the plateau plus 2·m²τ³/3 at the edges."""
    slope = step_in / edge_s
    return slope**2 * delay_s**2 * (edge_s - delay_s) + 2 * slope**2 * delay_s**3 / 3


@pytest.mark.parametrize(
    ("lag_deg", "flux_weakened", "verdict"),
    [
        (12.0, False, "pass"),
        (25.0, False, "phase lag 25.0 deg at 1 Hz above target"),
        (12.0, True, "health: k_m estimate 2.55 N*m/A left its band [2.55, 3.45] N*m/A"),
    ],
    ids=["on-target", "lagging", "flux-weakened"],
)
def test_duty_cycle_lag_step_error_energy_and_health(
    tmp_path: Path, lag_deg: float, flux_weakened: bool, verdict: str
) -> None:
    log, params, _, spans = duty_cycle_log(tmp_path, lag_deg, flux_weakened)

    results = duty_cycle.EXPERIMENT.analyze(log, params, stand())

    delay_s = lag_deg / 360
    assert results["phase_lag_deg"] == pytest.approx(lag_deg, abs=0.05)
    assert results["phase_target_deg"] == pytest.approx(20.0)
    assert results["phase_lag_ok"] is (lag_deg < 20)
    assert results["amplitude_ratio_1hz"] == pytest.approx(1.0, abs=1e-3)
    assert results["sine_amplitude_in"] == pytest.approx(0.5, rel=1e-3)
    # The step: 0.5 in in 0.1 s, so 5 in/s; followed `delay_s` late.
    assert results["step_ise_in2_s"] == pytest.approx(step_ise_in2_s(0.5, 0.1, delay_s), rel=0.01)
    assert results["tracking_max_in"] == pytest.approx(5.0 * delay_s, rel=1e-3)
    assert 0 < results["tracking_rms_in"] < results["tracking_max_in"]

    segments = [span for span in spans if span.index >= 0 and span.name not in ("load", "unload")]
    profile_s = segments[-1].t_end_s - segments[0].t_start_s
    assert profile_s == pytest.approx(15 + 2 / 3)
    omega = TWO_PI * CURRENT_HZ
    charge = (
        CURRENT_MEAN_A * profile_s + CURRENT_SWING_A * (1 - math.cos(omega * profile_s)) / omega
    )
    assert results["motor_energy_j"] == pytest.approx(ARMATURE_V * charge, rel=1e-3)
    assert results["motor_current_peak_a"] == pytest.approx(16.0, rel=1e-4)
    assert results["motor_peak_power_w"] == pytest.approx(16.0 * ARMATURE_V, rel=1e-4)
    a, b = CURRENT_MEAN_A, CURRENT_SWING_A
    square_integral = (
        a**2 * profile_s
        + b**2 * (profile_s / 2 - math.sin(2 * omega * profile_s) / (4 * omega))
        + 2 * a * b * (1 - math.cos(omega * profile_s)) / omega
    )
    read_s = spans[-1].t_end_s  # the drive is not read after the plan
    assert results["motor_current_rms_a"] == pytest.approx(
        math.sqrt(square_integral / read_s), rel=2e-3
    )

    assert results["health_fault"] is flux_weakened
    if flux_weakened:
        assert results["km_fraction_final"] == pytest.approx(0.7, abs=1e-3)
        expected_s = FLUX_FAULT_S + KM_SETTLE_S * math.log(2)
        assert results["health_detection_time_s"] == pytest.approx(expected_s)
    else:
        assert results["km_fraction_final"] == pytest.approx(1.0)
        assert results["health_message"] == "no fault detected"
    assert results["verdict"] == verdict


# --- transient ------------------------------------------------------------------------------

#: A soft load train for the synthetic campaign: 0.1 in per 10 kip, moving 8° behind the force
#: at 6 Hz (the real train, near 1e6 lbf/in, moves about one Temposonics code at 10 kip).
TRAIN_LBF_PER_IN = 1.0e5
TRAIN_LAG_DEG = 8.0
NUT_REST_IN = 0.5
SCREW_LEAD_IN = 0.5
#: Screw turns while each level's transient back-drives it, and what stays when it settles.
#: How long into a transient step the screw starts to give: the load builds first. Later
#: than the step's first drive sample, which comes at the tick's newest scan.
BACKDRIVE_ONSET_S = 0.005
SMALL_BACKDRIVE_REV = {
    "L1": (0.02, 0.0),
    "L2": (0.04, 0.0),
    "L3": (0.05, 0.0),
    "startup": (0.08, 0.002),
    "shock": (0.1, 0.004),
}
LOCKNUT_PRELOAD_LBF = 60.0


def spherical_bearing_lbf(thrust_lbf: np.ndarray) -> np.ndarray:
    """The preloaded pair: preload + F/2 up to twice the preload, F above, never below 0."""
    shared = np.maximum(0.0, LOCKNUT_PRELOAD_LBF + thrust_lbf / 2)
    return np.where(thrust_lbf >= 2 * LOCKNUT_PRELOAD_LBF, thrust_lbf, shared)


def level_of(name: str) -> str:
    """The campaign level a step belongs to, from its name."""
    if name.startswith("startup"):
        return "startup"
    if name.startswith("design shock"):
        return "shock"
    return name.split(" ", maxsplit=1)[0]


def transient_signals(
    plan: Plan,
    spans: list[StepSpan],
    frequency_hz: float,
    backdrive_rev: dict[str, tuple[float, float]],
    load_gain: float = 1.0,
) -> Signals:
    """Forces as commanded, the nut's elastic give, and a back-drive bump in each transient.

    `backdrive_rev` gives per level the screw's turns out and the turns it is left off by;
    `load_gain` is the share of the command the load cells see (a loop that falls short).
    """
    command_lbf = hydraulic_command(plan, spans, LBF_PER_N)

    def rod_lbf(t_s: np.ndarray) -> np.ndarray:
        return load_gain * command_lbf(t_s)

    delay_s = TRAIN_LAG_DEG / 360 / frequency_hz
    bumps = []
    base_rev = 0.0
    for span in spans:
        if span.index < 0 or plan.steps[span.index].kind is not StepKind.PROFILE:
            continue
        turns, left = backdrive_rev[level_of(span.name)]

        def bump(
            tau: np.ndarray, turns: float = turns, left: float = left, base: float = base_rev
        ) -> np.ndarray:
            """Out by `turns` in 0.2 s once the load has built, back to `left` over 0.3 s."""
            tau = tau - BACKDRIVE_ONSET_S
            out = np.sin(np.pi / 2 * np.clip(tau / 0.2, 0.0, 1.0))
            back = np.sin(np.pi / 2 * np.clip((tau - 0.2) / 0.3, 0.0, 1.0))
            return base + turns * out - (turns - left) * back

        bumps.append((span, bump))
        base_rev += left

    def screw_rev(t_s: np.ndarray) -> np.ndarray:
        values = np.zeros(t_s.shape)
        for span, bump in bumps:
            after = t_s >= span.t_start_s
            values[after] = bump(t_s[after] - span.t_start_s)
        return values

    def nut_in(t_s: np.ndarray) -> np.ndarray:
        give_in = rod_lbf(t_s - delay_s) / TRAIN_LBF_PER_IN
        return NUT_REST_IN + give_in + screw_rev(t_s) * SCREW_LEAD_IN

    return {
        "thrust_rod": rod_lbf,
        "thrust_bearing": rod_lbf,
        "force_command": command_lbf,
        "force_feedback": rod_lbf,
        "spherical_bearing_load": lambda t_s: spherical_bearing_lbf(rod_lbf(t_s)),
        "screw_angle": screw_rev,
        "axial_position": nut_in,
        "pressure_supply": constant(2450.0),
    }


def transient_plan(overrides: tuple[str, ...] = ()) -> tuple[ParameterSet, Plan]:
    """The campaign with its default parameters and `overrides`."""
    params = parameters(transient.EXPERIMENT, overrides)
    return params, transient.EXPERIMENT.plan(params, stand())


def transient_log(
    tmp_path: Path,
    spans: list[StepSpan],
    backdrive_rev: dict[str, tuple[float, float]],
    events: list[Event],
    status: str,
    load_gain: float = 1.0,
    overrides: tuple[str, ...] = (),
) -> Path:
    """A campaign of the plan with `overrides` whose step table is `spans`."""
    params, plan = transient_plan(overrides)
    signals = transient_signals(plan, spans, params["frequency"], backdrive_rev, load_gain)
    return write_log(
        tmp_path / f"transient_{status}.h5",
        transient.EXPERIMENT,
        params,
        plan,
        spans,
        signals,
        events=events,
        status=status,
        noise={"thrust_rod": 40.0, "thrust_bearing": 40.0, "axial_position": 0.005},
    )


def check_events(spans: list[StepSpan], messages: dict[str, str]) -> list[Event]:
    """The events a level's check leaves: info when it passed, warning when it failed."""
    events = []
    for span in spans:
        if span.name in messages:
            passed = span.outcome == "passed"
            severity = "info" if passed else "warning"
            events.append(Event(span.t_start_s, severity, "check", span.name, messages[span.name]))
            if not passed:
                cause = f"{span.name} failed: {messages[span.name]}"
                events.append(Event(span.t_end_s, "warning", "check", "runner", cause))
    return events


def assert_level_physics(level: dict[str, Any], peak_lbf: float, turns: float, left: float) -> None:
    """What every level shows: its peak force and how far the screw back-drove."""
    code_lbf = 61.0
    assert level["peak_rod_force_lbf"] == pytest.approx(peak_lbf, abs=4 * 40.0 + code_lbf)
    assert level["peak_bearing_force_lbf"] == pytest.approx(peak_lbf, abs=4 * 40.0 + code_lbf)
    assert level["backdrive_in"] == pytest.approx(turns * SCREW_LEAD_IN, abs=1e-4)
    assert level["residual_in"] == pytest.approx(left * SCREW_LEAD_IN, abs=1e-4)


def test_transient_campaign_stops_at_the_level_whose_check_failed(tmp_path: Path) -> None:
    backdrive = {**SMALL_BACKDRIVE_REV, "L2": (1.2, 0.1)}
    l1_message = "L1: back-drive 0.010 in, residual 0.0000 in, bearing 60 lbf"
    l2_message = "L2: back-drove 0.600 in (limit 0.5 in); left the nut 0.050 in off (limit 0.02 in)"
    check_1, check_2 = "L1 (10 kip) check", "L2 (25 kip) check"
    params, plan = transient_plan()
    spans = until(lay_out(plan, {check_2: "aborted"}), check_2)
    events = check_events(spans, {check_1: l1_message, check_2: l2_message})
    log = transient_log(tmp_path, spans, backdrive, events, "aborted")

    results = transient.EXPERIMENT.analyze(log, params, stand())

    levels = {level["level"]: level for level in results["levels"]}
    assert list(levels) == ["L1", "L2"]
    assert_level_physics(levels["L1"], 10_000.0, *backdrive["L1"])
    assert_level_physics(levels["L2"], 25_000.0, *backdrive["L2"])
    assert levels["L1"]["verdict"] == "pass"
    assert levels["L2"]["ran"] is True
    assert levels["L2"]["verdict"] == "fail"
    assert levels["L2"]["reason"] == l2_message
    assert results["verdict"] == f"stopped at L2: {l2_message}"
    assert results["levels_passed"] == 1
    assert results["backdrove"] is True
    assert results["max_backdrive_in"] == pytest.approx(0.6, abs=1e-4)
    assert results["peak_rod_force_lbf"] == pytest.approx(25_000.0, abs=4 * 40.0 + 61.0)
    assert results["trips"] == []


def test_transient_campaign_impedance_bearing_and_pass(tmp_path: Path) -> None:
    params, plan = transient_plan()
    spans = lay_out(plan)
    checks = [span.name for span in spans if span.name.endswith("check")]
    events = check_events(spans, {name: f"{level_of(name)}: within limits" for name in checks})
    log = transient_log(tmp_path, spans, SMALL_BACKDRIVE_REV, events, "completed")

    results = transient.EXPERIMENT.analyze(log, params, stand())

    levels = {level["level"]: level for level in results["levels"]}
    assert list(levels) == ["L1", "L2", "L3", "startup", "shock"]
    peaks = {"L1": 10e3, "L2": 25e3, "L3": 50e3, "startup": 80e3, "shock": 100e3}
    for name, level in levels.items():
        assert_level_physics(level, peaks[name], *SMALL_BACKDRIVE_REV[name])
        assert level["verdict"] == "pass", name
    for name in ("L1", "L2", "L3"):
        level = levels[name]
        # The oscillation: ±peak at 6 Hz, the nut 0.1 in per 10 kip, 8° behind.
        assert level["oscillation_force_amplitude_lbf"] == pytest.approx(peaks[name], rel=0.01)
        assert level["oscillation_nut_amplitude_in"] == pytest.approx(
            peaks[name] / TRAIN_LBF_PER_IN, rel=0.01
        )
        assert level["impedance_lbf_per_in"] == pytest.approx(TRAIN_LBF_PER_IN, rel=0.01)
        assert level["impedance_phase_deg"] == pytest.approx(TRAIN_LAG_DEG, abs=0.5)
        assert level["oscillation_force_ratio"] == pytest.approx(1.0, rel=0.01)
        # Tension half-cycles unload the spherical bearing: preload + F/2 reaches zero.
        assert level["spherical_bearing_min_lbf"] == pytest.approx(0.0, abs=1e-6)
        assert level["bearing_margin_lbf"] == pytest.approx(-20.0, abs=1e-6)
        assert level["bearing_unloaded"] is True
    # The shock only pushes: the bearing never drops below its 60 lbf preload.
    assert levels["shock"]["spherical_bearing_min_lbf"] == pytest.approx(60.0, abs=1e-6)
    assert levels["shock"]["bearing_margin_lbf"] == pytest.approx(40.0, abs=1e-6)
    assert levels["shock"]["bearing_unloaded"] is False
    assert results["levels_passed"] == 5
    assert results["max_backdrive_in"] == pytest.approx(0.05, abs=1e-4)
    assert results["backdrove"] is True
    assert results["peak_rod_force_lbf"] == pytest.approx(100e3, abs=4 * 40.0 + 61.0)
    assert results["verdict"] == "pass"


def test_transient_impedance_at_each_oscillation_frequency(tmp_path: Path) -> None:
    frequencies = ("oscillation_frequencies=12 Hz, 2 Hz, 6 Hz",)  # 6 Hz is `frequency` already
    params, plan = transient_plan(frequencies)
    names = [step.name for step in plan.steps if step.level == "L2" and "oscillation" in step.name]
    assert names == [f"L2 (25 kip) oscillation {f} Hz" for f in (2, 6, 12)], "rising, once each"
    spans = lay_out(plan)
    checks = [span.name for span in spans if span.name.endswith("check")]
    events = check_events(spans, {name: f"{level_of(name)}: within limits" for name in checks})
    log = transient_log(
        tmp_path, spans, SMALL_BACKDRIVE_REV, events, "completed", 0.9, overrides=frequencies
    )

    results = transient.EXPERIMENT.analyze(log, params, stand())

    levels = {level["level"]: level for level in results["levels"]}
    for name, peak_lbf in (("L1", 10e3), ("L2", 25e3), ("L3", 50e3)):
        entries = levels[name]["impedance_by_frequency"]
        assert [entry["frequency_hz"] for entry in entries] == [2.0, 6.0, 12.0]
        for entry in entries:
            frequency_hz = entry["frequency_hz"]
            # The train's give lags the force by a fixed 3.7 ms: a phase that grows with f.
            assert entry["impedance_phase_deg"] == pytest.approx(
                TRAIN_LAG_DEG * frequency_hz / 6.0, abs=0.5
            )
            assert entry["impedance_lbf_per_in"] == pytest.approx(TRAIN_LBF_PER_IN, rel=0.01)
            assert entry["oscillation_force_amplitude_lbf"] == pytest.approx(
                0.9 * peak_lbf, rel=0.01
            )
            assert entry["oscillation_force_ratio"] == pytest.approx(0.9, rel=0.01)
        # the flat keys stay those at `frequency`, as with one frequency
        assert levels[name]["impedance_phase_deg"] == entries[1]["impedance_phase_deg"]


def test_a_level_cut_short_before_its_oscillation_at_frequency_has_no_headline_impedance(
    tmp_path: Path,
) -> None:
    """Stopped after L2's 2 Hz oscillation: its 6 Hz keys are absent, not the 2 Hz figures."""
    frequencies = ("oscillation_frequencies=2 Hz, 12 Hz",)
    params, plan = transient_plan(frequencies)
    last = "L2 (25 kip) oscillation 2 Hz"
    spans = until(lay_out(plan, {last: "aborted"}), last)
    checks = [span.name for span in spans if span.name.endswith("check")]
    events = check_events(spans, {name: f"{level_of(name)}: within limits" for name in checks})
    log = transient_log(
        tmp_path, spans, SMALL_BACKDRIVE_REV, events, "aborted", overrides=frequencies
    )

    levels = {
        level["level"]: level
        for level in transient.EXPERIMENT.analyze(log, params, stand())["levels"]
    }
    assert [e["frequency_hz"] for e in levels["L2"]["impedance_by_frequency"]] == [2.0]
    assert "impedance_lbf_per_in" not in levels["L2"]
    assert levels["L1"]["impedance_lbf_per_in"] == pytest.approx(TRAIN_LBF_PER_IN, rel=0.01)


def test_frequencies_within_rounding_of_each_other_run_once() -> None:
    """5.9999999999 Hz is the 6 Hz of `frequency`: one step, named and timed at 6 Hz."""
    params, plan = transient_plan(("oscillation_frequencies=5.9999999999 Hz, 12 Hz",))
    assert transient_analysis.oscillation_frequencies_hz(params) == [6.0, 12.0]
    names = [step.name for step in plan.steps if step.level == "L1" and "oscillation" in step.name]
    assert names == ["L1 (10 kip) oscillation 6 Hz", "L1 (10 kip) oscillation 12 Hz"]


def test_transient_campaign_tripped_by_a_jammed_screw(tmp_path: Path) -> None:
    # A seized screw passes none of the load's torque to the holding motor: a limit trips.
    jam = "screw jam: torque_transmission reached 0.297, below its low limit 0.3"
    params, plan = transient_plan()
    jammed = "L3 (50 kip) transient"
    spans = until(lay_out(plan, {jammed: "tripped"}), jammed)
    trip_s = spans[-1].t_start_s + 0.6
    spans[-1] = replace(spans[-1], t_end_s=trip_s)
    checks = [span.name for span in spans if span.name.endswith("check")]
    events = check_events(spans, {name: f"{level_of(name)}: within limits" for name in checks})
    events.append(Event(trip_s, "trip", "limit", "torque_transmission", jam))
    jammed_backdrive = {**SMALL_BACKDRIVE_REV, "L3": (0.0, 0.0)}
    log = transient_log(tmp_path, spans, jammed_backdrive, events, "tripped")

    results = transient.EXPERIMENT.analyze(log, params, stand())

    levels = {level["level"]: level for level in results["levels"]}
    assert list(levels) == ["L1", "L2", "L3"]
    assert [levels[name]["verdict"] for name in ("L1", "L2")] == ["pass", "pass"]
    assert levels["L3"]["ran"] is False
    assert levels["L3"]["verdict"] == "fail"
    assert levels["L3"]["reason"] == "the level did not finish (trip or abort)"
    assert results["verdict"] == "stopped at L3: the level did not finish (trip or abort)"
    assert results["trips"] == [jam]
    assert results["levels_passed"] == 2


def test_transient_campaign_that_falls_short_of_its_loads_is_under_loaded(tmp_path: Path) -> None:
    params, plan = transient_plan()
    spans = lay_out(plan)
    checks = [span.name for span in spans if span.name.endswith("check")]
    events = check_events(spans, {name: f"{level_of(name)}: within limits" for name in checks})
    log = transient_log(tmp_path, spans, SMALL_BACKDRIVE_REV, events, "completed", load_gain=0.8)

    results = transient.EXPERIMENT.analyze(log, params, stand())

    levels = results["levels"]
    assert all(level["verdict"] == "pass" for level in levels)
    for level in levels:
        noise_lbf = 4 * 40.0 + 61.0
        assert level["peak_ratio"] == pytest.approx(
            0.8, abs=noise_lbf / level["commanded_peak_lbf"]
        )
    shock = next(level for level in levels if level["level"] == "shock")
    assert shock["commanded_peak_lbf"] == pytest.approx(100_000.0, rel=1e-3)
    assert results["verdict"].startswith("under-loaded: L1 reached 8")
    assert results["verdict"].endswith("shock reached 80% of its 100.0 kip")


# --- runs that ended before their main step ------------------------------------------------


@pytest.mark.parametrize(
    ("experiment", "verdict"),
    [
        (load_tracking.EXPERIMENT, "incomplete: the sine did not finish"),
        (transverse.EXPERIMENT, "incomplete: the stroking step did not finish"),
        (stiff_arm.EXPERIMENT, "incomplete: the load cycles did not finish"),
        (duty_cycle.EXPERIMENT, "incomplete: the load step did not finish"),
    ],
    ids=["load_tracking", "transverse", "stiff_arm", "duty_cycle"],
)
def test_a_run_tripped_in_its_first_step_is_analysed_as_incomplete(
    tmp_path: Path, experiment: Any, verdict: str
) -> None:
    params = parameters(experiment)
    plan = experiment.plan(params, stand())
    first = plan.steps[0].name
    spans = until(lay_out(plan, {first: "tripped"}), first)
    log = write_log(tmp_path / "tripped.h5", experiment, params, plan, spans, {}, status="tripped")

    results = experiment.analyze(log, params, stand())

    assert results["verdict"] == verdict
    assert "phase_lag_ok" not in results


def test_a_run_tripped_in_the_sines_first_period_is_analysed_as_incomplete(
    tmp_path: Path,
) -> None:
    experiment = load_tracking.EXPERIMENT
    params = parameters(experiment)
    plan = experiment.plan(params, stand())
    spans = until(lay_out(plan, {"sine": "tripped"}), "sine")
    spans[-1] = replace(spans[-1], t_end_s=spans[-1].t_start_s + 0.5 / params["frequency"])
    log = write_log(tmp_path / "early.h5", experiment, params, plan, spans, {}, status="tripped")
    assert experiment.analyze(log, params, stand()) == {
        "verdict": "incomplete: the sine did not finish"
    }
