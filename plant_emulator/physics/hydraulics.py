"""The seat's electro-hydraulic actuator: eq. 2 pressure dynamics, eq. 3 orifice flow, the spool
valve's own dynamics and the cylinder's end-stops.

State (the last block of `model`'s flat state): P_L [Pa] load pressure drop, x_v [m] spool
displacement, v_v [m/s] spool velocity (used by the second-order spool only; held at 0 by the
first-order one). Signs (docs/ARCHITECTURE.md): x_v > 0 raises P_L, P_L > 0 pushes the seat up,
F_af = A P_L.

Reading choices:
* Eq. 2 is written by the paper with the piston rate x_h' - x_s'. The cylinder stands on the
  sprung mass at the seat mount, which moves as x_s + a_1i sin(theta_s); its chamber volumes
  change with the actuator's own stroke rate, d_h' = x_h' - x_s' - a_1i cos(theta_s) theta_s'.
  We take d_h' (the caller passes it as `stroke_rate_mps`): with x_h' - x_s' the sprung mass's
  roll would move the seat without moving oil, and the power balance between the oil
  (P_L A stroke rate) and the mechanics (F_af d_h') would not close.
* Eq. 3 is implemented exactly as printed, both sgn() included: for |P_L| < P_s the outer sign
  is +1 and Q has the sign of x_v; beyond the supply pressure the flow reverses (the load drives
  oil back into the supply), which also keeps integrator sub-stages that overshoot P_s honest.
* Pressure bound: P_L stays in [-P_s, P_s]. The rate is zeroed outward at the bound and the
  integrator clamps the state after each step (`project_core`), the role of the relief and
  anti-cavitation valves of a real circuit. Within the bound a four-way valve can never exceed
  P_s, so this only acts when the seat's motion pumps the cylinder harder than the valve feeds it.
* Spool saturation: the command is clipped to the spool's stroke (a larger command means full
  opening) and the spool state is clamped at its limit with its outward rate zeroed: the spool
  stops at the limit, it is never moved there.
* End-stops: the cylinder's stroke is mechanically limited; beyond the limit a stiff
  spring-damper contact acts between seat and sprung mass along the actuator's line. It only
  pushes (a contact never pulls), so the damper term cannot make it sticky.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from firmware_py.core.errors import require, require_finite, require_finite_positive

# Hydraulic state layout (relative to the block's start, see model.P_L etc.).
H_P_L, H_X_V, H_V_V = range(3)

SPOOL_MODELS = ("first_order", "second_order")


@dataclass(frozen=True, slots=True)
class HydraulicParams:
    """Valve-controlled cylinder (domain.md's active-suspension set) and its end-stops."""

    # domain.md: Alleyne & Hedrick 1995 / Lin & Kanellakopoulos 1997 (as reimplemented publicly).
    piston_area_m2: float = 3.35e-4
    # Assumed typical mineral-oil value (domain.md); with it V_t and C_tp below are inferred.
    bulk_modulus_pa: float = 1.4e9
    # Inferred, not a source's number: from 4 beta_e / V_t = 4.515e13 N/m^5 (domain.md).
    total_volume_m3: float = 1.24e-4
    # Inferred, not a source's number: from C_tp 4 beta_e / V_t = 1 1/s (domain.md).
    leakage_coefficient_m5_per_ns: float = 2.2e-14
    discharge_coefficient: float = 0.61  # C_d, sharp-edged orifice (domain.md)
    fluid_density_kg_per_m3: float = 865.0  # rho, mineral oil (domain.md)
    # Inferred, not a source's number: from C_d w 4 beta_e / (V_t sqrt(rho)) = 1.545e9 (domain.md).
    area_gradient_m: float = 1.65e-3
    supply_pressure_pa: float = 10.3425e6  # P_s = 1500 psi (domain.md)
    spool_limit_m: float = 0.010  # spool stroke, 10 mm (domain.md, Hopsan 4/3 valve)
    # Spool dynamics: "first_order" (time constant) or "second_order" (wn, zeta).
    spool_model: str = "first_order"
    spool_time_constant_s: float = 0.003  # one of domain.md's two reported values (3 ms, 1/30 s)
    spool_natural_frequency_rad_per_s: float = 100.0  # Hopsan 4/3 valve (domain.md)
    spool_damping_ratio: float = 1.0  # Hopsan 4/3 valve (domain.md)
    # End-stops: chosen for this project, not from a source.
    stroke_limit_m: float = 0.10  # chosen: +-0.10 m of free stroke
    # Chosen: a stiff cushioned stop; A P_s against it is 0.7 mm, a full-speed hit about 3 mm.
    endstop_stiffness_n_per_m: float = 5e6
    endstop_damping_ns_per_m: float = 3e4  # chosen: contact damping ratio ~0.8 with a 75 kg seat

    def __post_init__(self) -> None:
        for name in (
            "piston_area_m2",
            "bulk_modulus_pa",
            "total_volume_m3",
            "discharge_coefficient",
            "fluid_density_kg_per_m3",
            "area_gradient_m",
            "supply_pressure_pa",
            "spool_limit_m",
            "spool_time_constant_s",
            "spool_natural_frequency_rad_per_s",
            "spool_damping_ratio",
            "stroke_limit_m",
            "endstop_stiffness_n_per_m",
        ):
            require_finite_positive(name, getattr(self, name))
        for name in ("leakage_coefficient_m5_per_ns", "endstop_damping_ns_per_m"):
            value = getattr(self, name)
            require_finite(name, value)
            require(value >= 0.0, name, ">= 0", value)
        require(self.spool_model in SPOOL_MODELS, "spool_model", f"one of {SPOOL_MODELS}",
                self.spool_model)  # fmt: skip

    @property
    def max_force_n(self) -> float:
        """A P_s [N], the largest force the bounded pressure can make."""
        return self.piston_area_m2 * self.supply_pressure_pa

    def packed(self) -> np.ndarray:
        """The parameters as the float64 array the compiled cores read (layout `_HP_*`)."""
        return np.array(
            [
                self.piston_area_m2,
                4.0 * self.bulk_modulus_pa / self.total_volume_m3,
                self.leakage_coefficient_m5_per_ns,
                self.discharge_coefficient,
                self.fluid_density_kg_per_m3,
                self.area_gradient_m,
                self.supply_pressure_pa,
                self.spool_limit_m,
                1.0 if self.spool_model == "first_order" else 2.0,
                self.spool_time_constant_s,
                self.spool_natural_frequency_rad_per_s,
                self.spool_damping_ratio,
                self.stroke_limit_m,
                self.endstop_stiffness_n_per_m,
                self.endstop_damping_ns_per_m,
            ],
            dtype=np.float64,
        )


# Layout of HydraulicParams.packed(); numba folds these module globals in as constants.
_HP_AREA = 0
_HP_STIFFNESS = 1  # 4 beta_e / V_t [Pa/m^3]
_HP_C_TP = 2
_HP_C_D = 3
_HP_RHO = 4
_HP_W = 5
_HP_P_S = 6
_HP_SPOOL_LIMIT = 7
_HP_SPOOL_ORDER = 8
_HP_TAU = 9
_HP_WN = 10
_HP_ZETA = 11
_HP_STROKE_LIMIT = 12
_HP_STOP_K = 13
_HP_STOP_C = 14


@njit(cache=True, error_model="numpy")
def _sgn(v: float) -> float:
    """sgn() with sgn(0) = 0, as the paper's eq. 3 needs (no flow through a closed spool)."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy")
def orifice_flow_core(
    x_v: float, p_l: float, c_d: float, w: float, rho: float, p_s: float
) -> float:
    """Eq. 3: Q = sgn(P_s - sgn(x_v) P_L) C_d w x_v sqrt(|P_s - sgn(x_v) P_L| / rho)  [m^3/s]."""
    dp = p_s - _sgn(x_v) * p_l
    return _sgn(dp) * c_d * w * x_v * math.sqrt(abs(dp) / rho)


@njit(cache=True, error_model="numpy")
def pressure_rate_core(p_l: float, x_v: float, stroke_rate: float, hp: np.ndarray) -> float:
    """Eq. 2 solved for P_L' [Pa/s]: (4 beta_e / V_t) (Q - C_tp P_L - A d_h').

    The rate is zeroed outward at |P_L| = P_s (the pressure bound, module docstring).
    """
    p_s = hp[_HP_P_S]
    q = orifice_flow_core(x_v, p_l, hp[_HP_C_D], hp[_HP_W], hp[_HP_RHO], p_s)
    rate = hp[_HP_STIFFNESS] * (q - hp[_HP_C_TP] * p_l - hp[_HP_AREA] * stroke_rate)
    if (p_l >= p_s and rate > 0.0) or (p_l <= -p_s and rate < 0.0):
        rate = 0.0
    return rate


@njit(cache=True, error_model="numpy")
def spool_rates_core(
    x_v: float, v_v: float, command: float, hp: np.ndarray
) -> tuple[float, float]:
    """(x_v', v_v') of the spool [m/s, m/s^2], outward rates zeroed at the spool limit.

    First order: tau x_v' = u - x_v (v_v stays 0). Second order:
    x_v'' = wn^2 (u - x_v) - 2 zeta wn x_v'. u is the command clipped to +-limit.
    """
    limit = hp[_HP_SPOOL_LIMIT]
    u = min(max(command, -limit), limit)
    if hp[_HP_SPOOL_ORDER] < 1.5:
        dx = (u - x_v) / hp[_HP_TAU]
        dv = 0.0
    else:
        wn = hp[_HP_WN]
        dx = v_v
        dv = wn * wn * (u - x_v) - 2.0 * hp[_HP_ZETA] * wn * v_v
    if x_v >= limit:
        if dx > 0.0:
            dx = 0.0
        if v_v >= 0.0 and dv > 0.0:
            dv = 0.0
    elif x_v <= -limit:
        if dx < 0.0:
            dx = 0.0
        if v_v <= 0.0 and dv < 0.0:
            dv = 0.0
    return dx, dv


@njit(cache=True, error_model="numpy")
def project_core(
    p_l: float, x_v: float, v_v: float, hp: np.ndarray, is_bypassed: bool
) -> tuple[float, float, float]:
    """Clamp (P_L, x_v, v_v) onto their bounds after an integrator step.

    P_L to [-P_s, P_s] (0 when the actuator is bypassed), x_v to +-limit with an outward
    spool velocity zeroed: the state stops at a limit, it does not bounce off it.
    """
    p_s = hp[_HP_P_S]
    p_l = 0.0 if is_bypassed else min(max(p_l, -p_s), p_s)
    limit = hp[_HP_SPOOL_LIMIT]
    if x_v >= limit:
        x_v = limit
        v_v = min(v_v, 0.0)
    elif x_v <= -limit:
        x_v = -limit
        v_v = max(v_v, 0.0)
    return p_l, x_v, v_v


@njit(cache=True, error_model="numpy")
def endstop_force_core(stroke: float, stroke_rate: float, hp: np.ndarray) -> float:
    """Contact force of the stroke end-stops on the seat [N], up positive (0 inside the limits).

    Beyond +limit: -(k_c penetration + c_c stroke rate), never pulling (<= 0); beyond -limit
    the mirror image (>= 0). Its reaction acts on the sprung mass like F_af's.
    """
    limit = hp[_HP_STROKE_LIMIT]
    if stroke > limit:
        f = -(hp[_HP_STOP_K] * (stroke - limit) + hp[_HP_STOP_C] * stroke_rate)
        return min(f, 0.0)
    if stroke < -limit:
        f = hp[_HP_STOP_K] * (-limit - stroke) - hp[_HP_STOP_C] * stroke_rate
        return max(f, 0.0)
    return 0.0


@njit(cache=True, error_model="numpy")
def is_endstop_engaged_core(stroke: float, hp: np.ndarray) -> bool:
    """True while the stroke is beyond either end-stop (the contact is loaded)."""
    return abs(stroke) > hp[_HP_STROKE_LIMIT]


def orifice_flow(x_v_m: float, P_L_pa: float, params: HydraulicParams) -> float:
    """Eq. 3: the load flow Q [m^3/s] for spool x_v [m] and pressure drop P_L [Pa] (any P_L)."""
    return float(
        orifice_flow_core(
            float(x_v_m),
            float(P_L_pa),
            params.discharge_coefficient,
            params.area_gradient_m,
            params.fluid_density_kg_per_m3,
            params.supply_pressure_pa,
        )
    )


def actuator_force_n(P_L_pa: float, params: HydraulicParams) -> float:
    """F_af = A P_L [N] (eq. 1), + pushes the seat up."""
    return params.piston_area_m2 * P_L_pa


def oil_energy_j(P_L_pa: float, params: HydraulicParams) -> float:
    """Energy stored in the compressed oil, V_t P_L^2 / (8 beta_e) [J].

    With eq. 2, d/dt of it is P_L (Q - C_tp P_L - A d_h'): with the spool closed the oil can
    only give back what the stroke put in, less the leakage: the tests' passivity check.
    """
    return params.total_volume_m3 * P_L_pa * P_L_pa / (8.0 * params.bulk_modulus_pa)


def endstop_force(stroke_m: float, stroke_rate_mps: float, params: HydraulicParams) -> float:
    """End-stop contact force on the seat [N], up positive; see `endstop_force_core`."""
    return float(endstop_force_core(float(stroke_m), float(stroke_rate_mps), params.packed()))


def is_endstop_engaged(stroke_m: float, params: HydraulicParams) -> bool:
    """True while |stroke| exceeds `stroke_limit_m` (count rising edges to count hits)."""
    return bool(is_endstop_engaged_core(float(stroke_m), params.packed()))


def derivatives(
    t: float,
    x: np.ndarray,
    u: tuple[float, float],
    params: HydraulicParams,
) -> np.ndarray:
    """dx/dt of the hydraulic block x = (P_L [Pa], x_v [m], v_v [m/s]).

    u = (spool_command_m, stroke_rate_mps), the stroke rate being d_h' (module docstring).
    Eq. 2 with eq. 3, plus the spool dynamics. t is unused (time-invariant).
    """
    del t
    hp = params.packed()
    p_l, x_v, v_v = (float(v) for v in x[:3])
    command, stroke_rate = (float(v) for v in u)
    dx_v, dv_v = spool_rates_core(x_v, v_v, command, hp)
    return np.array([pressure_rate_core(p_l, x_v, stroke_rate, hp), dx_v, dv_v])
