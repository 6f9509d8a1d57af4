"""`seat-sim tune`: Optuna searches a controller's parameters over a scenario set, every trial's
runs on the study engine (Dask); then the chosen configuration is judged on a held-out set.

* Objective: a comfort figure (SEAT %, a_w or VDV) aggregated over the set: the worst case or a
  high percentile (p90 by default: the worst case of a few dozen runs is one run, and a tuner
  that chases one run overfits it). Two-objective mode adds the mean hydraulic power over the
  set, and the study's Pareto front is the trade between comfort and effort.
* Constraints (Optuna's `Trial.set_constraint`; a trial is feasible when every one is <= 0): the
  end-stop hits summed over the set (0 allowed), the runs that failed or were lost (0 allowed),
  the largest force peak over a --force-limit-n, the largest per-run mean power over a
  --power-limit-w.
* Storage: Optuna's RDB storage, SQLite in the output directory by default; several `seat-sim
  tune` processes (or machines, with a shared PostgreSQL/MySQL URL in --storage) with the same
  study name work on one study. --trials is the study's total of complete trials: run the
  command again to resume or extend it. A trial interrupted by Ctrl-C is marked failed and its
  parameters queued again, so the resumed study evaluates them first, with the runs that had
  finished taken from the dataset.
* The chosen trial: the feasible trial with the best objective (two-objective: the feasible
  Pareto trial with the best comfort; --choose-trial N picks another). Its configuration is
  written as best.toml, which `seat-controller --config` loads (checked by its own loader
  before writing).
"""

from __future__ import annotations

import json
import logging
import math
import time
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.core.errors import UsageError
from firmware_py.runtime.command import to_toml, write_atomic
from firmware_py.runtime.config import parse_config
from plant_emulator.study.dataset import RunDataset
from plant_emulator.study.engine import Engine
from plant_emulator.study.report import histogram, importance_figure, pareto_figure
from plant_emulator.study.runs import RunSpec, canonical_json
from plant_emulator.study.sets import ScenarioSet
from plant_emulator.study.space import SearchSpace
from plant_emulator.study.summary import aggregate, json_safe, stats

log = logging.getLogger("seat.study")

COMFORT_METRICS = ("seat_percent", "seat_aw_mps2", "seat_vdv")
_PENALTY = 1e9  # the objective of a trial none of whose runs finished (it is infeasible too)


def _optuna() -> Any:
    try:
        import optuna
    except ImportError as err:
        raise UsageError("seat-sim tune needs Optuna: pip install "
                         "'active-truck-seat[study]'") from err
    return optuna


@dataclass(frozen=True, slots=True)
class Objective:
    """What a trial is judged by (module docstring)."""

    metric: str = "seat_percent"
    aggregate: str = "p90"
    two_objective: bool = False
    force_limit_n: float | None = None
    power_limit_w: float | None = None

    @property
    def directions(self) -> list[str]:
        return ["minimize", "minimize"] if self.two_objective else ["minimize"]

    @property
    def label(self) -> str:
        return f"{self.metric} {self.aggregate} over the set"

    def describe(self) -> dict[str, Any]:
        return {"metric": self.metric, "aggregate": self.aggregate,
                "two_objective": self.two_objective, "force_limit_n": self.force_limit_n,
                "power_limit_w": self.power_limit_w}

    def evaluate(self, rows: list[dict[str, Any]]) -> dict[str, Any]:
        """values, constraints and the figures behind them, for one trial's rows."""
        ok = [r for r in rows if r["status"] == "ok"]
        comfort = aggregate((r[self.metric] for r in ok), self.aggregate)
        power = aggregate((r["hydraulic_power_mean_w"] for r in ok), "mean")
        force_max = aggregate((r["force_peak_n"] for r in ok), "max")
        power_max = aggregate((r["hydraulic_power_mean_w"] for r in ok), "max")
        hits = float(sum(r["endstop_hits"] for r in ok))
        not_ok = float(len(rows) - len(ok))
        constraints = [
            hits, not_ok,
            (force_max - self.force_limit_n) if self.force_limit_n is not None else -1.0,
            (power_max - self.power_limit_w) if self.power_limit_w is not None else -1.0]
        constraints = [_PENALTY if not math.isfinite(c) else c for c in constraints]
        comfort_value = comfort if math.isfinite(comfort) else _PENALTY
        power_value = power if math.isfinite(power) else _PENALTY
        values = [comfort_value, power_value] if self.two_objective else [comfort_value]
        return {"values": values, "constraints": constraints, "comfort": comfort_value,
                "power_w": power_value, "force_peak_max_n": force_max,
                "power_max_w": power_max, "endstop_hits": hits, "not_ok_runs": not_ok,
                "feasible": all(c <= 0 for c in constraints)}


