"""The controllers to compare, behind one pure step API.

Every controller maps one cycle's `Measurements` (and the time, for the reference) to a spool
command and diagnostics:

    step(meas, t_s, dt_s) -> (spool_command_m, ControllerDiagnostics)

* passive: the actuator is bypassed (the bench/plant opens its bypass); the command is 0.
* skyhook: F_d = -c_sky x_h' (the usual industry baseline), through the same estimator and
  force loop.
* smc, smc_fixed, smc_qft: the paper's law (firmware_py.core.smc) on the truck seat, with the seat
  model below supplying f_es and F, through the same estimator and force loop.

References: the paper's x_hd = B sin(omega_d t), and isolation x_hd = 0 (absolute seat
position held still in the band the estimator sees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

from firmware_py.core.errors import ConfigError, require, require_finite, require_finite_positive
from firmware_py.core.estimator import Estimator, EstimatorParams, SeatStateEstimate
from firmware_py.core.force_loop import ForceLoop, ForceLoopParams, ValveModel
from firmware_py.core.signals import Measurements
from firmware_py.core.smc import (
    BoundaryLayer,
    LayerKind,
    MassBounds,
    ModelEstimate,
    Reference,
    SlidingGains,
    SlidingModeLaw,
)

# Enum members as module constants for the cycle: in Python 3.11 `Mode.ACTIVE` costs a
# metaclass __getattr__ dispatch (~180 ns, ten times a global's lookup) every time.
_LAYER_FIXED = LayerKind.FIXED
_LAYER_SIGN = LayerKind.SIGN
_LAYER_TIME_VARYING = LayerKind.TIME_VARYING


class ControllerKind(Enum):
    PASSIVE = "passive"
    SKYHOOK = "skyhook"
    SMC = "smc"
    SMC_FIXED = "smc_fixed"
    SMC_QFT = "smc_qft"


# (this module's own enum, as constants for the cycle: see the note above)
_KIND_PASSIVE = ControllerKind.PASSIVE
_KIND_SKYHOOK = ControllerKind.SKYHOOK
_KIND_SMC = ControllerKind.SMC
_KIND_SMC_FIXED = ControllerKind.SMC_FIXED
_KIND_SMC_QFT = ControllerKind.SMC_QFT


# --- references ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SineReference:
    """x_hd = B sin(omega_d t) (paper section 7: B = 0.05 m, omega_d = 2 pi 0.5 rad/s)."""

    amplitude_m: float = 0.05
    frequency_hz: float = 0.5

    def __post_init__(self) -> None:
        require_finite("amplitude_m", self.amplitude_m)
        require_finite_positive("frequency_hz", self.frequency_hz)

    def at(self, t_s: float) -> Reference:
        w = 2.0 * math.pi * self.frequency_hz
        b = self.amplitude_m
        return Reference(b * math.sin(w * t_s), b * w * math.cos(w * t_s),
                         -b * w * w * math.sin(w * t_s))


@dataclass(frozen=True, slots=True)
class IsolationReference:
    """Isolation: hold the seat still in absolute space above `follow_hz`, follow the cab below.

    follow_hz = 0: x_hd = 0 (pure isolation, in the band the estimator sees).
    follow_hz > 0: x_hd is the estimated seat-base position through a critically damped
    second-order low pass at follow_hz (its velocity and acceleration come from the filter
    states, so x_hd'' is exact for the law). The stroke then has to absorb only the base
    motion above follow_hz: the seat gives up isolation where the cab moves slowly and far
    (long road waves), which a 0.1 m stroke cannot absorb, and where |Wk| is small anyway
    (0.42 at 0.5 Hz).
    """

    # chosen (docs/TUNING.md): follow below 1 Hz, and never ask for more than 70 mm of the
    # 100 mm stroke; costs 0.8 points of SEAT % on class C 60 km/h, saves every end-stop hit
    # on class D 90 km/h. follow_hz = 0 is the plain x_hd = 0.
    follow_hz: float = 1.0
    stroke_budget_m: float = 0.07  # > 0: the desired stroke x_hd - base is kept within this

    def __post_init__(self) -> None:
        require(self.follow_hz >= 0.0, "follow_hz", ">= 0", self.follow_hz)
        require(self.stroke_budget_m >= 0.0, "stroke_budget_m", ">= 0", self.stroke_budget_m)

    def at(self, t_s: float) -> Reference:
        return Reference(0.0, 0.0, 0.0)


class FollowFilter:
    """x'' = w^2 (u - x) - 2 w x' (critically damped), semi-implicit Euler at the loop rate."""

    def __init__(self, follow_hz: float, stroke_budget_m: float = 0.0) -> None:
        self.w = 2.0 * math.pi * follow_hz
        self.budget = stroke_budget_m
        self.reset()

    def reset(self) -> None:
        self.x = self.v = 0.0

    def step(self, u: float, u_rate: float, u_accel: float, dt_s: float) -> Reference:
        """u: base position, with its rate and acceleration (for the stroke budget)."""
        w = self.w
        a = w * w * (u - self.x) - 2.0 * w * self.v
        self.v += dt_s * a
        self.x += dt_s * self.v
        if self.budget > 0.0 and abs(self.x - u) > self.budget:
            # the seat would need more stroke than budgeted: ride with the base at the budget's
            # edge (state clamped too, so the filter does not wind up)
            self.x = u + math.copysign(self.budget, self.x - u)
            self.v = u_rate
            return Reference(self.x, u_rate, u_accel)
        return Reference(self.x, self.v, a)


