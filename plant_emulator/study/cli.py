"""The study commands' shared options: where the runs go (--workers / --scheduler), a
controller configuration (--config) and plant values (--plant) for every run."""

from __future__ import annotations

import argparse
import os
import tomllib
from pathlib import Path
from typing import Any

from firmware_py.core.errors import ConfigError, UsageError
from firmware_py.runtime.config import parse_config
from plant_emulator.study.sets import plant_fields

# what of a seat-controller TOML does not change a simulated run (and so stays out of the
# run's identity): the bus, the real-time loop's settings, the field log
NOT_SIMULATED = ("bus", "loop", "log_dir")


def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("where the runs go (Dask)")
    g.add_argument("--workers", "--jobs", dest="workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (one thread each) of the embedded LocalCluster")
    g.add_argument("--scheduler", metavar="tcp://HOST:8786", default=None,
                   help="use this Dask scheduler's workers instead (they need only this package "
                   "installed); --workers is then ignored")


def check_engine_arguments(args: argparse.Namespace) -> None:
    """--workers and --scheduler, judged before the command creates its output directory.

    Raises:
        UsageError: a bad value (names the option).
    """
    if args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")


def engine_from_args(args: argparse.Namespace) -> Any:
    from plant_emulator.study.engine import Engine

    check_engine_arguments(args)
    return Engine(scheduler=args.scheduler, workers=args.workers,
                  progress=getattr(args, "quiet", 0) == 0)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, metavar="TOML",
                   help="a seat-controller configuration for every run (its [controller] kind "
                   "is each run's own; e.g. a tuned best.toml)")
    p.add_argument("--plant", action="append", default=[], metavar="FIELD=VALUE",
                   help="set a plant parameter for every run, e.g. "
                   "seat.damping_ns_per_m=1200 (the credible truck's seat damper; on the "
                   "paper's truck truck.seat_damping_ns_per_m; repeatable)")


def config_tables(path: Path | None, vehicle: str) -> dict[str, Any]:
    """The TOML tables of a seat-controller configuration, checked by its own loader against
    `vehicle`'s configuration (what the fields it leaves out take in a run).

    Raises:
        ConfigError: unreadable, not TOML, or a field the firmware would refuse (named).
    """
    from plant_emulator.closed_loop import vehicle_controller

    if path is None:
        return {}
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"--config {path}: {err.strerror or err}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"--config {path}: not valid TOML: {err}") from err
    try:
        parse_config(data, vehicle_controller(vehicle))
    except ConfigError as err:
        raise ConfigError(f"--config {path}: {err}") from None
    return {k: v for k, v in data.items() if k not in NOT_SIMULATED}


def plant_values(items: list[str], vehicle: str) -> tuple[tuple[str, float], ...]:
    """--plant FIELD=VALUE pairs, checked against `vehicle`'s plant fields and validation.

    Raises:
        UsageError: not FIELD=VALUE, an unknown field, or a value the plant refuses.
    """
    known = plant_fields(vehicle)
    out: dict[str, float] = {}
    for item in items:
        field, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--plant {item!r}: expected FIELD=VALUE")
        if field not in known:
            raise UsageError(f"--plant {field}: unknown field of the {vehicle} vehicle; known: "
                             f"{', '.join(known)}")
        try:
            out[field] = float(value)
        except ValueError:
            raise UsageError(f"--plant {field}: not a number: {value!r}") from None
    values = tuple(sorted(out.items()))
    _check_plant(values, vehicle)
    return values


def _check_plant(values: tuple[tuple[str, float], ...], vehicle: str) -> None:
    """Each value through its part's own validation, on `vehicle`'s parameters."""
    import dataclasses

    from plant_emulator.scenario import Scenario, plant_params_for

    params = plant_params_for(Scenario(vehicle=vehicle), False)
    parts: dict[str, Any] = {}
    for field, value in values:
        part, name = field.split(".", 1)
        try:
            parts[part] = dataclasses.replace(parts.get(part, getattr(params, part)),
                                              **{name: value})
        except ConfigError as err:
            raise UsageError(f"--plant {part}.{err}") from None


