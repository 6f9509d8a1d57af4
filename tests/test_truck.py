"""The 5-DOF truck: the appendix's force law, deflections and eq. 26-30, by hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from plant_emulator.physics import truck
from plant_emulator.physics.truck import (
    OMEGA_S,
    OMEGA_U,
    THETA_S,
    THETA_U,
    V_H,
    V_S,
    V_U,
    X_H,
    X_S,
    X_U,
    TruckParams,
    nonlinear_force,
)

P = TruckParams()
ZERO_ROAD = (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("k", "c", "d", "d_dot", "expected"),
    [
        # k (d + d^3) + c (1 + d'^2) d', worked by hand
        (2.0, 3.0, 0.5, 2.0, 2.0 * (0.5 + 0.125) + 3.0 * (1.0 + 4.0) * 2.0),  # 31.25
        (2.0, 3.0, -0.5, -2.0, -31.25),
        (1000.0, 400.0, 0.1, 0.0, 1000.0 * 0.101),  # 101 N: the cubic adds 1 % at 0.1 m
        (1000.0, 400.0, 0.0, 0.1, 400.0 * 1.01 * 0.1),  # 40.4 N
        (200e3, 50e3, 0.0, 0.0, 0.0),
        (1.0, 1.0, 1.0, -1.0, 2.0 - 2.0),  # spring and damper cancel
    ],
)
def test_nonlinear_force_hand_values(k, c, d, d_dot, expected):
    assert nonlinear_force(k, c, d, d_dot) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@settings(deadline=None, max_examples=200)
@given(
    d=st.floats(-0.5, 0.5),
    d_dot=st.floats(-5.0, 5.0),
)
def test_nonlinear_force_is_odd_and_restoring(d, d_dot):
    f = nonlinear_force(P.tyre_stiffness_n_per_m, P.tyre_damping_ns_per_m, d, d_dot)
    f_mirror = nonlinear_force(P.tyre_stiffness_n_per_m, P.tyre_damping_ns_per_m, -d, -d_dot)
    assert f == pytest.approx(-f_mirror, rel=1e-12, abs=1e-9)
    # the damper part always dissipates: F_damper * d' >= 0
    damper = nonlinear_force(0.0, P.tyre_damping_ns_per_m, d, d_dot)
    assert damper * d_dot >= 0.0


def test_deflections_match_the_appendix_by_hand():
    x = np.zeros(10)
    x[X_S], x[THETA_S], x[X_U], x[THETA_U], x[X_H] = 0.10, 0.05, 0.02, 0.01, 0.30
    road = (0.004, 0.0, -0.003, 0.0)
    d = truck.deflections(x, road, P)
    s_i, a1, t_i, a_i = 0.9, 0.8, 0.75, 0.3
    ds, du = math.sin(0.05), math.sin(0.01)
    assert d.d_s1 == pytest.approx((0.10 - 0.02) + s_i * (ds - du))
    assert d.d_s2 == pytest.approx((0.10 - 0.02) - s_i * (ds - du))
    assert d.d_h == pytest.approx((0.30 - 0.10) - a1 * ds)
    assert d.d_t1 == pytest.approx(0.02 + (t_i + a_i) * du - 0.004)
    assert d.d_t2 == pytest.approx(0.02 + t_i * du - 0.004)
    assert d.d_t3 == pytest.approx(0.02 - t_i * du + 0.003)
    assert d.d_t4 == pytest.approx(0.02 - (t_i + a_i) * du + 0.003)


def test_deflection_rates_are_the_time_derivatives():
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 0.05, 10)
    road = (0.01, 0.3, -0.02, -0.2)
    h = 1e-7
    moved = x.copy()
    for pos, vel in ((X_S, V_S), (THETA_S, OMEGA_S), (X_U, V_U), (THETA_U, OMEGA_U), (X_H, V_H)):
        moved[pos] += h * x[vel]
    road_moved = (road[0] + h * road[1], road[1], road[2] + h * road[3], road[3])
    d0 = truck.deflections(x, road, P)
    d1 = truck.deflections(moved, road_moved, P)
    for name in ("d_s1", "d_s2", "d_h", "d_t1", "d_t2", "d_t3", "d_t4"):
        numeric = (getattr(d1, name) - getattr(d0, name)) / h
        assert numeric == pytest.approx(getattr(d0, name + "_rate"), rel=1e-5, abs=1e-7)


def test_static_equilibrium_is_a_fixed_point():
    dx = truck.derivatives(0.0, np.zeros(10), (0.0, *ZERO_ROAD), P)
    assert np.all(dx == 0.0)


@settings(deadline=None, max_examples=100)
@given(
    shift=st.floats(-0.2, 0.2),
    rate=st.floats(-2.0, 2.0),
)
def test_a_common_vertical_motion_deflects_nothing(shift, rate):
    """Sprung mass, axle, seat and both roads moving together: no deflection, no force."""
    x = np.zeros(10)
    x[X_S] = x[X_U] = x[X_H] = shift
    x[V_S] = x[V_U] = x[V_H] = rate
    dx = truck.derivatives(0.0, x, (0.0, shift, rate, shift, rate), P)
    accelerations = dx[[V_S, OMEGA_S, V_U, OMEGA_U, V_H]]
    assert np.allclose(accelerations, 0.0, atol=1e-9)


def test_actuator_force_acts_on_seat_and_reacts_on_the_sprung_mass():
    force = 1000.0
    dx = truck.derivatives(0.0, np.zeros(10), (force, *ZERO_ROAD), P)
    assert dx[V_H] == pytest.approx(force / 75.0)  # eq. 1 / 30
    assert dx[V_S] == pytest.approx(-force / 3300.0)  # eq. 28
    assert dx[OMEGA_S] == pytest.approx(-0.8 * force / 3000.0)  # eq. 29
    assert dx[V_U] == 0.0 and dx[OMEGA_U] == 0.0


def test_seat_spring_pulls_seat_down_and_sprung_mass_up():
    x = np.zeros(10)
    x[X_H] = 0.05  # seat above its mount: d_h = 0.05
    dx = truck.derivatives(0.0, x, (0.0, *ZERO_ROAD), P)
    f_h = 1e3 * (0.05 + 0.05**3)
    assert dx[V_H] == pytest.approx(-f_h / 75.0)  # eq. 30
    assert dx[V_S] == pytest.approx(f_h / 3300.0)  # eq. 28
    assert dx[OMEGA_S] == pytest.approx(0.8 * f_h / 3000.0)  # eq. 29


def test_roll_is_restored_and_a_raised_track_1_lifts_and_rolls_the_axle():
    x = np.zeros(10)
    x[THETA_S] = 0.02
    dx = truck.derivatives(0.0, x, (0.0, *ZERO_ROAD), P)
    assert dx[OMEGA_S] < 0.0  # suspension side 1 extended pulls side 1 back down
    assert dx[OMEGA_U] > 0.0  # and the axle along with it (eq. 27, S_i (F_s1 - F_s2))

    dx = truck.derivatives(0.0, np.zeros(10), (0.0, 0.01, 0.0, 0.0, 0.0), P)
    assert dx[V_U] > 0.0  # tyres 1, 2 compressed push the axle up (eq. 26)
    assert dx[OMEGA_U] > 0.0  # on side 1 (+ lever arm): roll positive (eq. 27)
    expected = 2 * 1200e3 * (0.01 + 0.01**3) / 1000.0
    assert dx[V_U] == pytest.approx(expected)


def test_seat_mount_acceleration_includes_the_roll_terms():
    tp = P.packed()
    a = truck.seat_mount_acceleration_core(1.0, 0.1, 2.0, 3.0, tp)
    assert a == pytest.approx(1.0 + 0.8 * (3.0 * math.cos(0.1) - 4.0 * math.sin(0.1)))


@pytest.mark.parametrize("name", ["seat_mass_kg", "tyre_damping_ns_per_m", "inner_tyre_offset_m"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_parameters_name_the_field(name, bad):
    with pytest.raises(ConfigError, match=name):
        TruckParams(**{name: bad})
