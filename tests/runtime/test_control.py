"""PIDF behaviour on plants with known closed-loop answers."""

from __future__ import annotations

import math

import pytest

from rig.control import Pidf, PidfGains, RateLimiter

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
