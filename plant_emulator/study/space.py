"""What `seat-sim tune` searches, per controller: parameters of the seat-controller TOML (and,
for the passive seat, its damper, a plant parameter), with their ranges.

A parameter's name is where it lives: `gains.lambda_per_s` is [gains] lambda_per_s of the
seat-controller TOML; `plant.seat.damping_ns_per_m` is the plant's (the passive seat's damper is
hardware: the tuned TOML states it in a comment, and `seat-sim sweep --plant` sets it). The
spaces are per vehicle (`spaces(vehicle)`): the passive seat's damper is
`plant.seat.damping_ns_per_m` on the credible truck and `plant.truck.seat_damping_ns_per_m` on
the paper's, and the stroke budget's range follows each seat's stroke.
One parameter is derived: `gains.alpha_fraction` f gives alpha_per_s = f lambda / beta_d^2,
which keeps the time-varying layer's slope lambda/beta_d^2 - alpha (eq. 20-22) positive for any
lambda, as `SlidingModeLaw` requires (beta_d = beta = sqrt(m_max/m_min), the configured masses).

The ranges below are chosen around the firmware's defaults (docs/TUNING.md), wide enough to hold
what the sweeps there found and the paper's values, narrow enough that a few dozen trials
cover them. `--space FILE.toml` narrows, widens, pins or adds parameters:

    [smc_qft]
    "gains.lambda_per_s" = [10.0, 40.0]                    # a range (log scale if the default is)
    "gains.eta_mps2" = { low = 0.05, high = 0.5, log = true }
    "reference.follow_hz" = 1.0                            # pinned: not searched
    "estimator.highpass_hz" = [0.05, 0.5]                  # any TOML field may be added
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.core.errors import ConfigError, is_finite_number, require
from firmware_py.runtime.config import parse_config
from plant_emulator.study.sets import plant_fields

ALPHA_FRACTION = "gains.alpha_fraction"
_TABLES = ("controller", "gains", "reference", "seat_model", "force_loop", "estimator",
           "masses", "valve", "safety")


@dataclass(frozen=True, slots=True)
class Param:
    """One searched parameter (module docstring for the names)."""

    name: str
    low: float
    high: float
    log: bool = False

    def __post_init__(self) -> None:
        require(is_finite_number(self.low) and is_finite_number(self.high)
                and self.low < self.high, self.name, "a range [low, high] with low < high",
                [self.low, self.high])
        if self.log:
            require(self.low > 0, self.name, "low > 0 on a log scale", self.low)


_FORCE_LOOP = (
    Param("force_loop.pressure_bandwidth_hz", 40.0, 300.0, log=True),  # default 120
    Param("force_loop.integral_per_s", 0.0, 80.0),  # default 20
    Param("force_loop.spool_lag_gain", 1.0, 3.0),  # default 2 (3 = the full tau/dt inverse)
    Param("force_loop.prediction_s", 0.0, 0.004),  # default 0.002
)
# the estimator's stroke-rate filter: the force loop's flow feed-forward A d_h' and the law's
# seat velocity both take it, and the stroke sensor's 20 um of noise is 28 mm/s of raw rate at
# 1 kHz; a lower corner trades that noise for lag (default 400 Hz)
_NOISE = (Param("estimator.stroke_rate_lowpass_hz", 40.0, 400.0, log=True),)
_SMC = (
    Param("gains.lambda_per_s", 5.0, 80.0, log=True),  # eq. 8; paper 20
    Param("gains.eta_mps2", 0.01, 2.0, log=True),  # eq. 11; paper 0.1
    # F's force-loop share (SeatForceModel): sets k and so the layer's size (eq. 12, 20)
    Param("seat_model.force_error_n", 5.0, 150.0, log=True),  # default 30
)
# per vehicle: (the passive seat's damper, the stroke budget's range, the estimator's filters)
_VEHICLE: dict[str, tuple[Param, Param, tuple[Param, ...]]] = {
    # the paper's seat: C_h 400 Ns/m, 0.10 m of stroke (the space docs/studies/compare-paper
    # was tuned in)
    "paper": (Param("plant.truck.seat_damping_ns_per_m", 100.0, 5000.0, log=True),
              Param("reference.stroke_budget_m", 0.03, 0.09), ()),
    # the air seat: 550 Ns/m (damping ratio 0.36 with 75 kg; critical is 1230 Ns/m), +-60 mm
    # free stroke: a budget from a third of it to 5 mm short of the bumpers
    "truck": (Param("plant.seat.damping_ns_per_m", 150.0, 5000.0, log=True),
              Param("reference.stroke_budget_m", 0.02, 0.055), _NOISE),
}


def spaces(vehicle: str) -> dict[str, tuple[Param, ...]]:
    """The default search space of every controller on `vehicle`."""
    damper, budget, noise = _VEHICLE[vehicle]
    isolation = (Param("reference.follow_hz", 0.3, 2.5, log=True),  # the isolation corner
                 budget)
    return {
        "passive": (damper,),
        "skyhook": (Param("controller.skyhook_ns_per_m", 300.0, 10000.0, log=True),
                    *_FORCE_LOOP, *noise),
        "smc": (*_SMC, *_FORCE_LOOP, *noise, *isolation),
        "smc_fixed": (*_SMC, Param("controller.phi_initial", 0.005, 1.0, log=True),
                      *_FORCE_LOOP, *noise, *isolation),
        "smc_qft": (*_SMC, Param(ALPHA_FRACTION, 0.0, 0.8),  # the layer's rate (eq. 21-22)
                    Param("controller.phi_initial", 0.005, 1.0, log=True),  # phi(0), paper 0.1
                    *_FORCE_LOOP, *noise, *isolation),
    }


SPACES = spaces("paper")  # a set's default vehicle's (the controllers' names: every vehicle's)


@dataclass(frozen=True)
class SearchSpace:
    """The parameters searched for one controller, and the values pinned beside them."""

    kind: str
    params: tuple[Param, ...]
    pinned: tuple[tuple[str, float], ...] = ()
    # what its configurations are read against, and its plant fields: a scenario set's default
    # (sets.parse_set), the paper's truck
    vehicle: str = "paper"

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "vehicle": self.vehicle,
                "params": {p.name: {"low": p.low, "high": p.high, "log": p.log}
                           for p in self.params},
                "pinned": dict(self.pinned)}

    def suggest(self, trial: Any) -> dict[str, float]:
        """The trial's values (Optuna's define-by-run suggestions)."""
        return {p.name: float(trial.suggest_float(p.name, p.low, p.high, log=p.log))
                for p in self.params}

    def to_run(self, values: dict[str, float], base_tables: dict[str, Any]
               ) -> tuple[dict[str, Any], tuple[tuple[str, float], ...]]:
        """(the seat-controller TOML tables, the plant values) for these parameter values on
        top of `base_tables` ([controller] kind left out)."""
        tables = json.loads(json.dumps(base_tables))
        tables.get("controller", {}).pop("kind", None)
        plant: dict[str, float] = {}
        merged = {**dict(self.pinned), **values}
        for name, value in merged.items():
            if name == ALPHA_FRACTION:
                continue
            if name.startswith("plant."):
                plant[name[len("plant."):]] = value
                continue
            table, field = name.split(".", 1)
            tables.setdefault(table, {})[field] = value
        if ALPHA_FRACTION in merged:
            # beta_d^2 and lambda as the run will have them: the tables over the vehicle's
            # defaults
            base = _controller(tables, self.kind, self.vehicle)
            tables.setdefault("gains", {})["alpha_per_s"] = (
                merged[ALPHA_FRACTION] * base.gains.lambda_per_s / base.masses.beta**2)
        return tables, tuple(sorted(plant.items()))

    def defaults(self, base_tables: dict[str, Any]) -> dict[str, float]:
        """The values the configuration has without tuning (the firmware's defaults under
        `base_tables`; the vehicle's for a plant parameter), each kept inside its range: a
        study's first trial, so that tuning starts from what the seat ships with."""
        from firmware_py.core.controllers import SeatForceModel
        from plant_emulator.scenario import Scenario, plant_params_for

        c = _firmware(base_tables, self.kind, self.vehicle)
        ctl = c.controller
        where: dict[str, Any] = {
            "controller": ctl, "gains": ctl.gains, "reference": ctl.reference,
            "seat_model": ctl.seat_model or SeatForceModel(masses=ctl.masses),
            "force_loop": ctl.force_loop, "estimator": ctl.estimator, "masses": ctl.masses,
            "valve": ctl.valve, "safety": c.safety}
        plant = plant_params_for(Scenario(vehicle=self.vehicle), False)
        out = {}
        for p in self.params:
            value: Any
            if p.name == ALPHA_FRACTION:
                value = ctl.gains.alpha_per_s * ctl.masses.beta**2 / ctl.gains.lambda_per_s
            elif p.name.startswith("plant."):
                part, field = p.name[len("plant."):].split(".", 1)
                value = getattr(getattr(plant, part), field)
            else:
                table, field = p.name.split(".", 1)
                value = getattr(where[table], field, None)
            if not is_finite_number(value):  # a None (phi from eq. 20): the range's middle
                value = (p.low * p.high) ** 0.5 if p.log else 0.5 * (p.low + p.high)
            out[p.name] = min(p.high, max(p.low, float(value)))
        return out

    def check(self, base_tables: dict[str, Any]) -> None:
        """Both ends of every range make a configuration the firmware accepts.

        Raises:
            ConfigError: a parameter's end is refused (the firmware's message, with the name).
        """
        for p in self.params:
            for end in (p.low, p.high):
                try:
                    tables, _ = self.to_run({p.name: end}, base_tables)
                    _firmware(tables, self.kind, self.vehicle)
                except ConfigError as err:
                    raise ConfigError(f"search space {p.name} = {end:g}: {err}") from None


def _firmware(tables: dict[str, Any], kind: str, vehicle: str) -> Any:
    """The FirmwareConfig of `tables` as `kind`, read against `vehicle`'s defaults.

    Raises:
        ConfigError: the firmware's loader refuses it.
    """
    from plant_emulator.closed_loop import vehicle_controller

    tables = json.loads(json.dumps(tables))
    tables.setdefault("controller", {})["kind"] = kind
    return parse_config(tables, vehicle_controller(vehicle))


def _controller(tables: dict[str, Any], kind: str, vehicle: str) -> Any:
    return _firmware(tables, kind, vehicle).controller


def _check_name(kind: str, name: str, vehicle: str) -> None:
    if name == ALPHA_FRACTION:
        return
    if name.startswith("plant."):
        plant = plant_fields(vehicle)
        require(name[len("plant."):] in plant, f"[{kind}] {name}",
                f"a plant field of the {vehicle} vehicle (plant.{plant[0]}, ...)", name)
        return
    table, _, field = name.partition(".")
    require(table in _TABLES, f"[{kind}] {name}",
            f"TABLE.FIELD of the seat-controller TOML, TABLE one of {_TABLES}", name)
    known = _table_fields(table)
    require(field in known, f"[{kind}] {name}", f"a field of [{table}]: {', '.join(known)}",
            field)


def _table_fields(table: str) -> list[str]:
    """The fields the firmware's loader knows in `table` (firmware_py/runtime/config.py)."""
    import dataclasses

    from firmware_py.core.controllers import IsolationReference, SeatForceModel
    from firmware_py.core.estimator import EstimatorParams
    from firmware_py.core.force_loop import ForceLoopParams, ValveModel
    from firmware_py.core.safety import SafetyParams
    from firmware_py.core.smc import MassBounds, SlidingGains

    if table == "controller":
        return ["phi_initial", "skyhook_ns_per_m"]
    cls = {"gains": SlidingGains, "reference": IsolationReference, "seat_model": SeatForceModel,
           "force_loop": ForceLoopParams, "estimator": EstimatorParams, "masses": MassBounds,
           "valve": ValveModel, "safety": SafetyParams}[table]
    return [f.name for f in dataclasses.fields(cls) if f.name != "masses"]


def space_for(kind: str, overrides: dict[str, Any] | None = None,
              vehicle: str = "paper") -> SearchSpace:
    """The default space of `kind` on `vehicle`, with a --space file's table for it applied.

    Raises:
        ConfigError: a name or range that is wrong (named), an unknown vehicle.
    """
    if vehicle not in _VEHICLE:
        raise ConfigError(f"vehicle: one of {tuple(_VEHICLE)}, got {vehicle!r}")
    defaults = spaces(vehicle)
    if kind not in defaults:
        raise ConfigError(f"controller {kind!r}: no search space; known: {', '.join(defaults)}")
    params = {p.name: p for p in defaults[kind]}
    pinned: dict[str, float] = {}
    for name, value in (overrides or {}).items():
        _check_name(kind, name, vehicle)
        where = f"[{kind}] {name}"
        default = params.get(name)
        if is_finite_number(value):
            params.pop(name, None)
            pinned[name] = float(value)
        elif isinstance(value, list):
            require(len(value) == 2, where, "[low, high]", value)
            log = default.log if default is not None else False
            params[name] = _param(where, name, value[0], value[1], log)
        elif isinstance(value, dict):
            unknown = set(value) - {"low", "high", "log"}
            require(not unknown, where, "a table of low, high, log", value)
            log = value.get("log", default.log if default is not None else False)
            require(isinstance(log, bool), f"{where} log", "true or false", log)
            params[name] = _param(where, name, value.get("low"), value.get("high"), log)
        else:
            raise ConfigError(f"{where}: must be a number (pinned), [low, high] or "
                              f"{{ low, high, log }}, got {value!r}")
    require(bool(params), f"[{kind}]", "at least one parameter left to search", "none")
    return SearchSpace(kind, tuple(params.values()), tuple(sorted(pinned.items())), vehicle)


def _param(where: str, name: str, low: Any, high: Any, log: bool) -> Param:
    try:
        return Param(name, low, high, log)
    except ConfigError as err:
        raise ConfigError(f"{where}: {str(err).split(': ', 1)[-1]}") from None


def load_space_file(path: Path | None) -> dict[str, dict[str, Any]]:
    """The tables of a --space file, by controller.

    Raises:
        ConfigError: unreadable, not TOML, or a table that is no controller's (named).
    """
    if path is None:
        return {}
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"--space {path}: {err.strerror or err}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"--space {path}: not valid TOML: {err}") from err
    for key, value in data.items():
        if key not in SPACES or not isinstance(value, dict):
            raise ConfigError(f"--space {path}: {key}: unknown table; known: "
                              f"{', '.join(SPACES)}")
    return data

