"""Hydraulic force loop: the outer law's desired force -> spool command, through eq. 2-3 (pure).

The actuator force is F_af = A P_L (eq. 1). For a desired force F_d:

1. P_d = F_d / A, limited to +-pressure_limit_fraction * P_s (the valve cannot make more than
   the supply, and near P_s the orifice of eq. 3 has no authority left);
2. a pressure loop asks for dP_L/dt = w_p (P_d - P_L) + integral term;
3. eq. 2 solved for the load flow that gives it, with the measured P_L and stroke rate:
   Q_d = (V_t / 4 beta_e) dP_d/dt + C_tp P_L + A d_h';
4. eq. 3 inverted for the spool: x_v = Q_d / (C_d w sqrt(|P_s - sgn(Q_d) P_L| / rho)), with
   sgn(x_v) = sgn(Q_d), valid while |P_L| < P_s;
5. an optional lag compensation of the spool's first-order dynamics from the measured spool
   position: x_cmd = x_v,meas + g (x_v - x_v,meas), g in [1, tau/dt] (1 = off);
6. the command limited to +-spool_limit; the integral only integrates while the command is not
   saturated in the direction of its error (conditional integration: no wind-up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from firmware_py.core.errors import require, require_finite_positive


@dataclass(frozen=True, slots=True)
class ValveModel:
    """The firmware's nominal eq. 2-3 coefficients (domain reference set; inferred values noted)."""

    piston_area_m2: float = 3.35e-4  # Alleyne & Hedrick 1995 (domain.md)
    supply_pressure_pa: float = 10.3425e6  # 1500 psi (domain.md)
    bulk_modulus_pa: float = 1.4e9  # inferred (domain.md)
    total_volume_m3: float = 1.24e-4  # inferred (domain.md)
    leakage_m5_per_ns: float = 2.2e-14  # inferred (domain.md)
    discharge_coefficient: float = 0.61  # domain.md
    area_gradient_m: float = 1.65e-3  # inferred (domain.md)
    fluid_density_kg_per_m3: float = 865.0  # domain.md
    spool_limit_m: float = 0.010  # 4/3 valve, 10 mm stroke (domain.md, Hopsan)

    def __post_init__(self) -> None:
        for name in ("piston_area_m2", "supply_pressure_pa", "bulk_modulus_pa", "total_volume_m3",
                     "discharge_coefficient", "area_gradient_m", "fluid_density_kg_per_m3",
                     "spool_limit_m"):
            require_finite_positive(name, getattr(self, name))
        require(self.leakage_m5_per_ns >= 0.0, "leakage_m5_per_ns", ">= 0", self.leakage_m5_per_ns)

    @property
    def orifice_gain(self) -> float:
        """C_d w / sqrt(rho) [m^2 / sqrt(kg/m^3)]."""
        return self.discharge_coefficient * self.area_gradient_m / math.sqrt(
            self.fluid_density_kg_per_m3)

    @property
    def max_force_n(self) -> float:
        return self.piston_area_m2 * self.supply_pressure_pa


@dataclass(frozen=True, slots=True)
class ForceLoopParams:
    """Tuning of the pressure loop."""

    # chosen by the sweeps in docs/TUNING.md: the stiff oil column (A^2 4 beta_e / V_t = 5 MN/m)
    # turns any flow mismatch into force, so the loop must be fast, but a real bus delays the
    # command by ~0.6 ms: 120 Hz with the 2 ms look-ahead below holds up to 0.9 ms of delay
    pressure_bandwidth_hz: float = 120.0
    integral_per_s: float = 20.0  # chosen: removes the leakage/model offset in ~50 ms
    pressure_limit_fraction: float = 0.8  # keeps the orifice away from P_L = P_s
    spool_lag_gain: float = 2.0  # partial inverse of the spool lag (1 = off; tau/dt = 3 is full)
    command_limit_fraction: float = 0.95  # command margin inside the spool's stroke
    # look-ahead of the stroke-rate feed-forward: d_h'(t + T) ~ d_h' - T a_base (the seat
    # barely moves, the floor does); T covers the command's transport delay and the spool lag
    prediction_s: float = 2e-3  # chosen (docs/TUNING.md)

    def __post_init__(self) -> None:
        require_finite_positive("pressure_bandwidth_hz", self.pressure_bandwidth_hz)
        require(self.integral_per_s >= 0.0, "integral_per_s", ">= 0", self.integral_per_s)
        require(0.0 < self.pressure_limit_fraction < 1.0, "pressure_limit_fraction",
                "in (0, 1)", self.pressure_limit_fraction)
        require(self.spool_lag_gain >= 1.0, "spool_lag_gain", ">= 1", self.spool_lag_gain)
        require(0.0 < self.command_limit_fraction <= 1.0, "command_limit_fraction",
                "in (0, 1]", self.command_limit_fraction)
        require(0.0 <= self.prediction_s <= 0.01, "prediction_s", "in [0, 0.01] s",
                self.prediction_s)


