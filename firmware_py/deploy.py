"""seat-install: put the units, the config, the accounts and the docs onto a machine.

    seat-install                      # as root, on the ECU: install, enable nothing
    seat-install --enable             # ... and enable seat-controller and seat-log for boot
    seat-install --bench              # a HIL bench: also seat-plant.service and vcan0
    seat-install --root DIR --bindir /usr/local/bin   # into a staging tree (an image, a test)
    seat-install --dry-run            # say what would change, change nothing

What it installs (docs/DEPLOYMENT.md has the why of each):

* the units into /usr/local/lib/systemd/system/ (the place for software the administrator
  installs; /etc/systemd/system stays for overrides), rendered for this machine: ExecStart from
  --bindir (where pip put the console scripts), and BindsTo/After the CAN device of the
  config's `bus` (socketcan:can0 -> sys-subsystem-net-devices-can0.device);
* the networkd files into /usr/local/lib/systemd/network/ (can0; vcan0 with --bench);
* the accounts: a sysusers.d file, then `systemd-sysusers` creates them;
* /usr/local/lib/sysctl.d/60-seat.conf (the CAN sockets' receive buffer ceiling);
* /etc/seat-controller/seat-controller.toml, never over an existing one: an existing file
  that differs from the shipped one is kept, and the shipped one is put beside it as
  seat-controller.toml.dist;
* the log directory: systemd cannot read TOML, so seat-install reads `log_dir` from the
  config. The default, /var/log/seat-log, is the logger unit's own LogsDirectory= and needs
  nothing more. Any other directory is created for the seat-log account and made writable by
  a drop-in, /etc/systemd/system/seat-log.service.d/50-log-dir.conf (ReadWritePaths= and
  RequiresMountsFor=); a later run with the default log_dir removes that drop-in again. After
  changing log_dir, run seat-install again;
* the docs into /usr/local/share/doc/active-truck-seat/ (the units' Documentation=).

It checks everything before it writes anything: the config must load, run on SocketCAN and
feed the watchdog; the console scripts must exist under --bindir and be reachable inside the
units' sandbox (not under /home, /root or /tmp); log_dir must be a directory the sandbox can
give to the logger; no older copy of a unit in /etc/systemd/system may shadow the new one.
It is idempotent: a second run reports every file unchanged and changes nothing. It enables
units only with --enable, and reloads systemd only when it changed files on the running
system.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.resources
import logging
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from firmware_py.core.errors import ConfigError, UnavailableError, UsageError
from firmware_py.runtime.command import CommandParser, add_common_options, run_command

log = logging.getLogger("seat.install")

PROG = "seat-install"
CONFIG = PurePosixPath("/etc/seat-controller/seat-controller.toml")
UNIT_DIR = PurePosixPath("/usr/local/lib/systemd/system")
NETWORK_DIR = PurePosixPath("/usr/local/lib/systemd/network")
SYSUSERS_DIR = PurePosixPath("/usr/local/lib/sysusers.d")
SYSCTL_DIR = PurePosixPath("/usr/local/lib/sysctl.d")
DOC_DIR = PurePosixPath("/usr/local/share/doc/active-truck-seat")
LOG_DROPIN = PurePosixPath("/etc/systemd/system/seat-log.service.d/50-log-dir.conf")
DEFAULT_LOG_DIR = PurePosixPath("/var/log/seat-log")  # seat-log.service: LogsDirectory=seat-log
LOG_ACCOUNT = "seat-log"
SHIPPED_BINDIR = "/usr/local/bin/"  # as the files in systemd/ are written
SHIPPED_DEVICE = "sys-subsystem-net-devices-can0.device"
MARK = "# Written by seat-install"  # first line of every file seat-install writes itself

# Hidden or private inside the units' sandbox: ProtectHome=yes makes the first three
# inaccessible, PrivateTmp=yes gives the service its own empty /tmp and /var/tmp.
SANDBOX_HIDDEN = ("/home", "/root", "/run/user", "/tmp", "/var/tmp")
# Never a log directory: kernel and runtime file systems, the OS itself.
NOT_A_LOG_DIR = ("/proc", "/sys", "/dev", "/run", "/etc", "/usr", "/boot", "/efi", "/bin",
                 "/sbin", "/lib", "/lib32", "/lib64", "/libx32")

TRUCK_UNITS = ("seat-controller.service", "seat-log.service")
BENCH_UNITS = ("seat-plant.service",)
SCRIPTS = {"seat-controller.service": "seat-controller", "seat-log.service": "seat-log",
           "seat-plant.service": "seat-plant"}
TRUCK_NETWORK = ("80-can0.network",)
BENCH_NETWORK = ("80-vcan0.netdev", "80-vcan0.network")
SYSUSERS = {"sysusers-seat.conf": "seat.conf", "sysusers-seat-plant.conf": "seat-plant.conf"}
SYSCTL = {"sysctl-seat.conf": "60-seat.conf"}


# --- where the shipped files are -----------------------------------------------------------
@dataclass(frozen=True)
class Sources:
    """The shipped files: `systemd` holds the units and their companions; `docs` maps a
    path under DOC_DIR to its source file."""

    systemd: Path
    docs: dict[str, Path]
    origin: str


def _tree(base: Path) -> dict[str, Path]:
    return {p.relative_to(base).as_posix(): p for p in sorted(base.rglob("*"))
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(base).parts)}


def find_sources() -> Sources:
    """The files of this installation: a source checkout (an editable install) has them in
    systemd/ and docs/ beside the package; a wheel installs them as data files under
    <prefix>/share (pyproject.toml, [tool.setuptools.data-files]), where <prefix> is the one
    the package went into: the venv, /usr/local (Debian's /usr/local/lib/python3.X/dist-packages),
    ~/.local, or a --prefix.

    Raises:
        UnavailableError: neither holds the units.
    """
    package = Path(__file__).resolve().parent
    checkout = package.parent
    if (checkout / "systemd" / "seat-controller.service").is_file():
        docs = {name: checkout / name for name in ("README.md", "LICENSE")
                if (checkout / name).is_file()}
        docs.update({f"docs/{k}": v for k, v in _tree(checkout / "docs").items()})
        return Sources(checkout / "systemd", docs, f"the source checkout {checkout}")
    # <prefix>/lib/python3.X/site-packages/firmware_py: the prefix is three levels up
    for prefix in package.parents[:4]:
        share = prefix / "share"
        if (share / "active-truck-seat" / "systemd" / "seat-controller.service").is_file():
            return Sources(share / "active-truck-seat" / "systemd",
                           _tree(share / "doc" / "active-truck-seat"), f"the installation {share}")
    raise UnavailableError(f"the shipped units are neither in {checkout / 'systemd'} nor in a "
                           f"share/active-truck-seat above {package}: reinstall the package")


# --- checks --------------------------------------------------------------------------------
def _under(path: PurePosixPath, prefixes: tuple[str, ...]) -> str | None:
    for prefix in prefixes:
        if path == PurePosixPath(prefix) or PurePosixPath(prefix) in path.parents:
            return prefix
    return None


def check_log_dir(value: object) -> PurePosixPath:
    """The config's `log_dir` as a directory the logger's sandbox can be given.

    Raises:
        ConfigError: not a string, not absolute and normal, a system or sandbox-hidden place,
            or a character a unit file cannot carry plainly (names `log_dir`).
    """
    where = f"log_dir (in {CONFIG})"
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where}: must be a directory path (a string), got {value!r}")
    if not value.startswith("/") or os.path.normpath(value) != value.rstrip("/"):
        raise ConfigError(f"{where}: must be an absolute path without '.' or '..' parts, "
                          f"got {value!r}")
    if re.search(r"[\s\"'\\;]|[\x00-\x1f\x7f]", value):
        raise ConfigError(f"{where}: no spaces, quotes, backslashes or semicolons (the path "
                          f"goes into a unit file), got {value!r}")
    path = PurePosixPath(os.path.normpath(value))
    hidden = _under(path, SANDBOX_HIDDEN)
    if hidden is not None:
        raise ConfigError(f"{where}: {path} is under {hidden}, which the logger's sandbox hides "
                          "(ProtectHome=yes, PrivateTmp=yes); use e.g. /var/log/seat-log or "
                          "a directory on a data partition such as /data/seat-log")
    system = _under(path, NOT_A_LOG_DIR)
    depth = len(path.parts) - 1
    if system is not None or depth < 2 or (path.parts[1] == "var" and depth < 3):
        raise ConfigError(f"{where}: {path} is a system directory; give the logger a directory "
                          "of its own (seat-install hands it to the seat-log account), e.g. "
                          "/var/log/seat-log or /data/seat-log")
    return path


def check_config(cfg: Any, *, is_bench: bool) -> str:
    """What the units need of the config; returns the CAN interface of its bus.

    Raises:
        ConfigError: the bus is not SocketCAN, the watchdog is off, or the mode is lockstep
            on a truck (each names its field).
    """
    interface, _, channel = cfg.bus.partition(":")
    if interface.strip().lower() != "socketcan" or not re.fullmatch(r"[A-Za-z0-9_.-]{1,15}",
                                                                    channel):
        raise ConfigError(f"bus (in {CONFIG}): the units run on SocketCAN, socketcan:IFACE "
                          f"(socketcan:can0 on the truck), got {cfg.bus!r}; udp_multicast "
                          "benches run through seat-hil, not the units")
    if not cfg.loop.watchdog:
        raise ConfigError(f"[loop] watchdog (in {CONFIG}): must be true under systemd: the unit "
                          "is Type=notify with WatchdogSec=1s, and the loop sends READY=1 and "
                          "WATCHDOG=1 only with it; with false the unit would time out starting")
    if cfg.loop.mode != "realtime" and not is_bench:
        raise ConfigError(f"[loop] mode (in {CONFIG}): must be \"realtime\" on a truck, got "
                          f"{cfg.loop.mode!r} (lockstep waits for a plant; use --bench)")
    for name in ("priority", "cpu"):
        if getattr(cfg.loop, name) is not None:
            log.warning("[loop] %s is set in %s, but the unit sets the loop's scheduling "
                        "(CPUSchedulingPriority=, CPUAffinity=) and its system-call filter "
                        "refuses the loop changing it: the loop will report it not applied",
                        name, CONFIG)
    return channel


def device_unit(interface: str) -> str:
    """The systemd device unit of a network interface, as `systemd-escape --path` spells it:
    sys-subsystem-net-devices-can0.device."""
    path = f"sys/subsystem/net/devices/{interface}"
    escaped = "".join(c if (c.isalnum() and c.isascii()) or c in ":_." else
                      "-" if c == "/" else f"\\x{ord(c):02x}" for c in path)
    return escaped + ".device"


def check_bindir(root: Path, bindir: PurePosixPath, scripts: list[str]) -> None:
    """The console scripts exist under `bindir` (inside `root`) and run, with their
    interpreter, from a place the sandbox does not hide.

    Raises:
        UsageError: (names --bindir).
    """
    if not bindir.is_absolute():
        raise UsageError(f"--bindir {bindir}: must be an absolute path on the target")
    hidden = _under(bindir, SANDBOX_HIDDEN)
    if hidden is not None:
        raise UsageError(f"--bindir {bindir}: under {hidden}, which ProtectHome=/PrivateTmp= "
                         "hide from the units; install the package outside it (a venv in "
                         "/opt/active-truck-seat, or pip into /usr/local)")
    for script in scripts:
        path = _inside(root, bindir / script)
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise UsageError(f"--bindir {bindir}: no executable {script} there ({path}); give "
                             "the directory where pip installed the console scripts")
        with contextlib.suppress(OSError):
            first = path.read_bytes()[:256].split(b"\n", 1)[0]
            if first.startswith(b"#!") and len(first) > 2:
                interpreter = first[2:].split()[0].decode(errors="replace")
                real = os.path.realpath(interpreter) if str(root) == "/" else interpreter
                where = _under(PurePosixPath(real), SANDBOX_HIDDEN)
                if where is not None:
                    raise UsageError(f"--bindir {bindir}: {script} runs {real}, under {where}, "
                                     "which the units' sandbox hides (ProtectHome=yes): use a "
                                     "Python outside /home, /root and /tmp")
    if str(root) == "/":
        package = PurePosixPath(Path(__file__).resolve())
        where = _under(package, SANDBOX_HIDDEN)
        if where is not None:
            raise UsageError(f"the package itself is at {package.parent}, under {where}, which "
                             "the units' sandbox hides (ProtectHome=yes): install it "
                             "(pip install .) into a place such as /opt or /usr/local")


def check_overrides(root: Path, units: list[str]) -> None:
    """An older copy of a unit in /etc/systemd/system (the old README put them there) takes
    precedence over /usr/local/lib/systemd/system: the hardened unit would never run.

    Raises:
        UsageError: such a file exists (names it).
    """
    for unit in units:
        path = _inside(root, PurePosixPath("/etc/systemd/system") / unit)
        if path.is_symlink():
            if os.readlink(path) == "/dev/null":
                log.warning("%s is masked (/etc/systemd/system/%s -> /dev/null): it will not "
                            "start until `systemctl unmask %s`", unit, unit, unit)
        elif path.exists():
            raise UsageError(f"/etc/systemd/system/{unit} overrides the unit seat-install puts "
                             f"in {UNIT_DIR} (an older install by hand?): move it away, then run "
                             "seat-install again")


def _inside(root: Path, path: PurePosixPath) -> Path:
    return root / str(path).lstrip("/")


# --- what to write ---------------------------------------------------------------------------
def render_unit(text: str, bindir: PurePosixPath, interface: str | None) -> str:
    """A shipped unit as it must be on this machine: its ExecStart from `bindir`, and, for the
    truck's units, BindsTo/After/WantedBy the device of `interface`."""
    out = text.replace("ExecStart=" + SHIPPED_BINDIR, f"ExecStart={bindir}/")
    if interface is not None:
        out = out.replace(SHIPPED_DEVICE, device_unit(interface))
    head = (f"{MARK} (active-truck-seat {_version()}) from the shipped unit: ExecStart "
            f"from {bindir}" + (f", CAN device {interface}" if interface else "") + ".\n")
    return head + out


def log_dir_dropin(log_dir: PurePosixPath) -> str:
    unit_path = str(log_dir).replace("%", "%%")  # unit files expand % specifiers
    return (f"{MARK} from log_dir in {CONFIG}. The logger may write there\n"
            "# (ProtectSystem=strict makes the rest read-only). Run seat-install again after\n"
            "# changing log_dir: systemd cannot read the TOML itself.\n"
            f"[Unit]\nRequiresMountsFor={unit_path}\n\n[Service]\nReadWritePaths={unit_path}\n")


def _version() -> str:
    from firmware_py import __version__

    return __version__


# past tense -> what --dry-run says instead
_WOULD = {"installed": "would install", "updated": "would update", "created": "would create",
          "removed": "would remove", "enabled": "would enable", "ran": "would run"}


@dataclass
class Report:
    """What a run did (or would do, with --dry-run): one line per file or step."""

    is_dry_run: bool
    changed: int = 0
    unchanged: int = 0
    changed_live: bool = False  # a unit file changed on the running system: daemon-reload

    def change(self, verb: str, what: object, note: str = "") -> None:
        self.changed += 1
        self._line(_WOULD[verb] if self.is_dry_run else verb, what, note)

    def same(self, verb: str, what: object, note: str = "") -> None:
        self.unchanged += 1
        self._line(verb, what, note)

    @staticmethod
    def _line(verb: str, what: object, note: str) -> None:
        log.info("%-13s %s%s", verb, what, f" ({note})" if note else "")


def _write_file(path: Path, data: bytes, mode: int) -> None:
    """Whole or not at all: a temporary file beside it with its final mode, then a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), mode)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class Installer:
    def __init__(self, root: Path, report: Report) -> None:
        self.root = root
        self.report = report
        self.is_live = str(root) == "/"

    def path(self, target: PurePosixPath) -> Path:
        return _inside(self.root, target)

    def _put(self, target: PurePosixPath, data: bytes, mode: int) -> str | None:
        """Write `data` as `target` unless it is there already, byte for byte and with its
        mode; returns what was done ("installed", "updated") or None."""
        dest = self.path(target)
        if dest.is_file() and dest.read_bytes() == data \
                and (dest.stat().st_mode & 0o7777) == mode:
            return None
        verb = "updated" if dest.exists() else "installed"
        if not self.report.is_dry_run:
            _write_file(dest, data, mode)
        return verb

    def file(self, target: PurePosixPath, data: bytes, mode: int = 0o644,
             *, is_unit: bool = False) -> None:
        """Install one file, one line of report."""
        verb = self._put(target, data, mode)
        if verb is None:
            self.report.same("unchanged", target)
            return
        self.report.change(verb, target)
        if is_unit and self.is_live:
            self.report.changed_live = True

    def tree(self, target: PurePosixPath, files: dict[str, Path]) -> None:
        """Install many files under `target` (the docs), one line of report."""
        done = [v for v in (self._put(target / rel, src.read_bytes(), 0o644)
                            for rel, src in files.items()) if v is not None]
        if not done:
            self.report.same("unchanged", f"{target}/ ({len(files)} files)")
        else:
            verb = "updated" if "updated" in done else "installed"
            self.report.change(verb, f"{target}/", f"{len(done)} of {len(files)} files")

    def config(self, shipped: bytes) -> None:
        """The shipped config, never over an existing one (a differing one gets a .dist)."""
        dest = self.path(CONFIG)
        if not dest.exists():
            self.file(CONFIG, shipped)
            return
        if dest.read_bytes() == shipped:
            self.report.same("unchanged", CONFIG)
            return
        self.report.same("kept", CONFIG, "yours differs from the shipped one")
        self.file(PurePosixPath(f"{CONFIG}.dist"), shipped)

    def remove_dropin(self, target: PurePosixPath) -> None:
        dest = self.path(target)
        if not dest.exists():
            return
        if not dest.read_text(errors="replace").startswith(MARK):
            log.warning("left %s alone: seat-install did not write it", target)
            return
        if not self.report.is_dry_run:
            dest.unlink()
            with contextlib.suppress(OSError):
                dest.parent.rmdir()  # only if empty
        self.report.change("removed", target, "log_dir is the default again")
        if self.is_live:
            self.report.changed_live = True

    def run(self, argv: list[str], what: str) -> str:
        if self.report.is_dry_run:
            self.report.change("ran", " ".join(argv))
            return ""
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        except OSError as err:
            raise UnavailableError(f"{what}: cannot run {argv[0]}: {err}") from err
        if proc.returncode != 0:
            raise UnavailableError(f"{what}: {' '.join(argv)} failed (exit {proc.returncode}): "
                                   f"{(proc.stderr or proc.stdout).strip()}")
        return proc.stdout + proc.stderr

    def accounts(self, target: PurePosixPath, names: list[str]) -> None:
        missing = [n for n in names if self.account(n) is None]
        if not missing:
            self.report.same("exists", f"accounts {', '.join(names)}")
            return
        self.run(["systemd-sysusers", f"--root={self.root}", str(self.path(target))],
                 "creating the accounts")
        if not self.report.is_dry_run:
            still = [n for n in missing if self.account(n) is None]
            if still:
                raise UnavailableError(f"systemd-sysusers did not create {', '.join(still)} "
                                       f"from {target}")
        self.report.change("created", f"accounts {', '.join(missing)}", "systemd-sysusers")

    def account(self, name: str) -> tuple[int, int] | None:
        """(uid, gid) of `name` in the root's /etc/passwd."""
        with contextlib.suppress(OSError):
            for line in self.path(PurePosixPath("/etc/passwd")).read_text().splitlines():
                fields = line.split(":")
                if len(fields) >= 4 and fields[0] == name:
                    return int(fields[2]), int(fields[3])
        return None

    def log_directory(self, log_dir: PurePosixPath) -> None:
        """Create `log_dir` for the seat-log account (mode 0750), or check the one there."""
        dest = self.path(log_dir)
        ids = self.account(LOG_ACCOUNT)
        if dest.is_dir():
            st = dest.stat()
            if ids is not None and st.st_uid != ids[0]:
                log.warning("%s exists and belongs to uid %d, not %s: the logger must be able "
                            "to write there (chown %s:%s %s)", log_dir, st.st_uid, LOG_ACCOUNT,
                            LOG_ACCOUNT, LOG_ACCOUNT, log_dir)
            self.report.same("exists", log_dir)
            return
        if not self.report.is_dry_run:
            dest.mkdir(parents=True, mode=0o750)
            os.chmod(dest, 0o750)
            if ids is not None and os.geteuid() == 0:
                os.chown(dest, *ids)
            elif ids is not None:
                log.warning("not root: %s left owned by you; chown %s:%s it", log_dir,
                            LOG_ACCOUNT, LOG_ACCOUNT)
        self.report.change("created", log_dir, f"for {LOG_ACCOUNT}, mode 0750")

    def enable(self, units: list[str]) -> None:
        for unit in units:
            state = subprocess.run(["systemctl", f"--root={self.root}", "is-enabled", unit],
                                   capture_output=True, text=True, timeout=60)
            if state.stdout.strip() == "enabled":
                self.report.same("enabled", unit, "already")
                continue
            if not self.report.is_dry_run:
                self.run(["systemctl", f"--root={self.root}", "enable", unit],
                         f"enabling {unit}")
            self.report.change("enabled", unit)


def _units(is_bench: bool) -> list[str]:
    return list(TRUCK_UNITS) + (list(BENCH_UNITS) if is_bench else [])


def _need_tools(tools: list[str]) -> None:
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        raise UnavailableError(f"{', '.join(missing)} not found: seat-install installs systemd "
                               "units and needs systemd's own tools (Debian: apt install systemd)")


def install(args: argparse.Namespace) -> int:
    from firmware_py.runtime.config import load_config

    root = Path(args.root)
    if not root.is_dir():
        raise UsageError(f"--root {root}: not a directory")
    root = root.resolve()
    is_live = str(root) == "/"
    if is_live and os.geteuid() != 0 and not args.dry_run:
        raise UsageError("installing onto this machine (--root /) needs root; or give --root "
                         "DIR for a staging tree, or --dry-run")
    bindir = PurePosixPath(args.bindir)
    units = _units(args.bench)
    sources = find_sources()

    # --- every check before the first write ------------------------------------------------
    check_bindir(root, bindir, [SCRIPTS[u] for u in units])
    check_overrides(root, units)
    shipped_config = importlib.resources.files("firmware_py.data").joinpath(
        "seat-controller.toml").read_bytes()
    existing = _inside(root, CONFIG)
    config_path = existing if existing.is_file() else None
    if config_path is None:
        with tempfile.NamedTemporaryFile(suffix=".toml") as tmp:
            tmp.write(shipped_config)
            tmp.flush()
            cfg = load_config(tmp.name)
    else:
        cfg = load_config(config_path)
    interface = check_config(cfg, is_bench=args.bench)
    log_dir = check_log_dir(cfg.log_dir) if cfg.log_dir is not None else None
    if log_dir is not None and _inside(root, log_dir).exists() and \
            not _inside(root, log_dir).is_dir():
        raise ConfigError(f"log_dir (in {CONFIG}): {log_dir} exists and is not a directory")
    _need_tools(["systemd-sysusers"] + (["systemctl"] if args.enable else []))
    unit_text = {}
    for name in units + (list(TRUCK_NETWORK) + (list(BENCH_NETWORK) if args.bench else [])):
        src = sources.systemd / name
        if not src.is_file():
            raise UnavailableError(f"{src}: missing from {sources.origin}: reinstall the package")
        unit_text[name] = src.read_text()
    log.info("installing into %s from %s (bindir %s, CAN device %s)%s", root, sources.origin,
             bindir, interface, " [dry run: nothing is changed]" if args.dry_run else "")

    # --- the writes ---------------------------------------------------------------------
    report = Report(args.dry_run)
    inst = Installer(root, report)
    inst.config(shipped_config)
    for unit in units:
        rendered = render_unit(unit_text[unit], bindir, interface if unit in TRUCK_UNITS else None)
        inst.file(UNIT_DIR / unit, rendered.encode(), is_unit=True)
    for name in TRUCK_NETWORK + (BENCH_NETWORK if args.bench else ()):
        inst.file(NETWORK_DIR / name, unit_text[name].encode())
    if interface != "can0" and not (args.bench and interface == "vcan0"):
        log.warning("the config's bus is on %s: 80-can0.network configures can0 only; give %s "
                    "its own .network (bit rate) in /etc/systemd/network/", interface, interface)
    sysusers = [("sysusers-seat.conf", ["seat-controller", "seat-log"])]
    if args.bench:
        sysusers.append(("sysusers-seat-plant.conf", ["seat-plant"]))
    for src_name, accounts in sysusers:
        target = SYSUSERS_DIR / SYSUSERS[src_name]
        inst.file(target, (sources.systemd / src_name).read_bytes())
        inst.accounts(target, accounts)
    for src_name, dest_name in SYSCTL.items():
        inst.file(SYSCTL_DIR / dest_name, (sources.systemd / src_name).read_bytes())
    inst.tree(DOC_DIR, sources.docs)
    if log_dir is None:
        log.warning("log_dir is not set in %s: seat-log.service is installed but will not "
                    "start (field logging off)", CONFIG)
    elif log_dir == DEFAULT_LOG_DIR:
        inst.remove_dropin(LOG_DROPIN)
    else:
        inst.log_directory(log_dir)
        inst.file(LOG_DROPIN, log_dir_dropin(log_dir).encode(), is_unit=True)
    if args.enable:
        inst.enable([u for u in units if not (u == "seat-log.service" and log_dir is None)])
    if report.changed_live and (Path("/run/systemd/system").is_dir() or args.dry_run):
        inst.run(["systemctl", "daemon-reload"], "reloading systemd")

    log.info("%s: %d %s, %d unchanged", "dry run" if args.dry_run else "done", report.changed,
             "to change" if args.dry_run else "changed", report.unchanged)
    if not args.enable and not args.dry_run:
        log.info("nothing enabled; to run at boot: systemctl enable --now %s", " ".join(units))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog=PROG, description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", default="/", help="install into this tree (default /, the "
                   "running machine)")
    p.add_argument("--bindir", default=sysconfig.get_path("scripts"),
                   help="where the console scripts are on the target, for the units' "
                   "ExecStart (default: this Python's, %(default)s)")
    p.add_argument("--bench", action="store_true", help="a HIL bench: also seat-plant.service, "
                   "its account and the vcan0 netdev/network")
    p.add_argument("--enable", action="store_true", help="enable the units for boot "
                   "(systemctl enable); nothing is enabled without it")
    p.add_argument("--dry-run", action="store_true", help="say what would change; change "
                   "nothing")
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    try:
        return install(args)
    except OSError as err:  # a write that the checks could not foresee (disk full, EROFS)
        raise UnavailableError(f"{err.filename or ''}: {err.strerror or err}") from err


def main(argv: list[str] | None = None) -> int:
    return run_command(PROG, build_parser, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