CONSTRAINTS = ("endstop_hits", "not_ok_runs", "force_over_limit_n", "power_over_limit_w")


@dataclass
class TuneOutcome:
    kind: str
    study_name: str
    storage: str
    chosen_trial: int | None
    best_toml: Path | None
    config_tables: dict[str, Any]
    plant_values: tuple[tuple[str, float], ...]
    tuning: dict[str, Any]
    holdout: dict[str, Any]
    holdout_rows: list[dict[str, Any]]
    default_rows: list[dict[str, Any]]


def open_study(storage: str, study_name: str, kind: str, scenario_set: ScenarioSet,
               objective: Objective, space: SearchSpace, base_tables: dict[str, Any],
               seed: int) -> Any:
    """Create or load the study; a loaded one must have been made for the same controller,
    set, objective and space (otherwise its trials answer another question).

    Raises:
        UsageError: the stored study was made for something else (says what differs).
    """
    optuna = _optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # multivariate TPE: the gains interact (lambda and eta both set k); constant liar: trials in
    # flight together (a cluster's worth) are not all sampled at the same point
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                         n_startup_trials=8)
    try:
        study = optuna.create_study(storage=storage, study_name=study_name,
                                    directions=objective.directions, sampler=sampler,
                                    load_if_exists=True)
    except ValueError as err:  # directions differ from the stored study's
        raise UsageError(f"--study-name {study_name}: {err}") from err
    except Exception as err:  # noqa: BLE001 - SQLAlchemy's errors: bad URL, unreachable DB
        raise UsageError(f"--storage {storage}: {type(err).__name__}: {err}") from err
    made_for: dict[str, Any] = {
        "kind": kind, "set": json.loads(canonical_json(scenario_set.describe())),
        "objective": objective.describe(), "space": space.describe(),
        "base_config": json.loads(canonical_json(base_tables))}
    stored = {k: study.user_attrs.get(k) for k in made_for}
    if all(v is None for v in stored.values()):
        for k, v in made_for.items():
            study.set_user_attr(k, v)
        # the first trial is the configuration as it ships: tuning starts from it, and the
        # chosen configuration is never worse than it on the tuning set
        study.enqueue_trial(space.defaults(base_tables))
    else:
        for k, v in made_for.items():
            if stored[k] != v:
                raise UsageError(f"--study-name {study_name}: the study in {storage} was made "
                                 f"for another {k} ({stored[k]!r}); use another --study-name "
                                 "or --out")
    return study


def _trial_specs(kind: str, scenario_set: ScenarioSet, tables: dict[str, Any],
                 plant: tuple[tuple[str, float], ...], trial: int | None,
                 label: str = "") -> list[RunSpec]:
    config = canonical_json(tables)
    return [RunSpec(draw, kind, config, plant, trial=trial, label=label)
            for draw in scenario_set.draws()]


