"""Deployment files: the units as seat-install puts them onto a machine pass `systemd-analyze
verify` without a single warning and `systemd-analyze security --offline` within the issue's
figure; they run as their own accounts without capabilities, bound to their CAN device; the
networkd files say what docs/SAFETY.md says, and the shipped config parses to the defaults."""

from __future__ import annotations

import configparser
import dataclasses
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_py.core.safety import SafetyParams
from firmware_py.link.canlink import RX_BUFFER_BYTES
from firmware_py.runtime.config import FirmwareConfig, LoopConfig, load_config

ROOT = Path(__file__).resolve().parents[1]
UNITS = ROOT / "systemd"
TOML = ROOT / "firmware_py" / "data" / "seat-controller.toml"
SERVICES = ("seat-controller.service", "seat-plant.service", "seat-log.service")
REALTIME = ("seat-controller.service", "seat-plant.service")
SYSTEM_UNITS = Path("/usr/lib/systemd/system")
INSTALLED = "/usr/local/lib/systemd/system"
# systemd-analyze security --offline: the bound for the controller (docs/DEPLOYMENT.md
# has the figures); the plant and the logger are held to the same
EXPOSURE_LIMIT = 4.0

needs_analyze = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None or shutil.which("systemd-sysusers") is None
    or not SYSTEM_UNITS.is_dir(),
    reason="systemd-analyze, systemd-sysusers and /usr/lib/systemd/system needed")


def _ini(path: Path) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]  # keys are case-sensitive
    cp.read(path)
    return cp


def _values(path: Path, section: str, key: str) -> list[str]:
    """Every value of a key that a unit may repeat (configparser keeps only the last)."""
    out, current = [], None
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if line.startswith("["):
            current = line.strip("[]")
        elif current == section and line.startswith(f"{key}="):
            out.extend(line.partition("=")[2].split())
    return out


