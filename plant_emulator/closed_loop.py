"""The closed loop in one process: a plant run and exactly the firmware's controller objects.

Per period n: the sensors are read at t_n; the firmware's `ControllerApp` (the safety
monitor around estimator -> law -> force loop, the object the 1 kHz loop runs) computes the
command; the command is quantised as the CAN frame carries it and held over [t_n, t_n+1].
This is the lockstep HIL timing, without the bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from firmware_py.app import ControllerApp
from firmware_py.core.controllers import (
    ControllerConfig,
    ControllerKind,
    SeatForceModel,
    SineReference,
)
from firmware_py.core.errors import ConfigError
from firmware_py.core.safety import SafetyParams
from firmware_py.core.signals import STEP_MODULUS, SensorReading
from firmware_py.core.smc import MassBounds
from firmware_py.runtime.command import to_toml
from firmware_py.runtime.config import PAPER_CONTROLLER, SHIPPED_CONTROLLER, controller_tables
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics.model import PlantParams
from plant_emulator.physics.seat_suspension import SeatSuspensionParams
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.physics.truck_model import TruckPlantParams
from plant_emulator.scenario import PASSIVE_MODES, PlantRun, Scenario, quantize_command

# --- the controller per vehicle ---------------------------------------------------------------
# The credible truck: the configuration the seat ships with (firmware_py.runtime.config:
# SHIPPED_CONTROLLER, firmware_py/data/seat-controller.toml; tuned on this truck, docs/TUNING.md).
# The paper's truck: the paper's values (PAPER_CONTROLLER, the core's defaults).
VEHICLE_CONTROLLERS: dict[str, ControllerConfig] = {"truck": SHIPPED_CONTROLLER,
                                                    "paper": PAPER_CONTROLLER}


def vehicle_controller(vehicle: str) -> ControllerConfig:
    """The configuration a controller runs on `vehicle` unless told otherwise (the defaults a
    study's configuration tables are read against)."""
    try:
        return VEHICLE_CONTROLLERS[vehicle]
    except KeyError:
        raise ConfigError(f"vehicle: one of {tuple(VEHICLE_CONTROLLERS)}, got {vehicle!r}") \
            from None


def truck_seat_model(masses: MassBounds) -> SeatForceModel:
    """The law's seat model from the credible truck's own seat (physics/seat_suspension.py):
    the levelled spring (its rate with m_es, so m_es w_n^2) and the fixed damper.
    tests/test_vehicle.py checks that the shipped configuration's model is this one."""
    seat = SeatSuspensionParams()
    w = 2.0 * math.pi * seat.natural_frequency_hz
    shipped = SHIPPED_CONTROLLER.seat_model
    assert shipped is not None
    return replace(shipped, masses=masses, spring_n_per_m=masses.mass_es_kg * w * w,
                   damping_ns_per_m=seat.damping_ns_per_m)


def controller_config(kind: ControllerKind, scenario: Scenario,
                      masses: MassBounds | None = None) -> ControllerConfig:
    """The controller for a scenario and its vehicle (`vehicle_controller`) as `kind`, with the
    paper's sine reference where the scenario asks for it and, if given, other mass bounds
    (the seat model follows them)."""
    base = vehicle_controller(scenario.vehicle)
    reference = SineReference() if scenario.reference == "paper_sine" else base.reference
    config = replace(base, kind=kind, reference=reference)
    if masses is not None:
        model = base.seat_model
        if model is not None:
            # a levelled spring's rate is proportional to the load (spring_n_per_m is its rate
            # with m_es): other bounds, another m_es, another rate
            spring = (model.spring_n_per_m * masses.mass_es_kg / model.masses.mass_es_kg
                      if model.is_levelled else model.spring_n_per_m)
            model = replace(model, masses=masses, spring_n_per_m=spring)
        config = replace(config, masses=masses, seat_model=model)
    return config


def controller_toml(config: ControllerConfig, lockstep_timeout_s: float) -> str:
    """`config` as a seat-controller TOML file (what seat-hil hands the controller), every
    field written, so the controller over CAN runs exactly the in-process closed loop's
    configuration."""
    tables: dict[str, Any] = dict(controller_tables(config))
    tables["loop"] = {"lockstep_timeout_s": lockstep_timeout_s}
    return to_toml(tables)


@dataclass
class ClosedLoopResult:
    scenario: Scenario
    kind: ControllerKind
    metrics: dict[str, float]
    log: dict[str, np.ndarray]
    s: np.ndarray
    phi: np.ndarray
    force_desired_n: np.ndarray


def run_closed_loop(scenario: Scenario, kind: ControllerKind,
                    config: ControllerConfig | None = None,
                    command_delay_s: float = 0.0,
                    sensors: SensorParams | None = None,
                    safety: SafetyParams | None = None, *,
                    plant_params: PlantParams | TruckPlantParams | None = None,
                    ) -> ClosedLoopResult:
    """Run one controller on one scenario; returns metrics and per-period traces.

    command_delay_s: the bus and processing delay from the sensor sampling to the new command
    reaching the valve, inside one period (0 = the lockstep timing). The previous command is
    held until then, as the real-time plant process does with a command's arrival time.
    sensors: the sensor models (default: with noise; `SensorParams.ideal()`: quantisation only).
    safety: the safety monitor's parameters (default: the firmware's).
    plant_params: the plant (default: `plant_params_for(scenario, ...)`, the scenario's truck);
        a study passes the truck with its parameter errors. Its `is_actuator_bypassed` is
        overridden by the controller (the passive seat is the bypassed one).
    """
    config = config or controller_config(kind, scenario)
    app = ControllerApp(config, safety, period_s=CONTROL_PERIOD_S)
    is_bypassed = app.controller.is_bypassed
    if plant_params is not None and plant_params.is_actuator_bypassed != is_bypassed:
        plant_params = replace(plant_params, is_actuator_bypassed=is_bypassed)
    plant_run = PlantRun(scenario, is_bypassed=is_bypassed, sensors=sensors, params=plant_params)
    n = scenario.steps
    s = np.full(n, np.nan)
    phi = np.full(n, np.nan)
    force = np.full(n, np.nan)
    previous = 0.0
    for i in range(n):
        out = app.cycle(SensorReading(plant_run.measure(), i % STEP_MODULUS))
        if out.diagnostics is not None:
            d = out.diagnostics
            s[i], phi[i], force[i] = d.s, d.phi, d.force_desired_n
        command = quantize_command(out.spool_command_m)
        plant_run.apply(command, safe=out.mode in PASSIVE_MODES, previous_command_m=previous,
                    switch_s=command_delay_s)
        previous = command
    return ClosedLoopResult(scenario, kind, plant_run.metrics(), plant_run.log.columns(), s, phi,
                            force)