def optimize(study: Any, engine: Engine, dataset: RunDataset, kind: str,
             scenario_set: ScenarioSet, objective: Objective, space: SearchSpace,
             base_tables: dict[str, Any], trials: int) -> int:
    """Run trials until the study has `trials` complete ones; returns how many ran here."""
    optuna = _optuna()
    complete = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    todo = max(0, trials - complete)
    if todo == 0:
        return 0
    draws = len(scenario_set)
    pending: dict[int, tuple[Any, list[dict[str, Any]]]] = {}
    told = 0

    def complete_now() -> int:
        return len(study.get_trials(deepcopy=False,
                                    states=(optuna.trial.TrialState.COMPLETE,)))

    def source() -> Iterator[RunSpec]:
        for _ in range(todo):
            # other processes may work on the same study: stop when it has its budget
            if complete_now() + len(pending) >= trials:
                return
            trial = study.ask()
            values = space.suggest(trial)
            tables, plant = space.to_run(values, base_tables)
            trial.set_user_attr("config", tables)
            trial.set_user_attr("plant_values", [list(v) for v in plant])
            pending[trial.number] = (trial, [])
            yield from _trial_specs(kind, scenario_set, tables, plant, trial.number)

    try:
        for spec, row in engine.stream(source(), dataset, total=todo * draws,
                                       desc=f"tune {kind}"):
            assert spec.trial is not None
            trial, rows = pending[spec.trial]
            rows.append(row)
            if len(rows) < draws:
                continue
            result = objective.evaluate(rows)
            for name, value in zip(CONSTRAINTS, result["constraints"], strict=True):
                trial.set_constraint(name, value)
            for key in ("constraints", "comfort", "power_w", "force_peak_max_n", "power_max_w",
                        "endstop_hits", "not_ok_runs", "feasible"):
                trial.set_user_attr(key, json_safe(result[key]))
            study.tell(trial, result["values"])
            del pending[spec.trial]
            told += 1
            log.debug("trial %d: %s = %.4g, feasible %s", trial.number, objective.label,
                      result["comfort"], result["feasible"])
    finally:
        # an interrupted trial: failed, and queued again so that a resumed study evaluates it
        # first (its finished runs then come from the dataset)
        for trial, _ in pending.values():
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
            study.enqueue_trial(trial.params, skip_if_exists=True)
    return told


def trial_points(study: Any) -> list[dict[str, Any]]:
    optuna = _optuna()
    return [{"trial": t.number, "comfort": t.user_attrs.get("comfort"),
             "power_w": t.user_attrs.get("power_w"), "feasible": bool(t.user_attrs.get("feasible")),
             "params": t.params}
            for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if t.user_attrs.get("comfort") is not None]


def pareto_front(points: list[dict[str, Any]]) -> list[int]:
    """The feasible trials no other feasible trial beats on both comfort and power."""
    feasible = [p for p in points if p["feasible"]]
    front = []
    for p in feasible:
        dominated = any(q["comfort"] <= p["comfort"] and q["power_w"] <= p["power_w"]
                        and (q["comfort"] < p["comfort"] or q["power_w"] < p["power_w"])
                        for q in feasible)
        if not dominated:
            front.append(p["trial"])
    return sorted(front)


def choose(points: list[dict[str, Any]], front: list[int], two_objective: bool,
           wanted: int | None) -> int | None:
    """The chosen trial (module docstring); None when no trial is feasible."""
    if wanted is not None:
        if wanted not in {p["trial"] for p in points}:
            raise UsageError(f"--choose-trial {wanted}: not a complete trial of the study")
        return wanted
    candidates = [p for p in points if p["feasible"]
                  and (not two_objective or p["trial"] in front)]
    if not candidates:
        return None
    return min(candidates, key=lambda p: (p["comfort"], p["power_w"]))["trial"]


def importances(study: Any) -> dict[str, float] | str:
    """Optuna's PED-ANOVA importances of the parameters for the (first) objective, or why
    there are none (too few trials, one parameter)."""
    import warnings

    optuna = _optuna()
    try:
        with warnings.catch_warnings():  # "computes the importances ... to achieve low target"
            warnings.simplefilter("ignore")
            return dict(optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                target=lambda t: t.values[0]))
    except Exception as err:  # noqa: BLE001 - importance needs enough varied trials
        return f"not computed: {type(err).__name__}: {err}"


