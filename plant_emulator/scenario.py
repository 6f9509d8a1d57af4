"""Scenarios and the plant run: one place that turns a scenario into plant periods.

`PlantRun` is used unchanged by the in-process closed loop (`seat-sim run`) and by the plant
process on the CAN bus (`seat-plant`): the road is precomputed, the sensors are read at the
start of each period and the command is held over it. So a lockstep HIL run and the in-process
run of the same scenario step the same code with the same numbers.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import numpy as np

from firmware_py.core.controllers import SineReference
from firmware_py.core.errors import require, require_finite_positive
from firmware_py.core.signals import Measurements, Mode
from firmware_py.fieldlog import comfort
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics import hydraulics as hyd
from plant_emulator.physics import road as roads
from plant_emulator.physics.driver import DriverParams
from plant_emulator.physics.model import Plant, PlantParams, PlantTruth
from plant_emulator.physics.sensors import SensorParams, measure
from plant_emulator.physics.truck import TruckParams
from plant_emulator.physics.truck_model import (
    TruckPlant,
    TruckPlantParams,
    road_columns,
)

ROAD_KINDS = ("iso", "paper_sine", "bump", "pothole", "flat")
# "truck": the credible truck (physics/truck_model.py, docs/VEHICLE.md), the default for the
# closed loop; "paper": the paper's 5-DOF truck (appendix eq. 26-30) as the paper gives it.
VEHICLES = ("truck", "paper")
REFERENCES = ("isolation", "paper_sine")
SCENARIO_CODES = {name: i for i, name in enumerate(ROAD_KINDS, start=1)}
# The valve driver opens the seat's bypass (passive seat) while the controller is not in
# control: before its first ACTIVE (INIT) and in its safe state (SAFE).
PASSIVE_MODES = (Mode.INIT, Mode.SAFE)
SPOOL_RESOLUTION_M = 1e-6  # SEAT_SPOOL_CMD.SpoolCommand scale (dbc/seat.dbc)


@dataclass(frozen=True, slots=True)
class Scenario:
    """What the truck drives over, for how long, with whom.

    road: "iso" (ISO 8608 class + speed), "paper_sine" (section 7's sine under both tracks,
        sweep as the paper describes it, i.e. phase integrated, amplitude `sine_amplitude_m`),
        "bump" (half-sine, 0.05 m x 0.5 m) or "pothole" (0.05 m x 0.5 m), both at t = 1 s on
        track 1 and 2, or "flat".
    reference: "isolation" (x_hd = 0) or "paper_sine" (x_hd = 0.05 sin(pi t)).
    vehicle: "truck" (the credible truck) or "paper" (the paper's 5-DOF truck).
    driver_mass_kg: on the paper's truck the seat's mass m_h (driver + seat, eq. 1); on the
        credible truck the driver's body mass (the seat carries 74 % of it: driver.py).
    """

    road: str = "iso"
    road_class: str = "C"
    speed_kmh: float = 60.0
    duration_s: float = 10.0
    driver_mass_kg: float = 75.0
    seed: int = 1
    reference: str = "isolation"
    sine_amplitude_m: float = 0.01  # chosen: the paper's 0.3 m at up to 10 Hz under a tyre
    # would ask 1200 m/s^2 of the axle; the frequency sweep is kept, the height scaled down
    vehicle: str = "truck"

    def __post_init__(self) -> None:
        require(self.vehicle in VEHICLES, "vehicle", f"one of {VEHICLES}", self.vehicle)
        require(self.road in ROAD_KINDS, "road", f"one of {ROAD_KINDS}", self.road)
        require(self.reference in REFERENCES, "reference", f"one of {REFERENCES}",
                self.reference)
        require(isinstance(self.road_class, str) and self.road_class.upper() in "ABCDEFGH"
                and len(self.road_class) == 1, "road_class", "one of A-H", self.road_class)
        require_finite_positive("speed_kmh", self.speed_kmh)
        require_finite_positive("duration_s", self.duration_s)
        require_finite_positive("driver_mass_kg", self.driver_mass_kg)
        require_finite_positive("sine_amplitude_m", self.sine_amplitude_m)
        require(isinstance(self.seed, int), "seed", "an integer", self.seed)

    @property
    def code(self) -> int:
        """SEAT_HIL_SYNC.ScenarioCode."""
        return SCENARIO_CODES[self.road]

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / CONTROL_PERIOD_S))

    def build_road(self) -> roads.Road:
        if self.road == "iso":
            return roads.IsoRoad(self.road_class.upper(), self.speed_kmh, seed=self.seed)
        if self.road == "paper_sine":
            return roads.PaperSineRoad(amplitude_m=self.sine_amplitude_m,
                                       is_phase_integrated=True)
        if self.road == "bump":
            return roads.Bump.at_time(1.0, self.speed_kmh)
        if self.road == "pothole":
            return roads.Pothole.at_time(1.0, self.speed_kmh)
        return roads.FlatRoad()

    def label(self) -> str:
        if self.road == "iso":
            return f"ISO 8608 class {self.road_class.upper()} at {self.speed_kmh:g} km/h"
        return f"{self.road} at {self.speed_kmh:g} km/h"


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario flags, one set for every command that runs the truck (seat-sim run,
    seat-plant, seat-hil): same names, same defaults (those of `Scenario`)."""
    d = Scenario()
    g = parser.add_argument_group("scenario")
    g.add_argument("--road", choices=ROAD_KINDS, default=d.road,
                   help="ISO 8608 random road, the paper's sine, a bump, a pothole, or flat")
    g.add_argument("--road-class", default=d.road_class, help="ISO 8608 class A-H")
    g.add_argument("--speed", type=float, default=d.speed_kmh, help="vehicle speed [km/h]")
    g.add_argument("--duration", type=float, default=d.duration_s, help="simulated time [s]")
    g.add_argument("--vehicle", choices=VEHICLES, default=d.vehicle,
                   help="truck: the credible truck (cab on mounts, air seat, seated driver; "
                   "docs/VEHICLE.md); paper: the paper's 5-DOF truck")
    g.add_argument("--driver-mass", type=float, default=d.driver_mass_kg,
                   help="truck: the driver's body mass; paper: driver + seat mass m_h [kg]")
    g.add_argument("--reference", choices=REFERENCES, default=d.reference,
                   help="isolation (follow the cab slowly) or the paper's x_hd = 0.05 sin(pi t)")
    g.add_argument("--seed", type=int, default=d.seed, help="road and sensor-noise seed")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The `Scenario` the flags of `add_scenario_arguments` describe.

    Raises:
        ConfigError: a value out of its domain (the message names the field).
    """
    return Scenario(road=args.road, road_class=args.road_class, speed_kmh=args.speed,
                    duration_s=args.duration, driver_mass_kg=args.driver_mass, seed=args.seed,
                    reference=args.reference, vehicle=args.vehicle)


def scenario_arguments(scenario: Scenario) -> list[str]:
    """The flags that rebuild `scenario` in a child process (seat-hil -> seat-plant)."""
    return ["--road", scenario.road, "--road-class", scenario.road_class,
            "--speed", repr(scenario.speed_kmh), "--duration", repr(scenario.duration_s),
            "--driver-mass", repr(scenario.driver_mass_kg), "--seed", str(scenario.seed),
            "--reference", scenario.reference, "--vehicle", scenario.vehicle]


def plant_params_for(scenario: Scenario, is_bypassed: bool) -> PlantParams | TruckPlantParams:
    """The scenario's vehicle with its driver; bypassed for the passive seat."""
    if scenario.vehicle == "truck":
        return TruckPlantParams(driver=DriverParams(body_mass_kg=scenario.driver_mass_kg),
                                is_actuator_bypassed=is_bypassed)
    return PlantParams(truck=TruckParams(seat_mass_kg=scenario.driver_mass_kg),
                       is_actuator_bypassed=is_bypassed)


def quantize_command(spool_command_m: float) -> float:
    """The command as SEAT_SPOOL_CMD carries it (1 um steps), so in-process runs see what a
    CAN-connected plant sees."""
    return round(spool_command_m / SPOOL_RESOLUTION_M) * SPOOL_RESOLUTION_M


TRUTH_COLUMNS = ("t_s", "seat_accel_mps2", "floor_accel_mps2", "seat_position_m",
                 "sprung_position_m", "stroke_m", "force_n", "pressure_pa", "spool_m",
                 "command_m", "reference_m", "roll_rad", "supply_flow_m3ps")


@dataclass
class TruthLog:
    """Per-period truth, preallocated (one row per control period)."""

    n: int
    t_s: np.ndarray = field(init=False)
    seat_accel_mps2: np.ndarray = field(init=False)
    floor_accel_mps2: np.ndarray = field(init=False)
    seat_position_m: np.ndarray = field(init=False)
    sprung_position_m: np.ndarray = field(init=False)
    stroke_m: np.ndarray = field(init=False)
    force_n: np.ndarray = field(init=False)
    pressure_pa: np.ndarray = field(init=False)
    spool_m: np.ndarray = field(init=False)
    command_m: np.ndarray = field(init=False)
    reference_m: np.ndarray = field(init=False)
    roll_rad: np.ndarray = field(init=False)
    supply_flow_m3ps: np.ndarray = field(init=False)  # what the valve draws from the supply
    count: int = 0

    def __post_init__(self) -> None:
        for name in TRUTH_COLUMNS:
            setattr(self, name, np.full(self.n, np.nan))

    def columns(self) -> dict[str, np.ndarray]:
        """The logged periods so far, one array per column (truth.npz holds these)."""
        return {k: getattr(self, k)[: self.count] for k in TRUTH_COLUMNS}


class PlantRun:
    """One scenario on the plant: read sensors, apply a command for one period, log the truth."""

    def __init__(self, scenario: Scenario, is_bypassed: bool = False,
                 sensors: SensorParams | None = None,
                 params: PlantParams | TruckPlantParams | None = None) -> None:
        self.scenario = scenario
        self.is_bypassed = is_bypassed
        self.params = params or plant_params_for(scenario, is_bypassed)
        self.sensor_params = sensors or SensorParams()
        self.rng = np.random.default_rng(scenario.seed + 7919)
        n = scenario.steps
        t = np.arange(n + 1) * CONTROL_PERIOD_S
        self.plant: Plant | TruckPlant
        if isinstance(self.params, TruckPlantParams):
            # the rear axle runs over the front's tracks, wheelbase / speed later
            self.road = road_columns(scenario.build_road(), t, self.params.chassis.wheelbase_m,
                                     scenario.speed_kmh)
            self.plant = TruckPlant(self.params, period_s=CONTROL_PERIOD_S,
                                    road_at_start=tuple(self.road[0]))
        else:
            self.road = np.column_stack(scenario.build_road().sample(t))
            self.plant = Plant(self.params, period_s=CONTROL_PERIOD_S,
                               road_at_start=tuple(self.road[0]))
        self.log = TruthLog(n)
        self.step_index = 0
        self.endstop_hits = 0
        self.tyre_liftoffs = 0
        # the seat position the controller is asked for, logged beside the truth: the same
        # reference object the closed loop gives its controller (closed_loop.controller_config)
        sine = SineReference() if scenario.reference == "paper_sine" else None
        self._ref = (lambda tt: sine.at(tt).position_m) if sine is not None \
            else (lambda tt: 0.0)

    @property
    def is_done(self) -> bool:
        return self.step_index >= self.scenario.steps

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    def truth(self) -> PlantTruth:
        return self.plant.truth()

    def measure(self) -> Measurements:
        """The sensors at the start of the current period."""
        return measure(self.plant.truth(), self.rng, self.sensor_params)

    def apply(self, spool_command_m: float, safe: bool = False,
              previous_command_m: float | None = None, switch_s: float = 0.0) -> None:
        """Log the truth at the start of this period, then advance it by one period.

        spool_command_m is held over the period; with `previous_command_m` and 0 < switch_s <
        period, the previous command is held until switch_s (when the new command frame
        arrived, on the plant's clock) and the new one after it. `safe`: the controller's Mode
        is SAFE (or its commands timed out), so the valve driver centres the spool and opens
        the seat's bypass: the seat rides on its passive spring and damper.
        """
        tr = self.plant.truth()
        log, i = self.log, self.step_index
        log.t_s[i] = tr.t_s
        log.seat_accel_mps2[i] = tr.a_h_mps2
        log.floor_accel_mps2[i] = tr.a_s_mps2
        log.seat_position_m[i] = tr.x_h_m
        log.sprung_position_m[i] = tr.x_s_m
        log.stroke_m[i] = tr.stroke_m
        log.force_n[i] = tr.actuator_force_n
        log.pressure_pa[i] = tr.P_L_pa
        log.spool_m[i] = tr.x_v_m
        log.command_m[i] = spool_command_m
        log.reference_m[i] = self._ref(tr.t_s)
        log.roll_rad[i] = tr.theta_s_rad
        # An ideal critically centred 4-way valve with matched orifices draws from the supply
        # what it passes to the load, |Q_L| (Merritt, Hydraulic Control Systems, 1967, ch. 5);
        # the bypassed seat draws nothing.
        log.supply_flow_m3ps[i] = 0.0 if self.plant.is_bypassed else abs(
            hyd.orifice_flow(tr.x_v_m, tr.P_L_pa, self.params.hydraulics))
        log.count = i + 1
        self.plant.set_bypassed(self.is_bypassed or safe)
        if safe:
            spool_command_m = previous_command_m = 0.0
        end = self.road[i + 1]
        if previous_command_m is not None and 0.0 < switch_s < CONTROL_PERIOD_S:
            mid = self.road[i] + (end - self.road[i]) * (switch_s / CONTROL_PERIOD_S)
            self.plant.step(previous_command_m, mid, switch_s)
            self.plant.step(spool_command_m, end, CONTROL_PERIOD_S - switch_s)
        else:
            self.plant.step(spool_command_m, end)
        self.step_index += 1
        truth = self.plant.truth()
        self.endstop_hits = truth.endstop_hits
        self.tyre_liftoffs = truth.tyre_liftoffs

    def metrics(self, settle_s: float = 1.0) -> dict[str, float]:
        return plant_metrics(self.log.columns(), self.endstop_hits, settle_s,
                             self.params.hydraulics.supply_pressure_pa, self.tyre_liftoffs)


def plant_metrics(cols: dict[str, np.ndarray], endstop_hits: int, settle_s: float = 1.0,
                  supply_pressure_pa: float | None = None,
                  tyre_liftoffs: int = 0) -> dict[str, float]:
    """The issue's comfort and effort figures from a truth log (comfort over t >= settle_s).

    With `supply_pressure_pa` (and the log's supply flow) also the actuator's mean hydraulic
    power, P_s times the mean supply flow [W], over t >= settle_s."""
    fs = 1.0 / CONTROL_PERIOD_S
    t = cols["t_s"]
    late = t >= settle_s
    if late.sum() < 10:
        late = np.ones_like(t, dtype=bool)
    duration = float(late.sum()) / fs
    return {
        **comfort.ride_figures(cols["seat_accel_mps2"], cols["floor_accel_mps2"], fs, late),
        "force_peak_n": float(np.max(np.abs(cols["force_n"]))),
        "force_rms_n": float(np.sqrt(np.mean(cols["force_n"][late] ** 2))),
        "stroke_peak_m": float(np.max(np.abs(cols["stroke_m"]))),
        "endstop_hits": int(endstop_hits),
        "tyre_liftoffs": int(tyre_liftoffs),
        "spool_total_variation_m_per_s": float(
            np.sum(np.abs(np.diff(cols["command_m"][late]))) / duration),
        "tracking_error_rms_m": float(np.sqrt(np.mean(
            (cols["seat_position_m"][late] - cols["reference_m"][late]) ** 2))),
        **({"hydraulic_power_mean_w": float(
            supply_pressure_pa * np.mean(cols["supply_flow_m3ps"][late]))}
           if supply_pressure_pa is not None and "supply_flow_m3ps" in cols else {}),
    }
