"""PIDF behaviour on plants with known closed-loop answers."""

from __future__ import annotations

import math

import pytest

from rig.control import MotionCompensation, Pidf, PidfGains, RateLimiter

DT_S = 1e-3


def gains(**overrides: float) -> PidfGains:
    base = {"kp": 1.0, "ki": 0.0, "kd": 0.0, "kff": 0.0, "output_limit": 1e9}
    base["rate_limit_per_s"] = 1e12
    base.update(overrides)
    return PidfGains(**base)


def test_proportional_loop_on_integrator_tracks_with_time_constant() -> None:
    # plant dy/dt = K u, controller u = kp e: closed loop first order with tau = 1/(K kp).
    plant_gain, kp = 50.0, 0.2
    controller = Pidf(gains(kp=kp), DT_S)
    y = 0.0
    tau = 1 / (plant_gain * kp)
    for _ in range(round(tau / DT_S)):
        y += plant_gain * controller.update(1.0, y) * DT_S
    assert y == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_integral_removes_steady_error_on_first_order_plant() -> None:
    # plant tau dy/dt = -y + u: P alone leaves error 1/(1+kp); PI removes it.
    controller = Pidf(gains(kp=4.0, ki=40.0), DT_S)
    y, tau = 0.0, 0.05
    for _ in range(5000):
        y += (-y + controller.update(1.0, y)) / tau * DT_S
    assert y == pytest.approx(1.0, abs=1e-4)


def test_no_windup_after_long_saturation() -> None:
    controller = Pidf(gains(kp=1.0, ki=100.0, output_limit=1.0), DT_S)
    for _ in range(10_000):
        controller.update(10.0, 0.0)  # output pinned at +1 for 10 s
    assert controller.output == pytest.approx(1.0)
    output = controller.update(-1.0, 0.0)  # error reverses: output must leave the limit at once
    assert output < 0.0


def test_rate_limit_bounds_each_step() -> None:
    controller = Pidf(gains(kp=100.0, rate_limit_per_s=2.0), DT_S)
    outputs = [controller.update(1.0, 0.0) for _ in range(10)]
    steps = [b - a for a, b in zip([0.0, *outputs], outputs, strict=False)]
    assert max(steps) == pytest.approx(2.0 * DT_S)


def test_bumpless_transfer_keeps_output() -> None:
    first = Pidf(gains(kp=0.5, ki=5.0), DT_S)
    for _ in range(200):
        first.update(2.0, 1.0)
    held = first.output
    second = Pidf(gains(kp=3.0, ki=1.0, kff=0.2), DT_S)
    second.transfer(held, setpoint=5.0, feedback=4.0, rate=1.0)
    assert second.update(5.0, 4.0, setpoint_rate=1.0) == pytest.approx(held, abs=1.0 * DT_S + 1e-12)


def test_feedforward_adds_to_the_output_inside_its_limits() -> None:
    controller = Pidf(gains(kp=2.0, output_limit=5.0), DT_S)
    assert controller.update(1.0, 0.0, feedforward=1.5) == pytest.approx(3.5)
    assert controller.update(1.0, 0.0, feedforward=4.0) == pytest.approx(5.0), "clamped"


def test_transfer_with_a_feedforward_running_is_bumpless() -> None:
    controller = Pidf(gains(kp=3.0, ki=1.0), DT_S)
    controller.transfer(2.0, setpoint=5.0, feedback=4.0, feedforward=0.7)
    assert controller.update(5.0, 4.0, feedforward=0.7) == pytest.approx(2.0, abs=1.0 * DT_S)


def test_a_feedforward_that_is_not_a_number_leaves_the_loop_as_it_was() -> None:
    controller = Pidf(gains(kp=1.0, ki=10.0), DT_S)
    before = controller.update(1.0, 0.0)
    with pytest.raises(ValueError, match="feed-forward nan"):
        controller.update(1.0, 0.0, feedforward=math.nan)
    assert controller.output == before


# Motion compensation on the medium cylinder (4.25 in bore, 2 in rod) and a Moog 631 of
# 26 gal/min at 1000 psi total drop and 15 mA, on a 2500 psi supply: hand figures in
# inch-pounds, the compensation built in SI.
IN_M = 0.0254
LBF_N = 4.4482216152605
PSI_PA = 6894.757293168
IN3_PER_GAL = 231.0
CAP_IN2 = math.pi * 4.25**2 / 4
ANNULUS_IN2 = math.pi * (4.25**2 - 2.0**2) / 4
RATED_IN3_S = 26.0 * IN3_PER_GAL / 60


