"""A sweep: every controller over every scenario of a set, through the engine.

Outputs in the study directory: `runs/` (the Parquet dataset, one row per run, written as runs
finish), `sweep.csv` (the same rows, in set order, controllers side by side), `summary.json`
(per controller: percentiles, worst case, end-stop runs, failures) and `sweep.png` (a grid: bars
per case; a Monte Carlo set: the histogram of SEAT % per controller).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from firmware_py.runtime.command import write_atomic
from plant_emulator.study.dataset import RunDataset
from plant_emulator.study.engine import Engine
from plant_emulator.study.runs import RunSpec, canonical_json, provenance
from plant_emulator.study.sets import ScenarioSet
from plant_emulator.study.summary import json_safe, stats

_GRID_LABELS = {"road_class": "class", "speed_kmh": "km/h", "driver_mass_kg": "kg",
                "road": "road", "duration_s": "s", "command_delay_s": "delay s",
                "accel_noise_mps2": "noise m/s^2", "accel_bias_mps2": "bias m/s^2",
                "scenario_seed": "seed"}


Configured = tuple[dict[str, Any], tuple[tuple[str, float], ...]]


def _config_json(config_tables: dict[str, Any] | None) -> str:
    tables = dict(config_tables or {})
    ctl = dict(tables.pop("controller", {}))
    ctl.pop("kind", None)
    if ctl:
        tables["controller"] = ctl
    return canonical_json(tables)


def sweep_specs(scenario_set: ScenarioSet, controllers: list[str],
                config_tables: dict[str, Any] | None = None,
                plant_values: tuple[tuple[str, float], ...] = (),
                per_controller: dict[str, Configured] | None = None) -> list[RunSpec]:
    """One run per (scenario, controller), in set order; every controller sees the same
    scenarios (common random numbers). `config_tables`: seat-controller TOML tables for all of
    them ([controller] kind left out: each row's controller is its own); `per_controller`:
    (tables, plant values) of a controller that has its own (its tuned configuration)."""
    own = {c: (_config_json(t), p) for c, (t, p) in (per_controller or {}).items()}
    common = (_config_json(config_tables), plant_values)
    return [RunSpec(draw, c, *own.get(c, common))
            for draw in scenario_set.draws() for c in controllers]


def tuned_configurations(folder: Path, controllers: list[str], vehicle: str
                         ) -> dict[str, Configured]:
    """Each controller's tuned configuration from a `seat-sim tune` output: folder/<controller>/
    best.toml (every controller field written, so it means what it meant when tuned even if
    the shipped defaults have changed since) and, from report.json, the chosen trial's plant
    values (the passive seat's damper, which best.toml states only in a comment).

    Raises:
        UsageError: a controller without a chosen trial there, or tuned on another vehicle.
    """
    import tomllib

    from firmware_py.core.errors import ConfigError, UsageError
    from plant_emulator.study.cli import config_tables

    out: dict[str, Configured] = {}
    for c in controllers:
        path = folder / c / "report.json"
        try:
            report = json.loads(path.read_text())
        except OSError as err:
            raise UsageError(f"--tuned {folder}: {c}: {path}: {err.strerror or err} (a "
                             f"`seat-sim tune --controllers ...{c}...` output)") from err
        except ValueError as err:
            raise UsageError(f"--tuned {folder}: {path}: not valid JSON: {err}") from err
        chosen = report.get("chosen") or {}
        best = folder / c / "best.toml"
        if not chosen or not best.is_file():
            raise UsageError(f"--tuned {folder}: {c}: no chosen trial (no feasible trial: "
                             f"{path} has no 'chosen', or {best} is missing)")
        tuned_on = (report.get("set") or {}).get("vehicle")
        if tuned_on != vehicle:
            raise UsageError(f"--tuned {folder}: {c} was tuned on the {tuned_on} vehicle, this "
                             f"sweep runs the {vehicle}")
        try:
            kind = tomllib.loads(best.read_text()).get("controller", {}).get("kind")
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"--tuned {best}: not valid TOML: {err}") from err
        if kind != c:
            raise UsageError(f"--tuned {best}: its [controller] kind is {kind!r}, not {c!r}")
        plant = chosen.get("plant_values")
        if plant is None:  # a report from before plant_values were written: the params
            plant = [(k[len("plant."):], v) for k, v in chosen.get("params", {}).items()
                     if k.startswith("plant.")]
        out[c] = (config_tables(best, vehicle), tuple((f, float(v)) for f, v in plant))
    return out


def run_sweep(engine: Engine, scenario_set: ScenarioSet, controllers: list[str], out: Path,
              config_tables: dict[str, Any] | None = None,
              plant_values: tuple[tuple[str, float], ...] = (),
              per_controller: dict[str, Configured] | None = None) -> str:
    """Run the sweep into `out` (module docstring); returns the summary table's text."""
    specs = sweep_specs(scenario_set, controllers, config_tables, plant_values, per_controller)
    dataset = RunDataset(out / "runs")
    rows = engine.run(specs, dataset, desc=f"sweep {scenario_set.name}")
    # a stored row keeps the provenance of the study that ran it first; this sweep's own
    # scenario index and set name are what its CSV should show
    ordered = [{**rows[s.run_id], **provenance(s)} for s in specs]
    write_atomic(out / "sweep.csv", _csv(ordered))
    by_controller = {c: stats([r for r in ordered if r["controller"] == c])
                     for c in controllers}
    summary = {"set": scenario_set.describe(), "controllers": by_controller,
               "dataset": "runs/ (Parquet parts: pyarrow.dataset.dataset('runs'))"}
    write_atomic(out / "summary.json", json.dumps(json_safe(summary), indent=2) + "\n")
    grid = list(scenario_set.grid)
    if scenario_set.runs == 1 and grid:
        table = grid_table(ordered, controllers, grid)
        grid_figure(ordered, controllers, grid, out / "sweep.png")
    else:
        table = stats_table(by_controller)
        from plant_emulator.study.report import histogram

        histogram({c: [r for r in ordered if r["controller"] == c] for c in controllers},
                  "seat_percent", out / "sweep.png",
                  f"{scenario_set.name}: {len(scenario_set)} scenarios")
    return table


def _csv(rows: list[dict[str, Any]]) -> str:
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(keys), restval="")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _cell(r: dict[str, Any]) -> str:
    if r["status"] != "ok":
        return r["status"]
    return f"{r['seat_percent']:.1f} ({r['seat_aw_mps2']:.3f})"


def grid_table(rows: list[dict[str, Any]], controllers: list[str], grid: list[str]) -> str:
    """Markdown: one line per grid case, SEAT % (a_w) per controller, end-stop hits."""
    head = ("| " + " | ".join(_GRID_LABELS.get(g, g) for g in grid) + " | "
            + " | ".join(f"{c} SEAT % (a_w)" for c in controllers) + " | end-stop hits |")
    lines = [head, "|---" * (len(grid) + len(controllers) + 1) + "|"]
    by_case: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(tuple(r[g] for g in grid), {})[r["controller"]] = r
    for case, runs in by_case.items():
        hits = "/".join(str(runs[c]["endstop_hits"]) if runs[c]["status"] == "ok" else "-"
                        for c in controllers)
        lines.append("| " + " | ".join(f"{v:g}" if isinstance(v, float) else str(v)
                                       for v in case) + " | "
                     + " | ".join(_cell(runs[c]) for c in controllers) + f" | {hits} |")
    return "\n".join(lines)


def stats_table(by_controller: dict[str, dict[str, Any]]) -> str:
    """Markdown: per controller, SEAT % p50/p90/max, a_w p90, end-stop runs, failures."""
    lines = ["| controller | runs | SEAT % p50 | p90 | max | a_w p90 m/s^2 | VDV p90 | "
             "end-stop runs | power mean W | failed/lost |", "|---" * 10 + "|"]
    for c, s in by_controller.items():
        lines.append(
            f"| {c} | {s['runs']} | {s['seat_percent_p50']:.1f} | {s['seat_percent_p90']:.1f} | "
            f"{s['seat_percent_max']:.1f} | {s['seat_aw_mps2_p90']:.3f} | {s['seat_vdv_p90']:.3f}"
            f" | {s['runs_with_endstop_hits']} | {s['hydraulic_power_mean_w']:.0f} | "
            f"{s['failed']}/{s['lost']} |")
    return "\n".join(lines)


def grid_figure(rows: list[dict[str, Any]], controllers: list[str], grid: list[str],
                path: Path) -> None:
    """Bars of SEAT % per grid case and controller (failed runs: no bar, marked x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    by_case: dict[tuple[Any, ...], dict[str, dict[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(tuple(r[g] for g in grid), {})[r["controller"]] = r
    cases = list(by_case)
    x = np.arange(len(cases))
    width = 0.8 / len(controllers)
    fig, ax = plt.subplots(figsize=(max(8, len(cases) * 0.6), 4.5))
    for i, c in enumerate(controllers):
        values = [by_case[case][c]["seat_percent"] if by_case[case][c]["status"] == "ok"
                  else np.nan for case in cases]
        ax.bar(x + i * width, values, width, label=c)
        for j, v in enumerate(values):
            if not np.isfinite(v):
                ax.plot(x[j] + i * width, 0, "rx")
    ax.axhline(36.2, color="k", ls="--", lw=0.8, label="best active seat, field (36.2 %)")
    ax.set_xticks(x + 0.4 - width / 2)
    ax.set_xticklabels(["\n".join(f"{v:g}" if isinstance(v, float) else str(v) for v in case)
                        for case in cases], fontsize=7)
    ax.set_xlabel(" / ".join(_GRID_LABELS.get(g, g) for g in grid))
    ax.set_ylabel("SEAT % (Wk a_w seat / floor)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
