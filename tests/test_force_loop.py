"""The hydraulic force loop: eq. 2-3 inverted, limits, no wind-up, bad input."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.core.force_loop import ForceLoop, ForceLoopParams, ValveModel
from plant_emulator.physics.hydraulics import HydraulicParams, orifice_flow

VALVE = ValveModel()
PLANT = HydraulicParams()
NO_LAG = ForceLoopParams(spool_lag_gain=1.0, integral_per_s=0.0, prediction_s=0.0)


@settings(max_examples=200, deadline=None)
@given(force=st.floats(-2500.0, 2500.0), pressure=st.floats(-7e6, 7e6),
       stroke_rate=st.floats(-0.3, 0.3))
def test_spool_command_delivers_the_flow_eq2_asks_for(force, pressure, stroke_rate) -> None:
    """The plant's own eq. 3 at the commanded spool gives the flow the loop computed from eq. 2
    (wherever the command is not saturated): the inversion is exact."""
    loop = ForceLoop(VALVE, NO_LAG)
    spool, d = loop.step(force, pressure, 0.0, stroke_rate, 1e-3)
    if d.is_saturated:
        assert abs(spool) == pytest.approx(loop.spool_limit_m)
        return
    assert orifice_flow(spool, pressure, PLANT) == pytest.approx(d.flow_desired_m3ps,
                                                                 rel=1e-9, abs=1e-15)


def test_flow_by_hand_from_eq2() -> None:
    """Q = (V_t/4 beta_e) w_p (P_d - P_L) + C_tp P_L + A d_h' at P_L = 0, no integral."""
    loop = ForceLoop(VALVE, NO_LAG)
    _, d = loop.step(335.0, 0.0, 0.0, 0.1, 1e-3)  # P_d = 335 N / 3.35e-4 m^2 = 1 MPa
    w_p = 2 * math.pi * NO_LAG.pressure_bandwidth_hz
    expected = 1.24e-4 / (4 * 1.4e9) * w_p * 1e6 + 3.35e-4 * 0.1
    assert d.pressure_desired_pa == pytest.approx(1e6)
    assert d.flow_desired_m3ps == pytest.approx(expected, rel=1e-12)


def test_force_demand_is_limited_to_the_supply() -> None:
    loop = ForceLoop()
    _, d = loop.step(1e6, 0.0, 0.0, 0.0, 1e-3)
    assert d.is_force_limited
    assert d.pressure_desired_pa == pytest.approx(0.8 * VALVE.supply_pressure_pa)


def test_no_wind_up_while_saturated() -> None:
    """A long saturated demand does not charge the integral: when the error reverses, the
    command follows at once instead of staying pinned at the limit."""
    loop = ForceLoop(VALVE, ForceLoopParams(integral_per_s=50.0))
    for _ in range(2000):  # 2 s pinned at +limit: big positive error, spool saturated
        spool, d = loop.step(3000.0, -8e6, 0.0, 5.0, 1e-3)
        assert d.is_saturated and spool == pytest.approx(loop.spool_limit_m)
    spool, _ = loop.step(-300.0, 0.0, 0.0, 0.0, 1e-3)  # the demand reverses
    assert spool < 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_gives_a_finite_limited_command(bad: float) -> None:
    loop = ForceLoop()
    for args in ((bad, 0.0, 0.0, 0.0), (0.0, bad, 0.0, 0.0), (0.0, 0.0, bad, 0.0),
                 (0.0, 0.0, 0.0, bad)):
        spool, _ = loop.step(*args, 1e-3)
        assert math.isfinite(spool) and abs(spool) <= loop.spool_limit_m


def test_look_ahead_uses_the_base_acceleration() -> None:
    """d_h'(t + T) ~ d_h' - T a_base: a floor accelerating up means the stroke closes."""
    ahead = ForceLoop(VALVE, ForceLoopParams(integral_per_s=0.0, prediction_s=2e-3,
                                             spool_lag_gain=1.0))
    _, d = ahead.step(0.0, 0.0, 0.0, 0.0, 1e-3, base_accel_mps2=10.0)
    assert d.flow_desired_m3ps == pytest.approx(3.35e-4 * (-2e-3 * 10.0))


