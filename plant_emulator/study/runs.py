"""One run of a study: its full description, its identity, and the function a worker runs.

A `RunSpec` is a scenario draw (sets.ScenarioDraw), a controller with its configuration (the
TOML tables `seat-controller --config` reads, as JSON, over the draw's vehicle's configuration:
`closed_loop.vehicle_controller`, the shipped one on the credible truck, the paper's on the
paper's truck) and, for the passive seat, its hardware (`plant_values`: the seat's damper).
`execute_run` turns it into one dataset row through
`plant_emulator.closed_loop.run_closed_loop`, the firmware's real `ControllerApp` in-process:
there is no second simulation path.

Identity: `run_id` is a hash of everything that determines the result (the scenario, the
controller's configuration, the plant's values and errors, `ENGINE_VERSION`), not of where it
came from (set name, index, trial). A study that meets a run_id already in its dataset uses
the stored row instead of running it again: that is how an interrupted study resumes, and
how a tuning trial that repeats a configuration costs nothing. A change to the plant or the
controller's code is not in the hash: start a new output directory after one (or bump
ENGINE_VERSION when the change is meant to invalidate every stored result).

`execute_run` is a module-level function of this package, so a Dask worker that has the
package installed can run it: nothing is pickled by value.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import socket
import time
from dataclasses import dataclass
from typing import Any

from firmware_py.core.controllers import ControllerKind
from firmware_py.runtime.config import parse_config
from plant_emulator.physics.model import PlantParams
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.physics.truck_model import TruckPlantParams
from plant_emulator.scenario import Scenario, plant_params_for
from plant_emulator.study.sets import ScenarioDraw

# 2: a run's configuration is read against its vehicle's (version 1 read every run against the
# firmware's defaults, which were the paper truck's)
ENGINE_VERSION = 2

# plant_metrics' figures, in its order: every row has them (None when the run failed)
METRICS = ("seat_aw_mps2", "floor_aw_mps2", "seat_vdv", "seat_percent", "seat_a8_mps2",
           "force_peak_n", "force_rms_n", "stroke_peak_m", "endstop_hits",
           "spool_total_variation_m_per_s", "tracking_error_rms_m", "hydraulic_power_mean_w")
# what a row says about how it ended: "ok"; "failed": the run raised or diverged (it would do
# so again: a resumed study does not repeat it); "lost": the run killed its worker more often
# than the scheduler allows (distributed.scheduler.allowed-failures); a resumed study tries it
# again, since a worker's death may not have been the run's doing
STATUSES = ("ok", "failed", "lost")
_SCENARIO_FIELDS = ("vehicle", "road", "road_class", "speed_kmh", "duration_s", "driver_mass_kg",
                    "scenario_seed", "command_delay_s", "accel_noise_mps2", "accel_bias_mps2")


def canonical_json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run (module docstring). `config_json`: the controller's TOML tables as JSON, without
    [controller] kind (that is `controller`); "{}" is the vehicle's configuration."""

    draw: ScenarioDraw
    controller: str
    config_json: str = "{}"
    plant_values: tuple[tuple[str, float], ...] = ()
    trial: int | None = None  # provenance: the tuning trial that asked for it
    label: str = ""  # provenance: free text (the comparison's row)

    def description(self) -> dict[str, Any]:
        """Everything that determines the result, and nothing else."""
        d = self.draw
        return {
            "engine": ENGINE_VERSION, "controller": self.controller,
            "config": json.loads(self.config_json),
            "scenario": {k: getattr(d, k) for k in _SCENARIO_FIELDS},
            "plant_error": [list(e) for e in d.plant_error],
            "plant_values": [list(v) for v in self.plant_values],
        }

    @property
    def run_id(self) -> str:
        return hashlib.sha256(canonical_json(self.description()).encode()).hexdigest()[:20]

    def scenario(self) -> Scenario:
        d = self.draw
        return Scenario(road=d.road, road_class=d.road_class, speed_kmh=d.speed_kmh,
                        duration_s=d.duration_s, driver_mass_kg=d.driver_mass_kg,
                        seed=d.scenario_seed, vehicle=d.vehicle)

    def sensors(self) -> SensorParams:
        base = SensorParams()
        accel = dataclasses.replace(base.sprung_accel_mps2, noise_std=self.draw.accel_noise_mps2,
                                    bias=self.draw.accel_bias_mps2)
        return dataclasses.replace(base, sprung_accel_mps2=accel)

    def plant(self, is_bypassed: bool) -> PlantParams | TruckPlantParams:
        """The scenario's vehicle, with the set values (the passive seat's damper) and then the
        draw's relative errors applied (fields `part.name` of the vehicle's parameters)."""
        params = plant_params_for(self.scenario(), is_bypassed)
        parts: dict[str, Any] = {}
        for field, value in self.plant_values:
            part, name = field.split(".", 1)
            parts[part] = dataclasses.replace(parts.get(part, getattr(params, part)),
                                              **{name: value})
        for field, factor in self.draw.plant_error:
            part, name = field.split(".", 1)
            current = parts.get(part, getattr(params, part))
            parts[part] = dataclasses.replace(current, **{name: getattr(current, name) * factor})
        return dataclasses.replace(params, **parts) if parts else params

    def config_tables(self) -> dict[str, Any]:
        """The TOML tables parse_config reads, with the controller's kind."""
        tables = json.loads(self.config_json)
        tables.setdefault("controller", {})["kind"] = self.controller
        return tables