def medium_compensation(share: float = 1.0) -> MotionCompensation:
    return MotionCompensation(
        share=share,
        cap_area_m2=CAP_IN2 * IN_M**2,
        annulus_area_m2=ANNULUS_IN2 * IN_M**2,
        rated_flow_m3_s=RATED_IN3_S * IN_M**3,
        rated_drop_pa=1000 * PSI_PA,
        rated_current_a=15e-3,
        supply_pa=2500 * PSI_PA,
    )


def expected_ma(speed_in_s: float, area_in2: float, drop_psi: float) -> float:
    """The opening that passes speed x area at that drop, times the rated current."""
    return 15.0 * speed_in_s * area_in2 / (RATED_IN3_S * math.sqrt(drop_psi / 1000))


def test_compensation_opens_for_the_flow_an_extending_nut_needs_under_a_push() -> None:
    # 2 in/s out under 30 kip: the cylinder drives the motion across 2500 - 30000/A psi
    current_a = medium_compensation().current_a(2 * IN_M, 30_000 * LBF_N)
    assert current_a * 1e3 == pytest.approx(
        expected_ma(2.0, CAP_IN2, 2500 - 30_000 / CAP_IN2), rel=1e-9
    )
    assert current_a * 1e3 == pytest.approx(6.85, abs=0.01)


def test_a_retracting_nut_is_helped_by_the_load_pressure() -> None:
    current_a = medium_compensation().current_a(-2 * IN_M, 30_000 * LBF_N)
    assert current_a * 1e3 == pytest.approx(
        -expected_ma(2.0, CAP_IN2, 2500 + 30_000 / CAP_IN2), rel=1e-9
    )


def test_a_pull_loads_the_annulus_and_the_nut_moving_in_is_driven_by_it() -> None:
    current_a = medium_compensation().current_a(-1 * IN_M, -5_000 * LBF_N)
    assert current_a * 1e3 == pytest.approx(
        -expected_ma(1.0, ANNULUS_IN2, 2500 - 5_000 / ANNULUS_IN2), rel=1e-9
    )


def test_compensation_scales_with_its_share_and_is_off_at_zero() -> None:
    full = medium_compensation().current_a(3 * IN_M, 10_000 * LBF_N)
    assert medium_compensation(0.5).current_a(3 * IN_M, 10_000 * LBF_N) == pytest.approx(full / 2)
    assert medium_compensation(0.0).current_a(3 * IN_M, 10_000 * LBF_N) == 0.0
    assert medium_compensation().current_a(0.0, 10_000 * LBF_N) == 0.0


def test_a_load_beyond_the_supply_takes_the_least_drop_not_a_division_by_zero() -> None:
    current_a = medium_compensation().current_a(1 * IN_M, 40_000 * LBF_N)
    assert current_a * 1e3 == pytest.approx(expected_ma(1.0, CAP_IN2, 0.05 * 1000), rel=1e-9)


def test_derivative_acts_on_measurement_only() -> None:
    controller = Pidf(gains(kp=0.0, kd=1.0), DT_S)
    controller.update(0.0, 0.0)
    assert controller.update(100.0, 0.0) == pytest.approx(0.0), "a set-point step gives no kick"


def test_rate_limiter_reaches_target_in_bounded_time() -> None:
    limiter = RateLimiter(100.0, rate_per_s=200.0, dt_s=DT_S)
    steps = 0
    while not limiter.reached(0.0):
        limiter.toward(0.0)
        steps += 1
    assert steps == 500


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("which", ["setpoint", "feedback", "setpoint_rate"])
def test_a_non_finite_input_is_refused_and_leaves_the_loop_as_it_was(
    which: str, bad: float
) -> None:
    controller = Pidf(gains(kp=2.0, ki=5.0), DT_S)
    controller.update(1.0, 0.0)
    before = controller.update(1.0, 0.0)
    inputs = {"setpoint": 1.0, "feedback": 0.0, "setpoint_rate": 0.0, which: bad}
    with pytest.raises(ValueError, match="not a finite number"):
        controller.update(**inputs)
    # the integrator was not poisoned: the next good step carries on from `before`
    assert controller.update(1.0, 0.0) == pytest.approx(before + 5.0 * 1.0 * DT_S)
