"""State estimator: from the five measurements to the states the law needs (pure).

The ECU measures the vertical acceleration of the sprung mass at the seat base (the seat's
mounting point, a_1 from the roll axis), the roll angle theta_s, and the actuator stroke
d_h = x_h - (x_s + a_1 sin theta_s) (appendix). The law needs the absolute seat motion, so the
base motion is integrated from acceleration:

    a  --HP(w_c)-->  a_hp  --leaky int(w_c)-->  v_b  --leaky int(w_c)-->  p_b

Three first-order high passes at w_c (one on the acceleration to remove its bias, one in each
integrator) make the chain a third-order high pass on the base position: a constant
accelerometer bias b gives a_hp -> 0, so v_b and p_b return to zero instead of running away
(a bare double integrator would drift as b t^2 / 2). What this gives up: motion below about
f_c = w_c / 2 pi is not seen (default 0.15 Hz; phase lead at 1.5 Hz about 3 x 5.7 deg). The seat
therefore follows the cab below f_c, which is what its limited stroke forces anyway.

Stroke rate is the derivative of the measured stroke through a first-order low pass (default
400 Hz: the force loop's flow feed-forward needs it with little lag; lower it where stroke noise
matters more than force-loop bandwidth).

Discretisation is backward Euler (unconditionally stable, no overshoot on steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from firmware_py.core.errors import require_finite, require_finite_positive
from firmware_py.core.signals import Measurements


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Tuning of the estimator."""

    highpass_hz: float = 0.15  # chosen: below the cab bounce (~1.5 Hz) by a decade
    stroke_rate_lowpass_hz: float = 400.0  # chosen: the force loop's flow feed-forward A d_h'
    # needs the stroke rate with little lag (docs/TUNING.md)
    seat_lever_m: float = 0.8  # a_1i of the paper's section 8 list

    def __post_init__(self) -> None:
        require_finite_positive("highpass_hz", self.highpass_hz)
        require_finite_positive("stroke_rate_lowpass_hz", self.stroke_rate_lowpass_hz)
        require_finite("seat_lever_m", self.seat_lever_m)


class SeatStateEstimate(NamedTuple):
    """The states the law needs, from the measurements (SI units; built every cycle: a
    NamedTuple)."""

    seat_position_m: float  # x_h (absolute, high-passed)
    seat_velocity_mps: float  # x_h'
    base_position_m: float  # seat mounting point x_s + a_1 sin theta_s
    base_velocity_mps: float
    base_accel_mps2: float  # the measured acceleration, bias removed (high-passed)
    sprung_position_m: float  # x_s
    sprung_velocity_mps: float  # x_s' (roll rate neglected in the lever term)
    roll_rad: float  # theta_s
    stroke_m: float  # d_h as measured
    stroke_rate_mps: float  # d_h' filtered


class Estimator:
    """Streaming estimator; `step` takes one cycle's measurements and dt."""

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params or EstimatorParams()
        self.reset()

    def reset(self) -> None:
        """Forget the past (used at start and after a safe-state recovery)."""
        self._prev_accel: float | None = None
        self._accel_hp = 0.0
        self._base_velocity = 0.0
        self._base_position = 0.0
        self._prev_stroke: float | None = None
        self._stroke_rate = 0.0
        self._dt_s = -1.0  # the period the two filter gains below were computed for

    def _gains(self, dt_s: float) -> tuple[float, float]:
        """(high-pass gain, stroke-rate low-pass gain) for period dt_s, computed once per
        period length (they are constants of the loop's fixed period)."""
        if dt_s != self._dt_s:
            p = self.params
            self._k = 1.0 / (1.0 + 2.0 * math.pi * p.highpass_hz * dt_s)
            self._g = 1.0 - math.exp(-2.0 * math.pi * p.stroke_rate_lowpass_hz * dt_s)
            self._dt_s = dt_s
        return self._k, self._g

    def step(self, meas: Measurements, dt_s: float) -> SeatStateEstimate:
        k, g = self._gains(dt_s)
        a = meas.sprung_accel_mps2
        if self._prev_accel is None:
            self._prev_accel = a
        # high pass on acceleration: y[n] = k (y[n-1] + a[n] - a[n-1])
        self._accel_hp = k * (self._accel_hp + a - self._prev_accel)
        self._prev_accel = a
        self._base_velocity = k * (self._base_velocity + dt_s * self._accel_hp)
        self._base_position = k * (self._base_position + dt_s * self._base_velocity)

        d = meas.stroke_m
        if self._prev_stroke is None:
            self._prev_stroke = d
        raw_rate = (d - self._prev_stroke) / dt_s
        self._prev_stroke = d
        self._stroke_rate += g * (raw_rate - self._stroke_rate)

        lever = self.params.seat_lever_m * math.sin(meas.roll_rad)
        return SeatStateEstimate(
            seat_position_m=self._base_position + d,
            seat_velocity_mps=self._base_velocity + self._stroke_rate,
            base_position_m=self._base_position,
            base_velocity_mps=self._base_velocity,
            base_accel_mps2=self._accel_hp,
            sprung_position_m=self._base_position - lever,
            sprung_velocity_mps=self._base_velocity,
            roll_rad=meas.roll_rad,
            stroke_m=d,
            stroke_rate_mps=self._stroke_rate,
        )