@pytest.fixture(scope="module")
def installed_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A scratch root as seat-install --bench leaves it, with a non-default log_dir (so the
    logger's drop-in is verified too), stub console scripts, and the system's own units so
    that dependencies resolve."""
    root = tmp_path_factory.mktemp("root")
    for name in ("seat-controller", "seat-plant", "seat-log"):
        stub = root / "usr/local/bin" / name
        stub.parent.mkdir(parents=True, exist_ok=True)
        stub.write_text("#!/bin/sh\n")
        stub.chmod(0o755)
    config = root / "etc/seat-controller/seat-controller.toml"
    config.parent.mkdir(parents=True)
    config.write_text(TOML.read_text().replace('log_dir = "/var/log/seat-log"',
                                               'log_dir = "/data/seat-log"'))
    shutil.copytree(SYSTEM_UNITS, root / "usr/lib/systemd/system", symlinks=True)
    proc = subprocess.run([sys.executable, "-m", "firmware_py.deploy", "--root", str(root),
                           "--bindir", "/usr/local/bin", "--bench", "-q"],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert (root / "etc/systemd/system/seat-log.service.d/50-log-dir.conf").is_file()
    return root


@needs_analyze
def test_units_verify_clean(installed_root: Path) -> None:
    proc = subprocess.run(["systemd-analyze", "verify", f"--root={installed_root}",
                           *(f"{INSTALLED}/{u}" for u in SERVICES)],
                          capture_output=True, text=True, timeout=60)
    # verify exits 0 even on unknown keys or bad values: any output at all is a finding
    assert proc.returncode == 0 and proc.stdout + proc.stderr == "", proc.stdout + proc.stderr


@pytest.mark.parametrize("unit", SERVICES)
def test_documentation_links_point_at_installed_docs(installed_root: Path, unit: str) -> None:
    links = _values(installed_root / INSTALLED.lstrip("/") / unit, "Unit", "Documentation")
    assert links
    for link in links:
        assert link.startswith("file:///"), link
        assert (installed_root / link.removeprefix("file:///")).is_file(), link


def exposure(root: Path, unit: str) -> float:
    """`systemd-analyze security --offline=true` of the unit as installed in `root`."""
    out = subprocess.run(["systemd-analyze", "security", "--offline=true", f"--root={root}",
                          "--no-pager", unit], capture_output=True, text=True, timeout=60)
    match = re.search(rf"Overall exposure level for {re.escape(unit)}: (\d+\.\d)", out.stdout)
    assert match, out.stdout + out.stderr
    return float(match.group(1))


@needs_analyze
@pytest.mark.parametrize("unit", SERVICES)
def test_security_exposure(installed_root: Path, unit: str) -> None:
    assert exposure(installed_root, unit) <= EXPOSURE_LIMIT


@pytest.mark.parametrize("unit", SERVICES)
def test_units_run_as_their_own_account_without_capabilities(unit: str) -> None:
    s = _ini(UNITS / unit)["Service"]
    account = unit.removesuffix(".service")
    assert s["User"] == account and s["Group"] == account
    assert s["CapabilityBoundingSet"] == "" and s["AmbientCapabilities"] == ""
    assert s["NoNewPrivileges"] == "yes" and s["ProtectSystem"] == "strict"
    assert s["SystemCallErrorNumber"] == "EPERM"
    assert set(_values(UNITS / unit, "Service", "RestrictAddressFamilies")) <= {"AF_CAN",
                                                                                "AF_UNIX"}
    # real time must stay possible where it is used, and is refused where it is not
    is_rt = s.get("CPUSchedulingPolicy") == "fifo"
    assert is_rt == (unit in REALTIME)
    assert (s.get("RestrictRealtime", "no") == "yes") is not is_rt


def test_sysusers_creates_every_account_the_units_name() -> None:
    accounts = set()
    for conf in UNITS.glob("sysusers-*.conf"):
        for line in conf.read_text().splitlines():
            if line.startswith("u "):
                accounts.add(line.split()[1])
    assert accounts == {_ini(UNITS / u)["Service"]["User"] for u in SERVICES}


def test_sysctl_ceiling_is_the_links_receive_buffer() -> None:
    text = (UNITS / "sysctl-seat.conf").read_text()
    assert re.search(rf"^net\.core\.rmem_max = {RX_BUFFER_BYTES}$", text, re.MULTILINE)


@pytest.mark.parametrize(("unit", "device"), [
    ("seat-controller.service", "sys-subsystem-net-devices-can0.device"),
    ("seat-log.service", "sys-subsystem-net-devices-can0.device"),
    ("seat-plant.service", "sys-subsystem-net-devices-vcan0.device"),
])
def test_units_are_bound_to_their_can_device(unit: str, device: str) -> None:
    assert device in _values(UNITS / unit, "Unit", "BindsTo")
    assert device in _values(UNITS / unit, "Unit", "After")
    if unit != "seat-plant.service":  # started again when the interface comes back
        assert device in _values(UNITS / unit, "Install", "WantedBy")


def test_memory_deny_write_execute_only_where_no_jit_runs() -> None:
    """The controller and the logger forbid W+X memory, which numba needs: neither process
    may import it (the plant does, and its unit leaves the option off)."""
    for unit, expected in (("seat-controller.service", "yes"), ("seat-log.service", "yes"),
                           ("seat-plant.service", "no")):
        assert _ini(UNITS / unit)["Service"].get("MemoryDenyWriteExecute", "no") == expected
    code = ("import sys, firmware_py.runtime.cli, firmware_py.link.canlink, "
            "firmware_py.fieldlog.cli; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('numba', 'llvmlite')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout
    assert out.strip() == "[]"


def test_controller_unit_is_a_watched_realtime_notify_service() -> None:
    s = _ini(UNITS / "seat-controller.service")["Service"]
    assert s["Type"] == "notify" and s["Restart"] == "on-failure"
    assert s["NotifyAccess"] == "main"
    assert re.fullmatch(r"\d+(ms|s)", s["WatchdogSec"])
    assert s["CPUSchedulingPolicy"] == "fifo" and 1 <= int(s["CPUSchedulingPriority"]) <= 99
    assert s["LimitMEMLOCK"] == "infinity" and s["CPUAffinity"].strip()
    assert "--config /etc/seat-controller/seat-controller.toml" in s["ExecStart"]
    assert s["ExecStart"].startswith("/usr/local/bin/seat-controller ")


def test_logger_unit_runs_the_field_logger_on_the_config() -> None:
    s = _ini(UNITS / "seat-log.service")["Service"]
    assert s["ExecStart"] == ("/usr/local/bin/seat-log record "
                              "--config /etc/seat-controller/seat-controller.toml")
    assert s["LogsDirectory"] == "seat-log"  # the config's default log_dir is its place
    assert load_config(TOML).log_dir == "/var/log/seat-log"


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
