"""The credible truck's chassis: a two-axle rigid truck, sprung frame in heave, pitch and roll,
a front (steer) and a rear (drive) axle each in heave and roll, tyres that lift off.

Why two axles and pitch (the paper's appendix has one axle, heave and roll): the cab sits over
the front axle and its rear mounts about 1.5 m behind it, where the frame's motion is the
front axle's input plus the frame's pitch; the rear axle sees the same road track delayed by
wheelbase / speed (domain.md, ISO 8608 note), which puts the wheelbase-filtering notches into
the floor spectrum that a single-axle model cannot have. With a dynamic index
k_pitch^2 / (a b) = 1 (the default pitch inertia) the front and rear ends bounce independently,
which is the textbook picture of a truck's ride (Gillespie, Fundamentals of Vehicle Dynamics,
1992, ch. 5).

Conventions: positions from static equilibrium, gravity left out (as in the paper's model),
up positive, small angles (the frame's pitch and roll stay below about 1 degree on classes B-D;
sin(theta) = theta there to 5e-5). Longitudinal coordinate s [m] is measured rearward from the
front axle; lateral y [m] is + on side 1 (the left track, road_1). A frame point at (s, y)
moves as z + (s_cg - s) pitch + y roll (pitch + is nose up, roll + lifts side 1).

Tyres are unilateral: the total tyre force is max(0, static + k_t compression + c_t rate); the
force the model applies is that minus the static load (gravity's share), so a lifted tyre
applies -static, as gravity would. The rear duals of one side are one contact (they ride the
same track): stiffness and damping of the pair. Lift-offs are counted by the composed model.

State block (14): z, vz, pitch, pitch_rate, roll, roll_rate, z_front, vz_front, roll_front,
roll_rate_front, z_rear, vz_rear, roll_rear, roll_rate_rear (m, m/s, rad, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from firmware_py.core.errors import require, require_finite_positive

(Z, VZ, PITCH, PITCH_RATE, ROLL, ROLL_RATE, Z_F, VZ_F, ROLL_F, ROLL_RATE_F, Z_R, VZ_R, ROLL_R,
 ROLL_RATE_R) = range(14)
NUM_STATES = 14
GRAVITY_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class ChassisParams:
    """A laden 4x2 rigid truck of about 18.5 t (docs/VEHICLE.md has each value's source)."""

    # frame + body + payload, without the cab: an 18.5 t GVW 4x2 with 7.1 t / 11.5 t axle loads
    sprung_mass_kg: float = 15600.0
    # dynamic index k^2 / (a b) = 1 (Gillespie 1992: trucks near 1): 15600 * 2.9 * 1.6
    pitch_inertia_kg_m2: float = 72000.0
    roll_inertia_kg_m2: float = 12000.0  # estimate: laden box 2.5 m wide, 2 m high about its CG
    wheelbase_m: float = 4.5  # 4x2 rigid trucks 3.6-6 m; chosen
    cg_behind_front_axle_m: float = 2.9  # puts 7.1 t / 11.5 t on the axles with the cab
    front_unsprung_mass_kg: float = 700.0  # steer axle, wheels, brakes (estimate, 600-800)
    rear_unsprung_mass_kg: float = 1200.0  # drive axle with duals (estimate, 1000-1400)
    front_axle_roll_inertia_kg_m2: float = 450.0  # 700 kg at 0.8 m radius of gyration
    rear_axle_roll_inertia_kg_m2: float = 800.0  # 1200 kg at 0.8 m
    # suspension, per side; damping for a ratio ~0.3 on the sprung bounce (issue: 0.2-0.4)
    front_spring_n_per_m: float = 450e3  # leaf spring
    front_damper_ns_per_m: float = 28e3
    rear_spring_n_per_m: float = 600e3  # air suspension
    rear_damper_ns_per_m: float = 38e3
    front_spring_half_spacing_m: float = 0.45  # springs under the frame rails
    rear_spring_half_spacing_m: float = 0.55
    # tyres (315/80 R22.5 class): 1 MN/m each; damping 2 kNs/m each (issue: 1-5 kNs/m)
    front_tyre_stiffness_n_per_m: float = 1.0e6
    front_tyre_damping_ns_per_m: float = 2e3
    rear_tyre_stiffness_n_per_m: float = 1.0e6  # per tyre; a side is a dual pair
    rear_tyre_damping_ns_per_m: float = 2e3
    front_tyre_half_track_m: float = 1.025  # 2.05 m track
    rear_tyre_half_track_m: float = 0.9  # centre of the duals, 1.8 m

    def __post_init__(self) -> None:
        for f in fields(self):
            require_finite_positive(f.name, getattr(self, f.name))
        require(self.cg_behind_front_axle_m < self.wheelbase_m, "cg_behind_front_axle_m",
                f"< wheelbase_m ({self.wheelbase_m})", self.cg_behind_front_axle_m)

    def packed(self, front_static_n: float, rear_static_n: float) -> np.ndarray:
        """Parameters for the compiled cores (layout `_CP_*`), with the static contact force of
        one front tyre and of one rear dual pair [N] (the composed model computes them)."""
        require_finite_positive("front_static_n", front_static_n)
        require_finite_positive("rear_static_n", rear_static_n)
        return np.array([
            self.sprung_mass_kg, self.pitch_inertia_kg_m2, self.roll_inertia_kg_m2,
            self.wheelbase_m, self.cg_behind_front_axle_m,
            self.front_unsprung_mass_kg, self.rear_unsprung_mass_kg,
            self.front_axle_roll_inertia_kg_m2, self.rear_axle_roll_inertia_kg_m2,
            self.front_spring_n_per_m, self.front_damper_ns_per_m,
            self.rear_spring_n_per_m, self.rear_damper_ns_per_m,
            self.front_spring_half_spacing_m, self.rear_spring_half_spacing_m,
            self.front_tyre_stiffness_n_per_m, self.front_tyre_damping_ns_per_m,
            2.0 * self.rear_tyre_stiffness_n_per_m, 2.0 * self.rear_tyre_damping_ns_per_m,
            self.front_tyre_half_track_m, self.rear_tyre_half_track_m,
            front_static_n, rear_static_n,
        ], dtype=np.float64)


_CP_M, _CP_IP, _CP_IR, _CP_L, _CP_SCG = 0, 1, 2, 3, 4
_CP_MUF, _CP_MUR, _CP_JUF, _CP_JUR = 5, 6, 7, 8
_CP_KSF, _CP_CSF, _CP_KSR, _CP_CSR, _CP_YSF, _CP_YSR = 9, 10, 11, 12, 13, 14
_CP_KTF, _CP_CTF, _CP_KTR, _CP_CTR, _CP_YTF, _CP_YTR = 15, 16, 17, 18, 19, 20
_CP_FSF, _CP_FSR = 21, 22


@njit(cache=True, error_model="numpy")
def point_core(x: np.ndarray, o: int, s: float, y: float, p: np.ndarray) -> tuple[float, float]:
    """(height [m], vertical velocity [m/s]) of the frame point at (s, y)."""
    lever = p[_CP_SCG] - s
    return (x[o + Z] + lever * x[o + PITCH] + y * x[o + ROLL],
            x[o + VZ] + lever * x[o + PITCH_RATE] + y * x[o + ROLL_RATE])


@njit(cache=True, error_model="numpy")
def tyre_force_core(k: float, c: float, static_n: float, compression: float,
                    compression_rate: float) -> float:
    """Total contact force of a tyre [N], >= 0: max(0, static + k compression + c rate)."""
    f = static_n + k * compression + c * compression_rate
    return f if f > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def rates_core(x: np.ndarray, o: int, road: np.ndarray, load_z: float, load_pitch: float,
               load_roll: float, p: np.ndarray, dx: np.ndarray, tyres: np.ndarray) -> None:
    """Write the chassis block of dx/dt.

    road: (front_1, front_1', front_2, front_2', rear_1, rear_1', rear_2, rear_2') [m, m/s];
    load_*: what the cab mounts apply to the frame (force up [N], nose-up pitch moment and
    side-1-up roll moment about the frame's CG [N m]). tyres receives the four total contact
    forces (front 1, front 2, rear 1, rear 2) [N].
    """
    s_cg = p[_CP_SCG]
    wheelbase = p[_CP_L]
    fz = load_z
    my = load_pitch
    mx = load_roll
    # front axle (s = 0), then rear axle (s = L)
    for axle in range(2):
        if axle == 0:
            s, zi, m_u, j_u = 0.0, Z_F, p[_CP_MUF], p[_CP_JUF]
            k_s, c_s, y_s = p[_CP_KSF], p[_CP_CSF], p[_CP_YSF]
            k_t, c_t, y_t, static = p[_CP_KTF], p[_CP_CTF], p[_CP_YTF], p[_CP_FSF]
        else:
            s, zi, m_u, j_u = wheelbase, Z_R, p[_CP_MUR], p[_CP_JUR]
            k_s, c_s, y_s = p[_CP_KSR], p[_CP_CSR], p[_CP_YSR]
            k_t, c_t, y_t, static = p[_CP_KTR], p[_CP_CTR], p[_CP_YTR], p[_CP_FSR]
        za = x[o + zi]
        va = x[o + zi + 1]
        ra = x[o + zi + 2]
        wa = x[o + zi + 3]
        f_axle = 0.0
        m_axle = 0.0
        for side in range(2):
            y = y_s if side == 0 else -y_s
            zc, vc = point_core(x, o, s, y, p)
            # spring/damper extension: frame point above the axle point
            f = k_s * (zc - (za + y * ra)) + c_s * (vc - (va + y * wa))
            fz -= f
            my -= (s_cg - s) * f
            mx -= y * f
            f_axle += f
            m_axle += y * f
            yt = y_t if side == 0 else -y_t
            r = road[4 * axle + 2 * side]
            rd = road[4 * axle + 2 * side + 1]
            total = tyre_force_core(k_t, c_t, static, r - (za + yt * ra), rd - (va + yt * wa))
            tyres[2 * axle + side] = total
            f_axle += total - static
            m_axle += yt * (total - static)
        dx[o + zi] = va
        dx[o + zi + 1] = f_axle / m_u
        dx[o + zi + 2] = wa
        dx[o + zi + 3] = m_axle / j_u
    dx[o + Z] = x[o + VZ]
    dx[o + VZ] = fz / p[_CP_M]
    dx[o + PITCH] = x[o + PITCH_RATE]
    dx[o + PITCH_RATE] = my / p[_CP_IP]
    dx[o + ROLL] = x[o + ROLL_RATE]
    dx[o + ROLL_RATE] = mx / p[_CP_IR]


def derivatives(t: float, x: np.ndarray, u: np.ndarray, params: ChassisParams,
                static_n: tuple[float, float]) -> np.ndarray:
    """dx/dt of the chassis block alone (the convention's f(t, x, u, params)).

    u = (8 road values as in `rates_core`, load_z_n, load_pitch_nm, load_roll_nm); static_n =
    (one front tyre, one rear dual pair) [N]. t is unused (time-invariant).
    """
    del t
    xa = np.ascontiguousarray(x, dtype=np.float64)
    ua = np.asarray(u, dtype=np.float64)
    require(xa.shape == (NUM_STATES,), "x", f"of shape ({NUM_STATES},)", xa.shape)
    require(ua.shape == (11,), "u", "8 road values and 3 loads", ua.shape)
    dx = np.zeros(NUM_STATES)
    rates_core(xa, 0, ua[:8].copy(), float(ua[8]), float(ua[9]), float(ua[10]),
               params.packed(*static_n), dx, np.zeros(4))
    return dx
