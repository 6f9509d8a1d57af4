"""The paper's 5-DOF truck with its driver seat: appendix eq. 26-30 and the nonlinear force law.

One axle (the paper's "i-th axle"): sprung mass in bounce and roll (x_s, theta_s), axle in
bounce and roll (x_u, theta_u), seat in bounce (x_h). Every spring/damper pair follows the
appendix's common law F = k (d + d^3) + C (1 + |d'|^2) d'. Positions are measured from static
equilibrium and gravity is left out, as in the paper; up is positive.

Lateral layout (appendix, Fig. 13), side 1 is the + side of the roll lever arms:

    tyre 1 at +(T_i + A_i)   tyre 2 at +T_i   suspension 1 at +S_i   seat mount at +a_1i
    tyre 4 at -(T_i + A_i)   tyre 3 at -T_i   suspension 2 at -S_i

Reading choices (each is also written next to the code):
* Road input: the appendix writes the tyre deflections without the road; here the road under
  each track is subtracted, d_ti = (appendix expression) - road_i, with road_1 under tyres 1, 2
  (side 1) and road_2 under tyres 3, 4 (side 2). The tyre damper therefore needs the road
  velocity too: d_ti' = (appendix expression)' - road_i'.
* The actuator force F_af (and the end-stop contact force, `hydraulics.endstop_force`) acts
  along the seat's line of action: + on the seat (eq. 1 / 30), - on the sprung mass (eq. 28)
  and with the lever arm a_1i in roll, -a_1i F_af cos(theta_s) (eq. 29).
* Tyres act in tension as well as in compression (no lift-off), as the paper's law does.
* The law is the paper's, in SI units: with d in metres and d' in m/s the cubic terms are small
  (d = 0.1 m adds 1 % to the spring force; d' = 0.1 m/s adds 1 % to the damper force).

The mechanical state, in this order, is the first block of `model`'s flat state vector:
x_s, v_s, theta_s, omega_s, x_u, v_u, theta_u, omega_u, x_h, v_h (m, m/s, rad, rad/s).

The cores are scalar numba functions (`@njit(cache=True, error_model="numpy")`) so that
`model` can call them from its compiled integrator; the Python-facing functions below them are
thin wrappers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from firmware_py.core.errors import require_finite_positive

# Mechanical state layout (the first 10 entries of model's state vector).
X_S, V_S, THETA_S, OMEGA_S, X_U, V_U, THETA_U, OMEGA_U, X_H, V_H = range(10)
NUM_MECHANICAL_STATES = 10


@dataclass(frozen=True, slots=True)
class TruckParams:
    """One axle of the paper's heavy truck with the driver seat (appendix, section 8 list)."""

    # Project choice for the closed loop: inside the paper's bounds m_h = 50-100 kg (section 7);
    # the section 8 list has m_h = 100 kg and section 7 simulates 70 kg.
    seat_mass_kg: float = 75.0
    sprung_mass_kg: float = 3300.0  # m_s, paper section 8 list
    unsprung_mass_kg: float = 1000.0  # m_u, paper section 8 list
    suspension_stiffness_n_per_m: float = 200e3  # k_s (each side), paper section 8 list
    seat_stiffness_n_per_m: float = 1e3  # k_h, paper section 8 list
    suspension_damping_ns_per_m: float = 50e3  # C_s (each side), paper section 8 list
    seat_damping_ns_per_m: float = 0.4e3  # C_h, paper section 8 list
    sprung_roll_inertia_kg_m2: float = 3000.0  # J_s, paper section 8 list
    unsprung_roll_inertia_kg_m2: float = 900.0  # J_u, paper section 8 list
    dual_tyre_spacing_m: float = 0.3  # A_i, paper section 8 list
    suspension_offset_m: float = 0.9  # S_i, paper section 8 list
    seat_offset_m: float = 0.8  # a_1i, paper section 8 list ("a_{i_i}" in the text)
    tyre_stiffness_n_per_m: float = 1200e3  # k_t (each tyre), paper section 8 text
    tyre_damping_ns_per_m: float = 300e3  # C_t (each tyre), paper section 8 text
    # T_i, the inner tyre's lateral offset: inferred, not in the paper. 0.75 m puts the outer
    # tyre at T_i + A_i = 1.05 m, a dual-tyre axle of about 2.1 m over the outer tyres.
    inner_tyre_offset_m: float = 0.75

    def __post_init__(self) -> None:
        for f in fields(self):
            require_finite_positive(f.name, getattr(self, f.name))

    def packed(self) -> np.ndarray:
        """The parameters as the float64 array the compiled cores read (layout `_TP_*`)."""
        return np.array(
            [
                self.seat_mass_kg,
                self.sprung_mass_kg,
                self.unsprung_mass_kg,
                self.suspension_stiffness_n_per_m,
                self.seat_stiffness_n_per_m,
                self.suspension_damping_ns_per_m,
                self.seat_damping_ns_per_m,
                self.sprung_roll_inertia_kg_m2,
                self.unsprung_roll_inertia_kg_m2,
                self.dual_tyre_spacing_m,
                self.suspension_offset_m,
                self.seat_offset_m,
                self.tyre_stiffness_n_per_m,
                self.tyre_damping_ns_per_m,
                self.inner_tyre_offset_m,
            ],
            dtype=np.float64,
        )


