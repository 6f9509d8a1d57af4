"""The controller's TOML configuration: tables map onto the frozen parameter dataclasses.

A wrong field gets an error that names it (`[force_loop] pressure_bandwith_hz: unknown field;
known: ...`), and a wrong value the dataclass's own validation message, prefixed with the
table. See `firmware_py/data/seat-controller.toml` for the full file with defaults.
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
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyParams = field(default_factory=SafetyParams)
    loop: LoopConfig = field(default_factory=LoopConfig)
    log_dir: str | None = None  # field logging (firmware_py.fieldlog.cli); None = off


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}]: must be a table, got {table!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    for key in table:
        if key not in known:
            raise ConfigError(f"[{where}] {key}: unknown field; known: {', '.join(sorted(known))}")
    try:
        return cls(**table)
    except ConfigError as err:
        raise ConfigError(f"[{where}] {err}") from None
    except TypeError as err:
        raise ConfigError(f"[{where}]: {err}") from None


_TOP = {"bus", "controller", "masses", "gains", "reference", "seat_model", "estimator",
        "valve", "force_loop", "safety", "loop", "log_dir"}


def parse_config(data: dict[str, Any]) -> FirmwareConfig:
    """Build the configuration from a parsed TOML document.

    Raises:
        ConfigError: unknown table or field, or a value out of its domain (named).
    """
    for key in data:
        if key not in _TOP:
            raise ConfigError(f"{key}: unknown table or key; known: {', '.join(sorted(_TOP))}")
    ctl = dict(data.get("controller", {}))
    kind_name = ctl.pop("kind", "smc_qft")
    kinds = [k.value for k in ControllerKind]
    require(kind_name in kinds, "[controller] kind", f"one of {kinds}", kind_name)
    skyhook = ctl.pop("skyhook_ns_per_m", 2500.0)
    phi_initial = ctl.pop("phi_initial", 0.1)
    if ctl:
        raise ConfigError(f"[controller] {next(iter(ctl))}: unknown field; known: kind, "
                          "phi_initial, skyhook_ns_per_m")
    ref = dict(data.get("reference", {"kind": "isolation"}))
    ref_kind = ref.pop("kind", "isolation")
    if ref_kind == "isolation":
        reference: SineReference | IsolationReference = _build(IsolationReference, ref,
                                                                "reference")
    elif ref_kind == "sine":
        reference = _build(SineReference, ref, "reference")
    else:
        raise ConfigError(f"[reference] kind: must be 'isolation' or 'sine', got {ref_kind!r}")
    masses = _build(MassBounds, data.get("masses", {}), "masses")
    seat_model_table = dict(data.get("seat_model", {}))
    seat_model = _build(SeatForceModel, {**seat_model_table, "masses": masses}, "seat_model") \
        if seat_model_table else None
    controller = ControllerConfig(
        kind=ControllerKind(kind_name), reference=reference, masses=masses,
        gains=_build(SlidingGains, data.get("gains", {}), "gains"),
        phi_initial=phi_initial, seat_model=seat_model, skyhook_ns_per_m=skyhook,
        estimator=_build(EstimatorParams, data.get("estimator", {}), "estimator"),
        valve=_build(ValveModel, data.get("valve", {}), "valve"),
        force_loop=_build(ForceLoopParams, data.get("force_loop", {}), "force_loop"),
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
