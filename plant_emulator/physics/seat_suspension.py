"""The driver seat's suspension: an auto-levelling air spring and a damper between the cab floor
and the seat frame, the hydraulic actuator (`hydraulics`, eq. 2-3) in parallel, rubber end-stop
bumpers at the ends of the free stroke (`hydraulics.endstop_force_core`; the truck seat's
values are `truck_model.truck_seat_hydraulics`).

The air spring's levelling valve sets its pressure for the driver at the mid-stroke ride height,
so its rate grows with the load it carries and the suspension's natural frequency stays at
`natural_frequency_hz` for every driver (the point of an air seat; Firestone, Airstroke
Actuators / Airmount Isolators Engineering Manual: an air spring's rate is proportional to its
load at constant height). The damper is a fixed hydraulic damper. Both are linear about the ride
height. The seat's stroke d = z_frame - z_floor(seat base), + up.

State block (2): z_frame, v_frame (m, m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from firmware_py.core.errors import require_finite_positive

Z_FRAME, V_FRAME = range(2)
NUM_STATES = 2


@dataclass(frozen=True, slots=True)
class SeatSuspensionParams:
    """An air-suspension truck seat (docs/VEHICLE.md has each value's source)."""

    frame_mass_kg: float = 20.0  # the suspended seat (pan, backrest, cushion): vehicle.md, ~20 kg
    # 1.3 Hz with the driver (issue: 1.2-2 Hz; domain.md: passive seats resonate at 1.5-2 Hz);
    # docs/VEHICLE.md for the choice inside the range
    natural_frequency_hz: float = 1.3
    # fixed damper: damping ratio 0.36 with a 75 kg driver (55.2 kg seated + 20 kg frame)
    damping_ns_per_m: float = 550.0

    def __post_init__(self) -> None:
        for f in fields(self):
            require_finite_positive(f.name, getattr(self, f.name))

    def spring_n_per_m(self, seated_mass_kg: float) -> float:
        """The levelled air spring's rate [N/m] with `seated_mass_kg` of driver on the seat."""
        w = 2.0 * math.pi * self.natural_frequency_hz
        return (self.frame_mass_kg + seated_mass_kg) * w * w

    def packed(self, seated_mass_kg: float) -> np.ndarray:
        """(frame mass, spring rate, damping) for the compiled cores (layout `_SP_*`)."""
        require_finite_positive("seated_mass_kg", seated_mass_kg)
        return np.array([self.frame_mass_kg, self.spring_n_per_m(seated_mass_kg),
                         self.damping_ns_per_m], dtype=np.float64)


_SP_M, _SP_K, _SP_C = 0, 1, 2


@njit(cache=True, error_model="numpy")
def passive_force_core(stroke: float, stroke_rate: float, p: np.ndarray) -> float:
    """Air spring + damper force on the frame [N], + up (it pulls a raised seat back down)."""
    return -(p[_SP_K] * stroke + p[_SP_C] * stroke_rate)


@njit(cache=True, error_model="numpy")
def rates_core(x: np.ndarray, o: int, force_on_frame_n: float, p: np.ndarray,
               dx: np.ndarray) -> None:
    """Write the frame block of dx/dt; `force_on_frame_n` is every force on it [N, + up]."""
    dx[o + Z_FRAME] = x[o + V_FRAME]
    dx[o + V_FRAME] = force_on_frame_n / p[_SP_M]


def derivatives(t: float, x: np.ndarray, u: tuple[float, float, float, float],
                params: SeatSuspensionParams, seated_mass_kg: float) -> np.ndarray:
    """dx/dt of the frame alone: u = (stroke [m], stroke rate [m/s], actuator + end-stop force
    [N], cushion force [N]), forces + up on the frame. t is unused."""
    del t
    p = params.packed(seated_mass_kg)
    xa = np.ascontiguousarray(x, dtype=np.float64)
    dx = np.zeros(NUM_STATES)
    f = passive_force_core(float(u[0]), float(u[1]), p) + float(u[2]) + float(u[3])
    rates_core(xa, 0, f, p, dx)
    return dx