def defaults_label(vehicle: str) -> str:
    """What the untuned configuration of `vehicle` is called in reports."""
    return ("firmware defaults" if vehicle == "truck"
            else f"the {vehicle} vehicle's defaults")


def tuned_toml(kind: str, tables: dict[str, Any], plant: tuple[tuple[str, float], ...],
               header: list[str], vehicle: str) -> str:
    """The seat-controller TOML of a configuration, every controller field written (the
    tables over `vehicle`'s configuration, as the runs had them), checked by the firmware's
    loader: it means the same whatever the firmware's defaults.

    Raises:
        ConfigError: the loader refuses it (a bug here: the runs were made from the same
            tables by the same loader).
    """
    from firmware_py.runtime.config import controller_tables
    from plant_emulator.closed_loop import vehicle_controller

    defaults = vehicle_controller(vehicle)
    settings = json.loads(json.dumps(tables))
    settings.setdefault("controller", {})["kind"] = kind
    full = parse_config(settings, defaults).controller
    lines = [f"# {h}" for h in header]
    if plant:
        lines.append("# The passive seat's hardware (not a controller setting; `seat-sim sweep "
                     "--plant` sets it):")
        lines += [f"#   {field} = {value!r}" for field, value in plant]
    lines.append(f"# Tuned on the {vehicle} vehicle; every controller field is written.")
    text = "\n".join(lines) + "\n\n" + to_toml(controller_tables(full))
    # (compared as tables: "no seat model" and the paper's model written out are the same)
    if controller_tables(parse_config(tomllib.loads(text)).controller) != controller_tables(full):
        raise AssertionError("best.toml does not read back to the configuration it was made of")
    return text


