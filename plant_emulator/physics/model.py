"""The plant: truck (eq. 26-30) + hydraulic actuator (eq. 2-3) + end-stops in one state vector,
and a fixed-step RK4 integrator fast enough for hardware-in-the-loop.

State vector x (float64, length NUM_STATES), positions from static equilibrium, up positive:

    index    name      unit    meaning
    X_S      x_s       m       sprung-mass bounce
    V_S      v_s       m/s     its rate
    THETA_S  theta_s   rad     sprung-mass roll (side 1 up positive)
    OMEGA_S  omega_s   rad/s   its rate
    X_U      x_u       m       axle (unsprung mass) bounce
    V_U      v_u       m/s
    THETA_U  theta_u   rad     axle roll
    OMEGA_U  omega_u   rad/s
    X_H      x_h       m       seat (driver + seat) bounce
    V_H      v_h       m/s
    P_L      P_L       Pa      load pressure drop, + pushes the seat up
    X_V      x_v       m       spool displacement, + raises P_L
    V_V      v_v       m/s     spool velocity (second-order spool only; 0 for first order)

Input u = (spool_command_m, road_1_m, road_1_rate_mps, road_2_m, road_2_rate_mps): the road
under track 1 (tyres 1, 2) and track 2 (tyres 3, 4). The road rate is an input of its own
because the tyre dampers (C_t = 300 kNs/m) act on d_ti' = ... - road_i'; differencing the
road inside the plant would put the control period's sampling into the tyre force.

Integrator (`Plant`): each control period is n = ceil(period / dt_internal) RK4 substeps with
the spool command held (zero-order hold). The road is interpolated over the period by a cubic
Hermite spline through its values and rates at the period's two ends, so that the road
displacement and road rate the tyres see are consistent with each other at every sub-stage.
After each substep the bounded states are projected back (P_L to +-P_s, spool to its limit:
`hydraulics.project_core`) and the end-stop's rising edges are counted.

Stiffness guard: the paper's damper law C (1 + |d'|^2) d' stiffens with the square of the
rate, so a violent road (a bump at speed drives the tyre dampers at several m/s) can push the
fastest eigenvalue past RK4's stability at dt_internal. Before each period the kernel bounds
that eigenvalue (`_damper_stiffness_per_s`) and, only when needed, splits the period finer
(`Plant.refined_periods` counts it). On ordinary roads the step stays fixed at dt_internal.

Speed: the right-hand side and the substep loop are scalar code compiled with numba
(`@njit(cache=True, error_model="numpy")`: IEEE division, no per-division zero checks; the
parameters are validated positive and the state is checked finite after every period);
`Plant.step` is a thin wrapper around one compiled call per period.
The compile (or, with a warm on-disk cache, the load) happens once per process, in
`Plant.__init__`'s warm-up call, never inside the control loop. numba's cache tracks only the
file of the cached function, while these kernels inline truck.py's and hydraulics.py's cores:
`_flush_stale_kernel_caches` (run at import) keeps a hash of those two files beside the cache
and flushes this module's kernels when it changes.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from firmware_py.core.errors import (
    PlantDivergedError,
    require,
    require_finite_positive,
)
from plant_emulator.physics import hydraulics as hyd
from plant_emulator.physics import truck as trk
from plant_emulator.physics.hydraulics import HydraulicParams
from plant_emulator.physics.truck import TruckParams

X_S = trk.X_S
V_S = trk.V_S
THETA_S = trk.THETA_S
OMEGA_S = trk.OMEGA_S
X_U = trk.X_U
V_U = trk.V_U
THETA_U = trk.THETA_U
OMEGA_U = trk.OMEGA_U
X_H = trk.X_H
V_H = trk.V_H
P_L = trk.NUM_MECHANICAL_STATES + hyd.H_P_L
X_V = trk.NUM_MECHANICAL_STATES + hyd.H_X_V
V_V = trk.NUM_MECHANICAL_STATES + hyd.H_V_V
NUM_STATES = trk.NUM_MECHANICAL_STATES + 3

STATE_NAMES = (
    "x_s", "v_s", "theta_s", "omega_s", "x_u", "v_u", "theta_u", "omega_u",
    "x_h", "v_h", "P_L", "x_v", "v_v",
)  # fmt: skip

# 0.1 ms: 10 substeps per control period. The fastest dynamics are the pressure state near
# the supply pressure (a few thousand 1/s at full spool), the tyre dampers (~1200 1/s) and the
# oil column (~40 Hz); RK4 at 0.1 ms resolves them with a wide margin, and halving it changes
# the seat's acceleration RMS by far less than 1 % (tests/test_model.py, scripts/plant_speed.py).
DEFAULT_DT_INTERNAL_S = 1e-4
# A state or output beyond this magnitude (in its SI unit) has left every physical range the
# plant models (pressures are below 1e8 Pa, accelerations below 1e4 m/s^2): the integration
# has diverged, as surely as a NaN, and the run stops with PlantDivergedError instead of
# handing the metrics numbers whose squares overflow.
DIVERGED_MAGNITUDE = 1e12

RoadSample = Sequence[float]  # (road_1_m, road_1_rate_mps, road_2_m, road_2_rate_mps)
RoadFunction = Callable[[float], RoadSample]


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Truck + hydraulics; `is_actuator_bypassed` makes it the passive seat.

    Bypassed: the cylinder's ports are connected (P_L held at 0, no actuator force, flow
    irrelevant); the seat rides on k_h, C_h alone. The end-stops stay: they are mechanical.
    """

    truck: TruckParams = field(default_factory=TruckParams)
    hydraulics: HydraulicParams = field(default_factory=HydraulicParams)
    is_actuator_bypassed: bool = False

    def __post_init__(self) -> None:
        require(isinstance(self.truck, TruckParams), "truck", "a TruckParams", self.truck)
        require(
            isinstance(self.hydraulics, HydraulicParams),
            "hydraulics",
            "a HydraulicParams",
            self.hydraulics,
        )
        require(
            isinstance(self.is_actuator_bypassed, bool),
            "is_actuator_bypassed",
            "a bool",
            self.is_actuator_bypassed,
        )


