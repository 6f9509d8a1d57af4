"""The fair comparison: each controller tuned with the same budget on the same scenario set,
then every tuned configuration (and each firmware default beside it) judged on one held-out
set, which no tuning saw. One table says which configuration each row comes from.

Same budget: the same number of complete trials, the same sampler and seed, the same objective
and constraints, the same tuning scenarios (common random numbers: every controller meets the
same drivers, roads and errors). What differs is only what each controller can tune (its
search space, `space.spaces(vehicle)`): the passive seat has one parameter, its damper; that is the
passive seat's whole design freedom, not a handicap of the comparison.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from firmware_py.runtime.command import write_atomic
from plant_emulator.study.dataset import RunDataset
from plant_emulator.study.engine import Engine
from plant_emulator.study.report import histogram
from plant_emulator.study.sets import ScenarioSet
from plant_emulator.study.space import SearchSpace
from plant_emulator.study.summary import json_safe, stats
from plant_emulator.study.tune import Objective, TuneOutcome, defaults_label, tune


def compare(engine: Engine, out: Path, spaces: dict[str, SearchSpace],
            scenario_set: ScenarioSet, holdout_set: ScenarioSet, objective: Objective, *,
            trials: int, storage: str, study_prefix: str, base_tables: dict[str, Any],
            seed: int = 0) -> str:
    """Tune every controller of `spaces` into out/<kind>/, judge them on `holdout_set`, and
    write compare.md, compare.json and compare.png into `out`; returns the table."""
    dataset = RunDataset(out / "runs")
    outcomes: list[TuneOutcome] = []
    for kind, space in spaces.items():
        outcomes.append(tune(engine, out / kind, kind, scenario_set, holdout_set, objective,
                             space, trials=trials, storage=storage,
                             study_name=f"{study_prefix}-{kind}", base_tables=base_tables,
                             dataset=dataset, seed=seed))
    rows = []
    for o in outcomes:
        if o.best_toml is not None:
            rows.append({"controller": o.kind,
                         "configuration": f"tuned: {o.best_toml.relative_to(out)} (study "
                         f"{o.study_name}, trial {o.chosen_trial})",
                         **stats(o.holdout_rows)})
        else:
            rows.append({"controller": o.kind, "configuration": "tuned: no feasible trial",
                         **stats([])})
        rows.append({"controller": o.kind,
                     "configuration": defaults_label(scenario_set.vehicle),
                     **stats(o.default_rows)})
    table = compare_table(rows, objective, scenario_set, holdout_set, trials)
    write_atomic(out / "compare.md", table + "\n")
    write_atomic(out / "compare.json", json.dumps(json_safe({
        "objective": objective.describe(), "trials_per_controller": trials,
        "set": scenario_set.describe(), "holdout_set": holdout_set.describe(),
        "rows": rows}), indent=2) + "\n")
    histogram({f"{o.kind} tuned": o.holdout_rows for o in outcomes if o.best_toml is not None},
              objective.metric, out / "compare.png",
              f"held-out {holdout_set.name}: {len(holdout_set)} scenarios; each controller "
              f"tuned with {trials} trials on {scenario_set.name}")
    return table


def compare_table(rows: list[dict[str, Any]], objective: Objective, scenario_set: ScenarioSet,
                  holdout_set: ScenarioSet, trials: int) -> str:
    lines = [
        f"Held-out set {holdout_set.name!r} ({len(holdout_set)} scenarios, seed "
        f"{holdout_set.seed}); each controller tuned with {trials} trials on "
        f"{scenario_set.name!r} ({len(scenario_set)} scenarios, seed {scenario_set.seed}) for "
        f"{objective.label}" + (" and mean hydraulic power" if objective.two_objective else "")
        + ", 0 end-stop hits"
        + (f", force peak <= {objective.force_limit_n:g} N" if objective.force_limit_n else "")
        + (f", mean power <= {objective.power_limit_w:g} W per run"
           if objective.power_limit_w else "") + ".",
        "",
        "| controller | configuration | SEAT % p50 | p90 | max | a_w p90 m/s^2 | VDV p90 | "
        "end-stop runs | power mean W | force peak max N | failed/lost |",
        "|---" * 11 + "|"]

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None or v != v else format(v, fmt)

    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['configuration']} | {f(r['seat_percent_p50'], '.1f')} | "
            f"{f(r['seat_percent_p90'], '.1f')} | {f(r['seat_percent_max'], '.1f')} | "
            f"{f(r['seat_aw_mps2_p90'], '.3f')} | {f(r['seat_vdv_p90'], '.3f')} | "
            f"{r['runs_with_endstop_hits']} | {f(r['hydraulic_power_mean_w'], '.0f')} | "
            f"{f(r['force_peak_max_n'], '.0f')} | {r['failed']}/{r['lost']} |")
    return "\n".join(lines)
