"""Sliding mode control with a time-varying boundary layer: the paper's eq. 8-24.

The plant is eq. 25, x'' = f + b U, with U the actuator force F_af [N], b = 1/m_h and
f = -F_h/m_h (eq. 1). The law needs only bounds on the uncertain parts:

* b_min = 1/m_max <= b <= b_max = 1/m_min (eq. 5), b_es = sqrt(b_min b_max),
  beta = sqrt(b_max/b_min)
  (eq. 6);
* an estimate f_es of f and a bound F >= |f_es - f| (eq. 7), supplied by a `SeatModel`.

Units: positions m, velocities m/s, f, U_es, k, k_bar in m/s^2 (acceleration, like f),
U in N. The sliding variable s = x_err' + lambda x_err (eq. 8) is a velocity [m/s]; the paper
calls the boundary-layer thickness phi "metres", but phi bounds s and so has the unit of s
(m/s). Field and metric names keep the paper's "_m" where the issue asked for it.

Everything here is pure: no clock, no I/O. `SlidingModeLaw.step` takes dt as an argument and
returns `(force_n, LawDiagnostics)`; the same object runs in `seat-sim`, the 1 kHz firmware loop
and the HIL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple, Protocol

from firmware_py.core.errors import ConfigError, require, require_finite, require_finite_positive

# ---------------------------------------------------------------------------------------------
# Parameters


@dataclass(frozen=True, slots=True)
class MassBounds:
    """Driver + seat mass bounds [kg] (paper section 7: 50-100 kg); they bound b = 1/m_h."""

    mass_min_kg: float = 50.0  # paper section 7
    mass_max_kg: float = 100.0  # paper section 7

    def __post_init__(self) -> None:
        require_finite_positive("mass_min_kg", self.mass_min_kg)
        require_finite_positive("mass_max_kg", self.mass_max_kg)
        require(
            self.mass_min_kg <= self.mass_max_kg,
            "mass_min_kg",
            f"<= mass_max_kg ({self.mass_max_kg})",
            self.mass_min_kg,
        )

    @property
    def b_min(self) -> float:
        """Lowest control gain b = 1/m_max [1/kg] (eq. 5)."""
        return 1.0 / self.mass_max_kg

    @property
    def b_max(self) -> float:
        """Highest control gain b = 1/m_min [1/kg] (eq. 5)."""
        return 1.0 / self.mass_min_kg

    @property
    def b_es(self) -> float:
        """Estimated gain b_es = sqrt(b_min b_max) (after eq. 5); 0.01414 for 50-100 kg."""
        return math.sqrt(self.b_min * self.b_max)

    @property
    def beta(self) -> float:
        """Gain margin beta = sqrt(b_max / b_min) (eq. 6); 1.414 for 50-100 kg."""
        return math.sqrt(self.b_max / self.b_min)

    @property
    def mass_es_kg(self) -> float:
        """m_hes = sqrt(m_min m_max) = 1/b_es (section 7)."""
        return math.sqrt(self.mass_min_kg * self.mass_max_kg)


@dataclass(frozen=True, slots=True)
class SlidingGains:
    """Surface and reaching gains.

    lambda_per_s: surface bandwidth lambda of eq. 8 (paper section 8: 20).
    eta_mps2: reaching margin eta of eq. 11 (paper section 8: 0.1).
    alpha_per_s: exponential reaching rate of section 5 (s' = -alpha s). The paper's section 8
        uses s' = 0, i.e. alpha = 0, and section 9 gives no value; we take alpha = 0 for the
        paper case (the issue flags this as ambiguous) and leave it an option.
    """

    lambda_per_s: float = 20.0  # paper section 8
    eta_mps2: float = 0.1  # paper section 8
    alpha_per_s: float = 0.0  # paper section 8 (s' = 0); section 9 silent, see docstring

    def __post_init__(self) -> None:
        require_finite_positive("lambda_per_s", self.lambda_per_s)
        require_finite_positive("eta_mps2", self.eta_mps2)
        require_finite("alpha_per_s", self.alpha_per_s)
        require(self.alpha_per_s >= 0.0, "alpha_per_s", ">= 0", self.alpha_per_s)


class LayerKind(Enum):
    """How the switching term is formed."""

    SIGN = "sign"  # k sgn(s): plain SMC (section 4)
    FIXED = "fixed"  # k sat(s/phi), constant phi: the usual boundary layer
    TIME_VARYING = "time_varying"  # k_bar sat(s/phi), phi by eq. 21/22: the paper's "QFT"


# (this module's own enum, as constants for the cycle: see the note above)
_LAYER_FIXED = LayerKind.FIXED
_LAYER_SIGN = LayerKind.SIGN
_LAYER_TIME_VARYING = LayerKind.TIME_VARYING


@dataclass(frozen=True, slots=True)
class BoundaryLayer:
    """Boundary-layer settings.

    phi_initial: phi(0) [m/s, the paper's "m"]; None = from eq. 20 with phi'(0) = 0 (see
        `initial_boundary_layer`). Required for LayerKind.FIXED.
    beta_d: gain margin at the desired state (eq. 17). The paper defines it from b_es(x_d) but
        never gives a value. Here b = 1/m_h does not depend on the state (the paper says so in
        its conclusion), so b's bounds along x_d are those of b itself and beta_d = beta; None
        means exactly that. A number overrides it.
    phi_floor: lower bound kept on phi so sat(s/phi) stays defined if eq. 22 drives phi towards
        zero (numerical guard, documented rather than hidden; 1e-6 by default).
    """

    kind: LayerKind = LayerKind.TIME_VARYING
    phi_initial: float | None = None
    beta_d: float | None = None
    phi_floor: float = 1e-6

    def __post_init__(self) -> None:
        if self.phi_initial is not None:
            require_finite_positive("phi_initial", self.phi_initial)
        if self.kind is _LAYER_FIXED:
            require(self.phi_initial is not None, "phi_initial", "given for a fixed layer", None)
        if self.beta_d is not None:
            require_finite("beta_d", self.beta_d)
            require(self.beta_d >= 1.0, "beta_d", ">= 1", self.beta_d)
        require_finite_positive("phi_floor", self.phi_floor)


# ---------------------------------------------------------------------------------------------
# What the law needs to know about f


class ModelEstimate(NamedTuple):
    """f_es and its bound F (eq. 7) at one state [m/s^2] (built twice a cycle: a NamedTuple)."""

    f_es: float
    f_bound: float


class SeatModel(Protocol):
    """Supplies f_es(x) and F(x) >= |f_es - f| (eq. 7) for any seat state.

    `context` carries whatever the model needs beyond the seat state (the estimated sprung-mass
    motion); it is opaque to the law.
    """

    def estimate(self, position_m: float, velocity_mps: float, context: object) -> ModelEstimate:
        """f_es and F at seat position/velocity."""
        ...


@dataclass(frozen=True, slots=True)
class LinearSpringModel:
    """Section 7-8's f: the seat on a linear spring k_h to a base moving within bounds.

    f = -(k_h/m_h)(x_h - x_s), f_es = -(k_h/m_hes)(x_h - x_ses), F = max |f_es - f| over
    m_h in [m_min, m_max] and x_s in [x_s,min, x_s,max]. f is bilinear in (1/m_h, x_s/m_h), so
    the max is at one of the four corners: F is state dependent and exact.

    x_ses: the paper writes x_ses = sqrt(|x_s,max x_s,min|), which for the symmetric +-0.3 m
    bounds gives 0.3 m, the edge of the interval (rule "paper", the default, as written). The
    midpoint (rule "midpoint", 0 m here) would halve the x_s part of F; it is offered, not used
    for the paper reproduction.

    `context` is ignored: the law knows x_s only through its bounds, as in the paper.
    """

    masses: MassBounds = field(default_factory=MassBounds)
    spring_n_per_m: float = 100.0  # paper section 7
    sprung_position_min_m: float = -0.3  # paper section 7
    sprung_position_max_m: float = 0.3  # paper section 7
    sprung_estimate_rule: str = "paper"

    def __post_init__(self) -> None:
        require_finite_positive("spring_n_per_m", self.spring_n_per_m)
        require_finite("sprung_position_min_m", self.sprung_position_min_m)
        require_finite("sprung_position_max_m", self.sprung_position_max_m)
        require(
            self.sprung_position_min_m <= self.sprung_position_max_m,
            "sprung_position_min_m",
            f"<= sprung_position_max_m ({self.sprung_position_max_m})",
            self.sprung_position_min_m,
        )
        require(
            self.sprung_estimate_rule in ("paper", "midpoint"),
            "sprung_estimate_rule",
            "'paper' or 'midpoint'",
            self.sprung_estimate_rule,
        )

    @property
    def sprung_position_estimate_m(self) -> float:
        """x_ses (section 7), by the chosen rule."""
        lo, hi = self.sprung_position_min_m, self.sprung_position_max_m
        if self.sprung_estimate_rule == "paper":
            return math.sqrt(abs(lo * hi))
        return 0.5 * (lo + hi)

    def estimate(self, position_m: float, velocity_mps: float, context: object) -> ModelEstimate:
        k = self.spring_n_per_m
        m_es = self.masses.mass_es_kg
        f_es = -(k / m_es) * (position_m - self.sprung_position_estimate_m)
        worst = 0.0
        for m in (self.masses.mass_min_kg, self.masses.mass_max_kg):
            for xs in (self.sprung_position_min_m, self.sprung_position_max_m):
                worst = max(worst, abs(f_es + (k / m) * (position_m - xs)))
        return ModelEstimate(f_es, worst)


# ---------------------------------------------------------------------------------------------
# The equations, one function each


def sliding_surface(error_m: float, error_rate_mps: float, lambda_per_s: float) -> float:
    """s = x_err' + lambda x_err (eq. 8), x_err = x - x_d."""
    return error_rate_mps + lambda_per_s * error_m


def equivalent_control(
    f_es: float,
    desired_accel_mps2: float,
    error_rate_mps: float,
    lambda_per_s: float,
    alpha_per_s: float = 0.0,
    s: float = 0.0,
) -> float:
    """U_es = -f_es + x_d'' - lambda x_err' - alpha s (eq. 10; the -alpha s term from section 5)."""
    return -f_es + desired_accel_mps2 - lambda_per_s * error_rate_mps - alpha_per_s * s


def switching_gain(
    f_bound: float, eta: float, beta: float, u_es: float, alpha_per_s: float = 0.0, s: float = 0.0
) -> float:
    """k(x) = beta (F + eta) + (beta - 1)|U_es| + (beta - 2) alpha |s| (eq. 12; eq. 13 with alpha).

    The bound is taken with equality: the smallest k that guarantees s s' <= -eta |s|.
    """
    return beta * (f_bound + eta) + (beta - 1.0) * abs(u_es) + (beta - 2.0) * alpha_per_s * abs(s)


def layer_slope(lambda_per_s: float, alpha_per_s: float, beta_d: float) -> float:
    """lambda / beta_d^2 - alpha, the factor of eq. 20-24. Must be > 0 for a layer to exist."""
    return lambda_per_s / beta_d**2 - alpha_per_s


def initial_boundary_layer(k_desired: float, lambda_per_s: float, alpha_per_s: float,
                           beta_d: float) -> float:
    """phi(0) from eq. 20 at x_d(0).

    The paper writes phi(0) = k_bar(x_d(0)) / (lambda/beta_d^2 - alpha), but k_bar itself depends
    on phi' (eq. 18/19). We take phi'(0) = 0, for which eq. 18 and 19 both give
    k_bar(x_d) = k(x_d): phi(0) = k(x_d(0)) / (lambda/beta_d^2 - alpha), the balance point where
    eq. 21 and 22 meet (Slotine & Li's choice).
    """
    return k_desired / layer_slope(lambda_per_s, alpha_per_s, beta_d)


def boundary_layer_rate(
    phi: float, k_desired: float, lambda_per_s: float, alpha_per_s: float, beta_d: float
) -> float:
    """phi' by eq. 21 (expanding) or eq. 22 (contracting).

    eq. 21, when k(x_d) >= phi (lambda/beta_d^2 - alpha):
        phi' = beta_d^2 k(x_d) - (lambda - alpha beta_d^2) phi
    eq. 22, otherwise:
        phi' = k(x_d)/beta_d^2 - (phi/beta_d^2)(lambda/beta_d^2 - alpha)
    Both branches give phi' = 0 on the switching line, so phi' is continuous.
    """
    slope = layer_slope(lambda_per_s, alpha_per_s, beta_d)
    if k_desired >= phi * slope:
        return beta_d**2 * k_desired - (lambda_per_s - alpha_per_s * beta_d**2) * phi
    return k_desired / beta_d**2 - (phi / beta_d**2) * slope


def modulated_gain(
    k: float,
    k_desired: float,
    phi: float,
    lambda_per_s: float,
    alpha_per_s: float,
    beta: float,
    beta_d: float,
) -> float:
    """k_bar(x) by eq. 23 (phi' > 0) or eq. 24 (phi' < 0).

    eq. 23: k_bar = k - (beta_d/beta)^2 [k(x_d) - phi (lambda/beta_d^2 - alpha)]
    eq. 24: k_bar = k - (beta/beta_d)^2 [k(x_d) - phi (lambda/beta_d^2 - alpha)]
    The bracket has the sign of phi' (eq. 21/22), so the branch is chosen by the bracket; it is
    the same test as in `boundary_layer_rate`. These equal eq. 15/16 (k - phi'/beta^2 and
    k - phi' beta^2) with phi' from eq. 21/22.
    """
    bracket = k_desired - phi * layer_slope(lambda_per_s, alpha_per_s, beta_d)
    if bracket >= 0.0:
        return k - (beta_d / beta) ** 2 * bracket
    return k - (beta / beta_d) ** 2 * bracket


def sat(value: float) -> float:
    """Saturation: value clipped to [-1, 1]."""
    return 1.0 if value > 1.0 else -1.0 if value < -1.0 else value


def sign(value: float) -> float:
    """sgn with sgn(0) = 0."""
    return 1.0 if value > 0.0 else -1.0 if value < 0.0 else 0.0


# ---------------------------------------------------------------------------------------------
# The law


class Reference(NamedTuple):
    """Desired seat motion x_d, x_d', x_d''."""

    position_m: float
    velocity_mps: float
    accel_mps2: float


class LawDiagnostics(NamedTuple):
    """What one step of the law computed (units in the module docstring)."""

    s: float
    phi: float
    phi_dot: float
    k: float
    k_bar: float
    u_es: float
    k_desired: float
    force_n: float


class SlidingModeLaw:
    """U = (U_es - k sgn s)/b_es, or with a fixed layer, or the paper's time-varying layer.

    State: only phi (time-varying layer). `step` integrates phi by explicit Euler over dt after
    forming the command, so the command at step n uses phi_n.
    """

    def __init__(
        self,
        model: SeatModel,
        masses: MassBounds,
        gains: SlidingGains | None = None,
        layer: BoundaryLayer | None = None,
    ) -> None:
        self.model = model
        self.masses = masses
        self.gains = gains or SlidingGains()
        self.layer = layer or BoundaryLayer(kind=_LAYER_SIGN)
        self.beta = masses.beta
        self.b_es = masses.b_es
        self.beta_d = self.layer.beta_d if self.layer.beta_d is not None else self.beta
        if self.layer.kind is _LAYER_TIME_VARYING and layer_slope(
            self.gains.lambda_per_s, self.gains.alpha_per_s, self.beta_d
        ) <= 0.0:
            raise ConfigError(
                f"alpha_per_s: must be < lambda/beta_d^2 = "
                f"{self.gains.lambda_per_s / self.beta_d**2:.4g} for a time-varying layer "
                f"(eq. 20), got {self.gains.alpha_per_s!r}"
            )
        self.phi: float | None = self.layer.phi_initial
        # per-cycle constants, once (the step runs 1000 times a second)
        self._kind = self.layer.kind
        self._lambda = self.gains.lambda_per_s
        self._eta = self.gains.eta_mps2
        self._alpha = self.gains.alpha_per_s
        self._phi_floor = self.layer.phi_floor

    def reset(self, phi_initial: float | None = None) -> None:
        """Back to the initial layer (phi from eq. 20 at the next step if none is set)."""
        self.phi = phi_initial if phi_initial is not None else self.layer.phi_initial

    def desired_gain(self, reference: Reference, context: object) -> float:
        """k(x_d): eq. 12/13 evaluated at the desired state (x = x_d, so x_err = s = 0)."""
        f_es, f_bound = self.model.estimate(reference.position_m, reference.velocity_mps,
                                            context)
        u_es_d = equivalent_control(f_es, reference.accel_mps2, 0.0, self._lambda)
        return switching_gain(f_bound, self._eta, self.beta_d, u_es_d)

    def step(
        self,
        position_m: float,
        velocity_mps: float,
        reference: Reference,
        dt_s: float,
        context: object = None,
    ) -> tuple[float, LawDiagnostics]:
        """One control period: the actuator force U [N] and the diagnostics."""
        lam, alpha = self._lambda, self._alpha
        err = position_m - reference.position_m
        err_rate = velocity_mps - reference.velocity_mps
        s = sliding_surface(err, err_rate, lam)
        f_es, f_bound = self.model.estimate(position_m, velocity_mps, context)
        u_es = equivalent_control(f_es, reference.accel_mps2, err_rate, lam, alpha, s)
        k = switching_gain(f_bound, self._eta, self.beta, u_es, alpha, s)
        kind = self._kind
        k_d = 0.0
        phi_dot = 0.0
        if kind is _LAYER_SIGN:
            k_bar = k
            phi = 0.0
            switching = k * sign(s)
        elif kind is _LAYER_FIXED:
            assert self.phi is not None
            phi = self.phi
            k_bar = k
            switching = k * sat(s / phi)
        else:
            k_d = self.desired_gain(reference, context)
            if self.phi is None:
                self.phi = initial_boundary_layer(k_d, lam, alpha, self.beta_d)
            phi = self.phi
            phi_dot = boundary_layer_rate(phi, k_d, lam, alpha, self.beta_d)
            k_bar = modulated_gain(k, k_d, phi, lam, alpha, self.beta, self.beta_d)
            switching = k_bar * sat(s / phi)
            phi_next = phi + dt_s * phi_dot
            floor = self._phi_floor
            self.phi = floor if floor > phi_next else phi_next  # max(), without the call
        force = (u_es - switching) / self.b_es
        return force, LawDiagnostics(s, phi, phi_dot, k, k_bar, u_es, k_d, force)
