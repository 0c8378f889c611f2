"""PIDF loops for the servo-hydraulic axis: feed-forward, limits, anti-windup, bumpless transfer.

One `Pidf` per loop (force or displacement of the fitted cylinder). Units are
SI: error in N or m, output in amperes of valve coil current. Besides the
feed-forward of the set-point's own rate, a loop adds an output computed
outside it: the valve opening a motion imposed on the piston needs (the
motor stroking the nut while the force loop holds the load), given before
the force error has to ask for it (`MotionCompensation`). The derivative
acts on the measurement (a set-point step gives no kick) through a first-order
filter; the integrator stops when the output is limited in the direction the
error pushes (conditional integration), so a long saturation leaves no windup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PidfGains:
    """Gains and limits of one loop, in SI (output per unit error)."""

    kp: float
    ki: float
    kd: float
    kff: float
    output_limit: float
    rate_limit_per_s: float
    derivative_filter_hz: float = 200.0


class Pidf:
    """A discrete PIDF controller running at a fixed step `dt_s`."""

    def __init__(self, gains: PidfGains, dt_s: float) -> None:
        if dt_s <= 0:
            raise ValueError(f"the control step must be positive, got {dt_s:g} s")
        self.gains = gains
        self.dt_s = dt_s
        self._integral = 0.0
        self._output = 0.0
        self._last_feedback: float | None = None
        self._derivative = 0.0
        self._derivative_alpha = 1.0 - math.exp(-2 * math.pi * gains.derivative_filter_hz * dt_s)

    @property
    def output(self) -> float:
        """The last output."""
        return self._output

    def reset(self, output: float = 0.0) -> None:
        """Start afresh with the output at `output` and no memory of past errors."""
        self._integral = output
        self._output = output
        self._last_feedback = None
        self._derivative = 0.0

    def transfer(
        self,
        output: float,
        setpoint: float,
        feedback: float,
        rate: float = 0.0,
        feedforward: float = 0.0,
    ) -> None:
        """Take over from another loop without a bump: the next output continues from `output`.

        The integrator absorbs the difference between the present output and
        what the proportional and feed-forward terms would give, so switching
        between force and displacement control, or changing gains, leaves the
        valve command continuous.
        """
        error = setpoint - feedback
        self._integral = output - self.gains.kp * error - self.gains.kff * rate - feedforward
        self._output = output
        self._last_feedback = feedback
        self._derivative = 0.0

    def update(
        self,
        setpoint: float,
        feedback: float,
        setpoint_rate: float = 0.0,
        feedforward: float = 0.0,
    ) -> float:
        """One step: the new output for this set-point and measurement.

        `feedforward` is added to the output as it is, inside the limits.
        A set-point, measurement, rate or feed-forward that is not a finite
        number raises
        ValueError and leaves the loop as it was: a NaN would pass the
        output clamps and stay in the integrator for good. The runner then
        makes the stand safe, with the valve at null.
        """
        if not (
            math.isfinite(setpoint)
            and math.isfinite(feedback)
            and math.isfinite(setpoint_rate)
            and math.isfinite(feedforward)
        ):
            raise ValueError(
                f"control loop input is not a finite number: set-point {setpoint!r},"
                f" measurement {feedback!r}, set-point rate {setpoint_rate!r},"
                f" feed-forward {feedforward!r}"
            )
        gains = self.gains
        error = setpoint - feedback
        if self._last_feedback is not None:
            raw_derivative = -(feedback - self._last_feedback) / self.dt_s
            self._derivative += self._derivative_alpha * (raw_derivative - self._derivative)
        self._last_feedback = feedback
        candidate_integral = self._integral + gains.ki * error * self.dt_s
        unlimited = (
            gains.kp * error
            + candidate_integral
            + gains.kd * self._derivative
            + gains.kff * setpoint_rate
            + feedforward
        )
        limited = min(max(unlimited, -gains.output_limit), gains.output_limit)
        step = gains.rate_limit_per_s * self.dt_s
        limited = min(max(limited, self._output - step), self._output + step)
        pushing_further = (limited < unlimited and error > 0) or (limited > unlimited and error < 0)
        if not pushing_further:
            self._integral = candidate_integral
        self._output = limited
        return limited


#: The least valve drop the motion compensation reckons with, as a share of the rated drop.
MIN_DROP_SHARE = 0.05


@dataclass(frozen=True)
class MotionCompensation:
    """The valve current that lets the piston follow a motion imposed on it, under load.

    When the motor strokes the nut, the piston riding with it must take in
    or give out oil at the nut's speed v times the loaded side's area A (the
    cap end pushing, the annulus pulling) for the load to stay where it is.
    A valve rated `rated_flow_m3_s` at full opening across a total drop
    `rated_drop_pa` passes that flow at the opening

        x = v A / (Q_r sqrt(dp / dp_r)),

    dp = p_s - p_L when the cylinder drives the motion (the nut moves the
    way the load pushes) and p_s + p_L when the motion drives the cylinder,
    p_L = |F| / A the load pressure and p_s the supply at relief. The current
    is `share` of x times the rated current, signed as the motion (positive
    current extends the piston). The drop is taken at no less than
    MIN_DROP_SHARE of the rated one: near relief pressure the valve cannot
    pass the flow whatever it is told, and the output limits have the rest.
    """

    share: float
    cap_area_m2: float
    annulus_area_m2: float
    rated_flow_m3_s: float
    rated_drop_pa: float
    rated_current_a: float
    supply_pa: float

    def current_a(self, nut_speed_m_s: float, force_n: float) -> float:
        """The valve current for the nut moving at `nut_speed_m_s` (+x extends) under `force_n`."""
        if self.share == 0.0 or nut_speed_m_s == 0.0:
            return 0.0
        area_m2 = self.cap_area_m2 if force_n >= 0 else self.annulus_area_m2
        load_pa = abs(force_n) / area_m2
        cylinder_drives_motion = force_n * nut_speed_m_s > 0
        drop_pa = self.supply_pa - load_pa if cylinder_drives_motion else self.supply_pa + load_pa
        drop_pa = max(drop_pa, MIN_DROP_SHARE * self.rated_drop_pa)
        opening = (
            nut_speed_m_s
            * area_m2
            / (self.rated_flow_m3_s * math.sqrt(drop_pa / self.rated_drop_pa))
        )
        return self.share * opening * self.rated_current_a


class RateLimiter:
    """Moves a value toward a target no faster than a rate: the bounded unload of a stop."""

    def __init__(self, value: float, rate_per_s: float, dt_s: float) -> None:
        self.value = value
        self._step = rate_per_s * dt_s

    def toward(self, target: float) -> float:
        """Advance one step toward `target` and return the new value."""
        self.value += min(max(target - self.value, -self._step), self._step)
        return self.value

    def reached(self, target: float) -> bool:
        """True once the value sits at `target`."""
        return self.value == target