# Layout of TruckParams.packed(); numba folds these module globals in as constants.
_TP_M_H = 0
_TP_M_S = 1
_TP_M_U = 2
_TP_K_S = 3
_TP_K_H = 4
_TP_C_S = 5
_TP_C_H = 6
_TP_J_S = 7
_TP_J_U = 8
_TP_A_I = 9
_TP_S_I = 10
_TP_A1 = 11
_TP_K_T = 12
_TP_C_T = 13
_TP_T_I = 14


@njit(cache=True, error_model="numpy")
def nonlinear_force(k: float, c: float, d: float, d_dot: float) -> float:
    """The appendix's common law F = k (d + d^3) + C (1 + |d'|^2) d'  [N].

    k [N/m], c [N s/m], d [m] deflection, d_dot [m/s] its rate. Positive F pulls the two ends
    of a positive (extended) deflection back together.
    """
    return k * (d + d * d * d) + c * (1.0 + d_dot * d_dot) * d_dot


@njit(cache=True, error_model="numpy")
def deflections_core(
    x_s: float,
    theta_s: float,
    x_u: float,
    theta_u: float,
    x_h: float,
    road_1: float,
    road_2: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float, float, float]:
    """(d_s1, d_s2, d_h, d_t1, d_t2, d_t3, d_t4) [m]: the appendix's deflections, road included.

    p is `TruckParams.packed()`. Their rates are `deflection_rates_core`.
    """
    sin_s = math.sin(theta_s)
    sin_u = math.sin(theta_u)
    s_i = p[_TP_S_I]
    t_i = p[_TP_T_I]
    t_outer = t_i + p[_TP_A_I]
    d_s1 = (x_s - x_u) + s_i * (sin_s - sin_u)
    d_s2 = (x_s - x_u) - s_i * (sin_s - sin_u)
    d_h = (x_h - x_s) - p[_TP_A1] * sin_s
    # Appendix tyre deflections with the road under each track subtracted (module docstring).
    d_t1 = x_u + t_outer * sin_u - road_1
    d_t2 = x_u + t_i * sin_u - road_1
    d_t3 = x_u - t_i * sin_u - road_2
    d_t4 = x_u - t_outer * sin_u - road_2
    return d_s1, d_s2, d_h, d_t1, d_t2, d_t3, d_t4


@njit(cache=True, error_model="numpy")
def deflection_rates_core(
    v_s: float,
    theta_s: float,
    omega_s: float,
    v_u: float,
    theta_u: float,
    omega_u: float,
    v_h: float,
    road_1_rate: float,
    road_2_rate: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float, float, float]:
    """Time derivatives of `deflections_core` [m/s] (d/dt sin(theta) = cos(theta) omega)."""
    rs = math.cos(theta_s) * omega_s
    ru = math.cos(theta_u) * omega_u
    s_i = p[_TP_S_I]
    t_i = p[_TP_T_I]
    t_outer = t_i + p[_TP_A_I]
    dd_s1 = (v_s - v_u) + s_i * (rs - ru)
    dd_s2 = (v_s - v_u) - s_i * (rs - ru)
    dd_h = (v_h - v_s) - p[_TP_A1] * rs
    dd_t1 = v_u + t_outer * ru - road_1_rate
    dd_t2 = v_u + t_i * ru - road_1_rate
    dd_t3 = v_u - t_i * ru - road_2_rate
    dd_t4 = v_u - t_outer * ru - road_2_rate
    return dd_s1, dd_s2, dd_h, dd_t1, dd_t2, dd_t3, dd_t4


