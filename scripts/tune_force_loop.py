#!/usr/bin/env python3
"""The force-loop tuning sweep behind firmware_py/core/force_loop.py's defaults (docs/TUNING.md).

Runs SMC+QFT in isolation on ISO 8608 class C at 60 km/h, 75 kg, for several pressure-loop
bandwidths, spool-lag compensation gains, stroke-rate filter corners and feed-forward
look-aheads, each with no command delay (lockstep timing) and with the ~570 us the real-time
HIL measures here, and prints SEAT % and the spool's total variation as a Markdown table.

    python scripts/tune_force_loop.py [--duration 5]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from firmware_py.core.controllers import ControllerKind
from firmware_py.core.estimator import EstimatorParams
from firmware_py.core.force_loop import ForceLoopParams
from plant_emulator.closed_loop import controller_config, run_closed_loop
from plant_emulator.scenario import Scenario

# (pressure loop Hz, spool lag gain, stroke-rate low pass Hz, look-ahead s)
GRID = [(30, 1.0, 40, 0.0), (80, 1.0, 40, 0.0), (80, 2.0, 150, 0.0), (150, 2.0, 300, 0.0),
        (250, 2.0, 400, 0.0), (300, 2.0, 500, 0.0), (250, 2.0, 400, 2e-3), (150, 2.0, 400, 2e-3),
        (120, 2.0, 400, 2e-3), (100, 2.0, 400, 2e-3)]
DELAYS_S = (0.0, 570e-6, 900e-6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=5.0)
    args = parser.parse_args()
    scenario = Scenario(duration_s=args.duration, road_class="C", speed_kmh=60.0)
    base = controller_config(ControllerKind.SMC_QFT, scenario)
    passive = run_closed_loop(scenario, ControllerKind.PASSIVE).metrics
    print(f"passive seat: SEAT {passive['seat_percent']:.1f} %, "
          f"a_w {passive['seat_aw_mps2']:.3f} m/s^2\n")
    print("| pressure loop [Hz] | spool lag gain | stroke-rate LP [Hz] | look-ahead [ms] | "
          + " | ".join(f"SEAT % at {d * 1e6:.0f} us delay" for d in DELAYS_S)
          + " | spool TV [m/s] (no delay) |")
    print("|---:|---:|---:|---:|" + "---:|" * len(DELAYS_S) + "---:|")
    for bw, lag, lp, ahead in GRID:
        cfg = replace(base, force_loop=ForceLoopParams(pressure_bandwidth_hz=bw,
                                                       spool_lag_gain=lag, prediction_s=ahead),
                      estimator=EstimatorParams(stroke_rate_lowpass_hz=lp))
        cells, tv = [], 0.0
        for delay in DELAYS_S:
            m = run_closed_loop(scenario, ControllerKind.SMC_QFT, cfg,
                                command_delay_s=delay).metrics
            cells.append(f"{m['seat_percent']:.1f}")
            if delay == 0.0:
                tv = m["spool_total_variation_m_per_s"]
        print(f"| {bw} | {lag:g} | {lp} | {ahead * 1e3:g} | " + " | ".join(cells)
              + f" | {tv:.3f} |", flush=True)


if __name__ == "__main__":
    main()
