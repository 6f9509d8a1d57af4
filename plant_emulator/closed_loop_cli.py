"""seat-sim run and seat-sim sweep: the closed loop in one process; a set of runs on Dask."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from firmware_py.core.controllers import ControllerKind
from firmware_py.core.errors import ConfigError, UsageError
from firmware_py.runtime.command import prepare_output_dir, write_atomic
from plant_emulator.scenario import (
    VEHICLES,
    Scenario,
    add_scenario_arguments,
    scenario_from_args,
)
from plant_emulator.study.cli import (
    add_engine_arguments,
    add_run_arguments,
    check_engine_arguments,
    config_tables,
    engine_from_args,
    plant_values,
)
from plant_emulator.study.sets import ScenarioSet, grid_set, load_set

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
        "sweep", help="every controller over a scenario set (a grid or a Monte Carlo set) on Dask",
        description="Run every controller over every scenario of a set, on an embedded Dask "
        "LocalCluster (--workers) or an existing cluster (--scheduler), and write the run "
        "dataset (runs/, Parquet, one row per run as it finishes), sweep.csv, summary.json and "
        "sweep.png into --out. Without --set, the grid of --road-classes x --speeds x --masses. "
        "Run it again on the same --out to resume: finished runs are not repeated. "
        "See docs/STUDIES.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sweep.add_argument("--out", type=Path, required=True)
    sweep.add_argument("--set", dest="scenario_set", default=None, metavar="TOML|NAME",
                       help="a scenario set (a TOML file, or a shipped set's name: "
                       "robustness, tuning); replaces the grid flags below")
    sweep.add_argument("--controllers", default="passive,skyhook,smc_qft")
    g = sweep.add_argument_group("the grid (without --set)")
    g.add_argument("--road-classes", default=None, help="default: B,C,D")
    g.add_argument("--speeds", default=None, help="km/h; default: 60,90")
    g.add_argument("--masses", default=None, help="kg; default: 50,75,100")
    g.add_argument("--duration", type=float, default=None, help="s; default: 20")
    g.add_argument("--seed", type=int, default=None,
                   help="road and sensor-noise seed of every grid run; default: 1")
    g.add_argument("--command-delay-us", type=float, default=None,
                   help="sensor sampling -> new command at the valve; default: 0")
    g.add_argument("--vehicle", choices=VEHICLES, default=None,
                   help="truck: the credible truck (docs/VEHICLE.md); paper: the paper's; "
                   f"default: {Scenario().vehicle}")
    add_run_arguments(sweep)
    sweep.add_argument("--tuned", type=Path, default=None, metavar="DIR",
                       help="each controller runs its tuned configuration from DIR, the output "
                       "of `seat-sim tune --controllers ...` (DIR/<controller>/best.toml, and "
                       "from DIR/<controller>/report.json the chosen trial's plant values: the "
                       "passive seat's damper); not with --config or --plant")
    add_engine_arguments(sweep)
    sweep.set_defaults(func=_cmd_sweep)


def _cmd_run(args: argparse.Namespace) -> int:
    from plant_emulator.closed_loop import run_closed_loop
    from plant_emulator.plots import spectra, time_traces

    scenario = scenario_from_args(args)
    prepare_output_dir(args.out, "--out")  # before the run, not after it
    result = run_closed_loop(scenario, ControllerKind(args.controller),
                             command_delay_s=args.command_delay_us * 1e-6)
    write_atomic(args.out / "metrics.json", json.dumps(result.metrics, indent=2) + "\n")
    title = f"{args.controller}, {scenario.label()}, {args.driver_mass:g} kg"
    time_traces(result.log, args.out / "traces.png", title)
    spectra(result.log, args.out / "spectra.png", title)
    width = max(len(k) for k in result.metrics)
    for key, value in result.metrics.items():
        print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float) else
              f"{key:<{width}}  {value}")
    print(f"wrote {args.out}/metrics.json, traces.png, spectra.png")
    return 0


_GRID_DEFAULTS: dict[str, Any] = {"road_classes": "B,C,D", "speeds": "60,90",
                                  "masses": "50,75,100", "duration": 20.0, "seed": 1,
                                  "command_delay_us": 0.0, "vehicle": Scenario().vehicle}


def _sweep_set(args: argparse.Namespace) -> ScenarioSet:
    """The --set, or the grid its flags describe (the sweep before sets: same scenarios)."""
    given = [k for k in _GRID_DEFAULTS if getattr(args, k) is not None]
    if args.scenario_set is not None:
        if given:
            raise UsageError(f"--{given[0].replace('_', '-')}: a grid flag; the grid comes "
                             f"from --set {args.scenario_set} (leave the flag out)")
        return load_set(args.scenario_set)
    g = {k: getattr(args, k) if getattr(args, k) is not None else v
         for k, v in _GRID_DEFAULTS.items()}

    def numbers(option: str, text: str) -> list[float]:
        try:
            return [float(v) for v in text.split(",")]
        except ValueError:
            raise UsageError(f"--{option}: comma-separated numbers, got {text!r}") from None

    try:
        return grid_set(
            "grid", seed=0, vehicle=g["vehicle"],
            road_class=[c.strip().upper() for c in g["road_classes"].split(",")],
            speed_kmh=numbers("speeds", g["speeds"]),
            driver_mass_kg=numbers("masses", g["masses"]),
            duration_s=[float(g["duration"])], scenario_seed=[int(g["seed"])],
            command_delay_s=[float(g["command_delay_us"]) * 1e-6])
    except ConfigError as err:
        raise UsageError(f"sweep grid: {err}") from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    from plant_emulator.study.sweep import run_sweep, tuned_configurations

    controllers = [c.strip() for c in args.controllers.split(",")]
    for c in controllers:
        if c not in KINDS:
            raise UsageError(f"--controllers: {c!r} is not one of {KINDS}")
    scenario_set = _sweep_set(args)
    tables = config_tables(args.config, scenario_set.vehicle)
    plant = plant_values(args.plant, scenario_set.vehicle)
    check_engine_arguments(args)
    tuned = None
    if args.tuned is not None:
        if args.config is not None or args.plant:
            raise UsageError("--tuned: each controller's configuration comes from "
                             f"{args.tuned}; leave out --config and --plant")
        tuned = tuned_configurations(args.tuned, controllers, scenario_set.vehicle)
    prepare_output_dir(args.out, "--out")
    with engine_from_args(args) as engine:
        table = run_sweep(engine, scenario_set, controllers, args.out, tables, plant, tuned)
    print(table)
    print(f"wrote {args.out}/runs/, sweep.csv, summary.json and sweep.png "
          f"({len(scenario_set) * len(controllers)} runs)")
    return 0