class PlantTruth(NamedTuple):
    """What the sensors and the metrics need from the plant at one instant (SI units).

    Immutable like a frozen dataclass, but a NamedTuple: it is built every control period and
    costs about a microsecond to make where a 19-field frozen dataclass costs ten.
    """

    t_s: float
    x_s_m: float  # sprung-mass bounce
    v_s_mps: float
    a_s_mps2: float  # vertical acceleration of the seat mount (the seat base), exact
    theta_s_rad: float
    theta_s_dot_rad_per_s: float
    x_u_m: float
    theta_u_rad: float
    x_h_m: float
    v_h_mps: float
    a_h_mps2: float  # seat absolute vertical acceleration
    stroke_m: float  # d_h = x_h - x_s - a_1 sin(theta_s)
    stroke_rate_mps: float
    P_L_pa: float
    x_v_m: float
    actuator_force_n: float  # A P_L (0 when bypassed)
    endstop_force_n: float  # contact force on the seat, up positive
    is_endstop_engaged: bool
    endstop_hits: int  # rising edges of is_endstop_engaged since reset, counted per substep
    tyre_liftoffs: int = 0  # tyres losing contact since reset (the credible truck; the paper's
    # tyres pull and never lift off)


# ---------------------------------------------------------------------------------------------
# Compiled kernels
# ---------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _rhs(
    x: np.ndarray,
    command: float,
    r1: float,
    r1d: float,
    r2: float,
    r2d: float,
    tp: np.ndarray,
    hp: np.ndarray,
    is_bypassed: bool,
    dx: np.ndarray,
) -> None:
    """Write dx/dt into `dx`: eq. 26-30 with F_af = A P_L + end-stop force, eq. 2-3, spool."""
    x_s = x[X_S]
    v_s = x[V_S]
    th_s = x[THETA_S]
    om_s = x[OMEGA_S]
    x_h = x[X_H]
    v_h = x[V_H]
    p_l = x[P_L]
    x_v = x[X_V]
    stroke, stroke_rate = trk.seat_deflection_core(x_s, v_s, th_s, om_s, x_h, v_h, tp)
    if is_bypassed:
        f_af = 0.0
        dp = 0.0
    else:
        f_af = hp[hyd._HP_AREA] * p_l
        dp = hyd.pressure_rate_core(p_l, x_v, stroke_rate, hp)
    f_stop = hyd.endstop_force_core(stroke, stroke_rate, hp)
    a_u, alpha_u, a_s, alpha_s, a_h = trk.accelerations_core(
        x_s, v_s, th_s, om_s, x[X_U], x[V_U], x[THETA_U], x[OMEGA_U], x_h, v_h,
        f_af + f_stop, r1, r1d, r2, r2d, tp,
    )  # fmt: skip
    dx_v, dv_v = hyd.spool_rates_core(x_v, x[V_V], command, hp)
    dx[X_S] = v_s
    dx[V_S] = a_s
    dx[THETA_S] = om_s
    dx[OMEGA_S] = alpha_s
    dx[X_U] = x[V_U]
    dx[V_U] = a_u
    dx[THETA_U] = x[OMEGA_U]
    dx[OMEGA_U] = alpha_u
    dx[X_H] = v_h
    dx[V_H] = a_h
    dx[P_L] = dp
    dx[X_V] = dx_v
    dx[V_V] = dv_v


