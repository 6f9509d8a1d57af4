#!/usr/bin/env python3
"""Benchmark the HIL plant (a benchmark, not a test): wall time per simulated second.

Runs the full plant (truck + hydraulics + end-stops, `plant_emulator.physics.model.Plant`) on a
precomputed two-track sine road with a fixed open-loop spool command pattern, one
`Plant.step` + `Plant.truth()` per 1 ms control period (and, in a second row, the sensors'
`measure` too), as the HIL plant process does. Repeats the run and prints percentiles, then
the integrator check: the same run with the internal step halved must change the seat
acceleration RMS by less than 1 %.

    python scripts/plant_speed.py [--vehicle paper|truck|both] [--sim-seconds 20]
        [--repeats 10] [--dt-internal 1e-4]

`--vehicle truck` measures the credible truck (`physics.truck_model.TruckPlant`, 34 states),
whose rear axle gets the same two-track road 0.27 s later (4.5 m at 60 km/h).

Prints a Markdown table. The requirement it checks: 1 s simulated in <= 50 ms of wall time on
one core (real-time factor >= 20).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics.model import DEFAULT_DT_INTERNAL_S, Plant, PlantParams
from plant_emulator.physics.sensors import SensorParams, measure
from plant_emulator.physics.truck_model import TruckPlant

REAR_DELAY_PERIODS = 270  # the truck's rear axle: 4.5 m wheelbase at 60 km/h

REQUIRED_WALL_PER_SIM_S = 0.050


def road_samples(n_periods: int) -> list[tuple[float, float, float, float]]:
    """(road_1, rate_1, road_2, rate_2) at t_k = k * 1 ms, k = 0..n: 20 mm at 1.5 Hz, the
    second track 0.8x and 0.5 rad behind."""
    t = np.arange(n_periods + 1) * CONTROL_PERIOD_S
    w = 2.0 * math.pi * 1.5
    cols = (0.02 * np.sin(w * t), 0.02 * w * np.cos(w * t),
            0.016 * np.sin(w * t + 0.5), 0.016 * w * np.cos(w * t + 0.5))  # fmt: skip
    return [tuple(row) for row in np.column_stack(cols).tolist()]


def spool_commands(n_periods: int) -> list[float]:
    """A fixed open-loop pattern: 1 mm at 2 Hz plus 0.5 mm at 7 Hz (the stroke stays inside
    its stops, the valve works in both directions)."""
    t = np.arange(n_periods) * CONTROL_PERIOD_S
    u = 1e-3 * np.sin(2.0 * math.pi * 2.0 * t) + 0.5e-3 * np.sin(2.0 * math.pi * 7.0 * t)
    return u.tolist()


def with_bump_and_pulse(roads, commands):
    """The harder variant for the integrator check: a 50 mm, 0.1 s (1 - cos) bump under track
    1 at 1 s and a 4 mm spool pulse at 0.5 s, so that the seat reaches its end-stops."""
    roads = [list(r) for r in roads]
    w = 2.0 * math.pi / 0.1
    for k in range(len(roads)):
        t = k * CONTROL_PERIOD_S
        if 1.0 <= t < 1.1:
            roads[k][0] += 0.025 * (1.0 - math.cos(w * (t - 1.0)))
            roads[k][1] += 0.025 * w * math.sin(w * (t - 1.0))
    commands = [u + (4e-3 if 0.5 <= k * CONTROL_PERIOD_S < 0.6 else 0.0)
                for k, u in enumerate(commands)]  # fmt: skip
    return [tuple(r) for r in roads], commands


def make_plant(vehicle: str, dt_internal_s: float) -> Plant | TruckPlant:
    if vehicle == "truck":
        return TruckPlant(dt_internal_s=dt_internal_s, period_s=CONTROL_PERIOD_S)
    return Plant(PlantParams(), dt_internal_s=dt_internal_s, period_s=CONTROL_PERIOD_S)


def for_vehicle(vehicle: str, roads):
    """The truck's 8 road values: the two tracks at the front axle, then at the rear axle
    REAR_DELAY_PERIODS later (at rest before the road reaches it)."""
    if vehicle != "truck":
        return roads
    rest = (0.0, 0.0, 0.0, 0.0)
    return [tuple(r) + (tuple(roads[k - REAR_DELAY_PERIODS]) if k >= REAR_DELAY_PERIODS
                        else rest) for k, r in enumerate(roads)]


def halving_check(vehicle, dt_internal_s, commands, roads):
    """(rms at dt, rms at dt / 2, relative change, end-stop hits, refined periods)."""
    rms = []
    roads = for_vehicle(vehicle, roads)
    for dt in (dt_internal_s, 0.5 * dt_internal_s):
        plant = make_plant(vehicle, dt)
        _, acc = run_once(plant, commands, roads, False)
        rms.append(float(np.sqrt(np.mean(acc**2))))
        if dt == dt_internal_s:
            hits, refined = plant.truth().endstop_hits, plant.refined_periods
    return rms[0], rms[1], abs(rms[0] - rms[1]) / rms[1], hits, refined


def run_once(plant: Plant | TruckPlant, commands, roads, with_sensors: bool
             ) -> tuple[float, np.ndarray]:
    """One run from rest; returns (wall seconds, seat acceleration per period)."""
    plant.reset(road_at_start=roads[0])
    rng = np.random.default_rng(1)
    sensors = SensorParams()
    seat_accel = np.empty(len(commands))
    start = time.perf_counter()
    for k, command in enumerate(commands):
        plant.step(command, roads[k + 1])
        truth = plant.truth()
        if with_sensors:
            measure(truth, rng, sensors)
        seat_accel[k] = truth.a_h_mps2
    return time.perf_counter() - start, seat_accel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--dt-internal", type=float, default=DEFAULT_DT_INTERNAL_S)
    parser.add_argument("--vehicle", choices=("paper", "truck", "both"), default="both")
    args = parser.parse_args()
    for vehicle in (("paper", "truck") if args.vehicle == "both" else (args.vehicle,)):
        bench(vehicle, args)


def bench(vehicle: str, args: argparse.Namespace) -> None:

    n = round(args.sim_seconds / CONTROL_PERIOD_S)
    sim_s = n * CONTROL_PERIOD_S
    base_roads = road_samples(n)
    roads = for_vehicle(vehicle, base_roads)
    commands = spool_commands(n)

    t0 = time.perf_counter()
    plant = make_plant(vehicle, args.dt_internal)
    init_s = time.perf_counter() - t0

    rows = []
    for label, with_sensors in (("plant step + truth", False), ("+ sensors.measure", True)):
        walls = np.array([run_once(plant, commands, roads, with_sensors)[0]
                          for _ in range(args.repeats)])  # fmt: skip
        per_sim_s = walls / sim_s
        p50, p90 = np.percentile(per_sim_s, [50, 90])
        rows.append((label, p50, p90))

    bump_roads, pulse_commands = with_bump_and_pulse(base_roads, commands)
    checks = [
        ("sine road, open-loop spool",
         *halving_check(vehicle, args.dt_internal, commands, base_roads)),
        ("+ bump and spool pulse (end-stops)",
         *halving_check(vehicle, args.dt_internal, pulse_commands, bump_roads)),
    ]  # fmt: skip

    print(f"## Plant benchmark, {vehicle}'s truck ({platform.python_implementation()} "
          f"{platform.python_version()}, {platform.machine()}, one core)\n")  # fmt: skip
    print(f"- simulated per run: {sim_s:g} s, {n} control periods of {CONTROL_PERIOD_S * 1e3:g} ms,"
          f" {args.repeats} repeats")  # fmt: skip
    print(f"- internal step: {args.dt_internal * 1e3:g} ms ({plant.substeps_per_period} RK4 "
          f"substeps per period)")  # fmt: skip
    print(f"- Plant() construction (numba compile or cache load + warm-up): {init_s:.2f} s")
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"- machine load average (1, 5, 15 min) at the end: {load} on {os.cpu_count()} CPUs\n")
    print("| loop | wall per simulated s, p50 | p90 | real-time factor, p50 | p90 (slow runs) "
          "| <= 50 ms (p90) |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: | :---: |")
    for label, p50, p90 in rows:
        ok = "yes" if p90 <= REQUIRED_WALL_PER_SIM_S else "NO"
        print(f"| {label} | {p50 * 1e3:.1f} ms | {p90 * 1e3:.1f} ms | {1.0 / p50:.0f}x "
              f"| {1.0 / p90:.0f}x | {ok} |")  # fmt: skip
    print()
    dt_ms = args.dt_internal * 1e3
    print(f"| integrator check, {sim_s:g} s | seat accel RMS, dt = {dt_ms:g} ms | dt = "
          f"{0.5 * dt_ms:g} ms | change | < 1 % | end-stop hits | refined periods |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | :---: | ---: | ---: |")
    for label, rms, rms_half, change, hits, refined in checks:
        ok = "yes" if change < 0.01 else "NO"
        print(f"| {label} | {rms:.5f} m/s^2 | {rms_half:.5f} m/s^2 | {100.0 * change:.2e} % "
              f"| {ok} | {hits} | {refined} |")  # fmt: skip
    print()


if __name__ == "__main__":
    main()
