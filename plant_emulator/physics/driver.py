"""The seated driver: Boileau and Rakheja's 4-DOF vertical biodynamic model on a seat cushion.

Boileau, P.-E. and Rakheja, S., "Whole-body vertical biodynamic response characteristics of the
seated vehicle driver: measurement and model development", Int. J. Industrial Ergonomics 22
(1998) 449-472. Four masses in a chain, each joined to the one below by a spring and damper:

    m1 head and neck  -(k1, c1)-  m2 chest and upper torso  -(k2, c2)-  m3 lower torso
    -(k3, c3)-  m4 thighs and pelvis  -(k4, c4)-  seat surface

fitted (on a rigid seat, no backrest, hands on the steering wheel) to the synthesised
driving-point response the same group published as the range of idealised values that
ISO 5982:2001 adopted. Its 55.2 kg is the part of the body the seat carries; the legs rest on
the floor (counted in the cab). The model is taken as that of a 75 kg driver; other drivers
are scaled: every mass, stiffness and damping by body_mass / 75, which keeps the normalised
apparent mass and the resonances (the biodynamic literature normalises by the static mass for
that reason: Fairley and Griffin, J. Biomech. 22 (1989) 81-94).

The cushion is a spring and damper between the seat frame and the seat surface; the seat
surface is the massless point between the cushion and k4/c4, where ISO 2631-1 puts the seat
pad accelerometer. Massless, its position is a first-order state: the cushion force equals
the k4/c4 force, which gives its rate, and its acceleration follows from the frame's and m4's
(`surface_acceleration_core`). The cushion stays in contact (the driver never leaves it on
classes B-D: its static force is 540 N for 75 kg against a dynamic force of tens of N).

State block (9): z4, v4, z3, v3, z2, v2, z1, v1 (m, m/s), then the seat surface z_surface [m].
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from firmware_py.core.errors import require_finite_positive

Z4, V4, Z3, V3, Z2, V2, Z1, V1, Z_SURFACE = range(9)
NUM_STATES = 9

# Boileau & Rakheja (1998), their model's parameters (as reproduced in the seat literature,
# e.g. Abbas et al., Engineering 2 (2010) 710-719, table 1): masses [kg], N/m, N s/m.
BR_MASSES_KG = (5.31, 28.49, 8.62, 12.78)  # m1 head .. m4 thighs + pelvis
BR_STIFFNESS_N_PER_M = (310e3, 183e3, 162.8e3, 90e3)  # k1 .. k4
BR_DAMPING_NS_PER_M = (400.0, 4750.0, 4585.0, 2064.0)  # c1 .. c4
BR_BODY_MASS_KG = 75.0  # the driver the model stands for (project's reading, module docstring)


@dataclass(frozen=True, slots=True)
class DriverParams:
    """The driver's body mass and the cushion (docs/VEHICLE.md)."""

    body_mass_kg: float = 75.0
    # Chosen: with the 75 kg driver on a rigid frame, the body's apparent mass through the
    # cushion peaks at 4.0 Hz (cushion seats resonate near 4 Hz: vehicle.md). The dynamic
    # stiffness at the loaded height; a foam's static curve is far softer and progressive.
    cushion_stiffness_n_per_m: float = 100e3
    cushion_damping_ns_per_m: float = 1000.0

    def __post_init__(self) -> None:
        for f in fields(self):
            require_finite_positive(f.name, getattr(self, f.name))

    @property
    def scale(self) -> float:
        return self.body_mass_kg / BR_BODY_MASS_KG

    @property
    def seated_mass_kg(self) -> float:
        """The body mass the seat carries (m1 + .. + m4, scaled) [kg]."""
        return self.scale * sum(BR_MASSES_KG)

    def packed(self) -> np.ndarray:
        """m1..m4, k1..k4, c1..c4 (scaled), k_cushion, c_cushion: layout `_DP_*`."""
        s = self.scale
        return np.array([*(s * m for m in BR_MASSES_KG), *(s * k for k in BR_STIFFNESS_N_PER_M),
                         *(s * c for c in BR_DAMPING_NS_PER_M), self.cushion_stiffness_n_per_m,
                         self.cushion_damping_ns_per_m], dtype=np.float64)


_DP_M = 0  # m1..m4 at 0..3
_DP_K = 4  # k1..k4 at 4..7
_DP_C = 8  # c1..c4 at 8..11
_DP_KC = 12
_DP_CC = 13


@njit(cache=True, error_model="numpy")
def surface_rate_core(x: np.ndarray, o: int, z_frame: float, v_frame: float,
                      p: np.ndarray) -> float:
    """The seat surface's velocity [m/s]: cushion force = k4/c4 force, solved for its rate."""
    k4 = p[_DP_K + 3]
    c4 = p[_DP_C + 3]
    kc = p[_DP_KC]
    cc = p[_DP_CC]
    zs = x[o + Z_SURFACE]
    return (cc * v_frame + c4 * x[o + V4] - kc * (zs - z_frame) + k4 * (x[o + Z4] - zs)) / (
        cc + c4)


