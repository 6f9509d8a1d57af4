"""The controller's TOML configuration: defaults, and errors that name the field."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from firmware_py.core.controllers import (
    ControllerConfig,
    ControllerKind,
    SeatForceModel,
    SineReference,
)
from firmware_py.core.errors import ConfigError
from firmware_py.core.smc import MassBounds
from firmware_py.runtime.config import (
    PAPER_CONTROLLER,
    SHIPPED_CONTROLLER,
    FirmwareConfig,
    controller_tables,
    load_config,
    parse_config,
)

SHIPPED_FILE = Path(__file__).parent.parent / "firmware_py" / "data" / "seat-controller.toml"


def test_empty_document_is_the_shipped_controller() -> None:
    cfg = parse_config({})
    assert cfg.controller == SHIPPED_CONTROLLER == FirmwareConfig().controller
    assert cfg.controller.kind is ControllerKind.SMC_QFT
    assert cfg.loop.mode == "realtime"


def test_the_shipped_file_is_the_shipped_controller() -> None:
    """The file a seat is installed with and the defaults a field left out takes are one
    configuration: whichever is edited, the other must follow."""
    assert load_config(SHIPPED_FILE).controller == SHIPPED_CONTROLLER


def test_against_the_paper_defaults_an_empty_document_is_the_paper_controller() -> None:
    assert parse_config({}, PAPER_CONTROLLER).controller == PAPER_CONTROLLER == ControllerConfig()
    # a field given overrides, the rest keeps the paper's (not the shipped) values
    cfg = parse_config({"gains": {"eta_mps2": 0.5}}, PAPER_CONTROLLER).controller
    assert cfg.gains.eta_mps2 == 0.5 and cfg.gains.lambda_per_s == 20.0
    assert cfg.seat_model is None and cfg.masses == MassBounds()


def test_the_seat_model_follows_the_documents_masses() -> None:
    """The law's F is built from the seat model's masses: a file with other bounds must not
    keep the shipped model's."""
    masses = {"mass_min_kg": 60.0, "mass_max_kg": 100.0}
    cfg = parse_config({"masses": masses}).controller
    assert cfg.masses == MassBounds(60.0, 100.0)
    assert cfg.seat_model is not None and cfg.seat_model.masses == cfg.masses
    assert cfg.seat_model.is_levelled  # the rest of the shipped model kept


@pytest.mark.parametrize("config", [SHIPPED_CONTROLLER, PAPER_CONTROLLER,
                                    dataclasses.replace(PAPER_CONTROLLER,
                                                        reference=SineReference(0.02, 1.0),
                                                        phi_initial=0.3)])
@pytest.mark.parametrize("defaults", [SHIPPED_CONTROLLER, PAPER_CONTROLLER])
def test_controller_tables_read_back_whatever_the_defaults(config: ControllerConfig,
                                                           defaults: ControllerConfig) -> None:
    """What seat-hil hands the controller and a tuned best.toml are these tables: they must
    mean the same configuration against either vehicle's defaults."""
    back = parse_config(controller_tables(config), defaults).controller
    # no seat model is the appendix seat with the configured masses
    expected = config.seat_model or SeatForceModel(masses=config.masses)
    assert back.seat_model == expected
    assert dataclasses.replace(back, seat_model=config.seat_model) == config


def test_tables_reach_the_dataclasses() -> None:
    cfg = parse_config({
        "controller": {"kind": "skyhook", "skyhook_ns_per_m": 1800.0},
        "reference": {"kind": "sine", "amplitude_m": 0.02, "frequency_hz": 1.0},
        "force_loop": {"pressure_bandwidth_hz": 90.0},
        "loop": {"mode": "lockstep"},
        "bus": "udp_multicast:239.74.163.2",
    })
    assert cfg.controller.kind is ControllerKind.SKYHOOK
    assert cfg.controller.skyhook_ns_per_m == 1800.0
    assert cfg.controller.reference == SineReference(0.02, 1.0)
    assert cfg.controller.force_loop.pressure_bandwidth_hz == 90.0
    assert cfg.loop.mode == "lockstep" and cfg.bus == "udp_multicast:239.74.163.2"


@pytest.mark.parametrize(
    ("doc", "named"),
    [
        ({"force_loop": {"pressure_bandwith_hz": 100.0}}, "[force_loop] pressure_bandwith_hz"),
        ({"masses": {"mass_min_kg": 120.0}}, "[masses] mass_min_kg"),
        ({"gains": {"lambda_per_s": -1.0}}, "[gains] lambda_per_s"),
        ({"loop": {"mode": "fast"}}, "[loop] mode"),
        ({"controller": {"kind": "pid"}}, "[controller] kind"),
        ({"reference": {"kind": "isolation", "follow_hz": -1.0}}, "[reference] follow_hz"),
        ({"safety": {"stale_limit_cycles": 0}}, "[safety] stale_limit_cycles"),
        ({"contoller": {}}, "contoller"),
    ],
)
def test_a_wrong_field_is_named(doc: dict, named: str) -> None:
    with pytest.raises(ConfigError, match=named.replace("[", r"\[").replace("]", r"\]")):
        parse_config(doc)


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[loop\nmode = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_controller_tables_refuse_what_a_file_cannot_say() -> None:
    with pytest.raises(ConfigError, match="phi_initial"):
        controller_tables(dataclasses.replace(SHIPPED_CONTROLLER, phi_initial=None))


@dataclasses.dataclass(frozen=True)
class _TypedParams:
    """Stands in for a compiled build's dataclass: its constructor checks types itself and
    raises a TypeError that names no field (mypyc's "int object expected; got float")."""

    count: int = 1
    gain: float = 2.0

    def __post_init__(self) -> None:
        if type(self.count) is not int:
            raise TypeError(f"int object expected; got {type(self.count).__name__}")
        if self.gain <= 0:
            raise ConfigError(f"gain: must be > 0, got {self.gain!r}")


def test_a_type_error_that_names_no_field_is_reported_with_its_field() -> None:
    from firmware_py.runtime.config import _build

    with pytest.raises(ConfigError, match=r"^\[safety\] count: wrong type, got 1\.5 "
                                          r"\(int object expected; got float\)$"):
        _build(_TypedParams, {"gain": 3.0, "count": 1.5}, "safety", _TypedParams())
    # a field whose own check refuses it is not the one blamed for the TypeError
    with pytest.raises(ConfigError, match=r"^\[safety\] count: wrong type"):
        _build(_TypedParams, {"gain": -1.0, "count": 1.5}, "safety", _TypedParams())
    assert _build(_TypedParams, {"count": 3}, "safety", _TypedParams()) == _TypedParams(3)
