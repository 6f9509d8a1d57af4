#!/usr/bin/env python3
"""Tune the skyhook baseline and SMC+QFT on the credible truck (a small grid, not an optimiser).

Each candidate runs on the same few scenarios (ISO 8608 class C at 60 and 90 km/h, drivers of
50 and 100 kg: the extremes of the target's conditions, seed 1) with the real-time command
delay, and is scored by its mean SEAT %; a candidate with any end-stop hit is disqualified.
Its winners were the first shipped truck configuration (`firmware_py.runtime.config.
SHIPPED_CONTROLLER`, the [controller] skyhook_ns_per_m, [gains] and [reference] of
firmware_py/data/seat-controller.toml); docs/TUNING.md quotes this script's output. The fair
comparison (`seat-sim tune --controllers ...`, docs/studies/compare-truck) tunes with Optuna.

    python scripts/tune_truck.py [--duration 8] [--delay-us 570] [--jobs 2]

Prints one Markdown table per controller, best first.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from concurrent.futures import ProcessPoolExecutor

from firmware_py.core.controllers import ControllerKind
from plant_emulator import closed_loop as cl
from plant_emulator.scenario import Scenario

CASES = (("C", 60.0, 50.0), ("C", 60.0, 100.0), ("C", 90.0, 50.0), ("C", 90.0, 100.0))


def _run(job: tuple[str, dict[str, float], float, float]) -> tuple[dict[str, float], dict]:
    kind, knobs, duration, delay_us = job
    seats, hits, strokes, powers = [], 0, [], []
    for road_class, speed, mass in CASES:
        scenario = Scenario(road_class=road_class, speed_kmh=speed, driver_mass_kg=mass,
                            duration_s=duration)
        config = cl.controller_config(ControllerKind(kind), scenario)
        if "skyhook_ns_per_m" in knobs:
            config = dataclasses.replace(config, skyhook_ns_per_m=knobs["skyhook_ns_per_m"])
        if "lambda_per_s" in knobs:
            gains = dataclasses.replace(config.gains, lambda_per_s=knobs["lambda_per_s"])
            config = dataclasses.replace(config, gains=gains)
        if "follow_hz" in knobs:
            ref = dataclasses.replace(config.reference, follow_hz=knobs["follow_hz"])
            config = dataclasses.replace(config, reference=ref)
        m = cl.run_closed_loop(scenario, ControllerKind(kind), config,
                               command_delay_s=delay_us * 1e-6).metrics
        seats.append(m["seat_percent"])
        hits += m["endstop_hits"]
        strokes.append(m["stroke_peak_m"])
        powers.append(m["hydraulic_power_mean_w"])
    return knobs, {"seat_mean": sum(seats) / len(seats), "seat_worst": max(seats),
                   "hits": hits, "stroke_peak_m": max(strokes),
                   "power_mean_w": sum(powers) / len(powers)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--delay-us", type=float, default=570.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--skyhook", default="500,1000,1500,2000,3000,4500,6000",
                    help="skyhook gains to try [Ns/m] (empty: none)")
    ap.add_argument("--lambdas", default="10,20,40,80", help="SMC lambda [1/s] (empty: none)")
    ap.add_argument("--follow-hz", default="0.5,1", help="isolation reference follow_hz")
    args = ap.parse_args()

    def floats(text: str) -> list[float]:
        return [float(v) for v in text.split(",") if v.strip()]

    grids = {
        "skyhook": [{"skyhook_ns_per_m": c} for c in floats(args.skyhook)],
        "smc_qft": [{"lambda_per_s": lam, "follow_hz": fh}
                    for lam, fh in itertools.product(floats(args.lambdas),
                                                     floats(args.follow_hz))],
    }
    grids = {kind: grid for kind, grid in grids.items() if grid}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for kind, grid in grids.items():
            jobs = [(kind, knobs, args.duration, args.delay_us) for knobs in grid]
            results = list(pool.map(_run, jobs))
            results.sort(key=lambda r: (r[1]["hits"] > 0, r[1]["seat_mean"]))
            keys = list(grid[0])
            print(f"\n{kind}, class C 60/90 km/h, 50/100 kg, {args.duration:g} s, "
                  f"{args.delay_us:g} us command delay")
            print("| " + " | ".join(keys) + " | mean SEAT % | worst SEAT % | end-stop hits "
                  "| peak stroke [mm] | mean power [W] |")
            print("|" + "---|" * (len(keys) + 5))
            for knobs, r in results:
                print("| " + " | ".join(f"{knobs[k]:g}" for k in keys)
                      + f" | {r['seat_mean']:.1f} | {r['seat_worst']:.1f} | {r['hits']} | "
                      f"{1e3 * r['stroke_peak_m']:.1f} | {r['power_mean_w']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