def tune(engine: Engine, out: Path, kind: str, scenario_set: ScenarioSet,
         holdout_set: ScenarioSet, objective: Objective, space: SearchSpace, *,
         trials: int, storage: str, study_name: str, base_tables: dict[str, Any],
         dataset: RunDataset, seed: int = 0, choose_trial: int | None = None) -> TuneOutcome:
    """Tune `kind` into `out` (module docstring): study, best.toml, report.json, figures."""
    started = time.perf_counter()
    if space.vehicle != scenario_set.vehicle:
        raise UsageError(f"the search space is the {space.vehicle} vehicle's, the set "
                         f"{scenario_set.name!r} runs the {scenario_set.vehicle}")
    space.check(base_tables)
    out.mkdir(parents=True, exist_ok=True)
    study = open_study(storage, study_name, kind, scenario_set, objective, space, base_tables,
                       seed)
    ran = optimize(study, engine, dataset, kind, scenario_set, objective, space, base_tables,
                   trials)
    points = trial_points(study)
    front = pareto_front(points)
    chosen = choose(points, front, objective.two_objective, choose_trial)
    imp = importances(study)
    comfort_label = f"{objective.metric} ({objective.aggregate} over {scenario_set.name})"
    pareto_figure(points, front, chosen, out / "pareto.png", comfort_label)
    if isinstance(imp, dict):
        importance_figure(imp, out / "importances.png",
                          f"{kind}: {len(points)} trials on {scenario_set.name}")
    report: dict[str, Any] = {
        "controller": kind, "study": study_name, "storage": storage,
        "trials_complete": len(points), "trials_run_here": ran, "objective": objective.describe(),
        "set": scenario_set.describe(), "holdout_set": holdout_set.describe(),
        "space": space.describe(), "pareto_front": [p for p in points if p["trial"] in front],
        "importances": imp, "chosen_trial": chosen}
    best_toml = None
    tables: dict[str, Any] = {}
    plant: tuple[tuple[str, float], ...] = ()
    holdout: dict[str, Any] = {}
    holdout_rows: list[dict[str, Any]] = []
    default_rows: list[dict[str, Any]] = []
    if chosen is not None:
        trial = study.trials[chosen]
        tables = trial.user_attrs["config"]
        plant = tuple((f, float(v)) for f, v in trial.user_attrs["plant_values"])
        report["chosen"] = {"trial": chosen, "params": trial.params, "config": tables,
                            "plant_values": [list(v) for v in plant],
                            **{k: trial.user_attrs.get(k) for k in (
                                "comfort", "power_w", "force_peak_max_n", "power_max_w",
                                "endstop_hits", "not_ok_runs", "feasible")}}
        # the chosen configuration and the vehicle's defaults, on scenarios never tuned on
        specs = (_trial_specs(kind, holdout_set, tables, plant, chosen, "tuned")
                 + _trial_specs(kind, holdout_set, base_tables_without_kind(base_tables), (),
                                None, "default"))
        rows = engine.run(specs, dataset, desc=f"held-out {kind}")
        holdout_rows = [rows[s.run_id] for s in specs if s.label == "tuned"]
        default_rows = [rows[s.run_id] for s in specs if s.label == "default"]
        holdout = stats(holdout_rows)
        report["holdout"] = {"tuned": holdout, "default": stats(default_rows)}
        histogram({f"{kind} tuned (trial {chosen})": holdout_rows,
                   f"{kind} {defaults_label(scenario_set.vehicle)}": default_rows},
                  objective.metric,
                  out / "holdout.png",
                  f"held-out set {holdout_set.name}: {len(holdout_set)} scenarios, never "
                  "tuned on")
        header = [
            f"seat-sim tune: {kind}, study {study_name!r} ({storage}), trial {chosen}",
            f"objective: {objective.label} {scenario_set.name!r} = "
            f"{trial.user_attrs.get('comfort'):.4g}"
            + (f", mean hydraulic power {trial.user_attrs.get('power_w'):.4g} W"
               if objective.two_objective else ""),
            f"held-out {holdout_set.name!r} ({len(holdout_set)} scenarios): "
            f"{objective.metric} p50 {holdout.get(objective.metric + '_p50', math.nan):.4g}, "
            f"p90 {holdout.get(objective.metric + '_p90', math.nan):.4g}, max "
            f"{holdout.get(objective.metric + '_max', math.nan):.4g}; runs with end-stop hits "
            f"{holdout['runs_with_endstop_hits']}, failed/lost {holdout['failed']}/"
            f"{holdout['lost']}"]
        best_toml = out / "best.toml"
        write_atomic(best_toml, tuned_toml(kind, tables, plant, header, scenario_set.vehicle))
    else:
        report["chosen"] = None
        report["note"] = "no feasible trial: no best.toml written"
    report["wall_s"] = time.perf_counter() - started
    write_atomic(out / "report.json", json.dumps(json_safe(report), indent=2) + "\n")
    return TuneOutcome(kind, study_name, storage, chosen, best_toml, tables, plant,
                       report.get("chosen") or {}, holdout, holdout_rows, default_rows)


def base_tables_without_kind(base_tables: dict[str, Any]) -> dict[str, Any]:
    tables = json.loads(json.dumps(base_tables))
    ctl = tables.get("controller", {})
    ctl.pop("kind", None)
    if "controller" in tables and not ctl:
        del tables["controller"]
    return tables


def check_objective(metric: str, how: str, force_limit_n: float | None,
                    power_limit_w: float | None, two_objective: bool) -> Objective:
    """Raises: UsageError naming the option."""
    from plant_emulator.study.summary import AGGREGATES

    if metric not in COMFORT_METRICS:
        raise UsageError(f"--objective: one of {COMFORT_METRICS}, got {metric!r}")
    if how not in AGGREGATES:
        raise UsageError(f"--aggregate: one of {AGGREGATES}, got {how!r}")
    for option, value in (("--force-limit-n", force_limit_n), ("--power-limit-w", power_limit_w)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"{option}: must be a number > 0, got {value}")
    return Objective(metric, how, two_objective, force_limit_n, power_limit_w)