class ForceLoopDiagnostics(NamedTuple):  # built every cycle: a NamedTuple
    pressure_desired_pa: float
    flow_desired_m3ps: float
    spool_unlimited_m: float
    spool_command_m: float
    is_saturated: bool
    is_force_limited: bool


class ForceLoop:
    """Streaming force loop; its only state is the pressure error integral."""

    def __init__(self, valve: ValveModel | None = None, params: ForceLoopParams | None = None):
        self.valve = v = valve or ValveModel()
        self.params = p = params or ForceLoopParams()
        self._integral_pa = 0.0
        # the step's constants, once (the same expressions the step used to evaluate)
        self._p_limit = p.pressure_limit_fraction * v.supply_pressure_pa
        self._w_p = 2.0 * math.pi * p.pressure_bandwidth_hz
        self._compliance = v.total_volume_m3 / (4.0 * v.bulk_modulus_pa)
        self._p_load_limit = 0.999 * v.supply_pressure_pa
        self._orifice_gain = v.orifice_gain
        self._limit = self.spool_limit_m

    def reset(self) -> None:
        self._integral_pa = 0.0

    @property
    def spool_limit_m(self) -> float:
        return self.valve.spool_limit_m * self.params.command_limit_fraction

    def step(
        self,
        force_desired_n: float,
        pressure_pa: float,
        spool_position_m: float,
        stroke_rate_mps: float,
        dt_s: float,
        base_accel_mps2: float = 0.0,
    ) -> tuple[float, ForceLoopDiagnostics]:
        """The spool command [m] for one control period."""
        v, p = self.valve, self.params
        stroke_rate_mps -= p.prediction_s * base_accel_mps2
        p_limit = self._p_limit
        p_desired = force_desired_n / v.piston_area_m2
        is_force_limited = abs(p_desired) > p_limit
        p_desired = max(-p_limit, min(p_limit, p_desired))
        error = p_desired - pressure_pa
        p_rate = self._w_p * (error + self._integral_pa)
        flow = self._compliance * p_rate + v.leakage_m5_per_ns * pressure_pa + (
            v.piston_area_m2 * stroke_rate_mps)
        # eq. 3 inverted with sgn(x_v) = sgn(Q); |P_L| is kept below P_s for the square root
        p_load_limit = self._p_load_limit
        p_load = max(-p_load_limit, min(p_load_limit, pressure_pa))
        drop = v.supply_pressure_pa - math.copysign(1.0, flow) * p_load
        spool = flow / (self._orifice_gain * math.sqrt(drop))
        if p.spool_lag_gain > 1.0:
            spool = spool_position_m + p.spool_lag_gain * (spool - spool_position_m)
        limit = self._limit
        if not math.isfinite(spool):  # a NaN must not reach the clamp (min/max pass it on)
            spool = 0.0
        command = max(-limit, min(limit, spool))
        is_saturated = command != spool
        # conditional integration: freeze the integral while saturated in the error's direction
        if math.isfinite(error) and not (is_saturated and (spool > 0.0) == (error > 0.0)):
            self._integral_pa += dt_s * p.integral_per_s * error
        return command, ForceLoopDiagnostics(
            p_desired, flow, spool, command, is_saturated, is_force_limited
        )
