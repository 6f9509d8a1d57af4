"""The credible truck against published figures (docs/VEHICLE.md): its linear modes, the seated
driver's apparent mass, the floor and passive-seat comfort on ISO 8608 roads, the tyres'
dynamic load, lift-off, and the integrator.

Each check is a function of the parameters, run once on the defaults and once on parameters
pushed out of range, where it must fail: a validation that cannot fail is not one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_py.fieldlog import comfort
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics import driver as drv
from plant_emulator.physics import road as roads
from plant_emulator.physics import truck_model as tm
from plant_emulator.physics.cab import CabParams
from plant_emulator.physics.chassis import ChassisParams
from plant_emulator.physics.seat_suspension import SeatSuspensionParams

DEFAULT = tm.TruckPlantParams()

# Published ranges, (low, high): frequency [Hz] and damping ratio.
MODE_RANGES = {
    # Cebon, Handbook of Vehicle-Road Interaction (1999): heavy-vehicle body bounce and pitch
    # 1.5-4 Hz, axle hop 8-15 Hz; the issue: suspension damping ratio 0.2-0.4
    "chassis_bounce": ((1.5, 4.0), (0.2, 0.4)),
    "chassis_pitch": ((1.5, 4.0), (0.2, 0.4)),
    "front_axle_hop": ((8.0, 15.0), None),
    "rear_axle_hop": ((8.0, 15.0), None),
    # the issue: cab mounts at 1.5-3 Hz (heave and roll at least); vehicle.md: ratio ~0.3
    "cab_bounce": ((1.5, 3.0), (0.2, 0.4)),
    "cab_roll": ((1.5, 3.0), (0.2, 0.4)),
    "cab_pitch": ((1.5, 3.0), (0.2, 0.4)),
    # the issue: the seat at 1.2-2 Hz with the driver; domain.md: passive seats 1.5-2 Hz
    "seat": ((1.2, 2.0), (0.2, 0.4)),
}


def check_modes(params: tm.TruckPlantParams) -> dict[str, tm.Mode]:
    modes = tm.linear_modes(params)
    found = {}
    for m in modes:
        found.setdefault(m.name, m)  # the lowest mode of each group
    for name, (f_range, z_range) in MODE_RANGES.items():
        assert name in found, f"no {name} mode in {[m.name for m in modes]}"
        m = found[name]
        assert f_range[0] <= m.frequency_hz <= f_range[1], (name, m)
        if z_range is not None:
            assert z_range[0] <= m.damping_ratio <= z_range[1], (name, m)
    return found


def test_linear_modes_inside_the_published_ranges() -> None:
    found = check_modes(DEFAULT)
    assert found["driver"].frequency_hz > 4.0  # the body's modes sit above the seat's


@pytest.mark.parametrize("pushed", [
    # the paper's tyre damping (300 kNs/m) overdamps the axles into the frame
    DEFAULT.__class__(chassis=ChassisParams(front_tyre_damping_ns_per_m=300e3,
                                            rear_tyre_damping_ns_per_m=300e3)),
    # cab mounts four times stiffer: cab bounce near 5.6 Hz
    DEFAULT.__class__(cab=CabParams(front_mount_stiffness_n_per_m=240e3,
                                    rear_mount_stiffness_n_per_m=240e3)),
    # the paper's seat frequency (0.58 Hz)
    DEFAULT.__class__(seat=SeatSuspensionParams(natural_frequency_hz=0.58)),
], ids=["tyre_damping", "cab_mounts", "seat_frequency"])
def test_mode_check_fails_out_of_range(pushed: tm.TruckPlantParams) -> None:
    with pytest.raises(AssertionError):
        check_modes(pushed)


# Fairley and Griffin (J. Biomech. 22, 1989, 81-94): the mean normalised apparent mass of 60
# seated subjects (feet supported, no backrest) is fitted by a single-degree-of-freedom model
# at f0 = 5 Hz with damping ratio 0.475 (quoted in Griffin's chapter of the Biomedical
# Engineering and Design Handbook, 2009, fig. 11.7). Boileau and Rakheja fitted their model to
# the synthesised data that ISO 5982:2001 adopted; its primary resonance lies at 4-6 Hz.
FG_F0_HZ = 5.0
FG_ZETA = 0.475


def fairley_griffin(frequency_hz: np.ndarray) -> np.ndarray:
    r = frequency_hz / FG_F0_HZ
    return np.abs((1 + 2j * FG_ZETA * r) / (1 - r * r + 2j * FG_ZETA * r))


def check_apparent_mass(masses: tuple[float, ...], stiffness: tuple[float, ...],
                        damping: tuple[float, ...]) -> tuple[float, float]:
    f = np.linspace(0.5, 10.0, 191)
    original = (drv.BR_MASSES_KG, drv.BR_STIFFNESS_N_PER_M, drv.BR_DAMPING_NS_PER_M)
    try:
        drv.BR_MASSES_KG, drv.BR_STIFFNESS_N_PER_M, drv.BR_DAMPING_NS_PER_M = (
            masses, stiffness, damping)
        m = np.abs(drv.apparent_mass(f))
    finally:
        drv.BR_MASSES_KG, drv.BR_STIFFNESS_N_PER_M, drv.BR_DAMPING_NS_PER_M = original
    static = m[0]
    assert static == pytest.approx(sum(masses), rel=0.02)  # 0.5 Hz: the supported mass
    normalised = m / static
    peak = int(np.argmax(normalised))
    assert 4.0 <= f[peak] <= 6.0, f[peak]
    assert 1.3 <= normalised[peak] <= 1.8, normalised[peak]
    # the whole curve within 20 % of the published fit from 0.5 to 10 Hz
    ratio = normalised / fairley_griffin(f)
    assert np.all(np.abs(ratio - 1.0) < 0.2), (f[np.argmax(np.abs(ratio - 1))], ratio.max())
    return float(f[peak]), float(normalised[peak])


def test_driver_apparent_mass_matches_the_published_curve() -> None:
    peak_hz, peak = check_apparent_mass(drv.BR_MASSES_KG, drv.BR_STIFFNESS_N_PER_M,
                                        drv.BR_DAMPING_NS_PER_M)
    assert peak_hz == pytest.approx(4.6, abs=0.2)


def test_apparent_mass_check_fails_for_a_stiffer_body() -> None:
    with pytest.raises(AssertionError):
        check_apparent_mass(drv.BR_MASSES_KG, tuple(4 * k for k in drv.BR_STIFFNESS_N_PER_M),
                            drv.BR_DAMPING_NS_PER_M)


def passive_run(params: tm.TruckPlantParams, road_class: str, speed_kmh: float,
                duration_s: float = 6.0, road: object | None = None
                ) -> tuple[dict[str, float], np.ndarray, tm.TruckPlant]:
    """The passive truck on a road: (ride figures after 1 s, tyre forces, the plant)."""
    p = dataclasses.replace(params, is_actuator_bypassed=True)
    n = int(round(duration_s / CONTROL_PERIOD_S))
    t = np.arange(n + 1) * CONTROL_PERIOD_S
    rd = road if road is not None else roads.IsoRoad(road_class, speed_kmh, seed=1)
    r = tm.road_columns(rd, t, p.chassis.wheelbase_m, speed_kmh)
    plant = tm.TruckPlant(p, period_s=CONTROL_PERIOD_S, road_at_start=r[0])
    floor = np.zeros(n)
    seat = np.zeros(n)
    tyres = np.zeros((n, tm.NUM_TYRES))
    for i in range(n):
        plant.step(0.0, r[i + 1])
        tr = plant.truth()
        floor[i], seat[i] = tr.a_s_mps2, tr.a_h_mps2
        tyres[i] = plant.tyre_forces_n()
    late = t[1:] >= 1.0
    return comfort.ride_figures(seat, floor, 1.0 / CONTROL_PERIOD_S, late), tyres[late], plant


# Field ranges (the issue, vehicle.md): cab-floor a_w about 0.3-1.2 m/s^2 (Davies et al. 2021
# imply 0.75; suspended-cab tractors 0.56-1.44 at the seat); passive air seats SEAT 60-110 %
# (SAE 2017-01-1836: 75-91 %).
FLOOR_RANGE = (0.3, 1.2)
SEAT_RANGE = (60.0, 110.0)
ROADS = [("B", 90.0), ("C", 60.0), ("C", 90.0)]


def check_field_ranges(params: tm.TruckPlantParams, road_class: str, speed_kmh: float
                       ) -> dict[str, float]:
    figures, _, _ = passive_run(params, road_class, speed_kmh)
    assert FLOOR_RANGE[0] <= figures["floor_aw_mps2"] <= FLOOR_RANGE[1], figures
    assert SEAT_RANGE[0] <= figures["seat_percent"] <= SEAT_RANGE[1], figures
    return figures


@pytest.mark.parametrize(("road_class", "speed_kmh"), ROADS)
def test_floor_and_passive_seat_inside_the_field_ranges(road_class: str,
                                                        speed_kmh: float) -> None:
    check_field_ranges(DEFAULT, road_class, speed_kmh)


def test_class_b_at_60_is_at_the_low_end_of_the_field() -> None:
    """The smoothest case (class B, 60 km/h) gives a floor of about 0.27 m/s^2, a little under
    the field's 0.3 (the model has no frame bending, engine or driveline vibration, which
    real cab floors add on good roads); the passive seat is inside its range."""
    figures, _, _ = passive_run(DEFAULT, "B", 60.0)
    assert 0.2 <= figures["floor_aw_mps2"] <= FLOOR_RANGE[1], figures
    assert SEAT_RANGE[0] <= figures["seat_percent"] <= SEAT_RANGE[1], figures


@pytest.mark.parametrize("pushed", [
    # the paper's seat (0.58 Hz): passive SEAT far below the field's air seats
    DEFAULT.__class__(seat=SeatSuspensionParams(natural_frequency_hz=0.58)),
    # a cab bolted to the frame (mounts 100x stiffer): a much harsher floor
    DEFAULT.__class__(cab=CabParams(front_mount_stiffness_n_per_m=6e6,
                                    rear_mount_stiffness_n_per_m=6e6)),
], ids=["soft_seat", "rigid_cab"])
def test_field_range_check_fails_out_of_range(pushed: tm.TruckPlantParams) -> None:
    with pytest.raises(AssertionError):
        check_field_ranges(pushed, "C", 60.0)


def dynamic_load_ratio(params: tm.TruckPlantParams, road_class: str, speed_kmh: float
                       ) -> float:
    """The largest of the four contacts' dynamic load coefficient, RMS(F - F_static) /
    F_static."""
    _, tyres, plant = passive_run(params, road_class, speed_kmh)
    front, rear = params.static_tyre_loads_n()
    static = np.array([front, front, rear, rear])
    return float(np.max(np.sqrt(np.mean((tyres - static) ** 2, axis=0)) / static))


def test_dynamic_tyre_load_ratio_below_one_on_class_c() -> None:
    for speed in (60.0, 90.0):
        ratio = dynamic_load_ratio(DEFAULT, "C", speed)
        assert ratio < 1.0
        assert 0.02 < ratio < 0.3  # heavy vehicles on ordinary roads: DLC 0.05-0.3 (Cebon)


def test_tyre_load_check_fails_with_soft_rear_damping_and_a_light_axle() -> None:
    """Pushed: a nearly empty rear end (sprung mass to 3 t) on undamped springs, class E."""
    pushed = DEFAULT.__class__(chassis=ChassisParams(
        sprung_mass_kg=3000.0, pitch_inertia_kg_m2=9000.0, rear_damper_ns_per_m=500.0,
        front_damper_ns_per_m=500.0, rear_tyre_damping_ns_per_m=100.0,
        front_tyre_damping_ns_per_m=100.0))
    assert dynamic_load_ratio(pushed, "E", 90.0) > 0.3


def test_tyres_lift_off_and_are_counted_on_a_violent_road() -> None:
    figures, tyres, plant = passive_run(DEFAULT, "C", 60.0, duration_s=3.0)
    assert plant.truth().tyre_liftoffs == 0 and np.all(tyres > 0.0)
    bump = roads.Bump.at_time(1.0, 90.0, height_m=0.15, length_m=0.4)
    _, tyres, plant = passive_run(DEFAULT, "C", 90.0, duration_s=3.0, road=bump)
    assert plant.truth().tyre_liftoffs >= 2  # both front tyres leave the road at least once
    assert np.min(tyres) == 0.0  # a lifted tyre pulls nothing
    assert np.all(np.isfinite(tyres))


def _seat_rms(dt_internal_s: float, p: tm.TruckPlantParams = DEFAULT
              ) -> tuple[float, tm.TruckPlant]:
    """Active seat on class C at 60 km/h with a 40 mm bump and a spool pattern that reaches
    the end-stops: the seat-surface acceleration RMS."""
    n = 2000
    t = np.arange(n + 1) * CONTROL_PERIOD_S
    iso = tm.road_columns(roads.IsoRoad("C", 60.0, seed=2), t, p.chassis.wheelbase_m, 60.0)
    bump = tm.road_columns(roads.Bump.at_time(0.8, 60.0, height_m=0.04), t,
                           p.chassis.wheelbase_m, 60.0)
    r = iso + bump
    plant = tm.TruckPlant(p, period_s=CONTROL_PERIOD_S, dt_internal_s=dt_internal_s,
                          road_at_start=r[0])
    acc = np.zeros(n)
    for i in range(n):
        u = 1.5e-3 * math.sin(2 * math.pi * 3.0 * i * 1e-3) + (3e-3 if 500 <= i < 600 else 0.0)
        plant.step(u, r[i + 1])
        acc[i] = plant.truth().a_h_mps2
    return float(np.sqrt(np.mean(acc**2))), plant


def test_halving_the_internal_step_changes_the_seat_rms_by_less_than_1_percent() -> None:
    rms, plant = _seat_rms(tm.DEFAULT_DT_INTERNAL_S)
    rms_half, _ = _seat_rms(0.5 * tm.DEFAULT_DT_INTERNAL_S)
    assert plant.truth().endstop_hits > 0 and rms > 0.5  # end-stop contacts and real motion
    assert abs(rms - rms_half) / rms_half < 0.01
    # The truck is not stiff (linear springs, the head at 38 Hz): even one RK4 step per 1 ms
    # period stays within the 1 % (measured 0.08 %). The check still resolves 1 %: a 3 %
    # larger piston moves the figure by more than that.
    rms_coarse, _ = _seat_rms(1e-3)
    assert abs(rms_coarse - rms_half) / rms_half < 0.01
    pushed = dataclasses.replace(DEFAULT, hydraulics=dataclasses.replace(
        DEFAULT.hydraulics, piston_area_m2=1.03 * DEFAULT.hydraulics.piston_area_m2))
    rms_pushed, _ = _seat_rms(tm.DEFAULT_DT_INTERNAL_S, pushed)
    assert abs(rms_pushed - rms_half) / rms_half > 0.01


def test_static_equilibrium_is_a_fixed_point_and_truth_matches_the_derivatives() -> None:
    dx = tm.derivatives(0.0, np.zeros(tm.NUM_STATES), np.zeros(9), DEFAULT)
    assert np.all(dx == 0.0)
    _, _, plant = passive_run(DEFAULT, "C", 60.0, duration_s=1.5)
    x = plant.state
    out = tm.outputs(x, plant._road1, dataclasses.replace(DEFAULT, is_actuator_bypassed=True))
    tr = plant.truth()
    assert (tr.a_s_mps2, tr.a_h_mps2, tr.stroke_m) == (out[0], out[1], out[2])
    # the floor under the seat is the cab's rigid-body motion at the seat base
    cab = CabParams()
    d = tm.derivatives(0.0, x, np.concatenate([[0.0], plant._road1]),
                       dataclasses.replace(DEFAULT, is_actuator_bypassed=True))
    floor = (d[tm.O_CAB + 1] + (cab.cg_s_m - cab.seat_s_m) * d[tm.O_CAB + 3]
             + cab.seat_y_m * d[tm.O_CAB + 5])
    assert tr.a_s_mps2 == pytest.approx(floor, rel=1e-12)


def test_the_shipped_seat_model_is_the_plants_air_seat() -> None:
    """The shipped configuration states the air seat's data-sheet values as numbers (the
    firmware does not import the plant): they must stay the plant's seat, within the file's
    rounding, or the law's f_es is a model of another seat."""
    from firmware_py.runtime.config import SHIPPED_CONTROLLER
    from plant_emulator.closed_loop import truck_seat_model

    shipped = SHIPPED_CONTROLLER.seat_model
    assert shipped is not None
    plant = truck_seat_model(SHIPPED_CONTROLLER.masses)
    assert shipped.masses == SHIPPED_CONTROLLER.masses
    assert shipped.spring_n_per_m == pytest.approx(plant.spring_n_per_m, rel=1e-4)
    assert shipped.damping_ns_per_m == plant.damping_ns_per_m
    assert (shipped.is_cubic, shipped.is_levelled) == (False, True)


def test_other_mass_bounds_scale_the_levelled_spring() -> None:
    from firmware_py.core.controllers import ControllerKind
    from firmware_py.core.smc import MassBounds
    from plant_emulator.closed_loop import controller_config, truck_seat_model
    from plant_emulator.scenario import Scenario

    masses = MassBounds(60.0, 90.0)
    model = controller_config(ControllerKind.SMC_QFT, Scenario(vehicle="truck"), masses).seat_model
    assert model is not None and model.masses == masses
    assert model.spring_n_per_m == pytest.approx(truck_seat_model(masses).spring_n_per_m,
                                                 rel=1e-4)
