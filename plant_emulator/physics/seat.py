"""Force-level seat model: eq. 1 / eq. 25 of the paper, for the sections 8-9 simulation.

m_h x_h'' = -F_h + F_af, with the base (sprung mass) moving as x_s(t). Two seat-force forms:

* linear (section 8, the paper's simulated case): F_h = k_h (x_h - x_s);
* nonlinear (section 3 / appendix): F_h = k_h (d + d^3) + C_h (1 + |d'|^2) d', d = x_h - x_s
  (no roll in this one-axis model, so the a_1 sin(theta_s) term of d_h is zero).

State x = [x_h, x_h'], input u = (F_af [N], x_s [m], x_s' [m/s]). The integrator is separate
(`rk4_hold`): fixed-step RK4 finer than the control period, command held over the period. The
paper's base motion x_s(t) = 0.3 sin(omega(t) t) is `plant_emulator.road.paper_base_motion`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from firmware_py.core.errors import require, require_finite_positive


@dataclass(frozen=True, slots=True)
class SeatParams:
    """The driver + seat on its spring/damper (paper sections 3, 7, 8)."""

    mass_kg: float = 70.0  # paper section 7: "70 kg throughout the simulation"
    spring_n_per_m: float = 100.0  # paper section 7: k_h = 100 N/m "in obtaining plots"
    damping_ns_per_m: float = 0.0  # section 8's case is the linear spring alone
    is_nonlinear: bool = False  # False: section 8's linear spring; True: section 3's F_h

    def __post_init__(self) -> None:
        require_finite_positive("mass_kg", self.mass_kg)
        require_finite_positive("spring_n_per_m", self.spring_n_per_m)
        require(self.damping_ns_per_m >= 0.0, "damping_ns_per_m", ">= 0", self.damping_ns_per_m)


def seat_force(d_m: float, d_rate_mps: float, params: SeatParams) -> float:
    """F_h [N]: linear spring (section 8) or the appendix's nonlinear law (section 3)."""
    if params.is_nonlinear:
        return params.spring_n_per_m * (d_m + d_m**3) + params.damping_ns_per_m * (
            1.0 + d_rate_mps * d_rate_mps
        ) * d_rate_mps
    return params.spring_n_per_m * d_m + params.damping_ns_per_m * d_rate_mps


def derivatives(
    t: float, x: tuple[float, float], u: tuple[float, float, float], params: SeatParams
) -> tuple[float, float]:
    """dx/dt of eq. 1: x = (x_h, x_h'), u = (F_af, x_s, x_s')."""
    force_n, xs, xs_dot = u
    f_h = seat_force(x[0] - xs, x[1] - xs_dot, params)
    return x[1], (force_n - f_h) / params.mass_kg


def base_motion_grid(motion: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                     periods: int, period_s: float, substeps: int
                     ) -> list[list[tuple[float, float]]]:
    """The base motion at every RK4 half step of `periods` control periods, one list of
    2 substeps + 1 (x_s, x_s') pairs per period (evaluated once, vectorised)."""
    per = 2 * substeps
    t = np.arange(periods * per + 1) * (period_s / per)
    x, x_dot = motion(t)
    pairs = list(zip(np.asarray(x).tolist(), np.asarray(x_dot).tolist(), strict=True))
    return [pairs[k * per: k * per + per + 1] for k in range(periods)]


def rk4_hold(
    t: float,
    x: tuple[float, float],
    force_n: float,
    base: Sequence[tuple[float, float]],
    params: SeatParams,
    period_s: float,
    substeps: int,
) -> tuple[float, float]:
    """Advance eq. 1 over one control period with `substeps` RK4 steps, F_af held constant.

    base: the base motion (x_s, x_s') at the 2 substeps + 1 half-step points of the period,
    t, t + h/2, t + h, ..., t + period (precomputed: `base_motion_grid`).
    """
    h = period_s / substeps
    x0, x1 = x
    for i in range(substeps):
        ti = t + i * h
        b0 = base[2 * i]
        bm = base[2 * i + 1]
        b1 = base[2 * i + 2]
        k1 = derivatives(ti, (x0, x1), (force_n, *b0), params)
        k2 = derivatives(ti, (x0 + 0.5 * h * k1[0], x1 + 0.5 * h * k1[1]), (force_n, *bm), params)
        k3 = derivatives(ti, (x0 + 0.5 * h * k2[0], x1 + 0.5 * h * k2[1]), (force_n, *bm), params)
        k4 = derivatives(ti, (x0 + h * k3[0], x1 + h * k3[1]), (force_n, *b1), params)
        x0 += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        x1 += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    return x0, x1
