"""The control laws of eq. 8-24: hand-worked values and the guarantees they are built for."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.core.smc import (
    BoundaryLayer,
    LawDiagnostics,
    LayerKind,
    LinearSpringModel,
    MassBounds,
    ModelEstimate,
    Reference,
    SlidingGains,
    SlidingModeLaw,
    boundary_layer_rate,
    equivalent_control,
    initial_boundary_layer,
    layer_slope,
    modulated_gain,
    sat,
    sign,
    sliding_surface,
    switching_gain,
)

# --- hand-worked values -------------------------------------------------------------------


def test_gain_bounds_match_section_7() -> None:
    m = MassBounds(50.0, 100.0)
    # b_min = 1/100, b_max = 1/50: b_es = sqrt(1/5000) = 0.014142, beta = sqrt(2) = 1.4142
    assert m.b_es == pytest.approx(0.0141421356, rel=1e-8)
    assert m.beta == pytest.approx(1.41421356, rel=1e-8)
    assert m.mass_es_kg == pytest.approx(70.7106781, rel=1e-8)


def test_sliding_surface_eq8() -> None:
    # x_err = 0.1 - 0.0 = 0.1 m, x_err' = 1 - 0.157 = 0.843 m/s, lambda 20: s = 0.843 + 2 = 2.843
    assert sliding_surface(0.1, 0.843, 20.0) == pytest.approx(2.843)


def test_equivalent_control_eq10_and_section5() -> None:
    # U_es = -f_es + x_d'' - lambda x_err' - alpha s = -(-1.5) + 0.2 - 20*0.1 - 3*0.5 = -1.8
    assert equivalent_control(-1.5, 0.2, 0.1, 20.0, 3.0, 0.5) == pytest.approx(-1.8)
    assert equivalent_control(-1.5, 0.2, 0.1, 20.0) == pytest.approx(-0.3)


def test_switching_gain_eq12_eq13() -> None:
    b = math.sqrt(2.0)
    # eq. 12: beta (F + eta) + (beta - 1)|U_es| = 1.41421*(0.5+0.1) + 0.41421*2 = 1.67695
    assert switching_gain(0.5, 0.1, b, -2.0) == pytest.approx(b * 0.6 + (b - 1) * 2.0)
    assert switching_gain(0.5, 0.1, b, -2.0) == pytest.approx(1.676955, rel=1e-6)
    # eq. 13 adds (beta - 2) alpha |s| = -0.585786 * 4 * 0.25 = -0.585786
    assert switching_gain(0.5, 0.1, b, -2.0, 4.0, -0.25) == pytest.approx(1.676955 - 0.585786,
                                                                         rel=1e-5)


def test_boundary_layer_branches_eq21_eq22() -> None:
    lam, alpha, bd = 20.0, 1.0, math.sqrt(2.0)
    slope = lam / 2.0 - alpha  # 9
    # eq. 21 branch (k_d = 2 > phi*slope = 0.9): phi' = 2*2 - (20 - 1*2)*0.1 = 4 - 1.8 = 2.2
    assert boundary_layer_rate(0.1, 2.0, lam, alpha, bd) == pytest.approx(2.2)
    # eq. 22 branch (k_d = 0.5 < phi*slope = 0.9): phi' = 0.5/2 - (0.1/2)*9 = 0.25 - 0.45 = -0.2
    assert boundary_layer_rate(0.1, 0.5, lam, alpha, bd) == pytest.approx(-0.2)
    # on the switching line both give 0
    assert boundary_layer_rate(0.1, 0.1 * slope, lam, alpha, bd) == pytest.approx(0.0, abs=1e-12)
    assert initial_boundary_layer(0.9, lam, alpha, bd) == pytest.approx(0.1)


def test_modulated_gain_eq23_eq24() -> None:
    lam, alpha, b, bd = 20.0, 1.0, 2.0, math.sqrt(2.0)
    # bracket = k_d - phi*slope; slope = 9
    # eq. 23 (bracket 2 - 0.9 = 1.1 > 0): k_bar = 3 - (2/4)*1.1 = 2.45
    assert modulated_gain(3.0, 2.0, 0.1, lam, alpha, b, bd) == pytest.approx(2.45)
    # eq. 24 (bracket 0.5 - 0.9 = -0.4 < 0): k_bar = 3 - (4/2)*(-0.4) = 3.8
    assert modulated_gain(3.0, 0.5, 0.1, lam, alpha, b, bd) == pytest.approx(3.8)
    # and they equal eq. 15/16 with phi' from eq. 21/22
    phi_dot = boundary_layer_rate(0.1, 2.0, lam, alpha, bd)
    assert modulated_gain(3.0, 2.0, 0.1, lam, alpha, b, bd) == pytest.approx(3.0 - phi_dot / b**2)
    phi_dot = boundary_layer_rate(0.1, 0.5, lam, alpha, bd)
    assert modulated_gain(3.0, 0.5, 0.1, lam, alpha, b, bd) == pytest.approx(3.0 - phi_dot * b**2)


def test_linear_spring_model_f_bound_by_hand() -> None:
    model = LinearSpringModel()  # 50-100 kg, k 100 N/m, |x_s| <= 0.3, x_ses = 0.3 (paper rule)
    assert model.sprung_position_estimate_m == pytest.approx(0.3)
    est = model.estimate(0.1, 0.0, None)
    m_es = math.sqrt(5000.0)
    f_es = -(100.0 / m_es) * (0.1 - 0.3)
    assert est.f_es == pytest.approx(f_es)
    # worst corner: m = 50 kg, x_s = -0.3: f = -(100/50)(0.1 + 0.3) = -0.8
    assert est.f_bound == pytest.approx(abs(f_es + 0.8))
    assert LinearSpringModel(sprung_estimate_rule="midpoint").sprung_position_estimate_m == 0.0


def test_smc_law_command_by_hand() -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 0.0))
    ref = Reference(0.0, 0.0, 0.0)
    force, d = law.step(0.01, 0.0, ref, 1e-3)
    est = LinearSpringModel().estimate(0.01, 0.0, None)
    u_es = -est.f_es
    k = math.sqrt(2) * (est.f_bound + 0.1) + (math.sqrt(2) - 1) * abs(u_es)
    assert d.s == pytest.approx(0.2)
    assert force == pytest.approx((u_es - k) / MassBounds().b_es)


def test_sat() -> None:
    assert [sat(v) for v in (-3.0, -0.5, 0.0, 0.7, 2.0)] == [-1.0, -0.5, 0.0, 0.7, 1.0]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_min_kg": 120.0, "mass_max_kg": 100.0}, "mass_min_kg"),
        ({"mass_min_kg": -1.0}, "mass_min_kg"),
        ({"mass_max_kg": float("nan")}, "mass_max_kg"),
    ],
)
def test_mass_bounds_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        MassBounds(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"lambda_per_s": 0.0}, "lambda_per_s"), ({"eta_mps2": -0.1}, "eta_mps2"),
     ({"alpha_per_s": -1.0}, "alpha_per_s")],
)
def test_gain_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SlidingGains(**kwargs)


def test_layer_validation() -> None:
    with pytest.raises(ConfigError, match="phi_initial"):
        BoundaryLayer(kind=LayerKind.FIXED, phi_initial=0.0)
    with pytest.raises(ConfigError, match="phi_initial"):
        BoundaryLayer(kind=LayerKind.FIXED)
    with pytest.raises(ConfigError, match="alpha_per_s"):
        SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 10.0),
                       BoundaryLayer(kind=LayerKind.TIME_VARYING))


# --- the guarantees, as properties ---------------------------------------------------------

masses = st.floats(50.0, 100.0)
base = st.floats(-0.3, 0.3)
pos = st.floats(-0.5, 0.5)
vel = st.floats(-3.0, 3.0)
acc = st.floats(-2.0, 2.0)


def _s_dot(law: SlidingModeLaw, force: float, m: float, xs: float, x: float, v: float,
           ref: Reference) -> float:
    """s' on the TRUE plant x'' = -(k/m)(x - x_s) + U/m (section 8)."""
    k = law.model.spring_n_per_m  # type: ignore[attr-defined]
    accel = -(k / m) * (x - xs) + force / m
    return (accel - ref.accel_mps2) + law.gains.lambda_per_s * (v - ref.velocity_mps)


