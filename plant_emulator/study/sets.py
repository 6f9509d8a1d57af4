"""Scenario sets as data: a TOML description of what varies across a study, and its draws.

A set is a list of scenario draws made reproducibly from one seed. Each field is fixed, drawn
from a distribution, or a grid of values that every draw is repeated over:

    name = "robustness"
    seed = 2024                 # every random draw of the set comes from this
    runs = 200                  # random draws (each repeated over the grid, if any)
    vehicle = "truck"           # plant_emulator.scenario's: "truck" or "paper" (left out)
    duration_s = 10.0           # fixed
    driver_mass_kg = { uniform = [50.0, 120.0] }
    road = { choices = { iso = 0.8, bump = 0.1, pothole = 0.1 } }
    road_class = { choices = ["B", "C", "D", "E"] }
    speed_kmh = { uniform = [30.0, 90.0] }
    command_delay_s = { uniform = [0.0, 0.001] }
    accel_noise_mps2 = { uniform = [0.02, 0.1] }
    accel_bias_mps2 = { normal = [0.0, 0.05] }
    [plant_error]               # relative half-widths: factor ~ U(1 - e, 1 + e)
    "chassis.sprung_mass_kg" = 0.1   # the fields of the set's vehicle (`plant_fields`)

Distributions: a bare value or `{ value = x }` (fixed), `{ uniform = [lo, hi] }`,
`{ loguniform = [lo, hi] }`, `{ normal = [mean, std] }`, `{ choices = [a, b] }` or
`{ choices = { a = weight, b = weight } }`, and `{ grid = [a, b] }`.

Reproducibility: draw d of field f comes from its own stream,
`SeedSequence(seed, spawn_key=(d, crc32(f)))`: never from the worker or the order runs finish,
so the same seed gives the same runs whatever the number of workers, and adding a field to a
set leaves the other fields' draws as they were. The grid's combinations of one draw share its
random values (common random numbers: a grid compares like with like). The scenario's own seed
(road profile and sensor noise) is drawn the same way unless `scenario_seed` fixes it.

Validation is that of the firmware's config loader: an unknown or wrong field is a
`ConfigError` naming it (`driver_mass_kg: uniform: must be ...`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
import zlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.core.errors import ConfigError, is_finite_number, require, require_int
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.scenario import ROAD_KINDS
from plant_emulator.scenario import VEHICLES as SCENARIO_VEHICLES

# The vehicles a set may name: plant_emulator.scenario's (the credible truck, the paper's).
VEHICLES = SCENARIO_VEHICLES

DISTRIBUTIONS = ("value", "uniform", "loguniform", "normal", "choices", "grid")

# field -> (kind, static check of one value or bound); "number" fields take every distribution,
# "text" fields only value/choices/grid.
_NUMBER, _TEXT, _INT = "number", "text", "int"
_ROAD_CLASSES = tuple("ABCDEFGH")


def _positive(field: str, v: Any) -> None:
    require(is_finite_number(v) and v > 0, field, "a finite number > 0", v)


def _non_negative(field: str, v: Any) -> None:
    require(is_finite_number(v) and v >= 0, field, "a finite number >= 0", v)


def _finite(field: str, v: Any) -> None:
    require(is_finite_number(v), field, "a finite number", v)


def _delay_bound(field: str, v: Any) -> None:
    # a bound may be the period itself: uniform draws stay below their upper bound
    require(is_finite_number(v) and 0.0 <= v <= CONTROL_PERIOD_S, field,
            f"in [0, {CONTROL_PERIOD_S}] s (the issue's 0-1 ms)", v)


def _delay(field: str, v: Any) -> None:
    # run_closed_loop holds the previous command for the delay inside one period; a delay of a
    # whole period would be read as none (its `0 < switch_s < period`)
    require(is_finite_number(v) and 0.0 <= v < CONTROL_PERIOD_S, field,
            f"in [0, {CONTROL_PERIOD_S}) s (inside one control period)", v)


# The roads a comfort study draws: "flat" has no floor motion (SEAT % = 0/0) and "paper_sine"
# is the paper's tracking test, not a ride; both stay available to `seat-sim run`.
SET_ROADS = tuple(r for r in ROAD_KINDS if r in ("iso", "bump", "pothole"))
# Scenario puts a bump or pothole at t = 1 s and the comfort figures start at 1 s: the seat's
# answer to it needs the seconds after
EVENT_MIN_DURATION_S = 3.0


def _road(field: str, v: Any) -> None:
    require(v in SET_ROADS, field, f"one of {SET_ROADS}", v)


def _road_class(field: str, v: Any) -> None:
    require(isinstance(v, str) and v.upper() in _ROAD_CLASSES, field, "one of A-H", v)


def _seed(field: str, v: Any) -> None:
    require_int(field, v, 0, 2**31 - 1)


FIELDS: dict[str, tuple[str, Any]] = {
    "duration_s": (_NUMBER, _positive),
    "driver_mass_kg": (_NUMBER, _positive),
    "road": (_TEXT, _road),
    "road_class": (_TEXT, _road_class),
    "speed_kmh": (_NUMBER, _positive),
    "command_delay_s": (_NUMBER, _delay_bound),
    "accel_noise_mps2": (_NUMBER, _non_negative),
    "accel_bias_mps2": (_NUMBER, _finite),
    "scenario_seed": (_INT, _seed),
}
# The defaults of a field a set leaves out: those of a plain `seat-sim run`.
DEFAULTS: dict[str, Any] = {
    "duration_s": 10.0, "driver_mass_kg": 75.0, "road": "iso", "road_class": "C",
    "speed_kmh": 60.0, "command_delay_s": 0.0, "accel_noise_mps2": 0.05,
    "accel_bias_mps2": 0.0,
}
_TOP = {"name", "description", "seed", "runs", "vehicle", "plant_error", *FIELDS}
MAX_PLANT_ERROR = 0.5  # a relative error of more than +-50 % is another vehicle, not an error
# the plant's fields a set may put an error on (and `--plant` may set): every physical
# parameter of the truck and the hydraulics except the seat mass (that is the driver's,
# `driver_mass_kg`) and the spool model's name
_DRIVER_MASS_FIELDS = {"truck.seat_mass_kg", "driver.body_mass_kg"}  # `driver_mass_kg`'s


def plant_fields(vehicle: str) -> tuple[str, ...]:
    """The plant fields (part.field) of `vehicle` a set may put an error on and `--plant` may
    set: every float parameter of its parts, less the driver's mass."""
    from plant_emulator.scenario import Scenario, plant_params_for

    params = plant_params_for(Scenario(vehicle=vehicle), False)
    out = []
    for part in dataclasses.fields(params):
        value = getattr(params, part.name)
        if not dataclasses.is_dataclass(value):
            continue
        for f in dataclasses.fields(value):
            name = f"{part.name}.{f.name}"
            if f.type in ("float", float) and name not in _DRIVER_MASS_FIELDS:
                out.append(name)
    return tuple(out)


