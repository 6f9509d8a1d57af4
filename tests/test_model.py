"""The composed plant: fixed point, passivity, signs, limits, end-stops, integrator accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.core.errors import ConfigError, SeatError
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics import hydraulics as hyd
from plant_emulator.physics import model, truck
from plant_emulator.physics.hydraulics import HydraulicParams
from plant_emulator.physics.model import (
    NUM_STATES,
    P_L,
    V_H,
    V_S,
    X_V,
    Plant,
    PlantParams,
)

ACTIVE = PlantParams()
PASSIVE = PlantParams(is_actuator_bypassed=True)
ZERO_ROAD = (0.0, 0.0, 0.0, 0.0)


def bump_on_track_1(t: float, start_s: float = 0.1, length_s: float = 0.1, height_m: float = 0.04):
    """A (1 - cos) bump under tyres 1 and 2, with its exact rate; flat elsewhere."""
    if start_s <= t < start_s + length_s:
        w = 2.0 * math.pi / length_s
        ph = w * (t - start_s)
        return (0.5 * height_m * (1.0 - math.cos(ph)), 0.5 * height_m * w * math.sin(ph), 0.0, 0.0)
    return ZERO_ROAD


def sine_and_bump(t: float):
    """Both tracks on a 1.5 Hz, 20 mm road (out of phase), track 1 also over a 50 mm bump."""
    w = 2.0 * math.pi * 1.5
    r1, r1d = 0.02 * math.sin(w * t), 0.02 * w * math.cos(w * t)
    b1, b1d, _, _ = bump_on_track_1(t, start_s=1.0, length_s=0.1, height_m=0.05)
    return (r1 + b1, r1d + b1d, 0.016 * math.sin(w * t + 0.5), 0.016 * w * math.cos(w * t + 0.5))


def spool_pattern(t: float) -> float:
    """A 3 Hz, 1.5 mm sine with a 4 mm pulse at 0.5 s: enough to reach the end-stops."""
    return 1.5e-3 * math.sin(2.0 * math.pi * 3.0 * t) + (4e-3 if 0.5 <= t < 0.6 else 0.0)


def test_static_equilibrium_is_a_fixed_point():
    for params in (ACTIVE, PASSIVE):
        dx = model.derivatives(0.0, np.zeros(NUM_STATES), (0.0, *ZERO_ROAD), params)
        assert np.all(dx == 0.0)
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    for _ in range(100):
        plant.step(0.0, ZERO_ROAD)
    assert np.all(plant.state == 0.0)
    assert plant.truth().a_h_mps2 == 0.0


def test_state_indices_are_distinct_and_complete():
    indices = [getattr(model, name.upper()) for name in model.STATE_NAMES]
    assert sorted(indices) == list(range(NUM_STATES))


def _energy(plant: Plant, params: PlantParams) -> float:
    """Kinetic + spring + oil energy [J], for a road at rest (called after the bump)."""
    x = plant.state
    mech = truck.stored_energy_j(x[: truck.NUM_MECHANICAL_STATES], ZERO_ROAD, params.truck)
    return mech + hyd.oil_energy_j(float(x[P_L]), params.hydraulics)


@pytest.mark.parametrize("params", [PASSIVE, ACTIVE], ids=["bypassed", "closed_valve"])
def test_truck_is_passive_after_a_bump(params):
    """With the road at rest again and the spool closed, energy (with the oil's) only falls.

    The closed-valve case also checks that eq. 2's stroke-rate term and F_af = A P_L have
    consistent signs: with either sign flipped the oil column would create energy.
    """
    plant = Plant(params, period_s=CONTROL_PERIOD_S)
    energies = []
    for k in range(3000):
        plant.step(0.0, bump_on_track_1)
        if k >= 200:  # the bump is over at 0.2 s
            energies.append(_energy(plant, params))
    energies = np.array(energies)
    assert energies[0] > 10.0  # the bump did put energy in
    assert np.all(np.diff(energies) <= 1e-9 * energies[0])
    assert energies[-1] < 1e-3 * energies[0]


def test_positive_spool_raises_pressure_and_the_seat():
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    plant.step(1e-3, ZERO_ROAD)
    first = plant.truth()
    assert first.x_v_m > 0.0 and first.P_L_pa > 0.0 and first.actuator_force_n > 0.0
    for _ in range(50):
        plant.step(1e-3, ZERO_ROAD)
    up = plant.truth()
    assert up.stroke_m > 0.0 and up.x_h_m > 0.0
    assert up.x_s_m < 0.0  # the reaction pushes the cab down (eq. 28)
    assert up.theta_s_rad < 0.0  # and rolls it away from the seat side (eq. 29)


def test_bypassed_actuator_makes_no_force():
    plant = Plant(PASSIVE, period_s=CONTROL_PERIOD_S)
    for _ in range(200):
        plant.step(5e-3, ZERO_ROAD)
    t = plant.truth()
    assert t.P_L_pa == 0.0 and t.actuator_force_n == 0.0
    assert t.stroke_m == 0.0 and t.x_h_m == 0.0
    assert t.x_v_m > 0.0  # the spool still moves; its flow goes nowhere


def test_bypass_can_be_opened_and_closed_at_run_time():
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    assert not plant.is_bypassed
    for _ in range(20):
        plant.step(2e-3, ZERO_ROAD)
    assert plant.truth().P_L_pa > 0.0
    plant.set_bypassed(True)
    assert plant.is_bypassed
    assert plant.truth().P_L_pa == 0.0 and plant.truth().actuator_force_n == 0.0
    for _ in range(20):
        plant.step(2e-3, ZERO_ROAD)
    assert plant.truth().P_L_pa == 0.0
    plant.set_bypassed(False)
    plant.step(2e-3, ZERO_ROAD)
    assert plant.truth().P_L_pa > 0.0  # the oil is trapped again and the valve feeds it
    plant.reset()
    assert not plant.is_bypassed


def test_hard_driving_stays_within_the_end_stops_and_counts_hits():
    params = ACTIVE
    limit = params.hydraulics.stroke_limit_m
    plant = Plant(params, period_s=CONTROL_PERIOD_S)
    strokes, engaged = [], []
    for k in range(2000):
        # full spool, reversing every 0.5 s, on a rough road
        command = 0.05 if (k // 500) % 2 == 0 else -0.05
        plant.step(command, sine_and_bump)
        t = plant.truth()
        strokes.append(t.stroke_m)
        engaged.append(t.is_endstop_engaged)
    strokes = np.array(strokes)
    assert strokes.max() > limit and strokes.min() < -limit  # both stops reached
    assert np.abs(strokes).max() < limit + 5e-3  # at most 5 mm into the stop
    final = plant.truth()
    assert final.endstop_hits >= 4  # one arrival per reversal at least
    rising = int(np.sum(np.diff(np.array(engaged, dtype=int)) == 1)) + int(engaged[0])
    assert final.endstop_hits >= rising  # counted per substep, so never fewer


def test_spool_never_passes_its_limit_even_underdamped():
    hp = HydraulicParams(spool_model="second_order", spool_natural_frequency_rad_per_s=800.0,
                         spool_damping_ratio=0.2)  # fmt: skip
    plant = Plant(PlantParams(hydraulics=hp), period_s=CONTROL_PERIOD_S)
    limit = hp.spool_limit_m
    peak = 0.0
    for k in range(300):
        plant.step(1.0 if (k // 50) % 2 == 0 else -1.0, ZERO_ROAD)
        peak = max(peak, abs(plant.truth().x_v_m))
    assert peak == pytest.approx(limit, abs=1e-12)
    # not teleported: after one 1 ms period from rest the first-order spool is still on its way
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    plant.step(1.0, ZERO_ROAD)
    assert 0.0 < plant.truth().x_v_m < 0.5 * ACTIVE.hydraulics.spool_limit_m


def _seat_accel_rms(dt_internal_s: float) -> tuple[float, Plant]:
    plant = Plant(ACTIVE, dt_internal_s=dt_internal_s, road_at_start=sine_and_bump(0.0),
                  period_s=CONTROL_PERIOD_S)
    acc = []
    for k in range(2000):
        plant.step(spool_pattern(k * 1e-3), sine_and_bump)
        acc.append(plant.truth().a_h_mps2)
    return float(np.sqrt(np.mean(np.square(acc)))), plant


def test_halving_the_internal_step_changes_seat_accel_rms_by_less_than_1_percent():
    rms, plant = _seat_accel_rms(model.DEFAULT_DT_INTERNAL_S)
    rms_half, _ = _seat_accel_rms(0.5 * model.DEFAULT_DT_INTERNAL_S)
    assert plant.truth().endstop_hits > 0  # the run includes end-stop contacts
    assert rms > 1.0  # and real motion
    assert abs(rms - rms_half) / rms_half < 0.01


def test_a_coarse_step_is_measurably_wrong():
    """The halving check is not vacuous: the same run at a 1 ms step is off by more than 1 %."""
    rms, _ = _seat_accel_rms(model.DEFAULT_DT_INTERNAL_S)
    rms_coarse, _ = _seat_accel_rms(1e-3)
    assert abs(rms_coarse - rms) / rms > 0.01


def test_violent_road_is_refined_and_stays_accurate():
    """A 40 mm bump in 20 ms drives the tyre dampers at ~6 m/s: the stiffness guard steps in."""

    def sharp(t):
        return bump_on_track_1(t, start_s=0.05, length_s=0.02, height_m=0.04)

    results = []
    for dt in (model.DEFAULT_DT_INTERNAL_S, 1e-5):
        plant = Plant(PASSIVE, dt_internal_s=dt, period_s=CONTROL_PERIOD_S)
        peak = 0.0
        for _ in range(300):
            plant.step(0.0, sharp)
            peak = max(peak, abs(plant.truth().a_s_mps2))
        results.append((peak, plant.refined_periods))
    (peak, refined), (peak_fine, _) = results
    assert refined > 0
    assert math.isfinite(peak)
    assert peak == pytest.approx(peak_fine, rel=0.01)


def test_road_function_and_road_values_give_the_same_run():
    a, b = Plant(ACTIVE, period_s=CONTROL_PERIOD_S), Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    for k in range(300):
        t_end = (k + 1) * 1e-3
        a.step(1e-3, sine_and_bump)
        b.step(1e-3, sine_and_bump(t_end))
    assert np.array_equal(a.state, b.state)


def test_reset_reproduces_the_run_and_time_does_not_drift():
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    for _ in range(1000):
        plant.step(1e-3, sine_and_bump)
    first = plant.state
    assert plant.t_s == 1.0
    plant.reset()
    assert plant.t_s == 0.0 and plant.truth().endstop_hits == 0
    for _ in range(1000):
        plant.step(1e-3, sine_and_bump)
    assert np.array_equal(plant.state, first)


def test_truth_accelerations_agree_with_the_derivatives():
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    for k in range(150):
        plant.step(spool_pattern(k * 1e-3), sine_and_bump)
    t = plant.truth()
    x = plant.state
    dx = model.derivatives(0.0, x, (0.0, *sine_and_bump(t.t_s)), ACTIVE)
    assert t.a_h_mps2 == pytest.approx(dx[V_H], rel=1e-12)
    a1 = ACTIVE.truck.seat_offset_m
    theta, omega = x[model.THETA_S], x[model.OMEGA_S]
    mount = dx[V_S] + a1 * (dx[model.OMEGA_S] * math.cos(theta) - omega**2 * math.sin(theta))
    assert t.a_s_mps2 == pytest.approx(mount, rel=1e-12)
    assert t.actuator_force_n == pytest.approx(ACTIVE.hydraulics.piston_area_m2 * x[P_L])
    assert t.x_v_m == x[X_V]


def test_bad_inputs_raise_config_errors_naming_the_field():
    with pytest.raises(ConfigError, match="dt_internal_s"):
        Plant(ACTIVE, dt_internal_s=0.0, period_s=CONTROL_PERIOD_S)
    with pytest.raises(ConfigError, match="x0"):
        Plant(ACTIVE, x0=[0.0] * 3, period_s=CONTROL_PERIOD_S)
    plant = Plant(ACTIVE, period_s=CONTROL_PERIOD_S)
    with pytest.raises(ValueError, match="spool_command_m") as caught:
        plant.step(math.nan, ZERO_ROAD)
    assert not isinstance(caught.value, SeatError)  # a caller's bug, not a user's condition
    with pytest.raises(ConfigError, match="period_s"):
        plant.step(0.0, ZERO_ROAD, period_s=-1e-3)
    with pytest.raises(ConfigError, match="hydraulics"):
        PlantParams(hydraulics=None)  # type: ignore[arg-type]
