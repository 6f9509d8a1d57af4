"""The ECU's sensors: plant truth -> `firmware_py.core.signals.Measurements`.

Each channel reads value + bias + white noise, saturates at its symmetric range and is
quantized to its resolution, in that order (a transducer's output saturates before the
converter quantizes it). The resolutions are the CAN signals' scale factors, so a measured
value is exactly representable on the bus. Noise comes from the caller's numpy Generator, five
standard normals per call in the Measurements field order, drawn whether or not a channel's
noise is zero: the same seed gives the same readings whatever the noise settings.

Channels (docs/ARCHITECTURE.md "Measurements"):
* sprung_accel_mps2: the earth-vertical acceleration of the seat mount on the sprung mass,
  x_s'' + a_1 (theta_s'' cos theta_s - theta_s'^2 sin theta_s), exact rather than the
  small-angle x_s'' + a_1 theta_s'' (`truck.seat_mount_acceleration_core`). The accelerometer
  is taken as gravity-compensated and vertical: the plant has no gravity (static equilibrium),
  so the g cos(theta_s) a body-fixed sensor would add is left out.
* roll_rad: theta_s.  * spool_position_m: x_v.  * pressure_drop_pa: P_L.
* stroke_m: the actuator stroke d_h = x_h - x_s - a_1 sin theta_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from firmware_py.core.errors import require, require_finite, require_finite_positive
from firmware_py.core.signals import Measurements

if TYPE_CHECKING:
    from plant_emulator.physics.model import PlantTruth


@dataclass(frozen=True, slots=True)
class ChannelParams:
    """One channel, every value in the channel's SI unit (the unit its SensorParams field names).

    noise_std: white-noise standard deviation; bias: constant offset; full_scale: the range is
    [-full_scale, +full_scale]; resolution: the quantization step (the CAN scale factor).
    """

    noise_std: float
    resolution: float
    full_scale: float
    bias: float = 0.0
    # Derived: the most whole resolution steps that fit inside the range.
    max_steps: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        require_finite("noise_std", self.noise_std)
        require(self.noise_std >= 0.0, "noise_std", ">= 0", self.noise_std)
        require_finite_positive("resolution", self.resolution)
        require_finite_positive("full_scale", self.full_scale)
        require(self.resolution <= self.full_scale, "resolution", "<= full_scale",
                self.resolution)  # fmt: skip
        require_finite("bias", self.bias)
        object.__setattr__(self, "max_steps", math.floor(self.full_scale / self.resolution + 1e-9))


@dataclass(frozen=True, slots=True)
class SensorParams:
    """The five channels. Resolutions and ranges are the project's CAN signal definitions;
    noise levels are chosen, typical of the transducer class (no datasheet behind them)."""

    # MEMS accelerometer, ~300 ug/sqrt(Hz) over a 500 Hz band -> ~0.05 m/s^2 (chosen). Range
    # +-32 g (chosen): with the paper's tyre damping (300 kNs/m) the floor peaks near 300 m/s^2
    # on class D at 90 km/h; a +-4 g part clipped there and the integrated estimate walked off.
    sprung_accel_mps2: ChannelParams = field(
        default_factory=lambda: ChannelParams(noise_std=0.05, resolution=0.01, full_scale=320.0)
    )
    # Fused roll estimate, ~0.006 deg (chosen).
    roll_rad: ChannelParams = field(
        default_factory=lambda: ChannelParams(noise_std=1e-4, resolution=2e-5, full_scale=0.6)
    )
    # Spool LVDT, 2 um (chosen).
    spool_position_m: ChannelParams = field(
        default_factory=lambda: ChannelParams(noise_std=2e-6, resolution=1e-6, full_scale=0.012)
    )
    # Differential pressure from two transducers, 5 kPa (chosen).
    pressure_drop_pa: ChannelParams = field(
        default_factory=lambda: ChannelParams(noise_std=5e3, resolution=1e3, full_scale=30e6)
    )
    # Stroke LVDT, 20 um (chosen).
    stroke_m: ChannelParams = field(
        default_factory=lambda: ChannelParams(noise_std=2e-5, resolution=5e-6, full_scale=0.15)
    )

    def __post_init__(self) -> None:
        for name in ("sprung_accel_mps2", "roll_rad", "spool_position_m", "pressure_drop_pa",
                     "stroke_m"):  # fmt: skip
            value = getattr(self, name)
            require(isinstance(value, ChannelParams), name, "a ChannelParams", value)

    @classmethod
    def ideal(cls) -> SensorParams:
        """No noise and no bias: only range and quantization remain (tests, reference runs)."""
        base = cls()
        return cls(
            *(
                ChannelParams(0.0, ch.resolution, ch.full_scale)
                for ch in (
                    base.sprung_accel_mps2,
                    base.roll_rad,
                    base.spool_position_m,
                    base.pressure_drop_pa,
                    base.stroke_m,
                )
            )
        )


def read_channel(true_value: float, standard_normal: float, channel: ChannelParams) -> float:
    """One reading: (value + bias + noise_std * n), clamped to +-full_scale, quantized.

    The result is an integer number of `resolution` steps, never beyond the range (the last
    step inside +-full_scale). A non-finite true value reads as the range's end of its sign
    (NaN as 0): a transducer's output is always a number.
    """
    v = true_value + channel.bias + channel.noise_std * standard_normal
    fs = channel.full_scale
    m = channel.max_steps
    # plain comparisons rather than min/max/clip: this runs five times per control period
    if v >= fs:
        steps = m
    elif v <= -fs:
        steps = -m
    elif v != v:  # NaN
        steps = 0
    else:
        steps = round(v / channel.resolution)
        if steps > m:
            steps = m
        elif steps < -m:
            steps = -m
    # steps * res can land an ulp outside the range (30000 * 2e-5 = 0.6000000000000001); a
    # strict CAN encoder would reject that, so the product is clamped once more.
    out = steps * channel.resolution
    if out > fs:
        return fs
    if out < -fs:
        return -fs
    return out


def measure(
    truth: PlantTruth, rng: np.random.Generator, params: SensorParams | None = None
) -> Measurements:
    """What the ECU reads this cycle, from the plant's truth (module docstring for each channel)."""
    p = params if params is not None else _DEFAULT
    n = rng.standard_normal(5).tolist()
    return Measurements(
        sprung_accel_mps2=read_channel(truth.a_s_mps2, n[0], p.sprung_accel_mps2),
        roll_rad=read_channel(truth.theta_s_rad, n[1], p.roll_rad),
        spool_position_m=read_channel(truth.x_v_m, n[2], p.spool_position_m),
        pressure_drop_pa=read_channel(truth.P_L_pa, n[3], p.pressure_drop_pa),
        stroke_m=read_channel(truth.stroke_m, n[4], p.stroke_m),
    )


_DEFAULT = SensorParams()
