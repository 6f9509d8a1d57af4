"""Each process works inside its unit's sandbox: the unit's own system-call filter (refused
calls fail with EPERM, as SystemCallErrorNumber=EPERM makes them), no capabilities, no new
privileges, and MemoryDenyWriteExecute where the unit sets it; and it opens sockets of the
unit's RestrictAddressFamilies= only. tests/unit_sandbox.py says how this is reproduced
without systemd as PID 1, and what is not.

On the host the processes run on a python-can `virtual` bus; inside scripts/vcan-vm
(SEAT_SOCKETCAN=1) the same runs go over a real vcan0, which shows that CAN_RAW needs no
capability and that AF_CAN is the only family the bus needs.
"""

from __future__ import annotations

import os
import socket
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import unit_sandbox as sandbox

ROOT = Path(__file__).resolve().parents[1]
UNITS = ROOT / "systemd"

pytestmark = pytest.mark.skipif(bool(sandbox.missing_tools()),
                                reason=f"needs {', '.join(sandbox.missing_tools())}")

# System calls outside a unit's filter that its process makes, and why refusing them is harmless.
# A call that is not listed here fails the test: decide whether the unit must allow it.
HARMLESS_DENIALS = {
    "mbind": "numpy's OpenBLAS asks for NUMA placement of its 32 MiB buffers and ignores EPERM "
             "(an ECU has one memory node)",
}

BUSES = [pytest.param("virtual:sandbox", id="virtual"),
         pytest.param("socketcan:vcan0", id="vcan0", marks=pytest.mark.socketcan)]


class NotifyListener:
    """A real NOTIFY_SOCKET: an AF_UNIX datagram socket, read by a thread as PID 1 would."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.messages: list[bytes] = []
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(str(path))
        self._sock.settimeout(0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append(self._sock.recv(4096))
            except TimeoutError:
                continue

    def close(self) -> list[bytes]:
        self._stop.set()
        self._thread.join(5)
        self._sock.close()
        return self.messages


@dataclass(frozen=True)
class Case:
    unit: str
    argv: Callable[[Path, str], list[str]]
    outputs: tuple[str, ...]  # files the run must leave in tmp_path


CASES = {
    "controller": Case(
        "seat-controller.service",
        lambda tmp, bus: [sys.executable, "-m", "firmware_py.runtime.cli", "--bus", bus,
                          "--mode", "realtime", "--duration", "0.5",
                          "--stats-out", str(tmp / "stats.json")],
        ("stats.json",)),
    "logger": Case(
        "seat-log.service",
        lambda tmp, bus: [sys.executable, "-m", "firmware_py.fieldlog.cli", "record", "--bus",
                          bus, "--dir", str(tmp / "log"), "--duration", "0.5"],
        ("log/recorder.json",)),
    # several seconds: numba loads the plant's compiled step (compiles it on an empty cache);
    # the only check that the bench unit's filter allows what LLVM does
    "plant": Case(
        "seat-plant.service",
        lambda tmp, bus: [sys.executable, "-m", "plant_emulator.plant_process", "--bus", bus,
                          "--mode", "realtime", "--duration", "0.5", "--priority", "70",
                          "--cpu", "0", "--out", str(tmp / "plant")],
        ("plant/metrics.json",)),
}


def _run(name: str, bus: str, tmp_path: Path) -> tuple[sandbox.SandboxRun, list[bytes]]:
    case = CASES[name]
    listener = NotifyListener(tmp_path / "notify.sock")
    env = {**os.environ, "NOTIFY_SOCKET": str(listener.path), "PYTHONPATH": str(ROOT)}
    try:
        run = sandbox.run_confined(UNITS / case.unit, case.argv(tmp_path, bus), env=env,
                                   trace_path=tmp_path / "trace")
    finally:
        messages = listener.close()
    assert run.returncode == 0, run.stderr
    for out in case.outputs:
        assert (tmp_path / out).is_file(), (out, run.stderr)
    unexpected = set(run.denied) - set(HARMLESS_DENIALS)
    assert not unexpected, f"{case.unit} refuses {sorted(unexpected)}: allow them or list why not"
    allowed = sandbox.unit_families(UNITS / case.unit)
    assert run.families <= allowed, f"{case.unit}: used {run.families}, allows {allowed}"
    return run, messages


@pytest.mark.parametrize("bus", BUSES)
def test_controller_runs_in_its_sandbox(bus: str, tmp_path: Path) -> None:
    run, messages = _run("controller", bus, tmp_path)
    assert not run.wx_calls, run.wx_calls[:3]  # MemoryDenyWriteExecute=yes holds
    # the notify socket works from inside the filter: READY first, STOPPING last
    assert messages[0] == b"READY=1" and messages[-1] == b"STOPPING=1", messages[:3]
    if bus.startswith("socketcan"):
        assert "AF_CAN" in run.families


@pytest.mark.parametrize("bus", BUSES)
def test_logger_runs_in_its_sandbox(bus: str, tmp_path: Path) -> None:
    run, _ = _run("logger", bus, tmp_path)
    assert not run.wx_calls, run.wx_calls[:3]
    if bus.startswith("socketcan"):
        assert "AF_CAN" in run.families


def test_plant_runs_in_its_sandbox(tmp_path: Path) -> None:
    """On the virtual bus only: under scripts/vcan-vm's software emulation numba's compile
    under strace takes minutes, and the plant's bus is the controller's CanLink, shown on
    vcan0 above."""
    run, _ = _run("plant", "virtual:sandbox", tmp_path)
    # why seat-plant.service leaves MemoryDenyWriteExecute off: numba maps code W+X. If this
    # fails, the plant no longer compiles code at run time: turn MemoryDenyWriteExecute on.
    assert run.wx_calls
    assert sandbox.unit_service(UNITS / "seat-plant.service").get(
        "MemoryDenyWriteExecute", ["no"])[-1] != "yes"


@pytest.mark.parametrize(("unit", "is_allowed"), [("seat-controller.service", False),
                                                  ("seat-plant.service", True)])
def test_the_emulated_filter_is_the_units_own(unit: str, is_allowed: bool,
                                              tmp_path: Path) -> None:
    """The controller's filter refuses @resources (it never sets its own scheduling), the
    plant's allows it (it does): the same call, two outcomes, so the filter really applies."""
    code = "import os; os.sched_setaffinity(0, os.sched_getaffinity(0)); print('set')"
    run = sandbox.run_confined(UNITS / unit, [sys.executable, "-c", code], env=dict(os.environ),
                               trace_path=tmp_path / "trace")
    assert (run.returncode == 0) is is_allowed, run.stderr
    assert ("sched_setaffinity" in run.denied) is not is_allowed
    if not is_allowed:
        assert "Operation not permitted" in run.stderr