# --- the seat model the law uses on the truck --------------------------------------------


def _base_context(context: object) -> tuple[float, float]:
    """The law's context for SeatForceModel: (base position [m], base velocity [m/s])."""
    if context.__class__ is tuple and len(context) == 2:  # type: ignore[arg-type]
        return context  # type: ignore[return-value]
    raise TypeError(f"SeatForceModel needs (base_position_m, base_velocity_mps), got "
                    f"{context!r}")


@dataclass(frozen=True)
class SeatForceModel:
    """f = -F_h(d_h, d_h')/m for the seat on its suspension (eq. 1), from the measured stroke.

    The law's plant is one mass m on the seat's spring and damper, moved by the actuator
    (eq. 25). The stroke d_h is measured, so the seat force is known up to the sensor and
    estimator errors; the mass only within its bounds. With the base motion (p_b, v_b) from
    the estimator as context, the seat state (x, v) gives d = x - p_b, d' = v - v_b, and

        f_es = -F_h(d, d') / m_es
        F    = max|f - f_es| over the mass bounds + (dF_h + dF_af + F_body) / m_min

    The seat force, by `is_cubic`:
    * True (the paper's truck): F_h = k_h(d + d^3) + C_h(1 + |d'|^2) d' (appendix);
    * False (the credible truck's air seat): F_h = k d + C d', linear about the ride height.
    `is_levelled`: the spring is a levelled air spring, whose rate is proportional to the mass
    it carries (k = m w_n^2, `spring_n_per_m` being the rate with m_es): its share of f is then
    -k d / m_es for every mass, exact, and only the damper's share is uncertain through m.

    dF_h = k(1 + 3 d^2) stroke_error + C(1 + 3 d'^2) stroke_rate_error bounds the seat force
    error from the measurement errors (without the cubic terms: k and C), dF_af the force
    loop's tracking error (the law's U is a force demand, not the force itself), and
    `body_force_n` the seated body's own dynamics on the credible truck: the law's m moves as
    one mass, the driver on the cushion does not, and the difference between the cushion's
    force and the rigid-body force m_driver x'' is bounded by it (docs/TUNING.md).
    """

    masses: MassBounds = field(default_factory=MassBounds)
    spring_n_per_m: float = 1000.0  # paper section 8 list: k_h = 1 kN/m
    damping_ns_per_m: float = 400.0  # paper section 8 list: C_h = 0.4 kNs/m
    stroke_error_m: float = 2e-4  # chosen: sensor resolution + noise, with margin
    stroke_rate_error_mps: float = 0.02  # chosen: filtered-derivative error, with margin
    force_error_n: float = 30.0  # chosen: force-loop tracking error bound
    is_cubic: bool = True  # the paper's force law
    is_levelled: bool = False
    body_force_n: float = 0.0

    def __post_init__(self) -> None:
        require_finite_positive("spring_n_per_m", self.spring_n_per_m)
        require(self.damping_ns_per_m >= 0.0, "damping_ns_per_m", ">= 0", self.damping_ns_per_m)
        for name in ("stroke_error_m", "stroke_rate_error_mps", "force_error_n",
                     "body_force_n"):
            require(getattr(self, name) >= 0.0, name, ">= 0", getattr(self, name))
        for name in ("is_cubic", "is_levelled"):
            require(isinstance(getattr(self, name), bool), name, "true or false",
                    getattr(self, name))

    def bound(self) -> SeatForce:
        """This model with its derived constants computed once: what the law calls each cycle."""
        return SeatForce(self)

    def estimate(self, position_m: float, velocity_mps: float, context: object) -> ModelEstimate:
        """f_es and F (the class docstring); the law holds `bound()`'s, which derives the mass
        constants once instead of at each call."""
        return SeatForce(self).estimate(position_m, velocity_mps, context)


