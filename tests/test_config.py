"""The controller's TOML configuration: defaults, and errors that name the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_py.core.controllers import ControllerKind, IsolationReference, SineReference
from firmware_py.core.errors import ConfigError
from firmware_py.runtime.config import load_config, parse_config


def test_empty_document_is_all_defaults() -> None:
    cfg = parse_config({})
    assert cfg.controller.kind is ControllerKind.SMC_QFT
    assert cfg.controller.reference == IsolationReference()
    assert cfg.loop.mode == "realtime"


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
