"""The credible truck as one plant: chassis (two axles, heave/pitch/roll) + cab on its mounts +
air-suspension seat with the hydraulic actuator in parallel + a seated driver on the cushion,
in one state vector, integrated by fixed-step RK4 compiled with numba (as `model` does for the
paper's truck). docs/VEHICLE.md describes the structure and every parameter's source.

State vector (float64, NUM_STATES = 34), positions from static equilibrium, up +:

    0..13   chassis (`chassis`): z, vz, pitch, pitch rate, roll, roll rate, front axle z, vz,
            roll, roll rate, rear axle z, vz, roll, roll rate
    14..19  cab (`cab`): z, vz, pitch, pitch rate, roll, roll rate
    20..21  seat frame (`seat_suspension`): z_frame, v_frame
    22..30  driver (`driver`): z4, v4, z3, v3, z2, v2, z1, v1, seat surface z
    31..33  hydraulics (`hydraulics`): P_L, x_v, v_v

Input: the spool command [m] and eight road values (`ROAD_WIDTH`): height and rate under
track 1 and track 2 at the front axle, then the same at the rear axle. The rear axle's road is
the front's delayed by wheelbase / speed (`road_columns`).

The plant answers with the same `PlantTruth` as the paper's plant, its fields read for this
vehicle as follows (so the sensors, the CAN frames and the metrics work unchanged):

    x_s_m, v_s_mps, a_s_mps2   the cab floor under the seat (the seat base): the
                               accelerometer's place, and the "floor" of SEAT %
    theta_s_rad, ..._dot       the cab's roll (the seat base's roll)
    x_u_m, theta_u_rad         the front axle's heave and roll
    x_h_m, v_h_mps             the seat frame (the suspended seat: what the law controls)
    a_h_mps2                   the seat surface under the driver (ISO 2631-1's seat point)
    stroke_m, stroke_rate_mps  the seat suspension's stroke, frame - floor
    tyre_liftoffs              tyres (front two, rear two dual pairs) losing contact, counted

Integrator: each control period is ceil(period / dt_internal) RK4 substeps with the command
held and the road interpolated by cubic Hermite splines (as `model`). The model is piecewise
linear (tyre lift-off, end-stops, the valve's orifice law): no stiffness guard is needed; the
fastest dynamics (the head on k1, 38 Hz; the oil column) are well inside RK4 at 0.1 ms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from firmware_py.core.errors import PlantDivergedError, require, require_finite_positive
from plant_emulator.physics import cab as cb
from plant_emulator.physics import chassis as chs
from plant_emulator.physics import driver as drv
from plant_emulator.physics import hydraulics as hyd
from plant_emulator.physics import seat_suspension as sts
from plant_emulator.physics.cab import CabParams
from plant_emulator.physics.chassis import ChassisParams
from plant_emulator.physics.driver import DriverParams
from plant_emulator.physics.hydraulics import HydraulicParams
from plant_emulator.physics.model import (
    DEFAULT_DT_INTERNAL_S,
    DIVERGED_MAGNITUDE,
    PlantTruth,
    _hermite,
    flush_stale_kernel_caches,
)
from plant_emulator.physics.seat_suspension import SeatSuspensionParams

O_CHASSIS = 0
O_CAB = O_CHASSIS + chs.NUM_STATES
O_FRAME = O_CAB + cb.NUM_STATES
O_DRIVER = O_FRAME + sts.NUM_STATES
O_HYD = O_DRIVER + drv.NUM_STATES
NUM_STATES = O_HYD + 3
P_L = O_HYD + hyd.H_P_L
X_V = O_HYD + hyd.H_X_V
V_V = O_HYD + hyd.H_V_V
Z_FRAME = O_FRAME + sts.Z_FRAME
V_FRAME = O_FRAME + sts.V_FRAME
ROAD_WIDTH = 8
NUM_TYRES = 4

STATE_NAMES = (
    "z", "vz", "pitch", "pitch_rate", "roll", "roll_rate", "z_front", "vz_front", "roll_front",
    "roll_rate_front", "z_rear", "vz_rear", "roll_rear", "roll_rate_rear",
    "cab_z", "cab_vz", "cab_pitch", "cab_pitch_rate", "cab_roll", "cab_roll_rate",
    "frame_z", "frame_v", "z4", "v4", "z3", "v3", "z2", "v2", "z1", "v1", "surface_z",
    "P_L", "x_v", "v_v",
)  # fmt: skip


def truck_seat_hydraulics() -> HydraulicParams:
    """The actuator of eq. 2-3 (domain.md's set) with the truck seat's stroke and end-stops:
    +-60 mm free stroke (issue: +-50 to +-75 mm), then rubber bumpers (chosen: 200 kN/m, a
    0.5 m/s arrival with 75 kg sinks about 10 mm; 1 kNs/m)."""
    return HydraulicParams(stroke_limit_m=0.06, endstop_stiffness_n_per_m=2e5,
                           endstop_damping_ns_per_m=1e3)


@dataclass(frozen=True, slots=True)
class TruckPlantParams:
    """The credible truck; `is_actuator_bypassed` makes its seat the passive air seat."""

    chassis: ChassisParams = field(default_factory=ChassisParams)
    cab: CabParams = field(default_factory=CabParams)
    seat: SeatSuspensionParams = field(default_factory=SeatSuspensionParams)
    driver: DriverParams = field(default_factory=DriverParams)
    hydraulics: HydraulicParams = field(default_factory=truck_seat_hydraulics)
    is_actuator_bypassed: bool = False

    def __post_init__(self) -> None:
        for name, cls in (("chassis", ChassisParams), ("cab", CabParams),
                          ("seat", SeatSuspensionParams), ("driver", DriverParams),
                          ("hydraulics", HydraulicParams)):
            require(isinstance(getattr(self, name), cls), name, f"a {cls.__name__}",
                    getattr(self, name))
        require(isinstance(self.is_actuator_bypassed, bool), "is_actuator_bypassed", "a bool",
                self.is_actuator_bypassed)

    @property
    def suspended_mass_kg(self) -> float:
        """What the seat suspension carries: frame + the driver's seated mass [kg]."""
        return self.seat.frame_mass_kg + self.driver.seated_mass_kg

    def static_tyre_loads_n(self) -> tuple[float, float]:
        """(one front tyre, one rear dual pair) static contact force [N], by the lever rule:
        each mass's weight shared between the axles by its longitudinal position."""
        c, k = self.chassis, self.cab
        wheelbase = c.wheelbase_m
        on_cab = k.mass_kg  # the cab (with the driver's legs, module `cab`)
        seat = self.seat.frame_mass_kg + self.driver.body_mass_kg
        front = (c.front_unsprung_mass_kg
                 + c.sprung_mass_kg * (wheelbase - c.cg_behind_front_axle_m) / wheelbase
                 + on_cab * (wheelbase - k.cg_s_m) / wheelbase
                 + seat * (wheelbase - k.seat_s_m) / wheelbase)
        total = (c.front_unsprung_mass_kg + c.rear_unsprung_mass_kg + c.sprung_mass_kg
                 + on_cab + seat)
        rear = total - front
        return 0.5 * front * chs.GRAVITY_MPS2, 0.5 * rear * chs.GRAVITY_MPS2

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(chassis, cab, seat, driver, hydraulics) arrays for the compiled kernels."""
        return (self.chassis.packed(*self.static_tyre_loads_n()), self.cab.packed(),
                self.seat.packed(self.driver.seated_mass_kg), self.driver.packed(),
                self.hydraulics.packed())


def road_columns(road: object, t_s: np.ndarray, wheelbase_m: float, speed_kmh: float
                 ) -> np.ndarray:
    """The plant's eight road inputs at times t_s, shape (len(t_s), 8): `road.sample(t)` at
    the front axle and `road.sample(t - wheelbase / speed)` at the rear axle."""
    require_finite_positive("speed_kmh", speed_kmh)
    delay = wheelbase_m / (speed_kmh / 3.6)
    t = np.asarray(t_s, dtype=float)
    front = road.sample(t)  # type: ignore[attr-defined]
    rear = road.sample(t - delay)  # type: ignore[attr-defined]
    return np.column_stack([*front, *rear])


# ---------------------------------------------------------------------------------------------
# Compiled kernels
# ---------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _rhs(x: np.ndarray, command: float, road: np.ndarray, cp: np.ndarray, kp: np.ndarray,
         sp: np.ndarray, dp: np.ndarray, hp: np.ndarray, is_bypassed: bool, dx: np.ndarray,
         tyres: np.ndarray) -> None:
    """dx/dt of the whole truck into `dx`; the tyres' contact forces into `tyres`."""
    z_base, v_base = cb.seat_base_core(x, O_CAB, kp)
    stroke = x[Z_FRAME] - z_base
    stroke_rate = x[V_FRAME] - v_base
    if is_bypassed:
        f_af = 0.0
        dp_l = 0.0
    else:
        f_af = hp[hyd._HP_AREA] * x[P_L]
        dp_l = hyd.pressure_rate_core(x[P_L], x[X_V], stroke_rate, hp)
    f_stop = hyd.endstop_force_core(stroke, stroke_rate, hp)
    f_cushion = drv.rates_core(x, O_DRIVER, x[Z_FRAME], x[V_FRAME], dp, dx)
    f_suspension = sts.passive_force_core(stroke, stroke_rate, sp) + f_af + f_stop
    sts.rates_core(x, O_FRAME, f_suspension + f_cushion, sp, dx)
    fz_ch, my_ch, mx_ch, fz_cab, my_cab, mx_cab = cb.mount_loads_core(x, O_CHASSIS, O_CAB, cp,
                                                                       kp)
    cb.rates_core(x, O_CAB, fz_cab, my_cab, mx_cab, -f_suspension, kp, dx)
    chs.rates_core(x, O_CHASSIS, road, fz_ch, my_ch, mx_ch, cp, dx, tyres)
    dx_v, dv_v = hyd.spool_rates_core(x[X_V], x[V_V], command, hp)
    dx[P_L] = dp_l
    dx[X_V] = dx_v
    dx[V_V] = dv_v


@njit(cache=True, error_model="numpy")
def _road_at(s: float, road0: np.ndarray, road1: np.ndarray, period: float,
             out: np.ndarray) -> None:
    for j in range(0, ROAD_WIDTH, 2):
        out[j], out[j + 1] = _hermite(s, period, road0[j], road0[j + 1], road1[j], road1[j + 1])


@njit(cache=True, error_model="numpy")
def _outputs(x: np.ndarray, road: np.ndarray, cp: np.ndarray, kp: np.ndarray, sp: np.ndarray,
             dp: np.ndarray, hp: np.ndarray, is_bypassed: bool, dx: np.ndarray,
             tyres: np.ndarray, out: np.ndarray) -> None:
    """out = (floor accel, seat-surface accel, stroke, stroke rate, F_af, end-stop force,
    floor z, floor v) at state x; `tyres` gets the contact forces."""
    _rhs(x, 0.0, road, cp, kp, sp, dp, hp, is_bypassed, dx, tyres)
    z_base, v_base = cb.seat_base_core(x, O_CAB, kp)
    stroke = x[Z_FRAME] - z_base
    stroke_rate = x[V_FRAME] - v_base
    out[0] = cb.seat_base_acceleration_core(dx, O_CAB, kp)
    out[1] = drv.surface_acceleration_core(x, dx, O_DRIVER, x[V_FRAME], dx[V_FRAME], dp)
    out[2] = stroke
    out[3] = stroke_rate
    out[4] = 0.0 if is_bypassed else hp[hyd._HP_AREA] * x[P_L]
    out[5] = hyd.endstop_force_core(stroke, stroke_rate, hp)
    out[6] = z_base
    out[7] = v_base


@njit(cache=True, error_model="numpy")
def _advance(x: np.ndarray, command: float, road0: np.ndarray, road1: np.ndarray,
             period: float, n_sub: int, cp: np.ndarray, kp: np.ndarray, sp: np.ndarray,
             dp: np.ndarray, hp: np.ndarray, is_bypassed: bool, counters: np.ndarray,
             work: np.ndarray, road: np.ndarray, tyres: np.ndarray, out: np.ndarray) -> bool:
    """Advance x in place over one period: n_sub RK4 steps, command held.

    counters = [end-stop engaged, end-stop hits, tyre lift-offs, tyre 1..4 off (0/1)];
    work is a (5, NUM_STATES) scratch array. Returns False if the state became non-finite.
    """
    h = period / n_sub
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    n = x.shape[0]
    for i in range(n_sub):
        _road_at(i / n_sub, road0, road1, period, road)
        _rhs(x, command, road, cp, kp, sp, dp, hp, is_bypassed, k1, tyres)
        for j in range(n):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _road_at((i + 0.5) / n_sub, road0, road1, period, road)
        _rhs(xt, command, road, cp, kp, sp, dp, hp, is_bypassed, k2, tyres)
        for j in range(n):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _rhs(xt, command, road, cp, kp, sp, dp, hp, is_bypassed, k3, tyres)
        for j in range(n):
            xt[j] = x[j] + h * k3[j]
        _road_at((i + 1.0) / n_sub, road0, road1, period, road)
        _rhs(xt, command, road, cp, kp, sp, dp, hp, is_bypassed, k4, tyres)
        for j in range(n):
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        x[P_L], x[X_V], x[V_V] = hyd.project_core(x[P_L], x[X_V], x[V_V], hp, is_bypassed)
        z_base, _ = cb.seat_base_core(x, O_CAB, kp)
        engaged = hyd.is_endstop_engaged_core(x[Z_FRAME] - z_base, hp)
        if engaged and counters[0] == 0:
            counters[1] += 1
        counters[0] = 1 if engaged else 0
        # contact at the step's end (the tyres array holds k4's, at the end of the step)
        _rhs(x, command, road, cp, kp, sp, dp, hp, is_bypassed, k1, tyres)
        for t in range(NUM_TYRES):
            off = tyres[t] <= 0.0
            if off and counters[3 + t] == 0:
                counters[2] += 1
            counters[3 + t] = 1 if off else 0
    for j in range(n):
        if not abs(x[j]) < DIVERGED_MAGNITUDE:  # also NaN: every comparison with it fails
            return False
    _outputs(x, road1, cp, kp, sp, dp, hp, is_bypassed, k1, tyres, out)
    for j in range(out.size):  # noqa: SIM110 - numba: a loop. The outputs too: they can overflow
        if not abs(out[j]) < DIVERGED_MAGNITUDE:
            return False
    return True


_KERNELS = (_rhs, _road_at, _outputs, _advance)
flush_stale_kernel_caches(_KERNELS, (chs, cb, sts, drv, hyd), "truck_model.dependencies.sha256")


# ---------------------------------------------------------------------------------------------
# Python API
# ---------------------------------------------------------------------------------------------


def derivatives(t: float, x: np.ndarray, u: Sequence[float] | np.ndarray,
                params: TruckPlantParams) -> np.ndarray:
    """dx/dt of the whole truck, the convention's f(t, x, u, params): u = (spool_command_m,
    the 8 road values). t is unused (time-invariant).

    Raises:
        ConfigError: x or u has the wrong length.
    """
    del t
    xa = np.ascontiguousarray(x, dtype=np.float64)
    require(xa.shape == (NUM_STATES,), "x", f"of shape ({NUM_STATES},)", xa.shape)
    require(len(u) == 1 + ROAD_WIDTH, "u", "(spool_command_m, 8 road values)", len(u))
    dx = np.zeros(NUM_STATES)
    _rhs(xa, float(u[0]), np.asarray(u[1:], dtype=np.float64).copy(), *params.packed(),
         params.is_actuator_bypassed, dx, np.zeros(NUM_TYRES))
    return dx


def outputs(x: np.ndarray, road: Sequence[float], params: TruckPlantParams) -> np.ndarray:
    """(floor accel, seat-surface accel, stroke, stroke rate, F_af, end-stop force, floor z,
    floor v) at state x (SI units), as the plant's truth reports them."""
    out = np.zeros(8)
    _outputs(np.ascontiguousarray(x, dtype=np.float64), np.asarray(road, dtype=np.float64),
             *params.packed(), params.is_actuator_bypassed, np.zeros(NUM_STATES),
             np.zeros(NUM_TYRES), out)
    return out


class TruckPlant:
    """The credible truck for the HIL and the closed loop: the interface of `model.Plant`
    (step, truth, bypass, reset), with 8 road values per sample (`ROAD_WIDTH`)."""

    road_width = ROAD_WIDTH

    def __init__(self, params: TruckPlantParams | None = None, *, period_s: float,
                 dt_internal_s: float = DEFAULT_DT_INTERNAL_S,
                 x0: Sequence[float] | None = None,
                 road_at_start: Sequence[float] = (0.0,) * ROAD_WIDTH) -> None:
        """Raises: ConfigError for a bad period_s, dt_internal_s, x0 or road_at_start."""
        self.params = params if params is not None else TruckPlantParams()
        require_finite_positive("period_s", period_s)
        self.period_s = float(period_s)
        require_finite_positive("dt_internal_s", dt_internal_s)
        require(dt_internal_s <= 1e-3, "dt_internal_s", "<= 1e-3 s (the hydraulics need it)",
                dt_internal_s)
        self.dt_internal_s = float(dt_internal_s)
        self._cp, self._kp, self._sp, self._dp, self._hp = self.params.packed()
        self._bypassed = self.params.is_actuator_bypassed
        self._x = np.zeros(NUM_STATES)
        self._road0 = np.zeros(ROAD_WIDTH)
        self._road1 = np.zeros(ROAD_WIDTH)
        self._road = np.zeros(ROAD_WIDTH)
        self._tyres = np.zeros(NUM_TYRES)
        self._counters = np.zeros(3 + NUM_TYRES, dtype=np.int64)
        self._work = np.zeros((5, NUM_STATES))
        self._out = np.zeros(8)
        self._t_s = 0.0
        self._t_base_s = 0.0
        self._periods = 0
        self._period_s = -1.0
        self._n_sub = 1
        self._warm_up()
        self.reset(x0, road_at_start)

    def _args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self._cp, self._kp, self._sp, self._dp, self._hp

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel the loop uses, on scratch copies."""
        _advance(np.zeros(NUM_STATES), 0.0, self._road0.copy(), self._road1.copy(),
                 self.period_s, 1, *self._args(), self._bypassed,
                 np.zeros_like(self._counters), self._work, self._road, self._tyres, self._out)

    def reset(self, x0: Sequence[float] | None = None,
              road_at_start: Sequence[float] = (0.0,) * ROAD_WIDTH) -> None:
        """Back to t = 0 at x0 (default: static equilibrium), counters cleared.

        Raises:
            ConfigError: x0 or road_at_start has the wrong length or is not finite.
        """
        x = np.zeros(NUM_STATES) if x0 is None else np.array(x0, dtype=np.float64)
        require(x.shape == (NUM_STATES,), "x0", f"of length {NUM_STATES}", x0)
        require(bool(np.all(np.isfinite(x))), "x0", "finite", x0)
        road = np.array(road_at_start, dtype=np.float64)
        require(road.shape == (ROAD_WIDTH,), "road_at_start", f"{ROAD_WIDTH} values",
                road_at_start)
        require(bool(np.all(np.isfinite(road))), "road_at_start", "finite", road_at_start)
        self._bypassed = self.params.is_actuator_bypassed
        x[P_L], x[X_V], x[V_V] = hyd.project_core(x[P_L], x[X_V], x[V_V], self._hp,
                                                  self._bypassed)
        self._x[:] = x
        self._road1[:] = road
        self._t_s = 0.0
        self._t_base_s = 0.0
        self._periods = 0
        self._counters[:] = 0
        _outputs(self._x, self._road1, *self._args(), self._bypassed, self._work[0],
                 self._tyres, self._out)
        self._counters[0] = 1 if hyd.is_endstop_engaged_core(self._out[2], self._hp) else 0
        for t in range(NUM_TYRES):
            self._counters[3 + t] = 1 if self._tyres[t] <= 0.0 else 0

    def step(self, spool_command_m: float, road: Sequence[float],
             period_s: float | None = None) -> None:
        """Advance one control period [s] (default: `period_s`) with the command [m] held;
        `road` is the 8 road values at the period's end.

        Raises:
            ValueError: a non-finite command (a caller's bug).
            ConfigError: a bad period.
            PlantDivergedError: the state became non-finite.
        """
        if period_s is None:
            period_s = self.period_s
        if period_s != self._period_s:
            require_finite_positive("period_s", period_s)
            self._period_s = period_s
            self._n_sub = max(1, math.ceil(period_s / self.dt_internal_s - 1e-9))
            self._t_base_s = self._t_s
            self._periods = 0
        if not math.isfinite(spool_command_m):
            raise ValueError(f"spool_command_m: must be finite, got {spool_command_m!r}")
        t_end = self._t_base_s + (self._periods + 1) * period_s
        self._road0[:] = self._road1
        self._road1[:] = road
        ok = _advance(self._x, spool_command_m, self._road0, self._road1, period_s,
                      self._n_sub, *self._args(), self._bypassed, self._counters, self._work,
                      self._road, self._tyres, self._out)
        self._t_s = t_end
        self._periods += 1
        if not ok:
            raise PlantDivergedError(
                f"dt_internal_s: must be small enough for these parameters, the state became "
                f"non-finite at t = {t_end:.6f} s with {self.dt_internal_s!r}")

    @property
    def is_bypassed(self) -> bool:
        """True while the actuator is bypassed (passive air seat, P_L = 0)."""
        return self._bypassed

    def set_bypassed(self, is_bypassed: bool) -> None:
        """Open (True) or close (False) the actuator's bypass from the next period on."""
        is_bypassed = bool(is_bypassed)
        if is_bypassed == self._bypassed:
            return
        self._bypassed = is_bypassed
        if is_bypassed:
            self._x[P_L] = 0.0
        _outputs(self._x, self._road1, *self._args(), self._bypassed, self._work[0],
                 self._tyres, self._out)

    @property
    def t_s(self) -> float:
        return self._t_s

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (layout in the module docstring)."""
        return self._x.copy()

    @property
    def substeps_per_period(self) -> int:
        return self._n_sub

    @property
    def refined_periods(self) -> int:
        """Always 0: the truck needs no stiffness guard (module docstring)."""
        return 0

    def tyre_forces_n(self) -> np.ndarray:
        """The contact forces of front 1, front 2, rear 1, rear 2 (dual pairs) [N] now."""
        return self._tyres.copy()

    def truth(self) -> PlantTruth:
        """The plant's outputs now, in `PlantTruth`'s fields (module docstring)."""
        x = self._x
        o = self._out
        return PlantTruth(
            self._t_s, float(o[6]), float(o[7]), float(o[0]),
            float(x[O_CAB + cb.ROLL]), float(x[O_CAB + cb.ROLL_RATE]),
            float(x[O_CHASSIS + chs.Z_F]), float(x[O_CHASSIS + chs.ROLL_F]),
            float(x[Z_FRAME]), float(x[V_FRAME]), float(o[1]), float(o[2]), float(o[3]),
            float(x[P_L]), float(x[X_V]), float(o[4]), float(o[5]),
            bool(self._counters[0]), int(self._counters[1]), int(self._counters[2]))


# ---------------------------------------------------------------------------------------------
# Linear analysis (validation)
# ---------------------------------------------------------------------------------------------

# The state groups a mode is named by: rigid bodies by their own motion; "seat" is the seat
# frame with the driver moving on it (absolute), "driver" the body's motion relative to the
# frame (the biodynamic modes).
MODE_GROUPS = ("chassis_bounce", "chassis_pitch", "chassis_roll", "front_axle_hop",
               "front_axle_roll", "rear_axle_hop", "rear_axle_roll", "cab_bounce", "cab_pitch",
               "cab_roll", "seat", "driver")


@dataclass(frozen=True, slots=True)
class Mode:
    name: str
    frequency_hz: float  # undamped natural frequency |lambda| / 2 pi
    damping_ratio: float  # -Re(lambda) / |lambda|


def linear_modes(params: TruckPlantParams | None = None) -> list[Mode]:
    """The oscillatory modes of the passive truck linearized at static equilibrium (tyres in
    contact, seat inside its stroke, actuator bypassed), each named by the state group with the
    largest share of its kinetic energy (relative motion for the axles, seat and driver)."""
    p = params or TruckPlantParams()
    passive = TruckPlantParams(p.chassis, p.cab, p.seat, p.driver, p.hydraulics, True)
    mech = list(range(O_HYD))
    zero = np.zeros(1 + ROAD_WIDTH)
    eps = 1e-6
    jac = np.zeros((len(mech), len(mech)))
    for j, idx in enumerate(mech):
        xp = np.zeros(NUM_STATES)
        xm = np.zeros(NUM_STATES)
        xp[idx] = eps
        xm[idx] = -eps
        jac[:, j] = (derivatives(0.0, xp, zero, passive)[mech]
                     - derivatives(0.0, xm, zero, passive)[mech]) / (2 * eps)
    lam, vec = np.linalg.eig(jac)
    modes = []
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag <= 1e-9:
            continue
        energy = _mode_energies(p, lam[i] * vec[:, i])
        name = max(energy, key=lambda n: energy[n])
        w = abs(lam[i])
        modes.append(Mode(name, float(w / (2 * np.pi)), float(-lam[i].real / w)))
    return modes


def _mode_energies(p: TruckPlantParams, v: np.ndarray) -> dict[str, float]:
    """Kinetic-energy share of each group in mode shape v (velocities = lambda x)."""
    c, k = p.chassis, p.cab
    dm = p.driver.packed()

    def e(mass: float, idx: int, ref: int | None = None) -> float:
        rel = v[idx] - (v[ref] if ref is not None else 0.0)
        return float(mass * abs(rel) ** 2)

    body = [(float(dm[3]), O_DRIVER + drv.Z4), (float(dm[2]), O_DRIVER + drv.Z3),
            (float(dm[1]), O_DRIVER + drv.Z2), (float(dm[0]), O_DRIVER + drv.Z1)]
    return {
        "chassis_bounce": e(c.sprung_mass_kg, O_CHASSIS + chs.Z),
        "chassis_pitch": e(c.pitch_inertia_kg_m2, O_CHASSIS + chs.PITCH),
        "chassis_roll": e(c.roll_inertia_kg_m2, O_CHASSIS + chs.ROLL),
        "front_axle_hop": e(c.front_unsprung_mass_kg, O_CHASSIS + chs.Z_F),
        "front_axle_roll": e(c.front_axle_roll_inertia_kg_m2, O_CHASSIS + chs.ROLL_F),
        "rear_axle_hop": e(c.rear_unsprung_mass_kg, O_CHASSIS + chs.Z_R),
        "rear_axle_roll": e(c.rear_axle_roll_inertia_kg_m2, O_CHASSIS + chs.ROLL_R),
        "cab_bounce": e(k.mass_kg, O_CAB + cb.Z),
        "cab_pitch": e(k.pitch_inertia_kg_m2, O_CAB + cb.PITCH),
        "cab_roll": e(k.roll_inertia_kg_m2, O_CAB + cb.ROLL),
        "seat": e(p.seat.frame_mass_kg, Z_FRAME) + sum(e(m, i) for m, i in body),
        "driver": sum(e(m, i, Z_FRAME) for m, i in body),
    }