@settings(max_examples=400, deadline=None)
@given(m=masses, xs=base, x=pos, v=vel, xd=pos, vd=vel, ad=acc, alpha=st.floats(0.0, 9.0))
def test_smc_guarantees_sliding_condition_eq11(m, xs, x, v, xd, vd, ad, alpha) -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, alpha))
    ref = Reference(xd, vd, ad)
    force, d = law.step(x, v, ref, 1e-3)
    s_dot = _s_dot(law, force, m, xs, x, v, ref)
    assert d.s * s_dot <= -0.1 * abs(d.s) + 1e-9 * (1 + abs(d.s) * abs(s_dot))


@settings(max_examples=400, deadline=None)
@given(m=masses, xs=base, x=pos, v=vel, xd=pos, vd=vel, ad=acc, phi=st.floats(1e-3, 1.0),
       alpha=st.floats(0.0, 9.0))
def test_layer_law_guarantees_attraction_eq14(m, xs, x, v, xd, vd, ad, phi, alpha) -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, alpha),
                         BoundaryLayer(kind=LayerKind.TIME_VARYING, phi_initial=phi))
    ref = Reference(xd, vd, ad)
    force, d = law.step(x, v, ref, 1e-3)
    if abs(d.s) < d.phi:
        return  # eq. 14 speaks of |s| >= phi only
    s_dot = _s_dot(law, force, m, xs, x, v, ref)
    assert d.s * s_dot <= (d.phi_dot - 0.1) * abs(d.s) + 1e-9 * (1 + abs(d.s) * abs(s_dot))


