"""Run a command the way its systemd unit would confine it, without systemd as PID 1.

PID 1 on the development and CI machines is not systemd, so `systemd-run` cannot start the
units for real. This reproduces the parts of a unit's sandbox that decide whether the process
works at all, with the kernel's own mechanisms and systemd's own definitions:

* SystemCallFilter= with SystemCallErrorNumber=EPERM: the unit's allow list, expanded from
  the groups exactly as `systemd-analyze syscall-filter` lists them, and every other system
  call failed with EPERM by strace's fault injection (`-e inject=!ALLOWED:error=EPERM`);
* CapabilityBoundingSet= (empty) and NoNewPrivileges=yes: setpriv drops every capability from
  the bounding, inheritable and ambient sets and sets no_new_privs;
* MemoryDenyWriteExecute=yes: from the trace, systemd's own rule (no mmap with
  PROT_WRITE|PROT_EXEC, no mprotect to PROT_EXEC), and, on a kernel that has it (6.3+), the
  kernel's PR_SET_MDWE, which refuses W+X mappings as they happen;
* RestrictAddressFamilies=: from the trace, every socket() family used.

Not reproduced: the mount namespace (ProtectSystem=, PrivateTmp=, ...), the user switch, the
resource limits (LimitMEMLOCK=infinity, so mlockall is refused here) and the scheduling. The
process runs as uid 0 without any capability, which for the kernel's permission checks that
matter here (CAN_RAW sockets, mlockall, sched_setscheduler) is the same as an unprivileged
account.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

TOOLS = ("strace", "setpriv", "systemd-analyze")

# PR_SET_MDWE / PR_MDWE_REFUSE_EXEC_GAIN (Linux 6.3), then exec the command
_MDWE = ("import ctypes, os, sys\n"
         "libc = ctypes.CDLL(None, use_errno=True)\n"
         "if libc.prctl(65, 1, 0, 0, 0) != 0:\n"
         "    sys.exit(f'PR_SET_MDWE: errno {ctypes.get_errno()}')\n"
         "os.execvp(sys.argv[1], sys.argv[1:])\n")


@cache
def kernel_has_mdwe() -> bool:
    """PR_GET_MDWE answers (Linux 6.3+; Debian 12's 6.1 in scripts/vcan-vm has not got it)."""
    import ctypes

    return ctypes.CDLL(None, use_errno=True).prctl(66, 0, 0, 0, 0) >= 0


def missing_tools() -> list[str]:
    return [t for t in TOOLS if shutil.which(t) is None]


def unit_service(path: Path) -> dict[str, list[str]]:
    """The [Service] section of a unit, every value of a repeated key in order."""
    values: dict[str, list[str]] = {}
    section = None
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        if section == "Service" and "=" in line:
            key, _, value = line.partition("=")
            values.setdefault(key.strip(), []).append(value.strip())
    return values


@cache
def syscall_groups() -> dict[str, tuple[str, ...]]:
    """systemd's syscall groups (`systemd-analyze syscall-filter`): name -> members."""
    out = subprocess.run(["systemd-analyze", "syscall-filter", "--no-pager"],
                         capture_output=True, text=True, check=True, timeout=60).stdout
    groups: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in out.splitlines():
        if line.startswith("@"):
            current = groups.setdefault(line.split()[0], [])
        elif current is not None and line.strip() and not line.strip().startswith("#"):
            current.append(line.strip())
    return {k: tuple(v) for k, v in groups.items()}


def _expand(names: list[str]) -> set[str]:
    groups = syscall_groups()
    out: set[str] = set()
    for name in names:
        if name.startswith("@"):
            out |= _expand(list(groups[name]))
        else:
            out.add(name)
    return out


def allowed_syscalls(filters: list[str]) -> set[str]:
    """The system calls a unit's SystemCallFilter= lines allow (the first line an allow
    list, each later one adding, or removing with ~, as systemd.exec(5) says)."""
    if not filters or filters[0].startswith("~"):
        raise ValueError("only a unit whose first SystemCallFilter= is an allow list")
    allowed: set[str] = set()
    for line in filters:
        names = line.lstrip("~").split()
        if line.startswith("~"):
            allowed -= _expand(names)
        else:
            allowed |= _expand(names)
    return allowed


@dataclass
class SandboxRun:
    returncode: int
    stdout: str
    stderr: str
    trace: list[str]
    denied: Counter[str] = field(default_factory=Counter)  # system calls refused with EPERM
    families: set[str] = field(default_factory=set)  # socket() address families used
    wx_calls: list[str] = field(default_factory=list)  # what MemoryDenyWriteExecute= refuses


_SOCKET = re.compile(r"^\d+\s+socket\((AF_[A-Z0-9]+|\d+)")
_NAME = re.compile(r"^\d+\s+([a-z_0-9]+)\(")
_MMAP = re.compile(r"^\d+\s+mmap2?\([^,]*, [^,]*, ([A-Z_|]+|0)")
_MPROTECT = re.compile(r"^\d+\s+(?:pkey_)?mprotect\([^,]*, [^,]*, ([A-Z_|]+|0)")


# Inside scripts/vcan-vm every instruction is emulated (CPython ~18x slower) and strace stops
# the process at each system call: Python's start-up alone took more than 120 s there.
TIMEOUT_S = 1200.0 if os.environ.get("SEAT_VCAN_VM") == "1" else 120.0


def run_confined(unit: Path, argv: list[str], *, env: dict[str, str], trace_path: Path,
                 timeout_s: float = TIMEOUT_S) -> SandboxRun:
    """Run `argv` under `unit`'s system-call filter, capability bounds and (if the unit sets
    it) MemoryDenyWriteExecute; see the module docstring."""
    service = unit_service(unit)
    allowed = allowed_syscalls(service["SystemCallFilter"])
    if service.get("SystemCallErrorNumber", [""])[-1] != "EPERM":
        raise ValueError(f"{unit.name}: the emulation injects EPERM, as SystemCallErrorNumber")
    # '?' ignores names this architecture lacks (mmap2, _llseek, ...)
    inject = "inject=!" + ",".join(f"?{name}" for name in sorted(allowed)) + ":error=EPERM"
    command = list(argv)
    if service.get("MemoryDenyWriteExecute", ["no"])[-1] == "yes" and kernel_has_mdwe():
        command = [sys.executable, "-c", _MDWE, *command]
    confine = ["setpriv", "--no-new-privs", "--inh-caps=-all", "--ambient-caps=-all",
               "--bounding-set=-all", "--"]
    if service.get("CapabilityBoundingSet", ["x"])[-1] != "":
        raise ValueError(f"{unit.name}: the emulation drops every capability")
    strace = ["strace", "-f", "-qq", "-o", str(trace_path), "-e", "trace=all", "-e", inject]
    proc = subprocess.run([*confine, *strace, "--", *command], env=env, capture_output=True,
                          text=True, timeout=timeout_s)
    trace = trace_path.read_text(errors="replace").splitlines()
    run = SandboxRun(proc.returncode, proc.stdout, proc.stderr, trace)
    for line in trace:
        name = _NAME.match(line)
        if name is not None and "(INJECTED)" in line:
            run.denied[name.group(1)] += 1
        sock = _SOCKET.match(line)
        if sock is not None:
            run.families.add(sock.group(1))
        mm = _MMAP.match(line)
        if mm is not None and "PROT_WRITE" in mm.group(1) and "PROT_EXEC" in mm.group(1):
            run.wx_calls.append(line)
        mp = _MPROTECT.match(line)
        if mp is not None and "PROT_EXEC" in mp.group(1):
            run.wx_calls.append(line)
    return run


def unit_families(unit: Path) -> set[str]:
    return set(" ".join(unit_service(unit).get("RestrictAddressFamilies", [])).split())