@njit(cache=True, error_model="numpy")
def accelerations_core(
    x_s: float,
    v_s: float,
    theta_s: float,
    omega_s: float,
    x_u: float,
    v_u: float,
    theta_u: float,
    omega_u: float,
    x_h: float,
    v_h: float,
    seat_force_n: float,
    road_1: float,
    road_1_rate: float,
    road_2: float,
    road_2_rate: float,
    p: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """Eq. 26-30: (x_u'', theta_u'', x_s'', theta_s'', x_h'') in m/s^2 and rad/s^2.

    `seat_force_n` is the force the actuator (and its end-stops) exert on the seat, up
    positive: F_af in eq. 1. Its reaction acts on the sprung mass at the seat mount.
    """
    d_s1, d_s2, d_h, d_t1, d_t2, d_t3, d_t4 = deflections_core(
        x_s, theta_s, x_u, theta_u, x_h, road_1, road_2, p
    )
    dd_s1, dd_s2, dd_h, dd_t1, dd_t2, dd_t3, dd_t4 = deflection_rates_core(
        v_s, theta_s, omega_s, v_u, theta_u, omega_u, v_h, road_1_rate, road_2_rate, p
    )
    k_s = p[_TP_K_S]
    c_s = p[_TP_C_S]
    k_t = p[_TP_K_T]
    c_t = p[_TP_C_T]
    f_s1 = nonlinear_force(k_s, c_s, d_s1, dd_s1)
    f_s2 = nonlinear_force(k_s, c_s, d_s2, dd_s2)
    f_h = nonlinear_force(p[_TP_K_H], p[_TP_C_H], d_h, dd_h)
    f_t1 = nonlinear_force(k_t, c_t, d_t1, dd_t1)
    f_t2 = nonlinear_force(k_t, c_t, d_t2, dd_t2)
    f_t3 = nonlinear_force(k_t, c_t, d_t3, dd_t3)
    f_t4 = nonlinear_force(k_t, c_t, d_t4, dd_t4)

    cos_s = math.cos(theta_s)
    cos_u = math.cos(theta_u)
    s_i = p[_TP_S_I]
    t_i = p[_TP_T_I]
    t_outer = t_i + p[_TP_A_I]
    a1 = p[_TP_A1]

    # eq. 26
    a_u = ((f_s1 + f_s2) - (f_t1 + f_t2 + f_t3 + f_t4)) / p[_TP_M_U]
    # eq. 27
    alpha_u = (
        s_i * (f_s1 - f_s2) * cos_u
        + t_i * (f_t3 - f_t2) * cos_u
        + t_outer * (f_t4 - f_t1) * cos_u
    ) / p[_TP_J_U]
    # eq. 28, with the actuator's reaction -F_af on the sprung mass
    a_s = (-(f_s1 + f_s2) + f_h - seat_force_n) / p[_TP_M_S]
    # eq. 29, the reaction acting at the seat mount's lever arm a_1i
    alpha_s = (
        s_i * (f_s2 - f_s1) * cos_s + a1 * f_h * cos_s - a1 * seat_force_n * cos_s
    ) / p[_TP_J_S]
    # eq. 30 with F_af (eq. 1)
    a_h = (-f_h + seat_force_n) / p[_TP_M_H]
    return a_u, alpha_u, a_s, alpha_s, a_h


@njit(cache=True, error_model="numpy")
def seat_deflection_core(
    x_s: float,
    v_s: float,
    theta_s: float,
    omega_s: float,
    x_h: float,
    v_h: float,
    p: np.ndarray,
) -> tuple[float, float]:
    """(d_h [m], d_h' [m/s]): the seat deflection, which is also the actuator's stroke.

    d_h = (x_h - x_s) - a_1i sin(theta_s) (appendix); d_h' = (x_h' - x_s') - a_1i cos(theta_s)
    theta_s'. Positive: the seat is above its static position relative to its mount.
    """
    a1 = p[_TP_A1]
    return (x_h - x_s) - a1 * math.sin(theta_s), (v_h - v_s) - a1 * math.cos(theta_s) * omega_s


@njit(cache=True, error_model="numpy")
def seat_mount_acceleration_core(
    a_s: float, theta_s: float, omega_s: float, alpha_s: float, p: np.ndarray
) -> float:
    """Vertical acceleration of the seat mount, d^2/dt^2 (x_s + a_1i sin theta_s) [m/s^2].

    = x_s'' + a_1i (theta_s'' cos theta_s - theta_s'^2 sin theta_s), exact (not the small-angle
    x_s'' + a_1i theta_s''): the earth-vertical acceleration of the point the seat stands on.
    """
    a1 = p[_TP_A1]
    return a_s + a1 * (alpha_s * math.cos(theta_s) - omega_s * omega_s * math.sin(theta_s))


@dataclass(frozen=True, slots=True)
class Deflections:
    """The appendix's deflections [m] and their rates [m/s]; + means extended."""

    d_s1: float
    d_s2: float
    d_h: float
    d_t1: float
    d_t2: float
    d_t3: float
    d_t4: float
    d_s1_rate: float
    d_s2_rate: float
    d_h_rate: float
    d_t1_rate: float
    d_t2_rate: float
    d_t3_rate: float
    d_t4_rate: float


def deflections(
    x: np.ndarray, road: tuple[float, float, float, float], params: TruckParams
) -> Deflections:
    """Deflections of every spring/damper for mechanical state `x` (layout X_S..V_H).

    road = (road_1_m, road_1_rate_mps, road_2_m, road_2_rate_mps).
    """
    p = params.packed()
    r1, r1d, r2, r2d = (float(v) for v in road)
    d = deflections_core(
        float(x[X_S]), float(x[THETA_S]), float(x[X_U]), float(x[THETA_U]), float(x[X_H]),
        r1, r2, p,
    )  # fmt: skip
    dd = deflection_rates_core(
        float(x[V_S]), float(x[THETA_S]), float(x[OMEGA_S]), float(x[V_U]), float(x[THETA_U]),
        float(x[OMEGA_U]), float(x[V_H]), r1d, r2d, p,
    )  # fmt: skip
    return Deflections(*d, *dd)


def stored_energy_j(
    x: np.ndarray, road: tuple[float, float, float, float], params: TruckParams
) -> float:
    """Kinetic plus spring energy [J]; the spring k(d + d^3) stores k (d^2/2 + d^4/4).

    With the road at rest and no actuator force this can only fall (the dampers dissipate):
    the passivity check in the tests.
    """
    p = params
    d = deflections(x, road, p)

    def spring(k: float, dv: float) -> float:
        return k * (0.5 * dv * dv + 0.25 * dv**4)

    kinetic = 0.5 * (
        p.sprung_mass_kg * x[V_S] ** 2
        + p.sprung_roll_inertia_kg_m2 * x[OMEGA_S] ** 2
        + p.unsprung_mass_kg * x[V_U] ** 2
        + p.unsprung_roll_inertia_kg_m2 * x[OMEGA_U] ** 2
        + p.seat_mass_kg * x[V_H] ** 2
    )
    potential = (
        spring(p.suspension_stiffness_n_per_m, d.d_s1)
        + spring(p.suspension_stiffness_n_per_m, d.d_s2)
        + spring(p.seat_stiffness_n_per_m, d.d_h)
        + sum(spring(p.tyre_stiffness_n_per_m, dt) for dt in (d.d_t1, d.d_t2, d.d_t3, d.d_t4))
    )
    return float(kinetic + potential)


def derivatives(
    t: float,
    x: np.ndarray,
    u: tuple[float, float, float, float, float],
    params: TruckParams,
) -> np.ndarray:
    """dx/dt of the mechanical state (eq. 26-30), for tests and offline use.

    x: the 10 mechanical states (X_S..V_H). u = (seat_force_n, road_1_m, road_1_rate_mps,
    road_2_m, road_2_rate_mps); seat_force_n is F_af (+ up on the seat). t is unused: the
    truck is time-invariant.
    """
    del t
    xs = [float(v) for v in x[:NUM_MECHANICAL_STATES]]
    f, r1, r1d, r2, r2d = (float(v) for v in u)
    a_u, alpha_u, a_s, alpha_s, a_h = accelerations_core(
        xs[X_S], xs[V_S], xs[THETA_S], xs[OMEGA_S], xs[X_U], xs[V_U], xs[THETA_U], xs[OMEGA_U],
        xs[X_H], xs[V_H], f, r1, r1d, r2, r2d, params.packed(),
    )  # fmt: skip
    dx = np.empty(NUM_MECHANICAL_STATES)
    dx[X_S], dx[V_S] = xs[V_S], a_s
    dx[THETA_S], dx[OMEGA_S] = xs[OMEGA_S], alpha_s
    dx[X_U], dx[V_U] = xs[V_U], a_u
    dx[THETA_U], dx[OMEGA_U] = xs[OMEGA_U], alpha_u
    dx[X_H], dx[V_H] = xs[V_H], a_h
    return dx
