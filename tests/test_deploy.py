"""seat-install into scratch roots: what it installs, that a second run changes nothing, that it
never overwrites a config, that the logger's writable directory follows the config's log_dir,
and that every bad config or argument is refused in one line before anything is written."""

from __future__ import annotations

import hashlib
import logging
import os
import re
import shutil
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from firmware_py import deploy
from firmware_py.deploy import device_unit

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_CONFIG = ROOT / "firmware_py" / "data" / "seat-controller.toml"
BINDIR = "/usr/local/bin"
CONFIG = "etc/seat-controller/seat-controller.toml"
UNITS = "usr/local/lib/systemd/system"
DROPIN = "etc/systemd/system/seat-log.service.d/50-log-dir.conf"

pytestmark = pytest.mark.skipif(shutil.which("systemd-sysusers") is None,
                                reason="systemd-sysusers not available")


def stage(tmp_path: Path, config: str | None = None) -> Path:
    """A scratch root with the console scripts as stubs in /usr/local/bin (and a config)."""
    root = tmp_path / "root"
    for name in ("seat-controller", "seat-log", "seat-plant"):
        stub = root / BINDIR.lstrip("/") / name
        stub.parent.mkdir(parents=True, exist_ok=True)
        stub.write_text("#!/bin/sh\n")
        stub.chmod(0o755)
    if config is not None:
        (root / CONFIG).parent.mkdir(parents=True)
        (root / CONFIG).write_text(config)
    return root


@dataclass(frozen=True)
class Ran:
    returncode: int
    stderr: str


Install = Callable[..., Ran]  # (root, *args) -> Ran


@pytest.fixture
def install(capsys: pytest.CaptureFixture[str]) -> Iterator[Install]:
    """seat-install in this process (its one error path, its logging), output captured."""

    def run(root: Path, *args: str) -> Ran:
        capsys.readouterr()
        rc = deploy.main(["--root", str(root), "--bindir", BINDIR, *args])
        return Ran(rc, capsys.readouterr().err)

    root_logger = logging.getLogger()
    level = root_logger.level
    yield run
    # leave no handler on this test's captured stderr behind (run_command installs one)
    for handler in [h for h in root_logger.handlers if getattr(h, "_seat", False)]:
        root_logger.removeHandler(handler)
    root_logger.setLevel(level)


def snapshot(root: Path) -> dict[str, tuple[object, ...]]:
    """Every entry under `root`: type and mode, owner, content hash or link target, mtime."""
    out: dict[str, tuple[object, ...]] = {}
    for path in sorted(root.rglob("*")):
        st = path.lstat()
        if path.is_symlink():
            what: object = os.readlink(path)
        elif path.is_file():
            what = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            what = "dir"
        out[str(path.relative_to(root))] = (st.st_mode, st.st_uid, st.st_gid, what,
                                            st.st_mtime_ns)
    return out


def passwd(root: Path) -> dict[str, tuple[int, int]]:
    entries = {}
    for line in (root / "etc/passwd").read_text().splitlines():
        f = line.split(":")
        entries[f[0]] = (int(f[2]), int(f[3]))
    return entries


def config_with(**top: str) -> str:
    """The shipped config with top-level keys replaced (values are TOML)."""
    text = SHIPPED_CONFIG.read_text()
    for key, value in top.items():
        text, n = re.subn(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.MULTILINE)
        assert n == 1, key
    return text


