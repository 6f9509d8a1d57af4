"""Deployment files: the units pass `systemd-analyze verify` without a single warning, the
networkd files say what docs/SAFETY.md says, and the shipped config parses to the defaults."""

from __future__ import annotations

import configparser
import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from firmware_py.core.safety import SafetyParams
from firmware_py.runtime.config import FirmwareConfig, LoopConfig, load_config

ROOT = Path(__file__).resolve().parents[1]
UNITS = ROOT / "systemd"
TOML = ROOT / "firmware_py" / "data" / "seat-controller.toml"
SERVICES = ("seat-controller.service", "seat-plant.service", "seat-log.service")
SYSTEM_UNITS = Path("/usr/lib/systemd/system")


def _ini(path: Path) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]  # keys are case-sensitive
    cp.read(path)
    return cp


@pytest.mark.skipif(shutil.which("systemd-analyze") is None or not SYSTEM_UNITS.is_dir(),
                    reason="systemd-analyze (and /usr/lib/systemd/system) not available")
def test_units_verify_clean(tmp_path: Path) -> None:
    """Verify in a scratch root: the binaries the units name (/usr/local/bin/...) exist there
    as stubs, and the system's own units are copied so that dependencies resolve."""
    for name in ("seat-controller", "seat-plant", "seat-log"):
        stub = tmp_path / "usr/local/bin" / name
        stub.parent.mkdir(parents=True, exist_ok=True)
        stub.write_text("#!/bin/sh\n")
        stub.chmod(0o755)
    shutil.copytree(SYSTEM_UNITS, tmp_path / "usr/lib/systemd/system", symlinks=True)
    dest = tmp_path / "etc/systemd/system"
    dest.mkdir(parents=True)
    for unit in SERVICES:
        shutil.copy(UNITS / unit, dest / unit)
    proc = subprocess.run(["systemd-analyze", "verify", f"--root={tmp_path}",
                           *(f"/etc/systemd/system/{u}" for u in SERVICES)],
                          capture_output=True, text=True, timeout=60)
    # verify exits 0 even on unknown keys or bad values: any output at all is a finding
    assert proc.returncode == 0 and proc.stdout + proc.stderr == "", proc.stdout + proc.stderr


def test_controller_unit_is_a_watched_realtime_notify_service() -> None:
    s = _ini(UNITS / "seat-controller.service")["Service"]
    assert s["Type"] == "notify" and s["Restart"] == "on-failure"
    assert re.fullmatch(r"\d+(ms|s)", s["WatchdogSec"])
    assert s["CPUSchedulingPolicy"] == "fifo" and 1 <= int(s["CPUSchedulingPriority"]) <= 99
    assert s["LimitMEMLOCK"] == "infinity" and s["CPUAffinity"].strip()
    assert "--config /etc/seat-controller/seat-controller.toml" in s["ExecStart"]
    assert s["ExecStart"].startswith("/usr/local/bin/seat-controller ")


def test_netdev_and_network_files() -> None:
    netdev = _ini(UNITS / "80-vcan0.netdev")
    assert netdev["NetDev"]["Kind"] == "vcan" and netdev["NetDev"]["Name"] == "vcan0"
    assert _ini(UNITS / "80-vcan0.network")["Match"]["Name"] == "vcan0"
    can0 = _ini(UNITS / "80-can0.network")
    assert can0["Match"]["Name"] == "can0"
    assert can0["CAN"]["BitRate"] in ("1M", "1000000", "1000K")


def test_shipped_config_parses_to_the_defaults() -> None:
    cfg = load_config(TOML)
    default = FirmwareConfig()
    assert cfg.controller == default.controller
    assert cfg.safety == default.safety
    assert cfg.loop == default.loop
    assert cfg.log_dir == "/var/log/seat-log"


@pytest.mark.parametrize("cls", [SafetyParams, LoopConfig])
def test_shipped_config_documents_every_field(cls: type) -> None:
    text = TOML.read_text()
    for f in dataclasses.fields(cls):
        assert re.search(rf"^#? ?{f.name} = ", text, re.MULTILINE), f.name