class SeatForce:
    """`SeatForceModel.estimate` with the model's fields and derived constants held as plain
    declared attributes, set once: the form the law calls twice a cycle. A plain class, not the
    frozen dataclass, so that a compiled build (docs/TIMING.md, "The compiled core") can make
    it a C struct; the dataclass stays the validated configuration."""

    def __init__(self, model: SeatForceModel) -> None:
        m = model.masses
        self.k = model.spring_n_per_m
        self.c = model.damping_ns_per_m
        self.stroke_error_m = model.stroke_error_m
        self.stroke_rate_error_mps = model.stroke_rate_error_mps
        self.force_error_n = model.force_error_n
        self.body_force_n = model.body_force_n
        self.is_cubic = model.is_cubic
        self.is_levelled = model.is_levelled
        self.inv_es = 1.0 / m.mass_es_kg
        self.mass_error = max(abs(self.inv_es - 1.0 / m.mass_min_kg),
                              abs(self.inv_es - 1.0 / m.mass_max_kg))
        self.mass_min_kg = m.mass_min_kg

    def estimate(self, position_m: float, velocity_mps: float, context: object) -> ModelEstimate:
        base_position, base_velocity = _base_context(context)
        d = position_m - base_position
        dd = velocity_mps - base_velocity
        k = self.k
        c = self.c
        if self.is_cubic:
            f_spring = k * (d + d**3)
            f_damper = c * (1.0 + dd * dd) * dd
            k_local = k * (1.0 + 3.0 * d * d)
            c_local = c * (1.0 + 3.0 * dd * dd)
        else:
            f_spring = k * d
            f_damper = c * dd
            k_local = k
            c_local = c
        uncertain = abs(f_damper) if self.is_levelled else abs(f_spring + f_damper)
        force_error = (k_local * self.stroke_error_m + c_local * self.stroke_rate_error_mps
                       + self.force_error_n + self.body_force_n)
        return ModelEstimate(-(f_spring + f_damper) * self.inv_es,
                             uncertain * self.mass_error + force_error / self.mass_min_kg)


# --- diagnostics and the controllers ------------------------------------------------------


class ControllerDiagnostics(NamedTuple):
    """One cycle of a controller (NaN where a controller has no such quantity; a NamedTuple:
    built every cycle)."""

    force_desired_n: float
    pressure_desired_pa: float
    spool_command_m: float
    s: float
    phi: float
    k: float
    k_bar: float
    u_es: float
    reference_m: float
    seat_position_m: float
    seat_velocity_mps: float
    is_saturated: bool


