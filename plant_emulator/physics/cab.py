"""The cab on its own suspension: heave, pitch and roll of a rigid cab on four mounts.

Each mount is a spring and damper between a frame point and a cab point at the same (s, y)
(conventions of `chassis`: s rearward from the front axle, y + on side 1, up +, small angles).
A cab point at (s, y) moves as z + (s_cg - s) pitch + y roll. The driver's seat stands on the
cab floor at (seat_s, seat_y): its base moves with the cab, and the seat's suspension force
reacts there. The driver's legs and feet rest on the floor: that part of the body mass is
counted in the cab's (the seated part is `driver`'s).

State block (6): z, vz, pitch, pitch_rate, roll, roll_rate (m, m/s, rad, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from firmware_py.core.errors import require_finite_positive
from plant_emulator.physics import chassis as chs

Z, VZ, PITCH, PITCH_RATE, ROLL, ROLL_RATE = range(6)
NUM_STATES = 6


@dataclass(frozen=True, slots=True)
class CabParams:
    """A sleeper cab of about 1 t on four mounts (docs/VEHICLE.md has each value's source)."""

    mass_kg: float = 1000.0  # vehicle.md: a cab of about 1000 kg
    pitch_inertia_kg_m2: float = 1100.0  # estimate: 2.2 m long, 2.6 m high box about its CG
    roll_inertia_kg_m2: float = 900.0  # estimate: 2.3 m wide, 2.6 m high box
    cg_s_m: float = 0.6  # cab CG 0.6 m behind the front axle (cab-over layout)
    front_mount_s_m: float = 0.0  # front mounts over the front axle
    rear_mount_s_m: float = 1.6
    mount_half_spacing_m: float = 0.7  # mounts on brackets outside the frame rails
    # per mount; cab bounce 2.8 Hz, pitch and roll 1.9 Hz, damping ratio ~0.3 (issue: mounts
    # at 1.5-3 Hz; vehicle.md: 1.8-2.5 Hz, ratio 0.3); docs/VEHICLE.md for the choice
    front_mount_stiffness_n_per_m: float = 60e3
    front_mount_damping_ns_per_m: float = 2.3e3
    rear_mount_stiffness_n_per_m: float = 60e3
    rear_mount_damping_ns_per_m: float = 2.3e3
    seat_s_m: float = 0.4  # the driver's seat base, behind the front axle
    seat_y_m: float = 0.5  # left-hand drive: the seat on side 1

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in ("front_mount_s_m", "rear_mount_s_m", "seat_s_m", "seat_y_m",
                          "cg_s_m"):
                continue
            require_finite_positive(f.name, getattr(self, f.name))

    def packed(self) -> np.ndarray:
        """Parameters for the compiled cores (layout `_KP_*`)."""
        return np.array([
            self.mass_kg, self.pitch_inertia_kg_m2, self.roll_inertia_kg_m2, self.cg_s_m,
            self.front_mount_s_m, self.rear_mount_s_m, self.mount_half_spacing_m,
            self.front_mount_stiffness_n_per_m, self.front_mount_damping_ns_per_m,
            self.rear_mount_stiffness_n_per_m, self.rear_mount_damping_ns_per_m,
            self.seat_s_m, self.seat_y_m,
        ], dtype=np.float64)


_KP_M, _KP_IP, _KP_IR, _KP_SCG, _KP_SF, _KP_SR, _KP_Y = 0, 1, 2, 3, 4, 5, 6
_KP_KF, _KP_CF, _KP_KR, _KP_CR, _KP_SEAT_S, _KP_SEAT_Y = 7, 8, 9, 10, 11, 12


@njit(cache=True, error_model="numpy")
def point_core(x: np.ndarray, o: int, s: float, y: float, p: np.ndarray) -> tuple[float, float]:
    """(height [m], vertical velocity [m/s]) of the cab point at (s, y)."""
    lever = p[_KP_SCG] - s
    return (x[o + Z] + lever * x[o + PITCH] + y * x[o + ROLL],
            x[o + VZ] + lever * x[o + PITCH_RATE] + y * x[o + ROLL_RATE])


@njit(cache=True, error_model="numpy")
def seat_base_core(x: np.ndarray, o: int, p: np.ndarray) -> tuple[float, float]:
    """(height, velocity) of the floor under the seat [m, m/s]."""
    return point_core(x, o, p[_KP_SEAT_S], p[_KP_SEAT_Y], p)


@njit(cache=True, error_model="numpy")
def seat_base_acceleration_core(dx: np.ndarray, o: int, p: np.ndarray) -> float:
    """Vertical acceleration of the floor under the seat [m/s^2] from the cab's dx/dt."""
    return (dx[o + VZ] + (p[_KP_SCG] - p[_KP_SEAT_S]) * dx[o + PITCH_RATE]
            + p[_KP_SEAT_Y] * dx[o + ROLL_RATE])


@njit(cache=True, error_model="numpy")
def mount_loads_core(x: np.ndarray, o_chassis: int, o_cab: int, cp: np.ndarray,
                     p: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """The four mounts' loads: (frame force, pitch, roll moment about the frame CG, cab force,
    pitch, roll moment about the cab CG) [N, N m], + up / nose up / side 1 up."""
    fz_ch = my_ch = mx_ch = 0.0
    fz_cab = my_cab = mx_cab = 0.0
    s_ch = cp[chs._CP_SCG]
    s_cab = p[_KP_SCG]
    for i in range(4):
        s = p[_KP_SF] if i < 2 else p[_KP_SR]
        y = p[_KP_Y] if i % 2 == 0 else -p[_KP_Y]
        k = p[_KP_KF] if i < 2 else p[_KP_KR]
        c = p[_KP_CF] if i < 2 else p[_KP_CR]
        zf, vf = chs.point_core(x, o_chassis, s, y, cp)
        zc, vc = point_core(x, o_cab, s, y, p)
        f = k * (zc - zf) + c * (vc - vf)  # extension: pulls the cab down, the frame up
        fz_ch += f
        my_ch += (s_ch - s) * f
        mx_ch += y * f
        fz_cab -= f
        my_cab -= (s_cab - s) * f
        mx_cab -= y * f
    return fz_ch, my_ch, mx_ch, fz_cab, my_cab, mx_cab


@njit(cache=True, error_model="numpy")
def rates_core(x: np.ndarray, o: int, load_z: float, load_pitch: float, load_roll: float,
               seat_force_n: float, p: np.ndarray, dx: np.ndarray) -> None:
    """Write the cab block of dx/dt: mount loads (about the cab CG) plus the seat's reaction
    `seat_force_n` [N, + up on the cab] at the seat base."""
    lever = p[_KP_SCG] - p[_KP_SEAT_S]
    dx[o + Z] = x[o + VZ]
    dx[o + VZ] = (load_z + seat_force_n) / p[_KP_M]
    dx[o + PITCH] = x[o + PITCH_RATE]
    dx[o + PITCH_RATE] = (load_pitch + lever * seat_force_n) / p[_KP_IP]
    dx[o + ROLL] = x[o + ROLL_RATE]
    dx[o + ROLL_RATE] = (load_roll + p[_KP_SEAT_Y] * seat_force_n) / p[_KP_IR]


def derivatives(t: float, x: np.ndarray, u: np.ndarray, params: CabParams) -> np.ndarray:
    """dx/dt of the cab block alone: u = (load_z_n, load_pitch_nm, load_roll_nm,
    seat_force_n), the mount loads about the cab CG and the seat's reaction. t is unused."""
    del t
    xa = np.ascontiguousarray(x, dtype=np.float64)
    fz, my, mx, f_seat = (float(v) for v in u)
    dx = np.zeros(NUM_STATES)
    rates_core(xa, 0, fz, my, mx, f_seat, params.packed(), dx)
    return dx
