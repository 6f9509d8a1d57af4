#!/usr/bin/env python3
"""What limits SMC+QFT on the credible truck: the same scenario with one thing taken away at
a time (the command delay, the sensors' noise, the stroke budget), beside the tuned skyhook.

    python scripts/truck_limits.py [--road-class C] [--speed 60] [--driver-mass 75]
        [--duration 10]

Prints SEAT %, peak force (the force loop's limit is 0.8 A P_s = 2.77 kN), peak stroke (free
stroke 60 mm) and end-stop hits per variant.
"""

from __future__ import annotations

import argparse
import dataclasses

from firmware_py.core.controllers import ControllerKind
from firmware_py.core.safety import SafetyParams
from plant_emulator import closed_loop as cl
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.scenario import Scenario


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--road-class", default="C")
    ap.add_argument("--speed", type=float, default=60.0)
    ap.add_argument("--driver-mass", type=float, default=75.0)
    ap.add_argument("--duration", type=float, default=10.0)
    args = ap.parse_args()
    sc = Scenario(road_class=args.road_class, speed_kmh=args.speed,
                  driver_mass_kg=args.driver_mass, duration_s=args.duration)
    smc = cl.controller_config(ControllerKind.SMC_QFT, sc)
    wide = dataclasses.replace(smc, reference=dataclasses.replace(smc.reference,
                                                                  stroke_budget_m=0.055))
    quiet = SafetyParams(frozen_sensor_cycles=10**9)  # noise-free channels repeat themselves
    variants = [
        ("skyhook (tuned), 570 us", ControllerKind.SKYHOOK, None, 570.0, None, None),
        ("smc_qft, 570 us", ControllerKind.SMC_QFT, None, 570.0, None, None),
        ("smc_qft, 150 us", ControllerKind.SMC_QFT, None, 150.0, None, None),
        ("smc_qft, no delay (lockstep)", ControllerKind.SMC_QFT, None, 0.0, None, None),
        ("smc_qft, 570 us, noise-free sensors", ControllerKind.SMC_QFT, None, 570.0,
         SensorParams.ideal(), quiet),
        ("smc_qft, no delay, noise-free sensors", ControllerKind.SMC_QFT, None, 0.0,
         SensorParams.ideal(), quiet),
        ("smc_qft, 570 us, stroke budget 55 mm", ControllerKind.SMC_QFT, wide, 570.0, None,
         None),
    ]
    print(f"{sc.label()}, {args.driver_mass:g} kg, {args.duration:g} s\n")
    print("| variant | SEAT % | seat a_w | peak force [N] | peak stroke [mm] | end-stop hits |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, kind, config, delay_us, sensors, safety in variants:
        m = cl.run_closed_loop(sc, kind, config, command_delay_s=delay_us * 1e-6,
                               sensors=sensors, safety=safety).metrics
        print(f"| {label} | {m['seat_percent']:.1f} | {m['seat_aw_mps2']:.3f} | "
              f"{m['force_peak_n']:.0f} | {1e3 * m['stroke_peak_m']:.0f} | "
              f"{m['endstop_hits']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