NAN = float("nan")


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Everything a controller is built from (validated parts)."""

    kind: ControllerKind = ControllerKind.SMC_QFT
    reference: SineReference | IsolationReference = field(default_factory=IsolationReference)
    masses: MassBounds = field(default_factory=MassBounds)
    gains: SlidingGains = field(default_factory=lambda: SlidingGains(20.0, 0.1, 0.0))
    phi_initial: float | None = 0.1  # the paper's section 9 value; None = eq. 20
    seat_model: SeatForceModel | None = None
    # chosen: 2500 Ns/m is about 4.6x the critical damping of 75 kg on k_h = 1 kN/m (548 Ns/m);
    # a sky damper well above critical flattens the seat resonance without adding floor coupling
    skyhook_ns_per_m: float = 2500.0
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    valve: ValveModel = field(default_factory=ValveModel)
    force_loop: ForceLoopParams = field(default_factory=ForceLoopParams)

    def __post_init__(self) -> None:
        require(self.skyhook_ns_per_m >= 0.0, "skyhook_ns_per_m", ">= 0", self.skyhook_ns_per_m)
        if self.phi_initial is not None:
            require_finite_positive("phi_initial", self.phi_initial)


class SeatController:
    """Estimator -> outer law (skyhook or SMC) -> force loop -> spool command."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        c = self.config
        self.kind = c.kind
        self.estimator = Estimator(c.estimator)
        self.force_loop = ForceLoop(c.valve, c.force_loop)
        self.law: SlidingModeLaw | None = None
        if c.kind in (_KIND_SMC, _KIND_SMC_FIXED, _KIND_SMC_QFT):
            model = (c.seat_model or SeatForceModel(masses=c.masses)).bound()
            layer = {
                _KIND_SMC: BoundaryLayer(kind=_LAYER_SIGN),
                _KIND_SMC_FIXED: BoundaryLayer(
                    kind=_LAYER_FIXED, phi_initial=c.phi_initial or 0.1),
                _KIND_SMC_QFT: BoundaryLayer(
                    kind=_LAYER_TIME_VARYING, phi_initial=c.phi_initial),
            }[c.kind]
            self.law = SlidingModeLaw(model, c.masses, c.gains, layer)
        elif c.kind not in (_KIND_PASSIVE, _KIND_SKYHOOK):
            raise ConfigError(f"kind: unknown controller {c.kind!r}")
        self.last_estimate: SeatStateEstimate | None = None
        ref = c.reference
        self.follow = (FollowFilter(ref.follow_hz, ref.stroke_budget_m)
                       if isinstance(ref, IsolationReference) and ref.follow_hz > 0 else None)

    @property
    def is_bypassed(self) -> bool:
        """True for the passive seat: the actuator's bypass valve is open."""
        return self.kind is _KIND_PASSIVE

    def reset(self) -> None:
        self.estimator.reset()
        self.force_loop.reset()
        if self.law is not None:
            self.law.reset()
        if self.follow is not None:
            self.follow.reset()

    def step(self, meas: Measurements, t_s: float, dt_s: float, authority: float = 1.0
             ) -> tuple[float, ControllerDiagnostics]:
        """One cycle; `authority` (0..1) scales the outer law's force demand (bumpless start)."""
        est = self.estimator.step(meas, dt_s)
        self.last_estimate = est
        if self.follow is not None:
            ref = self.follow.step(est.base_position_m, est.base_velocity_mps,
                                   est.base_accel_mps2, dt_s)
        else:
            ref = self.config.reference.at(t_s)
        if self.kind is _KIND_PASSIVE:
            return 0.0, ControllerDiagnostics(0.0, 0.0, 0.0, NAN, NAN, NAN, NAN, NAN,
                                              ref.position_m, est.seat_position_m,
                                              est.seat_velocity_mps, False)
        s = phi = k = k_bar = u_es = NAN
        if self.law is None:
            force = -self.config.skyhook_ns_per_m * est.seat_velocity_mps
        else:
            force, d = self.law.step(est.seat_position_m, est.seat_velocity_mps, ref, dt_s,
                                     (est.base_position_m, est.base_velocity_mps))
            s, phi, k, k_bar, u_es = d.s, d.phi, d.k, d.k_bar, d.u_es
        force *= authority
        spool, fl = self.force_loop.step(force, meas.pressure_drop_pa, meas.spool_position_m,
                                         est.stroke_rate_mps, dt_s, est.base_accel_mps2)
        return spool, ControllerDiagnostics(
            force, fl.pressure_desired_pa, spool, s, phi, k, k_bar, u_es, ref.position_m,
            est.seat_position_m, est.seat_velocity_mps, fl.is_saturated)