@njit(cache=True, error_model="numpy")
def rates_core(x: np.ndarray, o: int, z_frame: float, v_frame: float, p: np.ndarray,
               dx: np.ndarray) -> float:
    """Write the driver block of dx/dt; returns the cushion force on the frame [N, + up]
    (the dynamic part: positions from static equilibrium)."""
    v_s = surface_rate_core(x, o, z_frame, v_frame, p)
    zs = x[o + Z_SURFACE]
    f_cushion = p[_DP_KC] * (zs - z_frame) + p[_DP_CC] * (v_s - v_frame)
    # spring/damper forces between neighbours, + in extension (pulls the lower one up)
    f4 = p[_DP_K + 3] * (x[o + Z4] - zs) + p[_DP_C + 3] * (x[o + V4] - v_s)
    f3 = p[_DP_K + 2] * (x[o + Z3] - x[o + Z4]) + p[_DP_C + 2] * (x[o + V3] - x[o + V4])
    f2 = p[_DP_K + 1] * (x[o + Z2] - x[o + Z3]) + p[_DP_C + 1] * (x[o + V2] - x[o + V3])
    f1 = p[_DP_K] * (x[o + Z1] - x[o + Z2]) + p[_DP_C] * (x[o + V1] - x[o + V2])
    dx[o + Z4] = x[o + V4]
    dx[o + V4] = (-f4 + f3) / p[_DP_M + 3]
    dx[o + Z3] = x[o + V3]
    dx[o + V3] = (-f3 + f2) / p[_DP_M + 2]
    dx[o + Z2] = x[o + V2]
    dx[o + V2] = (-f2 + f1) / p[_DP_M + 1]
    dx[o + Z1] = x[o + V1]
    dx[o + V1] = -f1 / p[_DP_M]
    dx[o + Z_SURFACE] = v_s
    return f_cushion


@njit(cache=True, error_model="numpy")
def surface_acceleration_core(x: np.ndarray, dx: np.ndarray, o: int, v_frame: float,
                              a_frame: float, p: np.ndarray) -> float:
    """The seat surface's acceleration [m/s^2] (ISO 2631-1's seat point): d/dt of
    `surface_rate_core`, from the frame's and m4's accelerations."""
    k4 = p[_DP_K + 3]
    c4 = p[_DP_C + 3]
    kc = p[_DP_KC]
    cc = p[_DP_CC]
    v_s = dx[o + Z_SURFACE]
    return (cc * a_frame + c4 * dx[o + V4] - kc * (v_s - v_frame) + k4 * (x[o + V4] - v_s)) / (
        cc + c4)


def derivatives(t: float, x: np.ndarray, u: tuple[float, float], params: DriverParams
                ) -> np.ndarray:
    """dx/dt of the driver block alone: u = (z_frame [m], v_frame [m/s]). t is unused."""
    del t
    xa = np.ascontiguousarray(x, dtype=np.float64)
    dx = np.zeros(NUM_STATES)
    rates_core(xa, 0, float(u[0]), float(u[1]), params.packed(), dx)
    return dx


def apparent_mass(frequency_hz: np.ndarray, params: DriverParams | None = None,
                  with_cushion: bool = False) -> np.ndarray:
    """The complex apparent mass F / a [kg] of the body driven at its base (the rigid seat of
    Boileau and Rakheja's fit; with_cushion: at the seat frame, through the cushion).

    Frequency response of the linear chain; with the cushion the base is the frame and the
    seat surface a massless node in series.
    """
    p = (params or DriverParams()).packed()
    m = p[_DP_M:_DP_M + 4]
    k = p[_DP_K:_DP_K + 4]
    c = p[_DP_C:_DP_C + 4]
    out = []
    for f in np.atleast_1d(np.asarray(frequency_hz, dtype=float)):
        w = 2.0 * np.pi * f
        z = k + 1j * w * c  # element impedances (force per displacement)
        if with_cushion:
            zc = p[_DP_KC] + 1j * w * p[_DP_CC]
            z4 = z[3] * zc / (z[3] + zc)  # cushion and k4/c4 in series
        else:
            z4 = z[3]
        # unknowns X4, X3, X2, X1 for base displacement 1
        a = np.zeros((4, 4), dtype=complex)
        b = np.zeros(4, dtype=complex)
        # m4: -w^2 m4 X4 = z4 (1 - X4) + z3 (X3 - X4)
        a[0, 0] = -w * w * m[3] + z4 + z[2]
        a[0, 1] = -z[2]
        b[0] = z4
        # m3: -w^2 m3 X3 = z3 (X4 - X3) + z2 (X2 - X3)
        a[1, 0] = -z[2]
        a[1, 1] = -w * w * m[2] + z[2] + z[1]
        a[1, 2] = -z[1]
        # m2
        a[2, 1] = -z[1]
        a[2, 2] = -w * w * m[1] + z[1] + z[0]
        a[2, 3] = -z[0]
        # m1
        a[3, 2] = -z[0]
        a[3, 3] = -w * w * m[0] + z[0]
        xs = np.linalg.solve(a, b)
        force = z4 * (1.0 - xs[0])  # force from the base into the body
        out.append(force / (-w * w))  # base acceleration is -w^2 x 1
    return np.array(out)