def test_params_validation() -> None:
    with pytest.raises(ConfigError, match="pressure_limit_fraction"):
        ForceLoopParams(pressure_limit_fraction=1.2)
    with pytest.raises(ConfigError, match="spool_lag_gain"):
        ForceLoopParams(spool_lag_gain=0.5)


# --- eq. 2-3 by hand away from zero, the integral, the lag compensation -----------------------

COMPLIANCE = 1.24e-4 / (4 * 1.4e9)  # V_t / (4 beta_e)
ORIFICE = 0.61 * 1.65e-3 / math.sqrt(865.0)  # C_d w / sqrt(rho)
W_P = 2 * math.pi * 120.0  # the pressure loop's bandwidth [rad/s]


@pytest.mark.parametrize("stroke_rate", [0.1, -0.1])
def test_flow_and_spool_by_hand_at_a_load_pressure(stroke_rate: float) -> None:
    """P_L = 2 MPa, P_d = 1 MPa: Q = (V_t/4 beta_e) w_p (P_d - P_L) + C_tp P_L + A d_h', and
    x_v = Q / (C_d w sqrt((P_s - sgn(Q) P_L)/rho)): opening towards the load (Q > 0) the drop
    is P_s - P_L, away from it P_s + P_L."""
    loop = ForceLoop(VALVE, NO_LAG)
    spool, d = loop.step(335.0, 2e6, 0.0, stroke_rate, 1e-3)
    flow = COMPLIANCE * W_P * (1e6 - 2e6) + 2.2e-14 * 2e6 + 3.35e-4 * stroke_rate
    assert (flow > 0) == (stroke_rate > 0)
    drop = 10.3425e6 - math.copysign(2e6, flow)
    assert d.flow_desired_m3ps == pytest.approx(flow, rel=1e-12)
    assert spool == pytest.approx(flow / (ORIFICE * math.sqrt(drop)), rel=1e-12)
    assert not d.is_saturated and d.spool_command_m == spool == d.spool_unlimited_m


def test_integral_accumulates_the_pressure_error() -> None:
    """integral_per_s 20, error 1 MPa, dt 1 ms: the integral grows by 20 kPa a cycle and adds
    to the error in the pressure rate: Q_k = (V_t/4 beta_e) w_p (1 MPa + k 20 kPa)."""
    loop = ForceLoop(VALVE, ForceLoopParams(spool_lag_gain=1.0, prediction_s=0.0,
                                            integral_per_s=20.0))
    flows = [loop.step(335.0, 0.0, 0.0, 0.0, 1e-3)[1].flow_desired_m3ps for _ in range(5)]
    assert flows == pytest.approx([COMPLIANCE * W_P * (1e6 + 2e4 * k) for k in range(5)],
                                  rel=1e-12)


def test_reset_forgets_the_integral() -> None:
    loop = ForceLoop()
    for _ in range(50):
        loop.step(300.0, 0.0, 0.0, 0.0, 1e-3)
    loop.reset()
    assert loop.step(300.0, 1e5, 1e-4, 0.01, 1e-3) == ForceLoop().step(300.0, 1e5, 1e-4, 0.01,
                                                                        1e-3)


@pytest.mark.parametrize("gain", [1.5, 2.0, 3.0])
def test_lag_compensation_by_hand(gain: float) -> None:
    """x_cmd = x_meas + g (x_v - x_meas): the command leads the measured spool by g times the
    step it should make."""
    plain = ForceLoop(VALVE, NO_LAG)
    lead = ForceLoop(VALVE, ForceLoopParams(spool_lag_gain=gain, integral_per_s=0.0,
                                            prediction_s=0.0))
    x_v, _ = plain.step(335.0, 2e5, 1e-4, 0.05, 1e-3)
    x_cmd, _ = lead.step(335.0, 2e5, 1e-4, 0.05, 1e-3)
    assert x_cmd == pytest.approx(1e-4 + gain * (x_v - 1e-4), rel=1e-12)