# --- seat-sim tune ------------------------------------------------------------------------------
def add_tune_command(sub: argparse._SubParsersAction) -> None:
    from plant_emulator.study.summary import AGGREGATES
    from plant_emulator.study.tune import COMFORT_METRICS

    p = sub.add_parser(
        "tune", help="tune a controller with Optuna over a scenario set (several: a fair "
        "comparison)",
        description="Search a controller's parameters with Optuna (TPE, constraints: 0 "
        "end-stop hits, 0 failed runs, optional force and power limits) against a comfort "
        "figure over a scenario set, each trial's runs on Dask; the study lives in --storage "
        "(SQLite in --out by default) so a rerun resumes it. Writes best.toml (seat-controller "
        "--config loads it), report.json, pareto.png, importances.png and holdout.png (the "
        "chosen configuration on a held-out set). With several --controllers, each is tuned "
        "with the same budget on the same set into --out/<controller>/, and compare.md "
        "tabulates them on the held-out set. See docs/STUDIES.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--set", dest="scenario_set", required=True, metavar="TOML|NAME",
                   help="the tuning scenarios (a TOML file or a shipped set: tuning, "
                   "robustness)")
    p.add_argument("--controllers", default="smc_qft",
                   help="one controller, or several for the fair comparison (e.g. "
                   "passive,skyhook,smc_qft)")
    p.add_argument("--trials", type=int, default=30,
                   help="complete trials per controller (the study's total: a rerun resumes)")
    p.add_argument("--objective", choices=COMFORT_METRICS, default="seat_percent")
    p.add_argument("--aggregate", choices=AGGREGATES, default="p90",
                   help="over the set: the worst case (max), a percentile, or the mean")
    p.add_argument("--two-objective", action="store_true",
                   help="minimise comfort and the mean hydraulic power: a Pareto front")
    p.add_argument("--force-limit-n", type=float, default=None,
                   help="constraint: no run's force peak above this")
    p.add_argument("--power-limit-w", type=float, default=None,
                   help="constraint: no run's mean hydraulic power above this")
    p.add_argument("--holdout", default=None, metavar="TOML|NAME",
                   help="the held-out set (default: the tuning set's distributions drawn "
                   "from --holdout-seed, --holdout-runs draws)")
    p.add_argument("--holdout-seed", type=int, default=None,
                   help="default: the tuning set's seed + 1 (new draws: never tuned on)")
    p.add_argument("--holdout-runs", type=int, default=None,
                   help="default: 3x the tuning set's draws")
    p.add_argument("--storage", default=None,
                   help="Optuna RDB storage URL (default: sqlite:///OUT/study.db); a shared "
                   "PostgreSQL/MySQL URL lets several machines work on one study")
    p.add_argument("--study-name", default=None,
                   help="default: <set name>-<controller>")
    p.add_argument("--space", type=Path, default=None, metavar="TOML",
                   help="narrow, widen, pin or add searched parameters (docs/STUDIES.md)")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    p.add_argument("--choose-trial", type=int, default=None,
                   help="write this trial's configuration instead of the chosen one (one "
                   "controller only)")
    add_run_arguments(p)
    add_engine_arguments(p)
    p.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    from firmware_py.core.controllers import ControllerKind
    from firmware_py.runtime.command import prepare_output_dir
    from plant_emulator.study.compare import compare
    from plant_emulator.study.dataset import RunDataset
    from plant_emulator.study.sets import load_set
    from plant_emulator.study.space import load_space_file, space_for
    from plant_emulator.study.tune import check_objective, tune

    kinds = [k.strip() for k in args.controllers.split(",") if k.strip()]
    known = [k.value for k in ControllerKind]
    for k in kinds:
        if k not in known:
            raise UsageError(f"--controllers: {k!r} is not one of {known}")
    if len(set(kinds)) != len(kinds) or not kinds:
        raise UsageError(f"--controllers: one or more distinct controllers, got "
                         f"{args.controllers!r}")
    if args.trials < 1:
        raise UsageError(f"--trials: must be >= 1, got {args.trials}")
    if args.choose_trial is not None and len(kinds) > 1:
        raise UsageError("--choose-trial: with one controller only")
    if args.plant:
        raise UsageError("--plant: not with tune (the passive seat's damper is searched; pin it "
                         "with --space)")
    objective = check_objective(args.objective, args.aggregate, args.force_limit_n,
                                args.power_limit_w, args.two_objective)
    tuning = load_set(args.scenario_set)
    if args.holdout is not None:
        holdout = load_set(args.holdout)
        if args.holdout_seed is not None or args.holdout_runs is not None:
            holdout = holdout.with_seed(args.holdout_seed if args.holdout_seed is not None
                                        else holdout.seed, args.holdout_runs)
    else:
        if args.holdout_runs is not None and args.holdout_runs < 1:
            raise UsageError(f"--holdout-runs: must be >= 1, got {args.holdout_runs}")
        holdout = tuning.with_seed(
            args.holdout_seed if args.holdout_seed is not None else tuning.seed + 1,
            args.holdout_runs or 3 * tuning.runs, name=f"{tuning.name}-holdout")
    if holdout.describe() == tuning.describe():
        raise UsageError("--holdout: the held-out set is the tuning set (give another seed)")
    if holdout.vehicle != tuning.vehicle:
        raise UsageError(f"--holdout: the held-out set runs the {holdout.vehicle} vehicle, the "
                         f"tuning set the {tuning.vehicle}: judge a configuration where it was "
                         "tuned")
    base = config_tables(args.config, tuning.vehicle)
    overrides = load_space_file(args.space)
    spaces = {k: space_for(k, overrides.get(k), tuning.vehicle) for k in kinds}
    check_engine_arguments(args)
    prepare_output_dir(args.out, "--out")
    storage = args.storage or f"sqlite:///{(args.out / 'study.db').resolve()}"
    with engine_from_args(args) as engine:
        if len(kinds) == 1:
            kind = kinds[0]
            outcome = tune(engine, args.out, kind, tuning, holdout, objective, spaces[kind],
                           trials=args.trials, storage=storage,
                           study_name=args.study_name or f"{tuning.name}-{kind}",
                           base_tables=base, dataset=RunDataset(args.out / "runs"),
                           seed=args.seed, choose_trial=args.choose_trial)
            _print_outcome(outcome, args.out)
            return 0 if outcome.best_toml is not None else 1
        table = compare(engine, args.out, spaces, tuning, holdout, objective,
                        trials=args.trials, storage=storage,
                        study_prefix=args.study_name or tuning.name, base_tables=base,
                        seed=args.seed)
    print(table)
    print(f"wrote {args.out}/compare.md, compare.json, compare.png and "
          f"{', '.join(f'{k}/' for k in kinds)}")
    return 0


def _print_outcome(outcome: Any, out: Path) -> None:
    import logging

    if outcome.best_toml is None:
        logging.getLogger("seat").error("no feasible trial (see %s/report.json and pareto.png)",
                                        out)
        return
    c = outcome.tuning
    h = outcome.holdout
    print(f"{outcome.kind}: trial {outcome.chosen_trial} of study {outcome.study_name}: "
          f"tuning objective {c.get('comfort'):.4g}, power {c.get('power_w'):.4g} W")
    print(f"held-out ({h['runs']} runs): SEAT % p50 {h['seat_percent_p50']:.2f}, p90 "
          f"{h['seat_percent_p90']:.2f}, max {h['seat_percent_max']:.2f}; end-stop runs "
          f"{h['runs_with_endstop_hits']}; failed/lost {h['failed']}/{h['lost']}")
    print(f"wrote {outcome.best_toml}, {out}/report.json, pareto.png, importances.png, "
          "holdout.png")