@njit(cache=True, error_model="numpy")
def _hermite(s: float, period: float, y0: float, d0: float, y1: float, d1: float):
    """Cubic Hermite value and rate at s in [0, 1] through (y0, d0) and (y1, d1) over `period`."""
    s2 = s * s
    s3 = s2 * s
    value = (
        (2.0 * s3 - 3.0 * s2 + 1.0) * y0
        + (s3 - 2.0 * s2 + s) * period * d0
        + (-2.0 * s3 + 3.0 * s2) * y1
        + (s3 - s2) * period * d1
    )
    rate = (
        (6.0 * s2 - 6.0 * s) * (y0 - y1) / period
        + (3.0 * s2 - 4.0 * s + 1.0) * d0
        + (3.0 * s2 - 2.0 * s) * d1
    )
    return value, rate


@njit(cache=True, error_model="numpy")
def _rhs_at(
    x: np.ndarray,
    s: float,
    command: float,
    road0: np.ndarray,
    road1: np.ndarray,
    period: float,
    tp: np.ndarray,
    hp: np.ndarray,
    is_bypassed: bool,
    dx: np.ndarray,
) -> None:
    """`_rhs` with the road interpolated at fraction s of the control period."""
    r1, r1d = _hermite(s, period, road0[0], road0[1], road1[0], road1[1])
    r2, r2d = _hermite(s, period, road0[2], road0[3], road1[2], road1[3])
    _rhs(x, command, r1, r1d, r2, r2d, tp, hp, is_bypassed, dx)


@njit(cache=True, error_model="numpy")
def _outputs(
    x: np.ndarray,
    road: np.ndarray,
    tp: np.ndarray,
    hp: np.ndarray,
    is_bypassed: bool,
    dx: np.ndarray,
    out: np.ndarray,
) -> None:
    """out = (a_mount, a_h, stroke, stroke rate, F_af, end-stop force) at state x, road `road`."""
    _rhs(x, 0.0, road[0], road[1], road[2], road[3], tp, hp, is_bypassed, dx)
    stroke, stroke_rate = trk.seat_deflection_core(
        x[X_S], x[V_S], x[THETA_S], x[OMEGA_S], x[X_H], x[V_H], tp
    )
    out[0] = trk.seat_mount_acceleration_core(dx[V_S], x[THETA_S], x[OMEGA_S], dx[OMEGA_S], tp)
    out[1] = dx[V_H]
    out[2] = stroke
    out[3] = stroke_rate
    out[4] = 0.0 if is_bypassed else hp[hyd._HP_AREA] * x[P_L]
    out[5] = hyd.endstop_force_core(stroke, stroke_rate, hp)


