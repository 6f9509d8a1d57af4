"""seat-sim run and seat-sim sweep: the closed loop in one process, one run or a grid."""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from firmware_py.core.controllers import ControllerKind
from plant_emulator.scenario import (
    VEHICLES,
    Scenario,
    add_scenario_arguments,
    scenario_from_args,
)

KINDS = [k.value for k in ControllerKind]


def _delay_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--command-delay-us", type=float, default=0.0,
                   help="sensor sampling -> new command at the valve (0: lockstep timing; the "
                   "real-time HIL on this machine measures ~570 us)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser(
        "run", help="one closed-loop run: plant + the firmware's estimator, law, force loop",
        description="Close the loop in one process through exactly the ControllerApp the "
        "firmware runs (safety monitor, estimator, law, force loop), on the 5-DOF truck with "
        "the hydraulic actuator, and write metrics.json and plots into --out.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    run.add_argument("--controller", choices=KINDS, default="smc_qft")
    run.add_argument("--out", type=Path, required=True)
    add_scenario_arguments(run)
    _delay_argument(run)
    run.set_defaults(func=_cmd_run)

    sweep = sub.add_parser(
        "sweep", help="a grid of runs on all cores: CSV and a summary figure",
        description="Run every combination of controllers, road classes, speeds and driver "
        "masses in parallel (one process per core) and write sweep.csv and sweep.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sweep.add_argument("--out", type=Path, required=True)
    sweep.add_argument("--controllers", default="passive,skyhook,smc_qft")
    sweep.add_argument("--road-classes", default="B,C,D")
    sweep.add_argument("--speeds", default="60,90", help="km/h")
    sweep.add_argument("--masses", default="50,75,100", help="kg")
    sweep.add_argument("--duration", type=float, default=20.0)
    sweep.add_argument("--seed", type=int, default=1)
    sweep.add_argument("--vehicle", choices=VEHICLES, default=Scenario().vehicle,
                       help="truck: the credible truck (docs/VEHICLE.md); paper: the paper's")
    sweep.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    _delay_argument(sweep)
    sweep.set_defaults(func=_cmd_sweep)


def _cmd_run(args: argparse.Namespace) -> int:
    from plant_emulator.closed_loop import run_closed_loop
    from plant_emulator.plots import spectra, time_traces

    scenario = scenario_from_args(args)
    result = run_closed_loop(scenario, ControllerKind(args.controller),
                             command_delay_s=args.command_delay_us * 1e-6)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    title = f"{args.controller}, {scenario.label()}, {args.driver_mass:g} kg, {args.vehicle}"
    time_traces(result.log, args.out / "traces.png", title)
    spectra(result.log, args.out / "spectra.png", title)
    width = max(len(k) for k in result.metrics)
    for key, value in result.metrics.items():
        print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float) else
              f"{key:<{width}}  {value}")
    print(f"wrote {args.out}/metrics.json, traces.png, spectra.png")
    return 0


def _one(job: tuple[str, str, float, float, float, int, float, str]) -> dict[str, object]:
    from plant_emulator.closed_loop import run_closed_loop

    kind, road_class, speed, mass, duration, seed, delay_us, vehicle = job
    scenario = Scenario(road="iso", road_class=road_class, speed_kmh=speed,
                        duration_s=duration, driver_mass_kg=mass, seed=seed, vehicle=vehicle)
    m = run_closed_loop(scenario, ControllerKind(kind), command_delay_s=delay_us * 1e-6).metrics
    return {"vehicle": vehicle, "controller": kind, "road_class": road_class,
            "speed_kmh": speed, "driver_mass_kg": mass, **m}


def _cmd_sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    controllers = [c.strip() for c in args.controllers.split(",")]
    for c in controllers:
        if c not in KINDS:
            raise SystemExit(f"seat-sim sweep: --controllers: {c!r} is not one of {KINDS}")
    jobs = list(itertools.product(
        controllers, [c.strip().upper() for c in args.road_classes.split(",")],
        [float(v) for v in args.speeds.split(",")], [float(v) for v in args.masses.split(",")],
        [args.duration], [args.seed], [args.command_delay_us], [args.vehicle]))
    rows = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(_one, job) for job in jobs]
        for fut in tqdm(as_completed(futures), total=len(futures), desc="sweep", unit="run"):
            rows.append(fut.result())
    rows.sort(key=lambda r: (r["road_class"], r["speed_kmh"], r["driver_mass_kg"],
                             controllers.index(r["controller"])))
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _sweep_figure(rows, controllers, args.out / "sweep.png")
    print(_sweep_table(rows, controllers))
    print(f"wrote {args.out}/sweep.csv and sweep.png ({len(rows)} runs)")
    return 0


def _sweep_table(rows: list[dict], controllers: list[str]) -> str:
    head = "| class | km/h | kg | " + " | ".join(f"{c} SEAT % (a_w)" for c in controllers) + \
        " | end-stop hits |"
    lines = [head, "|---" * (4 + len(controllers)) + "|"]
    keyed = {(r["road_class"], r["speed_kmh"], r["driver_mass_kg"], r["controller"]): r
             for r in rows}
    for rc, sp, ms in sorted({(r["road_class"], r["speed_kmh"], r["driver_mass_kg"])
                              for r in rows}):
        cells = []
        hits = []
        for c in controllers:
            r = keyed[(rc, sp, ms, c)]
            cells.append(f"{r['seat_percent']:.1f} ({r['seat_aw_mps2']:.3f})")
            hits.append(str(r["endstop_hits"]))
        lines.append(f"| {rc} | {sp:g} | {ms:g} | " + " | ".join(cells) + " | "
                     + "/".join(hits) + " |")
    return "\n".join(lines)


def _sweep_figure(rows: list[dict], controllers: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cases = sorted({(r["road_class"], r["speed_kmh"], r["driver_mass_kg"]) for r in rows})
    keyed = {(r["road_class"], r["speed_kmh"], r["driver_mass_kg"], r["controller"]): r
             for r in rows}
    x = np.arange(len(cases))
    width = 0.8 / len(controllers)
    fig, ax = plt.subplots(figsize=(max(8, len(cases) * 0.6), 4.5))
    for i, c in enumerate(controllers):
        ax.bar(x + i * width, [keyed[(*case, c)]["seat_percent"] for case in cases], width,
               label=c)
    ax.axhline(36.2, color="k", ls="--", lw=0.8, label="best active seat, field (36.2 %)")
    ax.set_xticks(x + 0.4 - width / 2)
    ax.set_xticklabels([f"{a}\n{b:g}\n{m:g}" for a, b, m in cases], fontsize=7)
    ax.set_xlabel("ISO 8608 class / km/h / driver kg")
    ax.set_ylabel("SEAT % (Wk a_w seat / floor)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