def test_base_acceleration_defaults_to_none() -> None:
    assert ForceLoop().step(300.0, 1e5, 1e-4, 0.01, 1e-3) == ForceLoop().step(
        300.0, 1e5, 1e-4, 0.01, 1e-3, base_accel_mps2=0.0)


def test_force_exactly_at_the_pressure_limit_is_not_limited() -> None:
    p_limit = 0.8 * VALVE.supply_pressure_pa
    force = p_limit * VALVE.piston_area_m2
    assert force / VALVE.piston_area_m2 == p_limit  # exactly, for these numbers
    _, d = ForceLoop().step(force, 0.0, 0.0, 0.0, 1e-3)
    assert not d.is_force_limited and d.pressure_desired_pa == p_limit
    _, d = ForceLoop().step(-math.nextafter(force, math.inf), 0.0, 0.0, 0.0, 1e-3)
    assert d.is_force_limited and d.pressure_desired_pa == -p_limit


@pytest.mark.parametrize("args", [(0.0, math.nan, 0.0, 0.0), (0.0, 0.0, math.nan, 0.0),
                                  (0.0, 0.0, 0.0, math.nan)])
def test_a_nan_input_centres_the_spool(args: tuple[float, float, float, float]) -> None:
    """NaN pressure, spool position or stroke rate: no flow can be computed; the command is
    the centred spool, not a limit (a NaN must not reach the clamp)."""
    spool, d = ForceLoop().step(*args, 1e-3)
    assert spool == 0.0 and d.spool_command_m == 0.0


def test_saturated_diagnostics_keep_the_unlimited_spool() -> None:
    loop = ForceLoop(VALVE, NO_LAG)
    spool, d = loop.step(0.0, 0.0, 0.0, 5.0, 1e-3)  # 5 m/s: far more flow than the valve has
    assert d.is_saturated and spool == d.spool_command_m == loop.spool_limit_m
    assert d.spool_unlimited_m == pytest.approx(
        d.flow_desired_m3ps / (ORIFICE * math.sqrt(VALVE.supply_pressure_pa)), rel=1e-12)
    assert d.spool_unlimited_m > 1.5 * loop.spool_limit_m


@pytest.mark.parametrize("error_pa", [0.5, 1e3, 1e6])
def test_the_integral_is_frozen_exactly_while_saturated_in_the_error_s_direction(
        error_pa: float) -> None:
    """Saturated open (a fast stroke) with a positive pressure error, however small: the
    integral does not move, so the loop afterwards behaves exactly as a fresh one."""
    loop = ForceLoop()
    pressure = 1e5
    for _ in range(500):
        _, d = loop.step((pressure + error_pa) * VALVE.piston_area_m2, pressure, 0.0, 2.0, 1e-3)
        assert d.is_saturated and d.spool_command_m > 0.0
    assert loop.step(100.0, 2e5, 1e-4, 0.0, 1e-3) == ForceLoop().step(100.0, 2e5, 1e-4, 0.0,
                                                                       1e-3)


def test_the_integral_runs_while_saturated_against_the_error() -> None:
    """Saturated open by a fast stroke while the pressure is too high (negative error): the
    integral is free to work the error off, by dt * integral_per_s * error per cycle."""
    params = ForceLoopParams(spool_lag_gain=1.0, prediction_s=0.0, integral_per_s=20.0)
    loop = ForceLoop(VALVE, params)
    for _ in range(100):
        _, d = loop.step(0.0, 1e6, 0.0, 4.0, 1e-3)  # P_d 0, P_L 1 MPa: error -1 MPa
        assert d.is_saturated and d.spool_command_m > 0.0
    _, d = loop.step(0.0, 0.0, 0.0, 0.0, 1e-3)  # no error now: only the integral is left
    assert d.flow_desired_m3ps == pytest.approx(COMPLIANCE * W_P * (100 * 1e-3 * 20.0 * -1e6),
                                                rel=1e-9)


