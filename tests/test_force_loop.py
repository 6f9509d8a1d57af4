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