@njit(cache=True, error_model="numpy")
def _damper_stiffness_per_s(
    x: np.ndarray, road0: np.ndarray, road1: np.ndarray, period: float, tp: np.ndarray,
    hp: np.ndarray,
) -> float:
    """An upper estimate of the plant's fastest damper eigenvalue [1/s] over the coming period.

    The law's damper C (1 + |d'|^2) d' has the local damping C (1 + 3 d'^2): on a violent road
    (a bump at speed drives the tyres at several m/s) the tyre dampers alone reach 1e5 1/s,
    beyond RK4's stability at 0.1 ms. The deflection rates are bounded from the state and from
    the road rates at the period's ends (and the Hermite spline's largest slope).
    """
    t_i = tp[trk._TP_T_I]
    t_outer = t_i + tp[trk._TP_A_I]
    s_i = tp[trk._TP_S_I]
    road_rate = max(
        max(abs(road0[1]), abs(road1[1])), max(abs(road0[3]), abs(road1[3]))
    ) + 1.5 * max(abs(road1[0] - road0[0]), abs(road1[2] - road0[2])) / period
    d_t = abs(x[V_U]) + t_outer * abs(x[OMEGA_U]) + road_rate
    c_t = tp[trk._TP_C_T] * (1.0 + 3.0 * d_t * d_t)
    lam_u = max(
        4.0 * c_t / tp[trk._TP_M_U],
        2.0 * (t_outer * t_outer + t_i * t_i) * c_t / tp[trk._TP_J_U],
    )
    d_s = abs(x[V_S] - x[V_U]) + s_i * (abs(x[OMEGA_S]) + abs(x[OMEGA_U]))
    c_s = tp[trk._TP_C_S] * (1.0 + 3.0 * d_s * d_s)
    lam_s = 2.0 * c_s * (1.0 / tp[trk._TP_M_U] + 1.0 / tp[trk._TP_M_S])
    d_h = abs(x[V_H] - x[V_S]) + tp[trk._TP_A1] * abs(x[OMEGA_S])
    c_h = tp[trk._TP_C_H] * (1.0 + 3.0 * d_h * d_h) + hp[hyd._HP_STOP_C]
    lam_h = c_h / tp[trk._TP_M_H]
    return max(lam_u, max(lam_s, lam_h))


# RK4's stability limit on the negative real axis is |lambda h| = 2.785; refine below 1.5.
_RK4_STABLE_LAMBDA_H = 1.5
# A refined period takes at most this many substeps (h >= 1 us at a 1 ms period).
_MAX_SUBSTEPS = 1000