def test_installs_everything_and_a_second_run_changes_nothing(
        tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    first = install(root)
    assert first.returncode == 0, first.stderr
    for rel in (CONFIG, f"{UNITS}/seat-controller.service", f"{UNITS}/seat-log.service",
                "usr/local/lib/systemd/network/80-can0.network",
                "usr/local/lib/sysusers.d/seat.conf", "usr/local/lib/sysctl.d/60-seat.conf",
                "usr/local/share/doc/active-truck-seat/docs/DEPLOYMENT.md",
                "usr/local/share/doc/active-truck-seat/docs/SAFETY.md",
                "usr/local/share/doc/active-truck-seat/LICENSE"):
        assert (root / rel).is_file(), rel
    assert not (root / f"{UNITS}/seat-plant.service").exists()  # a bench unit: --bench only
    assert (root / CONFIG).read_bytes() == SHIPPED_CONFIG.read_bytes()
    assert {"seat-controller", "seat-log"} <= set(passwd(root))
    unit = (root / f"{UNITS}/seat-controller.service").read_text()
    assert f"ExecStart={BINDIR}/seat-controller --config" in unit
    assert not (root / DROPIN).exists()  # the default log_dir is the unit's LogsDirectory
    assert not (root / "etc/systemd/system/multi-user.target.wants").exists()  # no --enable
    assert "nothing enabled" in first.stderr

    before = snapshot(root)
    second = install(root)
    assert second.returncode == 0, second.stderr
    assert snapshot(root) == before
    assert "done: 0 changed" in second.stderr
    lines = [ln for ln in second.stderr.splitlines() if ln.startswith("seat-install: ")]
    body = lines[1:-2]  # between "installing into ..." and the summary
    assert body and all(re.match(r"seat-install: (unchanged|exists) ", ln) for ln in body), body


def test_bench_adds_the_plant_its_account_and_vcan0(tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    proc = install(root, "--bench")
    assert proc.returncode == 0, proc.stderr
    for rel in (f"{UNITS}/seat-plant.service", "usr/local/lib/systemd/network/80-vcan0.netdev",
                "usr/local/lib/systemd/network/80-vcan0.network",
                "usr/local/lib/sysusers.d/seat-plant.conf"):
        assert (root / rel).is_file(), rel
    assert "seat-plant" in passwd(root)


def test_an_existing_config_is_never_overwritten(tmp_path: Path, install: Install) -> None:
    mine = config_with(bus='"socketcan:can0"') + "\n# tuned on truck 17\n"
    root = stage(tmp_path, mine)
    proc = install(root)
    assert proc.returncode == 0, proc.stderr
    assert (root / CONFIG).read_text() == mine
    assert (root / f"{CONFIG}.dist").read_bytes() == SHIPPED_CONFIG.read_bytes()
    assert re.search(r"kept +/etc/seat-controller/seat-controller.toml", proc.stderr)


def _effective(root: Path, unit: str) -> str:
    """The unit with its drop-ins, as systemd's own lookup finds them in `root`."""
    return subprocess.run(["systemd-analyze", "cat-config", f"--root={root}",
                           f"systemd/system/{unit}"], capture_output=True, text=True,
                          check=True, timeout=60).stdout


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_the_loggers_writable_directory_follows_log_dir(tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path, config_with(log_dir='"/data/seat-log"'))
    proc = install(root)
    assert proc.returncode == 0, proc.stderr
    unit = _effective(root, "seat-log.service")
    assert re.search(r"^ReadWritePaths=/data/seat-log$", unit, re.MULTILINE), unit
    assert re.search(r"^RequiresMountsFor=/data/seat-log$", unit, re.MULTILINE)
    log_dir = root / "data/seat-log"
    st = log_dir.stat()
    assert (st.st_uid, st.st_gid) == passwd(root)["seat-log"] and (st.st_mode & 0o777) == 0o750

    # back to the default: the drop-in goes, the unit's LogsDirectory is the place again
    (root / CONFIG).write_text(SHIPPED_CONFIG.read_text())
    proc = install(root)
    assert proc.returncode == 0, proc.stderr
    assert not (root / DROPIN).exists() and "removed" in proc.stderr
    assert "ReadWritePaths=/data/seat-log" not in _effective(root, "seat-log.service")
    assert log_dir.is_dir()  # the logs themselves are never removed


BAD_CONFIGS = [
    ("log_dir", {"log_dir": '"logs"'}, "absolute"),
    ("log_dir", {"log_dir": '"/home/fleet/logs"'}, "/home"),
    ("log_dir", {"log_dir": '"/tmp/seat-log"'}, "/tmp"),
    ("log_dir", {"log_dir": '"/var/log"'}, "system directory"),
    ("log_dir", {"log_dir": '"/etc/seat-log"'}, "system directory"),
    ("log_dir", {"log_dir": '"/data"'}, "system directory"),
    ("log_dir", {"log_dir": '"/data/my logs"'}, "no spaces"),
    ("log_dir", {"log_dir": '"/data/../var/x"'}, "'..'"),
    ("log_dir", {"log_dir": "5"}, "string"),
    ("bus", {"bus": '"udp_multicast:239.74.163.2"'}, "SocketCAN"),
    ("bus", {"bus": '"socketcan:"'}, "SocketCAN"),
]


@pytest.mark.parametrize(("field", "changes", "why"), BAD_CONFIGS,
                         ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(BAD_CONFIGS)])
def test_a_bad_config_is_refused_before_anything_is_written(
        field: str, changes: dict[str, str], why: str, tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path, config_with(**changes))
    _refused(install, root, field, why)


@pytest.mark.parametrize(("line", "field", "why"), [
    ("watchdog = false", "watchdog", "READY=1"),
    ('mode = "lockstep"', "mode", "realtime"),
])
def test_a_loop_that_cannot_run_under_systemd_is_refused(
        line: str, field: str, why: str, tmp_path: Path, install: Install) -> None:
    key = line.split(" = ")[0]
    text, n = re.subn(rf"^{key} = .*$", line, SHIPPED_CONFIG.read_text(), flags=re.MULTILINE)
    assert n == 1
    _refused(install, stage(tmp_path, text), field, why)


def _refused(install: Install, root: Path, field: str, why: str, *args: str) -> None:
    before = snapshot(root)
    proc = install(root, *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("seat-install: "), proc.stderr
    assert field in lines[0] and why in lines[0], lines[0]
    assert snapshot(root) == before  # nothing written


@pytest.mark.parametrize(("args", "field", "why"), [
    (["--bindir", "/opt/nowhere/bin"], "--bindir", "no executable seat-controller"),
    (["--bindir", "/home/fleet/venv/bin"], "--bindir", "/home"),
    (["--bindir", "bin"], "--bindir", "absolute"),
])
def test_a_bad_bindir_is_refused(
        args: list[str], field: str, why: str, tmp_path: Path, install: Install) -> None:
    _refused(install, stage(tmp_path), field, why, *args)


def test_a_missing_root_is_refused(tmp_path: Path, install: Install) -> None:
    proc = install(tmp_path / "nowhere")
    assert proc.returncode == 2 and "--root" in proc.stderr and not (tmp_path / "nowhere").exists()


def test_dry_run_changes_nothing(tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    before = snapshot(root)
    proc = install(root, "--dry-run", "--enable")
    assert proc.returncode == 0, proc.stderr
    assert snapshot(root) == before
    assert "would install" in proc.stderr and "would enable" in proc.stderr


@pytest.mark.skipif(shutil.which("systemctl") is None, reason="needs systemctl")
def test_enable_links_the_units_for_boot_and_for_the_can_device(
        tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    proc = install(root, "--enable")
    assert proc.returncode == 0, proc.stderr
    wants = root / "etc/systemd/system"
    for target in ("multi-user.target.wants", "sys-subsystem-net-devices-can0.device.wants"):
        for unit in ("seat-controller.service", "seat-log.service"):
            link = wants / target / unit
            assert link.is_symlink() and os.readlink(link) == f"/{UNITS}/{unit}", link
    again = install(root, "--enable")
    assert again.returncode == 0 and "done: 0 changed" in again.stderr, again.stderr


def test_the_units_bind_to_the_configs_can_interface(tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path, config_with(bus='"socketcan:can1"'))
    proc = install(root)
    assert proc.returncode == 0, proc.stderr
    for unit in ("seat-controller.service", "seat-log.service"):
        text = (root / UNITS / unit).read_text()
        assert "BindsTo=sys-subsystem-net-devices-can1.device" in text
        assert "can0" not in text.replace("80-can0", ""), unit
    assert "80-can0.network configures can0 only" in proc.stderr


@pytest.mark.skipif(shutil.which("systemd-escape") is None, reason="needs systemd-escape")
@pytest.mark.parametrize("interface", ["can0", "vcan0", "can-1", "seat_can.2"])
def test_device_unit_names_as_systemd_spells_them(interface: str) -> None:
    expected = subprocess.run(["systemd-escape", "--path", "--suffix=device",
                               f"/sys/subsystem/net/devices/{interface}"],
                              capture_output=True, text=True, check=True).stdout.strip()
    assert device_unit(interface) == expected


def test_an_older_unit_in_etc_that_would_shadow_the_new_one_is_refused(
        tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    old = root / "etc/systemd/system/seat-controller.service"
    old.parent.mkdir(parents=True)
    old.write_text("[Service]\nExecStart=/usr/local/bin/seat-controller\n")
    _refused(install, root, "/etc/systemd/system/seat-controller.service", "overrides")


def test_a_masked_unit_is_reported_not_refused(tmp_path: Path, install: Install) -> None:
    root = stage(tmp_path)
    mask = root / "etc/systemd/system/seat-log.service"
    mask.parent.mkdir(parents=True)
    mask.symlink_to("/dev/null")
    proc = install(root)
    assert proc.returncode == 0, proc.stderr
    assert "seat-log.service is masked" in proc.stderr and mask.is_symlink()