@dataclass(frozen=True, slots=True)
class Distribution:
    """One field's law: kind in DISTRIBUTIONS, and its arguments."""

    kind: str
    args: tuple[Any, ...]
    weights: tuple[float, ...] | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (grid and value: not drawn; `ScenarioSet.draws` expands a grid)."""
        if self.kind == "value":
            return self.args[0]
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        if self.kind == "choices":
            p = None if self.weights is None else np.asarray(self.weights) / sum(self.weights)
            return self.args[int(rng.choice(len(self.args), p=p))]
        raise AssertionError(self.kind)

    def describe(self) -> Any:
        """The TOML form (for the report and --print-config)."""
        if self.kind == "value":
            return self.args[0]
        if self.kind == "choices" and self.weights is not None:
            return {"choices": dict(zip(self.args, self.weights, strict=True))}
        return {self.kind: list(self.args)}


def _parse_distribution(field: str, raw: Any) -> Distribution:
    kind, check = FIELDS[field]
    if not isinstance(raw, dict):
        (_delay if field == "command_delay_s" else check)(field, raw)
        return Distribution("value", (raw,))
    if len(raw) != 1 or next(iter(raw)) not in DISTRIBUTIONS:
        raise ConfigError(f"{field}: must be a value or a table with one of "
                          f"{', '.join(DISTRIBUTIONS)}, got {raw!r}")
    name, arg = next(iter(raw.items()))
    where = f"{field}: {name}"
    if name == "value":
        (_delay if field == "command_delay_s" else check)(field, arg)
        return Distribution("value", (arg,))
    if name in ("choices", "grid"):
        weights = None
        if isinstance(arg, dict) and name == "choices":
            values = list(arg)
            weights = tuple(arg.values())
            for w in weights:
                require(is_finite_number(w) and w > 0, where, "weights > 0", w)
        else:
            require(isinstance(arg, list) and len(arg) > 0, where, "a non-empty list", arg)
            values = list(arg)
        if kind == _TEXT and field == "road_class":
            values = [v.upper() if isinstance(v, str) else v for v in values]
        for v in values:
            check(field, v)
        require(len(set(values)) == len(values), where, "a list without repeats", arg)
        return Distribution(name, tuple(values), weights)
    require(kind == _NUMBER, where, "value, choices or grid for this field", raw)
    require(isinstance(arg, list) and len(arg) == 2
            and all(is_finite_number(a) for a in arg), where, "[two numbers]", arg)
    a, b = float(arg[0]), float(arg[1])
    if name == "normal":
        require(b >= 0, f"{where} std", ">= 0", b)
        check(field, a)
    else:
        require(a <= b, where, "[low, high] with low <= high", arg)
        check(field, a)
        check(field, b)
        if name == "loguniform":
            require(a > 0, where, "low > 0", arg)
    return Distribution(name, (a, b))


@dataclass(frozen=True, slots=True)
class ScenarioDraw:
    """One scenario of a set: everything a run needs besides the controller.

    plant_error: (field, factor) pairs, sorted: the plant's `field` is multiplied by `factor`.
    """

    set_name: str
    set_seed: int
    index: int  # position in the set (draw * grid combinations + combination)
    draw: int  # the random draw it shares with its grid siblings
    vehicle: str
    road: str
    road_class: str
    speed_kmh: float
    duration_s: float
    driver_mass_kg: float
    scenario_seed: int
    command_delay_s: float
    accel_noise_mps2: float
    accel_bias_mps2: float
    plant_error: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class ScenarioSet:
    """A validated set (module docstring); `draws()` lists its scenarios."""

    name: str
    seed: int
    runs: int
    vehicle: str = "paper"
    description: str = ""
    fields: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    plant_error: dict[str, float] = dataclasses.field(default_factory=dict)
    source: str = ""

    @property
    def grid(self) -> dict[str, Distribution]:
        return {k: d for k, d in self.fields.items() if d.kind == "grid"}

    def __len__(self) -> int:
        n = self.runs
        for d in self.grid.values():
            n *= len(d.args)
        return n

    def with_seed(self, seed: int, runs: int | None = None, name: str | None = None
                  ) -> ScenarioSet:
        """The same distributions drawn from another seed: a held-out set."""
        _seed("seed", seed)
        return dataclasses.replace(self, seed=seed, runs=runs if runs is not None else self.runs,
                                   name=name or f"{self.name}-seed{seed}")

    def draws(self) -> list[ScenarioDraw]:
        """Every scenario of the set, in index order (deterministic, see module docstring)."""
        grid = self.grid
        names = list(grid)
        combos = list(itertools.product(*(grid[n].args for n in names))) or [()]
        out = []
        for d in range(self.runs):
            values: dict[str, Any] = dict(DEFAULTS)
            for field, dist in self.fields.items():
                if dist.kind != "grid":
                    values[field] = dist.draw(_stream(self.seed, d, field))
            if "scenario_seed" not in self.fields:
                values["scenario_seed"] = int(_stream(self.seed, d, "scenario_seed").integers(
                    0, 2**31 - 1))
            errors = tuple(sorted(
                (f, float(_stream(self.seed, d, f).uniform(1.0 - e, 1.0 + e)))
                for f, e in self.plant_error.items()))
            for c, combo in enumerate(combos):
                values.update(zip(names, combo, strict=True))
                self._check_draw(values)
                out.append(ScenarioDraw(
                    set_name=self.name, set_seed=self.seed, index=d * len(combos) + c, draw=d,
                    vehicle=self.vehicle, road=str(values["road"]),
                    road_class=str(values["road_class"]).upper(),
                    speed_kmh=float(values["speed_kmh"]), duration_s=float(values["duration_s"]),
                    driver_mass_kg=float(values["driver_mass_kg"]),
                    scenario_seed=int(values["scenario_seed"]),
                    command_delay_s=float(values["command_delay_s"]),
                    accel_noise_mps2=float(values["accel_noise_mps2"]),
                    accel_bias_mps2=float(values["accel_bias_mps2"]), plant_error=errors))
        return out

    def _check_draw(self, values: dict[str, Any]) -> None:
        # a normal distribution can leave a field's domain; say which field, in which draw
        for field, value in values.items():
            (_delay if field == "command_delay_s" else FIELDS[field][1])(field, value)
        if values["road"] != "iso":
            require(values["duration_s"] >= EVENT_MIN_DURATION_S, "duration_s",
                    f">= {EVENT_MIN_DURATION_S} s where road is a bump or pothole (at t = 1 s)",
                    values["duration_s"])

    def describe(self) -> dict[str, Any]:
        """The set as its TOML would read (the report and --print-config show this)."""
        out: dict[str, Any] = {"name": self.name, "seed": self.seed, "runs": self.runs,
                               "vehicle": self.vehicle}
        if self.description:
            out["description"] = self.description
        out.update({k: d.describe() for k, d in self.fields.items()})
        if self.plant_error:
            out["plant_error"] = dict(self.plant_error)
        return out


def _stream(seed: int, draw: int, field: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(
        seed, spawn_key=(draw, zlib.crc32(field.encode()))))


def parse_set(data: dict[str, Any], source: str = "") -> ScenarioSet:
    """A `ScenarioSet` from a parsed TOML document.

    Raises:
        ConfigError: an unknown or wrong field (named), a missing seed or runs.
    """
    for key in data:
        if key not in _TOP:
            raise ConfigError(f"{key}: unknown field; known: {', '.join(sorted(_TOP))}")
    for key in ("name", "seed", "runs"):
        if key not in data:
            raise ConfigError(f"{key}: missing (a set needs name, seed and runs)")
    name = data["name"]
    require(isinstance(name, str) and name.strip() != "", "name", "a non-empty string", name)
    _seed("seed", data["seed"])
    require_int("runs", data["runs"], 1)
    # left out: the paper's truck, what every set meant before sets could name the vehicle (a
    # file written then keeps its meaning; a new one names its vehicle)
    vehicle = data.get("vehicle", "paper")
    require(vehicle in VEHICLES, "vehicle", f"one of {VEHICLES}", vehicle)
    description = data.get("description", "")
    require(isinstance(description, str), "description", "a string", description)
    fields = {k: _parse_distribution(k, v) for k, v in data.items() if k in FIELDS}
    if "scenario_seed" in fields:
        require(fields["scenario_seed"].kind in ("value", "grid"), "scenario_seed",
                "a fixed integer or a grid (leave it out to draw it from the set's seed)",
                data["scenario_seed"])
    errors = data.get("plant_error", {})
    if not isinstance(errors, dict):
        raise ConfigError(f"[plant_error]: must be a table, got {errors!r}")
    known = plant_fields(vehicle)
    for key, value in errors.items():
        if key not in known:
            raise ConfigError(f"[plant_error] {key}: unknown field for the {vehicle} vehicle; "
                              f"known: {', '.join(known)}")
        require(is_finite_number(value) and 0.0 <= value <= MAX_PLANT_ERROR,
                f"[plant_error] {key}", f"a relative half-width in [0, {MAX_PLANT_ERROR}]",
                value)
    return ScenarioSet(name=name, seed=data["seed"], runs=data["runs"], vehicle=vehicle,
                       description=description, fields=fields,
                       plant_error={k: float(v) for k, v in errors.items()}, source=source)


def shipped_sets() -> list[str]:
    """The names of the sets that ship with the package (plant_emulator/study/sets/)."""
    folder = resources.files("plant_emulator.study") / "sets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_set(path_or_name: str | Path) -> ScenarioSet:
    """Read a set from a TOML file, or a shipped set by name (`robustness`).

    Raises:
        ConfigError: the file cannot be read or parsed, or a field is wrong (named, with the
            file).
    """
    path = Path(path_or_name)
    if not path.exists() and path.suffix == "" and str(path_or_name) in shipped_sets():
        text = (resources.files("plant_emulator.study") / "sets" /
                f"{path_or_name}.toml").read_text()
        source = f"{path_or_name} (shipped)"
    else:
        try:
            text = path.read_text()
        except OSError as err:
            raise ConfigError(f"scenario set {path}: {err.strerror or err} (shipped sets: "
                              f"{', '.join(shipped_sets())})") from err
        source = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"scenario set {source}: not valid TOML: {err}") from err
    try:
        return parse_set(data, source)
    except ConfigError as err:
        raise ConfigError(f"scenario set {source}: {err}") from None


def grid_set(name: str, seed: int, vehicle: str = "paper", **grids: list[Any]) -> ScenarioSet:
    """A pure grid (one draw, every combination): what `seat-sim sweep`'s flags describe."""
    data: dict[str, Any] = {"name": name, "seed": seed, "runs": 1, "vehicle": vehicle}
    for key, values in grids.items():
        data[key] = {"grid": list(values)} if len(values) > 1 else values[0]
    return parse_set(data, source="command line")