@njit(cache=True, error_model="numpy")
def _advance(
    x: np.ndarray,
    command: float,
    road0: np.ndarray,
    road1: np.ndarray,
    period: float,
    n_sub: int,
    tp: np.ndarray,
    hp: np.ndarray,
    is_bypassed: bool,
    counters: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Advance x in place over one control period: n_sub RK4 steps, command held.

    counters = [engaged (0/1), hits, refined periods]; work is a (5, NUM_STATES) scratch
    array; out receives `_outputs` at the period's end. Returns False if the state became
    non-finite. n_sub is raised (up to _MAX_SUBSTEPS) when `_damper_stiffness_per_s` says
    the nominal step would leave RK4's stability region; counters[2] counts such periods.
    """
    lam = _damper_stiffness_per_s(x, road0, road1, period, tp, hp)
    if lam * period / n_sub > _RK4_STABLE_LAMBDA_H:
        n_sub = min(_MAX_SUBSTEPS, int(math.ceil(lam * period / _RK4_STABLE_LAMBDA_H)))
        counters[2] += 1
    h = period / n_sub
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    n = x.shape[0]
    for i in range(n_sub):
        s0 = i / n_sub
        sm = (i + 0.5) / n_sub
        s1 = (i + 1.0) / n_sub
        _rhs_at(x, s0, command, road0, road1, period, tp, hp, is_bypassed, k1)
        for j in range(n):
            xt[j] = x[j] + 0.5 * h * k1[j]
        _rhs_at(xt, sm, command, road0, road1, period, tp, hp, is_bypassed, k2)
        for j in range(n):
            xt[j] = x[j] + 0.5 * h * k2[j]
        _rhs_at(xt, sm, command, road0, road1, period, tp, hp, is_bypassed, k3)
        for j in range(n):
            xt[j] = x[j] + h * k3[j]
        _rhs_at(xt, s1, command, road0, road1, period, tp, hp, is_bypassed, k4)
        for j in range(n):
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        x[P_L], x[X_V], x[V_V] = hyd.project_core(x[P_L], x[X_V], x[V_V], hp, is_bypassed)
        stroke, _ = trk.seat_deflection_core(
            x[X_S], x[V_S], x[THETA_S], x[OMEGA_S], x[X_H], x[V_H], tp
        )
        engaged = hyd.is_endstop_engaged_core(stroke, hp)
        if engaged and counters[0] == 0:
            counters[1] += 1
        counters[0] = 1 if engaged else 0
    for j in range(n):
        if not abs(x[j]) < DIVERGED_MAGNITUDE:  # also NaN: every comparison with it fails
            return False
    _outputs(x, road1, tp, hp, is_bypassed, k1, out)
    for j in range(out.size):  # noqa: SIM110 - numba: a loop. The outputs too: they can overflow
        if not abs(out[j]) < DIVERGED_MAGNITUDE:
            return False
    return True


_KERNELS = (_rhs, _hermite, _rhs_at, _outputs, _damper_stiffness_per_s, _advance)


def flush_stale_kernel_caches(kernels: tuple[Any, ...], modules: tuple[Any, ...],
                              marker_name: str) -> None:
    """Drop the on-disk numba cache of `kernels` when a file of `modules` has changed.

    numba keys a cached function to its own source file only, yet these kernels inline the
    cores of other modules (truck.py and hydraulics.py here; the credible truck's components in
    truck_model.py): an edit there would otherwise run the old physics. A SHA-256 of those
    files is kept beside the cache (`marker_name`); on a mismatch the kernels' cache indexes
    are flushed, so they recompile once. Best effort: an unwritable or unusual cache location
    leaves numba's own behaviour in place.
    """
    digest = hashlib.sha256()
    for module in modules:
        digest.update(Path(str(module.__file__)).read_bytes())
    stamp = digest.hexdigest()
    try:
        marker = Path(kernels[-1]._cache.cache_path) / marker_name
        if marker.is_file() and marker.read_text() == stamp:
            return
        for kernel in kernels:
            kernel._cache.flush()
        marker.write_text(stamp)
    except (AttributeError, OSError):
        return


def _flush_stale_kernel_caches() -> None:
    """This module's kernels inline truck.py's and hydraulics.py's cores."""
    kernels: tuple[Any, ...] = _KERNELS  # numba's Dispatcher does not type its cache
    flush_stale_kernel_caches(kernels, (trk, hyd), "model.dependencies.sha256")


_flush_stale_kernel_caches()


# ---------------------------------------------------------------------------------------------
# Python API
# ---------------------------------------------------------------------------------------------


def derivatives(
    t: float,
    x: np.ndarray,
    u: Sequence[float],
    params: PlantParams,
) -> np.ndarray:
    """dx/dt of the whole plant [SI units per second], the convention's f(t, x, u, params).

    x: the NUM_STATES state (layout in the module docstring). u = (spool_command_m, road_1_m,
    road_1_rate_mps, road_2_m, road_2_rate_mps). t is unused (the plant is time-invariant).
    Not clamped: the bounds are enforced by the integrator's projection (`Plant`).

    Raises:
        ConfigError: x or u has the wrong length.
    """
    del t
    xa = np.ascontiguousarray(x, dtype=np.float64)
    require(xa.shape == (NUM_STATES,), "x", f"of shape ({NUM_STATES},)", xa.shape)
    require(len(u) == 5, "u", "(spool_command_m, road_1_m, road_1_rate_mps, road_2_m, "
            "road_2_rate_mps)", u)  # fmt: skip
    command, r1, r1d, r2, r2d = (float(v) for v in u)
    dx = np.empty(NUM_STATES)
    _rhs(
        xa, command, r1, r1d, r2, r2d, params.truck.packed(), params.hydraulics.packed(),
        params.is_actuator_bypassed, dx,
    )  # fmt: skip
    return dx


class Plant:
    """The HIL plant: advance one control period at a time with the spool command held.

    `step(spool_command_m, road, period_s)` then `truth()`. The road is either a function
    road(t) -> (road_1_m, road_1_rate_mps, road_2_m, road_2_rate_mps), called once per period
    at the period's end, or those four values at the period's end (precomputed roads: pass
    sample k + 1 when stepping from t_k). The start of each period reuses the previous end
    (initially `road_at_start`), and the Hermite spline joins the two (module docstring).

    The constructor runs the compiled kernels once on scratch data, so the numba compile (a
    few seconds on a cold cache) or cache load (well under a second) is paid here, not in the
    first control period.
    """

    def __init__(
        self,
        params: PlantParams | None = None,
        *,
        period_s: float,
        dt_internal_s: float = DEFAULT_DT_INTERNAL_S,
        x0: Sequence[float] | None = None,
        road_at_start: RoadSample = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        """`period_s`: the control period the plant is stepped by (the caller's: the loop's
        period lives in firmware_py.runtime.timing, not in the physics).

        Raises: ConfigError for a bad period_s, dt_internal_s, x0 or road_at_start."""
        self.params = params if params is not None else PlantParams()
        require_finite_positive("period_s", period_s)
        self.period_s = float(period_s)
        require_finite_positive("dt_internal_s", dt_internal_s)
        require(dt_internal_s <= 1e-3, "dt_internal_s", "<= 1e-3 s (the hydraulics need it)",
                dt_internal_s)  # fmt: skip
        self.dt_internal_s = float(dt_internal_s)
        self._tp = self.params.truck.packed()
        self._hp = self.params.hydraulics.packed()
        self._bypassed = self.params.is_actuator_bypassed
        self._x = np.zeros(NUM_STATES)
        self._road0 = np.zeros(4)
        self._road1 = np.zeros(4)
        self._counters = np.zeros(3, dtype=np.int64)
        self._work = np.zeros((5, NUM_STATES))
        self._out = np.zeros(6)
        self._t_s = 0.0
        self._t_base_s = 0.0
        self._periods = 0
        self._period_s = -1.0
        self._n_sub = 1
        self._warm_up()
        self.reset(x0, road_at_start)

    def _warm_up(self) -> None:
        """Compile (or load from cache) every kernel the loop uses, on scratch copies."""
        x = np.zeros(NUM_STATES)
        counters = np.zeros(3, dtype=np.int64)
        _advance(x, 0.0, self._road0.copy(), self._road1.copy(), self.period_s, 1,
                 self._tp, self._hp, self._bypassed, counters, self._work, self._out)  # fmt: skip

    def reset(
        self, x0: Sequence[float] | None = None, road_at_start: RoadSample = (0.0, 0.0, 0.0, 0.0)
    ) -> None:
        """Back to t = 0 at state x0 (default: static equilibrium), hit counter cleared, the
        bypass as `params.is_actuator_bypassed` says.

        Raises:
            ConfigError: x0 or road_at_start has the wrong length or is not finite.
        """
        x = np.zeros(NUM_STATES) if x0 is None else np.array(x0, dtype=np.float64)
        require(x.shape == (NUM_STATES,), "x0", f"of length {NUM_STATES}", x0)
        require(bool(np.all(np.isfinite(x))), "x0", "finite", x0)
        road = np.array(road_at_start, dtype=np.float64)
        require(road.shape == (4,), "road_at_start", "4 values", road_at_start)
        require(bool(np.all(np.isfinite(road))), "road_at_start", "finite", road_at_start)
        self._bypassed = self.params.is_actuator_bypassed
        x[P_L], x[X_V], x[V_V] = hyd.project_core(x[P_L], x[X_V], x[V_V], self._hp,
                                                  self._bypassed)  # fmt: skip
        self._x[:] = x
        self._road1[:] = road
        self._t_s = 0.0
        self._t_base_s = 0.0
        self._periods = 0
        stroke, _ = trk.seat_deflection_core(
            x[X_S], x[V_S], x[THETA_S], x[OMEGA_S], x[X_H], x[V_H], self._tp
        )
        self._counters[0] = 1 if hyd.is_endstop_engaged_core(stroke, self._hp) else 0
        self._counters[1] = 0
        self._counters[2] = 0
        _outputs(self._x, self._road1, self._tp, self._hp, self._bypassed, self._work[0],
                 self._out)  # fmt: skip

    def step(
        self,
        spool_command_m: float,
        road: RoadFunction | RoadSample,
        period_s: float | None = None,
    ) -> None:
        """Advance one control period [s] (default: the plant's `period_s`; a shorter one
        splits a period) with the spool command [m] held.

        Raises:
            ValueError: a non-finite command (a caller's bug).
            ConfigError: a bad period.
            PlantDivergedError: the state became non-finite
                (dt_internal_s too coarse for the parameters).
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
        # t = t_base + n * period, not a running sum: no drift over hours of HIL.
        t_end = self._t_base_s + (self._periods + 1) * period_s
        end = road(t_end) if callable(road) else road
        self._road0[:] = self._road1
        r = self._road1
        r[0], r[1], r[2], r[3] = end
        ok = _advance(
            self._x, spool_command_m, self._road0, r, period_s, self._n_sub, self._tp,
            self._hp, self._bypassed, self._counters, self._work, self._out,
        )  # fmt: skip
        self._t_s = t_end
        self._periods += 1
        if not ok:
            raise PlantDivergedError(
                f"dt_internal_s: must be small enough for these parameters, the state became "
                f"non-finite at t = {t_end:.6f} s with {self.dt_internal_s!r}"
            )

    @property
    def is_bypassed(self) -> bool:
        """True while the actuator is bypassed (passive seat, P_L = 0, no actuator force)."""
        return self._bypassed

    def set_bypassed(self, is_bypassed: bool) -> None:
        """Open (True) or close (False) the seat's bypass from the next period on (the valve
        driver's safe state: the controller's Mode SAFE or a command timeout).

        Starts as `params.is_actuator_bypassed`. Opening it connects the cylinder's ports: P_L
        drops to 0 at once (the bypass valve's own dynamics are not modelled). Closing it traps
        the oil at P_L = 0, from where eq. 2 takes over.
        """
        is_bypassed = bool(is_bypassed)
        if is_bypassed == self._bypassed:
            return
        self._bypassed = is_bypassed
        if is_bypassed:
            self._x[P_L] = 0.0
        _outputs(self._x, self._road1, self._tp, self._hp, self._bypassed, self._work[0],
                 self._out)  # fmt: skip

    @property
    def t_s(self) -> float:
        """Simulated time since reset [s]."""
        return self._t_s

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (layout in the module docstring)."""
        return self._x.copy()

    @property
    def substeps_per_period(self) -> int:
        """Nominal RK4 substeps per period, ceil(period / dt_internal) (before any refinement)."""
        return self._n_sub

    @property
    def refined_periods(self) -> int:
        """Periods since reset that the stiffness guard split finer than dt_internal."""
        return int(self._counters[2])

    def truth(self) -> PlantTruth:
        """The plant's true outputs at the current time."""
        x = self._x.tolist()
        o = self._out.tolist()
        return PlantTruth(
            self._t_s, x[X_S], x[V_S], o[0], x[THETA_S], x[OMEGA_S], x[X_U], x[THETA_U],
            x[X_H], x[V_H], o[1], o[2], o[3], x[P_L], x[X_V], o[4], o[5],
            bool(self._counters[0]), int(self._counters[1]),
        )  # fmt: skip
