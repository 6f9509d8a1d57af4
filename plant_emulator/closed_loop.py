"""The closed loop in one process: a plant run and exactly the firmware's controller objects.

Per period n: the sensors are read at t_n; the firmware's `ControllerApp` (the safety
monitor around estimator -> law -> force loop, the object the 1 kHz loop runs) computes the
command; the command is quantised as the CAN frame carries it and held over [t_n, t_n+1].
This is the lockstep HIL timing, without the bus.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from firmware_py.app import ControllerApp
from firmware_py.core.controllers import (
    ControllerConfig,
    ControllerKind,
    IsolationReference,
    SineReference,
)
from firmware_py.core.safety import SafetyParams
from firmware_py.core.signals import SensorReading
from firmware_py.core.smc import MassBounds
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics.model import PlantParams
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.scenario import PASSIVE_MODES, PlantRun, Scenario, quantize_command


def controller_config(kind: ControllerKind, scenario: Scenario,
                      masses: MassBounds | None = None) -> ControllerConfig:
    """The controller for a scenario: its reference, and the paper's 50-100 kg mass bounds."""
    reference = SineReference() if scenario.reference == "paper_sine" else IsolationReference()
    return ControllerConfig(kind=kind, reference=reference, masses=masses or MassBounds())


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
                    plant_params: PlantParams | None = None) -> ClosedLoopResult:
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
        app.on_reading(SensorReading(plant_run.measure(), i % 65536))
        out = app.cycle()
        if out.diagnostics is not None:
            d = out.diagnostics
            s[i], phi[i], force[i] = d.s, d.phi, d.force_desired_n
        command = quantize_command(out.spool_command_m)
        plant_run.apply(command, safe=out.mode in PASSIVE_MODES, previous_command_m=previous,
                    switch_s=command_delay_s)
        previous = command
    return ClosedLoopResult(scenario, kind, plant_run.metrics(), plant_run.log.columns(), s, phi,
                            force)
