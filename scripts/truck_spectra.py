#!/usr/bin/env python3
"""The credible truck's seat-surface and cab-floor acceleration spectra, with |Wk|.

Runs the passive air seat, the tuned skyhook and SMC+QFT in the closed loop (the firmware's
ControllerApp, `plant_emulator.closed_loop`) on one scenario and draws the floor's PSD (the
seat base) and each seat's seat-surface PSD (ISO 2631-1's seat point) over |Wk|:

    python scripts/truck_spectra.py [--road-class C] [--speed 60] [--driver-mass 75]
        [--duration 20] [--command-delay-us 570] [--out docs/figures/truck_spectra.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from firmware_py.core.controllers import ControllerKind  # noqa: E402
from firmware_py.fieldlog.comfort import wk_weighting  # noqa: E402
from firmware_py.runtime.timing import CONTROL_PERIOD_S  # noqa: E402
from plant_emulator.closed_loop import run_closed_loop  # noqa: E402
from plant_emulator.plots import _psd  # noqa: E402
from plant_emulator.scenario import Scenario  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--road-class", default="C")
    ap.add_argument("--speed", type=float, default=60.0)
    ap.add_argument("--driver-mass", type=float, default=75.0)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--command-delay-us", type=float, default=570.0)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/truck_spectra.png"))
    args = ap.parse_args()
    scenario = Scenario(road_class=args.road_class, speed_kmh=args.speed,
                        driver_mass_kg=args.driver_mass, duration_s=args.duration)
    fs = 1.0 / CONTROL_PERIOD_S
    fig, ax = plt.subplots(figsize=(8, 4.8))
    floor_drawn = False
    for kind in (ControllerKind.PASSIVE, ControllerKind.SKYHOOK, ControllerKind.SMC_QFT):
        r = run_closed_loop(scenario, kind, command_delay_s=args.command_delay_us * 1e-6)
        late = r.log["t_s"] >= 1.0
        f, p_seat = _psd(r.log["seat_accel_mps2"][late], fs)
        sel = (f >= 0.3) & (f <= 40.0)
        if not floor_drawn:
            _, p_floor = _psd(r.log["floor_accel_mps2"][late], fs)
            ax.loglog(f[sel], p_floor[sel], "k", lw=1.0,
                      label=f"cab floor under the seat, a_w {r.metrics['floor_aw_mps2']:.2f}")
            floor_drawn = True
        ax.loglog(f[sel], p_seat[sel], lw=0.9,
                  label=f"seat surface, {kind.value}: a_w {r.metrics['seat_aw_mps2']:.2f}, "
                  f"SEAT {r.metrics['seat_percent']:.0f} %")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("acceleration PSD [(m/s^2)^2/Hz]")
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    wk = np.array([wk_weighting(float(v)) for v in f[sel]])
    ax2.semilogx(f[sel], wk, "k--", lw=1.0, label="|Wk| (ISO 2631-1)")
    ax2.set_ylabel("|Wk|")
    ax2.set_ylim(0, 1.2)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower left", fontsize=7)
    ax.set_title(f"credible truck, ISO 8608 class {args.road_class} at {args.speed:g} km/h, "
                 f"{args.driver_mass:g} kg, {args.command_delay_us:g} us delay", fontsize=9)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