def provenance(spec: RunSpec) -> dict[str, Any]:
    """The row's description columns: where the run came from and its full scenario."""
    d = spec.draw
    row: dict[str, Any] = {
        "run_id": spec.run_id, "controller": spec.controller, "trial": spec.trial,
        "label": spec.label, "set_name": d.set_name, "set_seed": d.set_seed, "index": d.index,
        "draw": d.draw}
    row.update({k: getattr(d, k) for k in _SCENARIO_FIELDS})
    row.update({f"plant_error.{f}": v for f, v in d.plant_error})
    row.update({f"plant.{f}": v for f, v in spec.plant_values})
    row["config"] = spec.config_json
    return row


def failed_row(spec: RunSpec, status: str, error: str, run_s: float = math.nan,
               worker: str = "") -> dict[str, Any]:
    return {**provenance(spec), "status": status, "error": error,
            **dict.fromkeys(METRICS), "run_s": run_s, "worker": worker}


def execute_run(spec: RunSpec) -> dict[str, Any]:
    """Run `spec` and return its row; a run that raises or gives a non-finite figure is a row
    with status "failed" and the error, never an exception (the study records it)."""
    from plant_emulator.closed_loop import run_closed_loop, vehicle_controller

    worker = f"{socket.gethostname()}:{os.getpid()}"
    started = time.perf_counter()
    try:
        kind = ControllerKind(spec.controller)
        firmware = parse_config(spec.config_tables(), vehicle_controller(spec.draw.vehicle))
        result = run_closed_loop(spec.scenario(), kind, firmware.controller,
                                 command_delay_s=spec.draw.command_delay_s,
                                 sensors=spec.sensors(), safety=firmware.safety,
                                 plant_params=spec.plant(kind is ControllerKind.PASSIVE))
        metrics = result.metrics
        bad = [k for k in METRICS if not math.isfinite(float(metrics.get(k, math.nan)))]
        if bad:
            raise FloatingPointError(f"non-finite figures: {', '.join(bad)}")
    except Exception as err:  # noqa: BLE001 - a study records every failure, it never drops one
        return failed_row(spec, "failed", f"{type(err).__name__}: {err}",
                          time.perf_counter() - started, worker)
    return {**provenance(spec), "status": "ok", "error": "",
            **{k: metrics[k] for k in METRICS}, "run_s": time.perf_counter() - started,
            "worker": worker}
