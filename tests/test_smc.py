"""The control laws of eq. 8-24: hand-worked values and the guarantees they are built for."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.core.smc import (
    BoundaryLayer,
    LayerKind,
    LinearSpringModel,
    MassBounds,
    Reference,
    SlidingGains,
    SlidingModeLaw,
    boundary_layer_rate,
    equivalent_control,
    initial_boundary_layer,
    modulated_gain,
    sat,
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
