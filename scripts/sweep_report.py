#!/usr/bin/env python3
"""A `seat-sim sweep` CSV as the README's comfort table, with the issue's targets judged.

Per case: SEAT % (seat a_w) of each controller, then each active controller's mean hydraulic
power (P_s x mean supply flow) and peak stroke, and the end-stop hits. Then the verdicts on
the credible truck's targets: SMC+QFT SEAT <= 30 % on class C at 60-90 km/h for every mass,
at least 15 % (relative) below the tuned skyhook there, and no end-stop hit anywhere.

    python scripts/sweep_report.py out/sweep/sweep.csv
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def main() -> int:
    rows = list(csv.DictReader(open(Path(sys.argv[1]))))  # noqa: SIM115
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    keyed = {(r["road_class"], float(r["speed_kmh"]), float(r["driver_mass_kg"]),
              r["controller"]): r for r in rows}
    cases = sorted({k[:3] for k in keyed})
    active = [c for c in controllers if c != "passive"]
    head = ("| class | km/h | kg | " + " | ".join(f"{c} SEAT % (a_w)" for c in controllers)
            + " | " + " | ".join(f"{c} power [W] / stroke [mm]" for c in active)
            + " | end-stop hits |")
    print(head)
    print("|---" * (3 + len(controllers) + len(active) + 1) + "|")
    for case in cases:
        rs = [keyed[(*case, c)] for c in controllers]
        cells = [f"{float(r['seat_percent']):.1f} ({float(r['seat_aw_mps2']):.3f})" for r in rs]
        effort = [f"{float(keyed[(*case, c)]['hydraulic_power_mean_w']):.0f} / "
                  f"{1e3 * float(keyed[(*case, c)]['stroke_peak_m']):.0f}" for c in active]
        hits = "/".join(str(int(float(r["endstop_hits"]))) for r in rs)
        print(f"| {case[0]} | {case[1]:g} | {case[2]:g} | " + " | ".join(cells) + " | "
              + " | ".join(effort) + f" | {hits} |")
    if "smc_qft" in controllers and "skyhook" in controllers:
        target = [c for c in cases if c[0] == "C"]
        smc = [float(keyed[(*c, "smc_qft")]["seat_percent"]) for c in target]
        sky = [float(keyed[(*c, "skyhook")]["seat_percent"]) for c in target]
        gain = [1.0 - s / k for s, k in zip(smc, sky, strict=True)]
        hits = sum(int(float(r["endstop_hits"])) for r in rows if r["controller"] == "smc_qft")
        print()
        print(f"- SMC+QFT SEAT <= 30 % on class C, every speed and mass: "
              f"{'met' if max(smc) <= 30.0 else 'NOT met'} (worst {max(smc):.1f} %, best "
              f"{min(smc):.1f} %)")
        print(f"- SMC+QFT at least 15 % below the tuned skyhook on class C: "
              f"{'met' if min(gain) >= 0.15 else 'NOT met'} (relative gain "
              f"{100 * min(gain):.0f} to {100 * max(gain):.0f} %)")
        print(f"- no end-stop hit (SMC+QFT, every case): {'met' if hits == 0 else 'NOT met'} "
              f"({hits} hits)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
