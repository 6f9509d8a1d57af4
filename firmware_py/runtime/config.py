"""The controller's TOML configuration: tables map onto the frozen parameter dataclasses.

A wrong field gets an error that names it (`[force_loop] pressure_bandwith_hz: unknown field;
known: ...`), and a wrong value the dataclass's own validation message, prefixed with the
table. See `firmware_py/data/seat-controller.toml` for the full file with defaults.

Two controller configurations, and which is which:

* `SHIPPED_CONTROLLER`: what a seat on a truck runs, the defaults of every field of the TOML
  file (and of `FirmwareConfig`): SMC+QFT tuned on the credible truck's air seat
  (docs/TUNING.md, the fair comparison of docs/STUDIES.md). A field left out of a file takes
  its value here.
* `PAPER_CONTROLLER`: the paper's truck's configuration (its 50-100 kg bounds, lambda 20, the
  appendix's cubic seat model), which is `ControllerConfig()`: the core's dataclasses keep
  the paper's values as their defaults, so the paper's reproduction and the law's tests do not
  move when the truck's tuning does. `parse_config(data, PAPER_CONTROLLER)` reads a file
  against it (the study engine does so on the paper's vehicle).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_py.core.controllers import (
    ControllerConfig,
    ControllerKind,
    IsolationReference,
    SeatForceModel,
    SineReference,
)
from firmware_py.core.errors import ConfigError, require, require_bool, require_finite_positive
from firmware_py.core.estimator import EstimatorParams
from firmware_py.core.force_loop import ForceLoopParams, ValveModel
from firmware_py.core.safety import SafetyParams
from firmware_py.core.smc import MassBounds, SlidingGains

# --- the controller a seat ships with: SMC+QFT on the credible truck's air seat ---------------
# The law's one mass is the suspended seat: its 20 kg frame plus the 74 % of the driver the
# seat carries (docs/TUNING.md); bounds for drivers of 41-122 kg.
_TRUCK_MASSES = MassBounds(mass_min_kg=50.0, mass_max_kg=110.0)
# The air seat as its data sheet gives it (docs/VEHICLE.md): a levelled air spring at 1.3 Hz
# whatever the load, so its rate with m_es = sqrt(50 x 110) kg is m_es (2 pi 1.3 Hz)^2; a fixed
# 550 Ns/m damper; linear about the ride height. body_force_n bounds the seated body's own
# dynamics (measured on the passive truck: 39 N on class C at 90 km/h; docs/TUNING.md).
# tests/test_vehicle.py checks these against the plant's seat.
_TRUCK_SEAT_MODEL = SeatForceModel(
    masses=_TRUCK_MASSES, spring_n_per_m=4948.0, damping_ns_per_m=550.0, is_cubic=False,
    is_levelled=True, body_force_n=60.0)
SHIPPED_CONTROLLER = ControllerConfig(
    kind=ControllerKind.SMC_QFT,
    # follow the cab below 0.5 Hz, never ask for more than 40 mm of the +-60 mm stroke
    reference=IsolationReference(follow_hz=0.5, stroke_budget_m=0.04),
    masses=_TRUCK_MASSES,
    gains=SlidingGains(lambda_per_s=10.0, eta_mps2=0.1, alpha_per_s=0.0),
    phi_initial=0.1,
    seat_model=_TRUCK_SEAT_MODEL,
    # the tuned skyhook of the same seat (kind = "skyhook" only)
    skyhook_ns_per_m=3000.0,
    # the seat base is 0.5 m from the cab's roll centre (diagnostic only)
    estimator=EstimatorParams(seat_lever_m=0.5),
)
# The paper's truck's configuration: the core's defaults (module docstring).
PAPER_CONTROLLER = ControllerConfig()


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """How the 1 kHz loop runs (firmware_py.runtime.cli)."""

    mode: str = "realtime"  # "realtime" (own deadlines) or "lockstep" (plant is time master)
    link: str = "lean"  # "lean" (raw sockets, compiled codec) or "python-can" (comparison)
    wake: str = "frame"  # realtime: "frame" (wake on the sensor frame, deadline as timeout)
    # or "deadline" (sleep to each deadline, then drain what has arrived)
    priority: int | None = None  # SCHED_FIFO priority (None: leave the scheduler alone)
    cpu: int | None = None  # pin to this CPU
    lock_memory: bool = True
    spin_us: int = 0  # busy-wait this long before each deadline (deadline wake only)
    status_every_cycles: int = 10  # SEAT_CTRL_STATUS at 10 ms
    lockstep_timeout_s: float = 2.0  # lockstep: give up waiting for the plant after this
    watchdog: bool = True  # send WATCHDOG=1 to systemd while healthy (if NOTIFY_SOCKET set)

    def __post_init__(self) -> None:
        require(self.mode in ("realtime", "lockstep"), "mode", "'realtime' or 'lockstep'",
                self.mode)
        require(self.wake in ("frame", "deadline"), "wake", "'frame' or 'deadline'", self.wake)
        require(self.link in ("lean", "python-can"), "link", "'lean' or 'python-can'",
                self.link)
        require_bool("lock_memory", self.lock_memory)
        require_bool("watchdog", self.watchdog)
        if self.priority is not None:
            require(isinstance(self.priority, int) and 1 <= self.priority <= 99, "priority",
                    "an integer in 1..99", self.priority)
        if self.cpu is not None:
            require(isinstance(self.cpu, int) and self.cpu >= 0, "cpu", "an integer >= 0",
                    self.cpu)
        require(isinstance(self.spin_us, int) and 0 <= self.spin_us < 1000, "spin_us",
                "an integer in 0..999", self.spin_us)
        require(isinstance(self.status_every_cycles, int) and self.status_every_cycles >= 1,
                "status_every_cycles", "an integer >= 1", self.status_every_cycles)
        require_finite_positive("lockstep_timeout_s", self.lockstep_timeout_s)


@dataclass(frozen=True, slots=True)
class FirmwareConfig:
    bus: str = "socketcan:vcan0"
    controller: ControllerConfig = SHIPPED_CONTROLLER
    safety: SafetyParams = field(default_factory=SafetyParams)
    loop: LoopConfig = field(default_factory=LoopConfig)
    log_dir: str | None = None  # field logging (firmware_py.fieldlog.cli); None = off


def _build(cls: type, table: dict[str, Any], where: str, default: Any = None) -> Any:
    """`cls` from a TOML table; the fields it leaves out take `default`'s (an instance of
    `cls`), or the class defaults without one."""
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}]: must be a table, got {table!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    for key in table:
        if key not in known:
            raise ConfigError(f"[{where}] {key}: unknown field; known: {', '.join(sorted(known))}")
    def build(values: dict[str, Any]) -> Any:
        return dataclasses.replace(default, **values) if default is not None else cls(**values)

    try:
        return build(table)
    except ConfigError as err:
        raise ConfigError(f"[{where}] {err}") from None
    except TypeError as err:
        # the compiled build's constructors check each argument's type before the field's own
        # check runs, and their TypeError names no field: find the field by trying each alone
        for key, value in table.items():
            try:
                build({key: value})
            except TypeError as one:
                raise ConfigError(f"[{where}] {key}: wrong type, got {value!r} ({one})") from None
            except ConfigError:
                pass
        raise ConfigError(f"[{where}]: {err}") from None


_TOP = {"bus", "controller", "masses", "gains", "reference", "seat_model", "estimator",
        "valve", "force_loop", "safety", "loop", "log_dir"}


def parse_config(data: dict[str, Any], defaults: ControllerConfig = SHIPPED_CONTROLLER
                 ) -> FirmwareConfig:
    """Build the configuration from a parsed TOML document.

    defaults: what a controller field left out takes (`SHIPPED_CONTROLLER`, the shipped file's
        values; `PAPER_CONTROLLER` for the paper's truck). The seat model always takes the
        document's [masses].

    Raises:
        ConfigError: unknown table or field, or a value out of its domain (named).
    """
    for key in data:
        if key not in _TOP:
            raise ConfigError(f"{key}: unknown table or key; known: {', '.join(sorted(_TOP))}")
    ctl = dict(data.get("controller", {}))
    kind_name = ctl.pop("kind", defaults.kind.value)
    kinds = [k.value for k in ControllerKind]
    require(kind_name in kinds, "[controller] kind", f"one of {kinds}", kind_name)
    skyhook = ctl.pop("skyhook_ns_per_m", defaults.skyhook_ns_per_m)
    phi_initial = ctl.pop("phi_initial", defaults.phi_initial)
    if ctl:
        raise ConfigError(f"[controller] {next(iter(ctl))}: unknown field; known: kind, "
                          "phi_initial, skyhook_ns_per_m")
    reference: SineReference | IsolationReference = defaults.reference
    if "reference" in data:
        if not isinstance(data["reference"], dict):
            raise ConfigError(f"[reference]: must be a table, got {data['reference']!r}")
        ref = dict(data["reference"])
        ref_kind = ref.pop("kind", "isolation")
        # the defaults' reference is the base of a table of its own kind only
        if ref_kind == "isolation":
            reference = _build(IsolationReference, ref, "reference",
                               reference if isinstance(reference, IsolationReference) else None)
        elif ref_kind == "sine":
            reference = _build(SineReference, ref, "reference",
                               reference if isinstance(reference, SineReference) else None)
        else:
            raise ConfigError(f"[reference] kind: must be 'isolation' or 'sine', got "
                              f"{ref_kind!r}")
    masses = _build(MassBounds, data.get("masses", {}), "masses", defaults.masses)
    seat_model_table = dict(data.get("seat_model", {}))
    seat_model = defaults.seat_model
    if seat_model_table or (seat_model is not None and seat_model.masses != masses):
        base_model = seat_model or SeatForceModel(masses=masses)
        seat_model = _build(SeatForceModel, {**seat_model_table, "masses": masses},
                            "seat_model", base_model)
    controller = ControllerConfig(
        kind=ControllerKind(kind_name), reference=reference, masses=masses,
        gains=_build(SlidingGains, data.get("gains", {}), "gains", defaults.gains),
        phi_initial=phi_initial, seat_model=seat_model, skyhook_ns_per_m=skyhook,
        estimator=_build(EstimatorParams, data.get("estimator", {}), "estimator",
                         defaults.estimator),
        valve=_build(ValveModel, data.get("valve", {}), "valve", defaults.valve),
        force_loop=_build(ForceLoopParams, data.get("force_loop", {}), "force_loop",
                          defaults.force_loop),
    )
    bus = data.get("bus", "socketcan:vcan0")
    require(isinstance(bus, str) and bool(bus.strip()), "bus",
            "a bus spec string (socketcan:can0, udp_multicast:239.74.163.2, auto)", bus)
    log_dir = data.get("log_dir")
    require(log_dir is None or (isinstance(log_dir, str) and bool(log_dir.strip())), "log_dir",
            "a directory path (a string)", log_dir)
    return FirmwareConfig(
        bus=bus, controller=controller,
        safety=_build(SafetyParams, data.get("safety", {}), "safety"),
        loop=_build(LoopConfig, data.get("loop", {}), "loop"),
        log_dir=log_dir,
    )


CONTROLLER_TABLES = ("controller", "reference", "masses", "gains", "seat_model", "estimator",
                     "valve", "force_loop")


def controller_tables(config: ControllerConfig) -> dict[str, dict[str, Any]]:
    """`config` as the TOML tables `parse_config` reads back to it, every field written (so
    that a file made from it means the same whatever the defaults it is later read against).

    Raises:
        ConfigError: phi_initial None (eq. 20's phi(0)): the file format has no spelling for
            it, and leaving it out would read back as the defaults' phi(0).
    """

    def table(obj: Any, skip: tuple[str, ...] = ()) -> dict[str, Any]:
        return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)
                if f.name not in skip}

    c = config
    if c.phi_initial is None:
        raise ConfigError("[controller] phi_initial: None (eq. 20) cannot be written to a file")
    ctl: dict[str, Any] = {"kind": c.kind.value, "skyhook_ns_per_m": c.skyhook_ns_per_m,
                           "phi_initial": c.phi_initial}
    ref_kind = "sine" if isinstance(c.reference, SineReference) else "isolation"
    out: dict[str, dict[str, Any]] = {
        "controller": ctl, "reference": {"kind": ref_kind, **table(c.reference)},
        "masses": table(c.masses), "gains": table(c.gains)}
    # no seat model: the controller's own, the paper's appendix seat with these masses
    model = c.seat_model or SeatForceModel(masses=c.masses)
    out["seat_model"] = table(model, skip=("masses",))
    out.update({"estimator": table(c.estimator), "valve": table(c.valve),
                "force_loop": table(c.force_loop)})
    return out


def load_config(path: str | Path | None) -> FirmwareConfig:
    """Read and check a TOML file (None: all defaults).

    Raises:
        ConfigError: the file cannot be read or parsed, or a field is wrong (named).
    """
    if path is None:
        return FirmwareConfig()
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"config file {path}: {err.strerror}") from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {path}: not valid TOML: {err}") from err
    return parse_config(data)
