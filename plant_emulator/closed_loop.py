"""The closed loop in one process: a plant run and exactly the firmware's controller objects.

Per period n: the sensors are read at t_n; the firmware's `ControllerApp` (the safety
monitor around estimator -> law -> force loop, the object the 1 kHz loop runs) computes the
command; the command is quantised as the CAN frame carries it and held over [t_n, t_n+1].
This is the lockstep HIL timing, without the bus.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, replace

import numpy as np

from firmware_py.app import ControllerApp
from firmware_py.core.controllers import (
    ControllerConfig,
    ControllerKind,
    IsolationReference,
    SeatForceModel,
    SineReference,
)
from firmware_py.core.estimator import EstimatorParams
from firmware_py.core.safety import SafetyParams
from firmware_py.core.signals import STEP_MODULUS, SensorReading
from firmware_py.core.smc import MassBounds, SlidingGains
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics.cab import CabParams
from plant_emulator.physics.model import PlantParams
from plant_emulator.physics.seat_suspension import SeatSuspensionParams
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.physics.truck_model import TruckPlantParams
from plant_emulator.scenario import PASSIVE_MODES, PlantRun, Scenario, quantize_command

# --- the controller on the credible truck (docs/TUNING.md, scripts/tune_truck.py) -----------
# The law's one mass is the suspended seat: its 20 kg frame plus the 74 % of the driver the
# seat carries; bounds for drivers of 41-122 kg.
TRUCK_MASSES = MassBounds(mass_min_kg=50.0, mass_max_kg=110.0)
# Bound on the seated body's dynamic force beyond the rigid-body m x'' (SeatForceModel):
# measured on the passive truck, 5 s, 100 kg: max 39 N on class C at 90 km/h (16 N with 50 kg
# at 60 km/h); class D with bumper contacts reaches 1.4 kN, which no sensible F covers.
TRUCK_BODY_FORCE_N = 60.0
# Tuned by scripts/tune_truck.py (docs/TUNING.md): class C at 60/90 km/h, 50/100 kg, 570 us.
TRUCK_GAINS = SlidingGains(lambda_per_s=10.0, eta_mps2=0.1, alpha_per_s=0.0)
TRUCK_PHI_INITIAL = 0.1
TRUCK_SKYHOOK_NS_PER_M = 3000.0
# +-60 mm of free stroke: never ask for more than 40 mm of it; follow the cab below 0.5 Hz
TRUCK_REFERENCE = IsolationReference(follow_hz=0.5, stroke_budget_m=0.04)


def truck_seat_model(masses: MassBounds = TRUCK_MASSES) -> SeatForceModel:
    """The law's seat model for the credible truck's air seat: the levelled spring (its rate
    with m_es, so m_es w_n^2) and the fixed damper, as the seat's data sheet gives them."""
    seat = SeatSuspensionParams()
    w = 2.0 * math.pi * seat.natural_frequency_hz
    return SeatForceModel(masses=masses, spring_n_per_m=masses.mass_es_kg * w * w,
                          damping_ns_per_m=seat.damping_ns_per_m, is_cubic=False,
                          is_levelled=True, body_force_n=TRUCK_BODY_FORCE_N)


def controller_config(kind: ControllerKind, scenario: Scenario,
                      masses: MassBounds | None = None) -> ControllerConfig:
    """The controller for a scenario and its vehicle.

    paper: the paper's 50-100 kg mass bounds and the firmware's defaults (tuned on it);
    truck: the air seat's model, its mass bounds and the gains tuned on it (TRUCK_*).
    """
    sine = scenario.reference == "paper_sine"
    if scenario.vehicle == "paper":
        reference = SineReference() if sine else IsolationReference()
        return ControllerConfig(kind=kind, reference=reference, masses=masses or MassBounds())
    m = masses or TRUCK_MASSES
    return ControllerConfig(
        kind=kind, reference=SineReference() if sine else TRUCK_REFERENCE, masses=m,
        gains=TRUCK_GAINS, phi_initial=TRUCK_PHI_INITIAL, seat_model=truck_seat_model(m),
        skyhook_ns_per_m=TRUCK_SKYHOOK_NS_PER_M,
        # the seat's lateral offset from the cab's roll centre (diagnostic only)
        estimator=EstimatorParams(seat_lever_m=CabParams().seat_y_m))


def controller_toml(config: ControllerConfig, lockstep_timeout_s: float) -> str:
    """`config` as a seat-controller TOML file (what seat-hil hands the controller), so the
    controller over CAN runs exactly the in-process closed loop's configuration."""

    def table(name: str, obj: object, skip: tuple[str, ...] = ()) -> str:
        rows = []
        for f in dataclasses.fields(obj):  # type: ignore[arg-type]
            if f.name in skip:
                continue
            value = getattr(obj, f.name)
            rows.append(f"{f.name} = {_toml_value(value)}")
        return f"[{name}]\n" + "\n".join(rows) + "\n"

    c = config
    ctl = [f'kind = "{c.kind.value}"', f"skyhook_ns_per_m = {c.skyhook_ns_per_m!r}"]
    if c.phi_initial is not None:
        ctl.append(f"phi_initial = {c.phi_initial!r}")
    parts = ["[controller]\n" + "\n".join(ctl) + "\n",
             f"[loop]\nlockstep_timeout_s = {lockstep_timeout_s!r}\n"]
    ref = c.reference
    kind = "sine" if isinstance(ref, SineReference) else "isolation"
    parts.append(table("reference", ref).replace("[reference]\n",
                                                  f'[reference]\nkind = "{kind}"\n'))
    parts.append(table("masses", c.masses))
    parts.append(table("gains", c.gains))
    if c.seat_model is not None:
        parts.append(table("seat_model", c.seat_model, skip=("masses",)))
    parts.append(table("estimator", c.estimator))
    parts.append(table("valve", c.valve))
    parts.append(table("force_loop", c.force_loop))
    return "\n".join(parts)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(float(value)) if isinstance(value, float) else repr(value)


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