def test_property_would_catch_a_gain_too_small() -> None:
    """The eq. 11 check is not vacuous: with beta forced to 1 (no mass margin) it fails."""
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 0.0))
    law.beta = 1.0  # pretend the mass were known exactly (it is not)
    ref = Reference(0.0, 0.0, 0.0)
    x, v, m, xs = 0.0, 2.0, 100.0, -0.3  # heavy driver, large s
    force, d = law.step(x, v, ref, 1e-3)
    assert d.s * _s_dot(law, force, m, xs, x, v, ref) > -0.1 * abs(d.s)



# --- the law's step: every layer, its state and its diagnostics -------------------------------

B = math.sqrt(2.0)  # beta for 50-100 kg
B_ES = MassBounds().b_es
GAINS = SlidingGains(20.0, 0.1, 0.0)


class RecordingModel:
    """A seat model whose f_es depends on the velocity and the context it is handed, and that
    records every call: the law must hand it the state (or the desired state) and the context."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float, object]] = []

    def estimate(self, position_m: float, velocity_mps: float, context: object) -> ModelEstimate:
        self.calls.append((position_m, velocity_mps, context))
        assert isinstance(context, float)
        return ModelEstimate(-3.0 * position_m - 2.0 * velocity_mps + context, 0.5 + context)


def test_sign_layer_step_by_hand_with_a_moving_reference() -> None:
    """x_err = x - x_d with x_d != 0; U = (U_es - k sgn s)/b_es; no layer state."""
    model = RecordingModel()
    law = SlidingModeLaw(model, MassBounds(), SlidingGains(20.0, 0.1, 2.0))
    ref = Reference(0.02, 0.1, 0.5)
    force, d = law.step(0.01, -0.05, ref, 1e-3, 0.25)
    err, err_rate = 0.01 - 0.02, -0.05 - 0.1
    s = err_rate + 20.0 * err
    f_es, f_bound = -3.0 * 0.01 - 2.0 * -0.05 + 0.25, 0.5 + 0.25
    u_es = -f_es + 0.5 - 20.0 * err_rate - 2.0 * s
    k = B * (f_bound + 0.1) + (B - 1) * abs(u_es) + (B - 2) * 2.0 * abs(s)
    assert model.calls == [(0.01, -0.05, 0.25)]
    assert tuple(d) == pytest.approx(
        tuple(LawDiagnostics(s, 0.0, 0.0, k, k, u_es, 0.0, (u_es + k) / B_ES)))
    assert force == d.force_n and s < 0.0


@pytest.mark.parametrize(("position", "share"), [(0.01, 0.4), (0.05, 1.0), (-0.05, -1.0)])
def test_fixed_layer_step_by_hand(position: float, share: float) -> None:
    """k sat(s/phi) with phi = phi_initial, constant: s = 20 x at rest, phi 0.5."""
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), GAINS,
                         BoundaryLayer(kind=LayerKind.FIXED, phi_initial=0.5))
    for _ in range(3):  # the layer does not move
        force, d = law.step(position, 0.0, Reference(0.0, 0.0, 0.0), 1e-3)
    assert d.s == pytest.approx(20.0 * position) and sat(d.s / 0.5) == pytest.approx(share)
    est = LinearSpringModel().estimate(position, 0.0, None)
    k = B * (est.f_bound + 0.1) + (B - 1) * abs(est.f_es)
    assert (d.phi, d.phi_dot, d.k_desired) == (0.5, 0.0, 0.0) and law.phi == 0.5
    assert d.k == pytest.approx(k) and d.k_bar == d.k
    assert force == pytest.approx((-est.f_es - k * share) / B_ES)


def test_time_varying_layer_starts_at_eq20_and_integrates_eq21_22() -> None:
    """phi(0) from eq. 20 at x_d(0) (phi' = 0 there), then explicit Euler of eq. 21/22 with the
    command of step n formed from phi_n, and k_bar from eq. 23/24."""
    model = RecordingModel()
    law = SlidingModeLaw(model, MassBounds(), GAINS, BoundaryLayer(kind=LayerKind.TIME_VARYING))
    ref0, ref1 = Reference(0.0, 0.0, 0.0), Reference(0.01, 0.2, 3.0)
    _, d0 = law.step(0.003, 0.01, ref0, 1e-3, 0.1)
    assert model.calls[1] == (0.0, 0.0, 0.1)  # k(x_d) is evaluated at the desired state
    est_d = ModelEstimate(0.1, 0.6)  # RecordingModel at x_d = 0, x_d' = 0, context 0.1
    k_d0 = B * (est_d.f_bound + 0.1) + (B - 1) * abs(-est_d.f_es + 0.0)
    phi0 = k_d0 / layer_slope(20.0, 0.0, B)
    assert d0.k_desired == pytest.approx(k_d0) and d0.phi == pytest.approx(phi0)
    assert d0.phi_dot == pytest.approx(0.0, abs=1e-12) and law.phi == pytest.approx(phi0)
    force, d1 = law.step(0.003, 0.01, ref1, 1e-3, 0.1)
    assert model.calls[-1] == (0.01, 0.2, 0.1)
    f_d = -3.0 * 0.01 - 2.0 * 0.2 + 0.1
    k_d1 = B * (0.6 + 0.1) + (B - 1) * abs(-f_d + 3.0)
    phi_dot = boundary_layer_rate(phi0, k_d1, 20.0, 0.0, B)
    assert d1.k_desired == pytest.approx(k_d1) and d1.phi == pytest.approx(phi0)
    assert d1.phi_dot == pytest.approx(phi_dot) and phi_dot > 0.0
    assert law.phi == pytest.approx(phi0 + 1e-3 * phi_dot)
    k_bar = modulated_gain(d1.k, k_d1, phi0, 20.0, 0.0, B, B)
    assert d1.k_bar == pytest.approx(k_bar) and d1.k_bar != pytest.approx(d1.k)
    assert force == pytest.approx((d1.u_es - k_bar * sat(d1.s / phi0)) / B_ES)


def test_time_varying_layer_uses_the_given_initial_phi_and_its_floor() -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), GAINS,
                         BoundaryLayer(kind=LayerKind.TIME_VARYING, phi_initial=1.0,
                                       phi_floor=0.5))
    _, d = law.step(0.0, 0.0, Reference(0.0, 0.0, 0.0), 1e-2)
    assert d.phi == 1.0 and d.phi_dot < 0.0
    for _ in range(300):  # eq. 22 shrinks the layer towards k(x_d)/slope = 0.17; the floor holds
        law.step(0.0, 0.0, Reference(0.0, 0.0, 0.0), 1e-2)
    assert law.phi == 0.5


def test_reset_returns_to_the_initial_layer() -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), GAINS,
                         BoundaryLayer(kind=LayerKind.TIME_VARYING, phi_initial=0.1))
    for _ in range(50):
        law.step(0.02, 0.3, Reference(0.0, 0.0, 0.0), 1e-3)
    assert law.phi != pytest.approx(0.1)
    law.reset()
    assert law.phi == 0.1
    law.reset(phi_initial=0.3)
    assert law.phi == 0.3
    free = SlidingModeLaw(LinearSpringModel(), MassBounds(), GAINS,
                          BoundaryLayer(kind=LayerKind.TIME_VARYING))
    _, first = free.step(0.0, 0.0, Reference(0.0, 0.0, 0.0), 1e-3)
    free.step(0.02, 0.3, Reference(0.01, 0.0, 0.0), 1e-3)
    free.reset()
    assert free.phi is None
    _, again = free.step(0.0, 0.0, Reference(0.0, 0.0, 0.0), 1e-3)
    assert again.phi == first.phi  # eq. 20 again


def test_an_explicit_beta_d_is_used_for_the_layer() -> None:
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), GAINS,
                         BoundaryLayer(kind=LayerKind.TIME_VARYING, beta_d=2.0))
    assert law.beta_d == 2.0 and law.beta == pytest.approx(B)
    _, d = law.step(0.0, 0.0, Reference(0.0, 0.0, 0.0), 1e-3)
    est = LinearSpringModel().estimate(0.0, 0.0, None)
    k_d = 2.0 * (est.f_bound + 0.1) + 1.0 * abs(est.f_es)
    assert d.k_desired == pytest.approx(k_d) and d.phi == pytest.approx(k_d / (20.0 / 4.0))


# --- the functions' own edges ------------------------------------------------------------------


def test_sat_and_sign_at_their_edges() -> None:
    assert [sat(v) for v in (-1.5, -1.0, 1.0, 1.5)] == [-1.0, -1.0, 1.0, 1.0]
    assert [sign(v) for v in (-2.0, -1e-300, 0.0, 1e-300, 0.5)] == [-1.0, -1.0, 0.0, 1.0, 1.0]


def test_defaults_of_the_optional_terms_are_the_desired_state() -> None:
    """alpha and s default to 0 separately: giving one of them alone adds no alpha s term."""
    assert equivalent_control(-1.5, 0.2, 0.1, 20.0, alpha_per_s=3.0) == pytest.approx(-0.3)
    assert equivalent_control(-1.5, 0.2, 0.1, 20.0, s=0.5) == pytest.approx(-0.3)
    base = switching_gain(0.5, 0.1, B, -2.0)
    assert switching_gain(0.5, 0.1, B, -2.0, alpha_per_s=4.0) == pytest.approx(base)
    assert switching_gain(0.5, 0.1, B, -2.0, s=0.25) == pytest.approx(base)


def test_modulated_gain_just_inside_eq23() -> None:
    """A bracket of 0.5 (between 0 and 1) is eq. 23's side: k - (beta_d/beta)^2 bracket."""
    lam, alpha, b, bd = 20.0, 1.0, 2.0, math.sqrt(2.0)
    assert modulated_gain(3.0, 1.4, 0.1, lam, alpha, b, bd) == pytest.approx(3.0 - 0.5 * 0.5)


def test_linear_spring_model_bound_below_one_and_asymmetric_bounds() -> None:
    """F is the largest |f_es - f| over the four corners, whatever its size, and the corners
    are the base's own bounds (x - x_s,min and x - x_s,max, not their mirror)."""
    model = LinearSpringModel(spring_n_per_m=10.0, sprung_position_min_m=-0.1,
                              sprung_position_max_m=0.3, sprung_estimate_rule="midpoint")
    est = model.estimate(0.05, 0.0, None)
    f_es = -(10.0 / math.sqrt(5000.0)) * (0.05 - 0.1)
    corners = [abs(f_es + (10.0 / m) * (0.05 - xs)) for m in (50.0, 100.0) for xs in (-0.1, 0.3)]
    assert est.f_es == pytest.approx(f_es) and est.f_bound == pytest.approx(max(corners))
    assert est.f_bound < 1.0


# --- parameters: every rule, its boundary and its message --------------------------------------


@pytest.mark.parametrize(("build", "message"), [
    (lambda: MassBounds(mass_min_kg=-1.0), "mass_min_kg: must be a finite number > 0, got -1.0"),
    (lambda: MassBounds(mass_max_kg=math.nan), "mass_max_kg: must be a finite number > 0, got nan"),
    (lambda: MassBounds(120.0, 100.0), "mass_min_kg: must be <= mass_max_kg (100.0), got 120.0"),
    (lambda: SlidingGains(lambda_per_s=0.0), "lambda_per_s: must be a finite number > 0, got 0.0"),
    (lambda: SlidingGains(eta_mps2=-0.1), "eta_mps2: must be a finite number > 0, got -0.1"),
    (lambda: SlidingGains(alpha_per_s=math.inf), "alpha_per_s: must be a finite number, got inf"),
    (lambda: SlidingGains(alpha_per_s=-1.0), "alpha_per_s: must be >= 0, got -1.0"),
    (lambda: BoundaryLayer(phi_initial=0.0), "phi_initial: must be a finite number > 0, got 0.0"),
    (lambda: BoundaryLayer(kind=LayerKind.FIXED),
     "phi_initial: must be given for a fixed layer, got None"),
    (lambda: BoundaryLayer(beta_d=math.nan), "beta_d: must be a finite number, got nan"),
    (lambda: BoundaryLayer(beta_d=0.9), "beta_d: must be >= 1, got 0.9"),
    (lambda: BoundaryLayer(phi_floor=0.0), "phi_floor: must be a finite number > 0, got 0.0"),
    (lambda: LinearSpringModel(spring_n_per_m=0.0),
     "spring_n_per_m: must be a finite number > 0, got 0.0"),
    (lambda: LinearSpringModel(sprung_position_min_m=-math.inf),
     "sprung_position_min_m: must be a finite number, got -inf"),
    (lambda: LinearSpringModel(sprung_position_max_m=math.nan),
     "sprung_position_max_m: must be a finite number, got nan"),
    (lambda: LinearSpringModel(sprung_position_min_m=0.5),
     "sprung_position_min_m: must be <= sprung_position_max_m (0.3), got 0.5"),
    (lambda: LinearSpringModel(sprung_estimate_rule="mean"),
     "sprung_estimate_rule: must be 'paper' or 'midpoint', got 'mean'"),
    (lambda: SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 5.0),
                            BoundaryLayer(kind=LayerKind.TIME_VARYING, beta_d=2.0)),
     "alpha_per_s: must be < lambda/beta_d^2 = 5 for a time-varying layer (eq. 20), got 5.0"),
])
def test_params_are_refused_with_field_rule_and_value(build, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError) as err:
        build()
    assert str(err.value) == message


def test_params_at_their_boundary_are_accepted() -> None:
    assert MassBounds(75.0, 75.0).beta == 1.0
    assert SlidingGains(alpha_per_s=0.0).alpha_per_s == 0.0
    assert BoundaryLayer(beta_d=1.0).beta_d == 1.0
    assert LinearSpringModel(sprung_position_min_m=0.1, sprung_position_max_m=0.1
                             ).sprung_position_estimate_m == pytest.approx(0.1)
    law = SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 4.99),
                         BoundaryLayer(kind=LayerKind.TIME_VARYING, beta_d=2.0))
    assert law.beta_d == 2.0
    # the slope only matters for the time-varying layer
    assert SlidingModeLaw(LinearSpringModel(), MassBounds(), SlidingGains(20.0, 0.1, 50.0),
                          BoundaryLayer(kind=LayerKind.FIXED, phi_initial=0.1)).phi == 0.1
