"""The hydraulic actuator: eq. 3's sign logic, eq. 2's signs, spool limits and end-stops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from plant_emulator.physics import hydraulics as hyd
from plant_emulator.physics.hydraulics import HydraulicParams

# Round numbers so that eq. 3 can be worked by hand: C_d w = 1e-3 m, P_s = 10 MPa,
# rho = 800 kg/m^3, so sqrt(8 MPa / rho) = 100 m/s and sqrt(18 MPa / rho) = 150 m/s.
HAND = HydraulicParams(
    discharge_coefficient=0.5,
    area_gradient_m=2e-3,
    fluid_density_kg_per_m3=800.0,
    supply_pressure_pa=10e6,
)
DEFAULT = HydraulicParams()


@pytest.mark.parametrize(
    ("x_v", "p_l", "expected_q"),
    [
        # x_v > 0, P_s - P_L > 0: supply feeds the load, Q = 1e-3 * 1e-3 * 100
        (+1e-3, +2e6, +1e-4),
        # x_v > 0, P_s - P_L < 0 (P_L beyond supply): the outer sgn reverses the flow
        (+1e-3, +18e6, -1e-4),
        # x_v < 0, P_s + P_L > 0: the load drains to tank, Q = 1e-3 * (-1e-3) * 100
        (-1e-3, -2e6, -1e-4),
        # x_v < 0, P_s + P_L < 0 (P_L beyond -supply): reversed again
        (-1e-3, -18e6, +1e-4),
        # against an assisting load the drop is P_s + |P_L|: sqrt(18e6 / 800) = 150
        (+1e-3, -8e6, +1.5e-4),
        (-1e-3, +8e6, -1.5e-4),
        # on the supply pressure exactly: no drop, no flow
        (+1e-3, +10e6, 0.0),
    ],
)
def test_orifice_flow_sign_logic_by_hand(x_v, p_l, expected_q):
    assert hyd.orifice_flow(x_v, p_l, HAND) == pytest.approx(expected_q, rel=1e-12, abs=1e-18)


@settings(deadline=None, max_examples=200)
@given(p_l=st.floats(-30e6, 30e6))
def test_no_flow_through_a_closed_spool(p_l):
    assert hyd.orifice_flow(0.0, p_l, DEFAULT) == 0.0


@settings(deadline=None, max_examples=200)
@given(x_v=st.floats(-0.01, 0.01).filter(lambda v: abs(v) > 1e-9),
       p_l=st.floats(-0.999 * 10.3425e6, 0.999 * 10.3425e6))  # fmt: skip
def test_within_supply_pressure_flow_follows_the_spool(x_v, p_l):
    q = hyd.orifice_flow(x_v, p_l, DEFAULT)
    assert math.copysign(1.0, q) == math.copysign(1.0, x_v)


def test_default_flow_gain_matches_domain_lumped_constant():
    """C_d w 4 beta_e / (V_t sqrt(rho)) = 1.545e9 (domain.md): the inferred w and V_t agree."""
    p = DEFAULT
    lumped = (p.discharge_coefficient * p.area_gradient_m * 4.0 * p.bulk_modulus_pa
              / (p.total_volume_m3 * math.sqrt(p.fluid_density_kg_per_m3)))  # fmt: skip
    assert lumped == pytest.approx(1.545e9, rel=0.01)
    assert 4.0 * p.bulk_modulus_pa / p.total_volume_m3 == pytest.approx(4.515e13, rel=0.01)
    assert p.leakage_coefficient_m5_per_ns * 4.0 * p.bulk_modulus_pa / p.total_volume_m3 == (
        pytest.approx(1.0, rel=0.01)
    )
    assert p.max_force_n == pytest.approx(3.46e3, rel=0.01)


def _rates(p_l, x_v, command, stroke_rate, params=DEFAULT, v_v=0.0):
    return hyd.derivatives(0.0, np.array([p_l, x_v, v_v]), (command, stroke_rate), params)


def test_pressure_rises_with_positive_spool_and_falls_with_negative():
    assert _rates(0.0, +1e-3, 0.0, 0.0)[hyd.H_P_L] > 0.0
    assert _rates(0.0, -1e-3, 0.0, 0.0)[hyd.H_P_L] < 0.0


def test_eq2_by_hand():
    p = DEFAULT
    k = 4.0 * p.bulk_modulus_pa / p.total_volume_m3
    # closed spool, seat extending at 0.1 m/s: the chamber grows, P_L falls by k A v
    rate = _rates(0.0, 0.0, 0.0, 0.1)[hyd.H_P_L]
    assert rate == pytest.approx(-k * p.piston_area_m2 * 0.1)
    # closed spool, no motion, P_L = 1 MPa: leakage alone, k C_tp P_L
    rate = _rates(1e6, 0.0, 0.0, 0.0)[hyd.H_P_L]
    assert rate == pytest.approx(-k * p.leakage_coefficient_m5_per_ns * 1e6)
    # open spool: eq. 3's flow in
    q = hyd.orifice_flow(2e-3, 3e6, p)
    rate = _rates(3e6, 2e-3, 0.0, 0.0)[hyd.H_P_L]
    assert rate == pytest.approx(k * (q - p.leakage_coefficient_m5_per_ns * 3e6))


def test_pressure_bound_stops_outward_rates_only():
    ps = DEFAULT.supply_pressure_pa
    # at +P_s, the seat pushed into the cylinder (stroke rate < 0) cannot raise P_L further
    assert _rates(ps, 0.0, 0.0, -1.0)[hyd.H_P_L] == 0.0
    assert _rates(-ps, 0.0, 0.0, +1.0)[hyd.H_P_L] == 0.0
    # but it may come back down
    assert _rates(ps, 0.0, 0.0, +0.1)[hyd.H_P_L] < 0.0
    # the projection clamps the state
    p_l, _, _ = hyd.project_core(1.5 * ps, 0.0, 0.0, DEFAULT.packed(), False)
    assert p_l == ps
    p_l, _, _ = hyd.project_core(5e6, 0.0, 0.0, DEFAULT.packed(), True)
    assert p_l == 0.0  # bypassed: no pressure


def test_first_order_spool_rate_and_saturation():
    p = DEFAULT
    tau, limit = p.spool_time_constant_s, p.spool_limit_m
    assert _rates(0.0, 0.0, 2e-3, 0.0)[hyd.H_X_V] == pytest.approx(2e-3 / tau)
    # a command beyond the stroke means full opening: the rate aims at the limit, not beyond
    assert _rates(0.0, 0.0, 1.0, 0.0)[hyd.H_X_V] == pytest.approx(limit / tau)
    # at the limit, no further outward motion; inward is free
    assert _rates(0.0, limit, 1.0, 0.0)[hyd.H_X_V] == 0.0
    assert _rates(0.0, limit, 0.0, 0.0)[hyd.H_X_V] == pytest.approx(-limit / tau)


def test_second_order_spool_stops_at_its_limit():
    p = HydraulicParams(spool_model="second_order", spool_damping_ratio=0.2,
                        spool_natural_frequency_rad_per_s=500.0)  # fmt: skip
    limit = p.spool_limit_m
    # pushed outward at the limit: no outward motion, no outward acceleration
    dx, dv = _rates(0.0, limit, 1.0, 0.0, p, v_v=0.5)[[hyd.H_X_V, hyd.H_V_V]]
    assert dx == 0.0 and dv <= 0.0
    dx, dv = _rates(0.0, limit, 1.0, 0.0, p, v_v=0.0)[[hyd.H_X_V, hyd.H_V_V]]
    assert dx == 0.0 and dv == 0.0
    _, x_v, v_v = hyd.project_core(0.0, 1.2 * limit, 0.3, p.packed(), False)
    assert x_v == limit and v_v == 0.0  # clamped and stopped, not bounced
    _, x_v, v_v = hyd.project_core(0.0, -1.2 * limit, -0.3, p.packed(), False)
    assert x_v == -limit and v_v == 0.0


def test_endstop_force_by_hand():
    p = DEFAULT
    k, c, lim = p.endstop_stiffness_n_per_m, p.endstop_damping_ns_per_m, p.stroke_limit_m
    assert hyd.endstop_force(0.05, 1.0, p) == 0.0
    assert hyd.endstop_force(lim + 1e-3, 0.0, p) == pytest.approx(-k * 1e-3)
    assert hyd.endstop_force(lim + 1e-3, 0.1, p) == pytest.approx(-(k * 1e-3 + c * 0.1))
    assert hyd.endstop_force(-lim - 1e-3, -0.1, p) == pytest.approx(k * 1e-3 + c * 0.1)
    assert not hyd.is_endstop_engaged(0.0, p)
    assert hyd.is_endstop_engaged(lim + 1e-6, p)
    assert hyd.is_endstop_engaged(-lim - 1e-6, p)


@settings(deadline=None, max_examples=200)
@given(stroke=st.floats(-0.2, 0.2), stroke_rate=st.floats(-5.0, 5.0))
def test_endstop_only_ever_pushes_back_towards_the_middle(stroke, stroke_rate):
    f = hyd.endstop_force(stroke, stroke_rate, DEFAULT)
    assert f * stroke <= 0.0
    if abs(stroke) <= DEFAULT.stroke_limit_m:
        assert f == 0.0


def test_oil_energy_by_hand():
    p = DEFAULT
    assert hyd.oil_energy_j(2e6, p) == pytest.approx(1.24e-4 * 4e12 / (8 * 1.4e9))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"piston_area_m2": 0.0}, "piston_area_m2"),
        ({"supply_pressure_pa": -1.0}, "supply_pressure_pa"),
        ({"spool_model": "third_order"}, "spool_model"),
        ({"leakage_coefficient_m5_per_ns": -1e-14}, "leakage_coefficient_m5_per_ns"),
        ({"spool_time_constant_s": float("nan")}, "spool_time_constant_s"),
        ({"stroke_limit_m": float("inf")}, "stroke_limit_m"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        HydraulicParams(**kwargs)
