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
from plant_emulator.study.sets import PLANT_FIELDS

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


def engine_from_args(args: argparse.Namespace) -> Any:
    from plant_emulator.study.engine import Engine

    if args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    return Engine(scheduler=args.scheduler, workers=args.workers,
                  progress=getattr(args, "quiet", 0) == 0)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, metavar="TOML",
                   help="a seat-controller configuration for every run (its [controller] kind "
                   "is each run's own; e.g. a tuned best.toml)")
    p.add_argument("--plant", action="append", default=[], metavar="FIELD=VALUE",
                   help="set a plant parameter for every run, e.g. "
                   "truck.seat_damping_ns_per_m=1200 (the passive seat's damper; repeatable)")


def config_tables(path: Path | None) -> dict[str, Any]:
    """The TOML tables of a seat-controller configuration, checked by its own loader.

    Raises:
        ConfigError: unreadable, not TOML, or a field the firmware would refuse (named).
    """
    if path is None:
        return {}
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"--config {path}: {err.strerror or err}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"--config {path}: not valid TOML: {err}") from err
    try:
        parse_config(data)
    except ConfigError as err:
        raise ConfigError(f"--config {path}: {err}") from None
    return {k: v for k, v in data.items() if k not in NOT_SIMULATED}


def plant_values(items: list[str]) -> tuple[tuple[str, float], ...]:
    """--plant FIELD=VALUE pairs, checked against the plant's fields and its validation.

    Raises:
        UsageError: not FIELD=VALUE, an unknown field, or a value the plant refuses.
    """
    out: dict[str, float] = {}
    for item in items:
        field, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--plant {item!r}: expected FIELD=VALUE")
        if field not in PLANT_FIELDS:
            raise UsageError(f"--plant {field}: unknown field; known: {', '.join(PLANT_FIELDS)}")
        try:
            out[field] = float(value)
        except ValueError:
            raise UsageError(f"--plant {field}: not a number: {value!r}") from None
    values = tuple(sorted(out.items()))
    _check_plant(values)
    return values


def _check_plant(values: tuple[tuple[str, float], ...]) -> None:
    import dataclasses

    from plant_emulator.physics.model import PlantParams

    params = PlantParams()
    parts = {"truck": params.truck, "hydraulics": params.hydraulics}
    for field, value in values:
        part, name = field.split(".", 1)
        try:
            parts[part] = dataclasses.replace(parts[part], **{name: value})
        except ConfigError as err:
            raise UsageError(f"--plant {err}") from None