# --- parameters: every rule, its boundary and its message -------------------------------------


@pytest.mark.parametrize(("cls", "field", "bad", "message"), [
    (ValveModel, "piston_area_m2", 0.0, "piston_area_m2: must be a finite number > 0, got 0.0"),
    (ValveModel, "supply_pressure_pa", -1.0, "supply_pressure_pa: must be a finite number > 0"),
    (ValveModel, "bulk_modulus_pa", math.nan, "bulk_modulus_pa: must be a finite number > 0"),
    (ValveModel, "total_volume_m3", math.inf, "total_volume_m3: must be a finite number > 0"),
    (ValveModel, "discharge_coefficient", 0.0, "discharge_coefficient: must be a finite "),
    (ValveModel, "area_gradient_m", 0.0, "area_gradient_m: must be a finite number > 0"),
    (ValveModel, "fluid_density_kg_per_m3", 0.0, "fluid_density_kg_per_m3: must be a finite "),
    (ValveModel, "spool_limit_m", 0.0, "spool_limit_m: must be a finite number > 0"),
    (ValveModel, "leakage_m5_per_ns", -1e-15, "leakage_m5_per_ns: must be >= 0, got -1e-15"),
    (ForceLoopParams, "pressure_bandwidth_hz", 0.0,
     "pressure_bandwidth_hz: must be a finite number > 0, got 0.0"),
    (ForceLoopParams, "integral_per_s", -1.0, "integral_per_s: must be >= 0, got -1.0"),
    (ForceLoopParams, "pressure_limit_fraction", 0.0,
     "pressure_limit_fraction: must be in (0, 1), got 0.0"),
    (ForceLoopParams, "pressure_limit_fraction", 1.0,
     "pressure_limit_fraction: must be in (0, 1), got 1.0"),
    (ForceLoopParams, "spool_lag_gain", 0.99, "spool_lag_gain: must be >= 1, got 0.99"),
    (ForceLoopParams, "command_limit_fraction", 0.0,
     "command_limit_fraction: must be in (0, 1], got 0.0"),
    (ForceLoopParams, "command_limit_fraction", 1.01,
     "command_limit_fraction: must be in (0, 1], got 1.01"),
    (ForceLoopParams, "prediction_s", -1e-6, r"prediction_s: must be in [0, 0.01] s, got -1e-06"),
    (ForceLoopParams, "prediction_s", 0.0101, "prediction_s: must be in [0, 0.01] s, got 0.0101"),
])
def test_params_are_refused_with_field_rule_and_value(cls: type, field: str, bad: float,
                                                      message: str) -> None:
    with pytest.raises(ConfigError) as err:
        cls(**{field: bad})
    assert str(err.value).startswith(message)


@pytest.mark.parametrize(("cls", "field", "edge"), [
    (ValveModel, "leakage_m5_per_ns", 0.0), (ForceLoopParams, "integral_per_s", 0.0),
    (ForceLoopParams, "pressure_limit_fraction", 0.999),
    (ForceLoopParams, "spool_lag_gain", 1.0), (ForceLoopParams, "command_limit_fraction", 1.0),
    (ForceLoopParams, "prediction_s", 0.0), (ForceLoopParams, "prediction_s", 0.01),
])
def test_params_at_their_boundary_are_accepted(cls: type, field: str, edge: float) -> None:
    assert getattr(cls(**{field: edge}), field) == edge


def test_derived_valve_figures() -> None:
    assert VALVE.orifice_gain == pytest.approx(ORIFICE, rel=1e-12)
    assert VALVE.max_force_n == pytest.approx(3.35e-4 * 10.3425e6, rel=1e-12)
    loop = ForceLoop(VALVE, ForceLoopParams(command_limit_fraction=0.5))
    assert loop.spool_limit_m == pytest.approx(0.005)
