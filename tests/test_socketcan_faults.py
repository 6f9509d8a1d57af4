"""Faults only a real SocketCAN interface has, on both frame paths (issue 14 item 5).

Runs where vcan0 exists (`-m socketcan`, inside scripts/vcan-vm on this machine): a plant
link and the controller's link on vcan0 in one process, the real `ControllerApp` cycled as the
loop does, and the interface itself misbehaving:

* vcan0 taken down mid-run and brought up again: every send and receive fails while it is
  down; each failure is counted (`tx_error`, `rx_error`), nothing raises, the controller goes
  SAFE on the 6th cycle without a reading (docs/SAFETY.md), and recovers to ACTIVE once
  readings flow again (200 good cycles);
* error frames on the bus (CAN_ERR_FLAG, as a controller reports bus errors): counted
  `rx_error_frames` and ignored, so control goes on;
* a full transmit queue (ENOBUFS) is not reproducible on vcan (it has no queue: a send is
  delivered at once or fails); the transport maps ENOBUFS to TX_QUEUE_FULL, counted
  `tx_queue_full` (tests/test_link.py checks the mapping on the host).
"""

from __future__ import annotations

import math
import socket
import struct
import subprocess
import time

import pytest

from firmware_py.app import ControllerApp
from firmware_py.core.signals import Measurements, Mode
from firmware_py.link.node import open_ecu_link, open_plant_link
from firmware_py.runtime.config import load_config
from firmware_py.runtime.timing import CONTROL_PERIOD_S

pytestmark = pytest.mark.socketcan
CAN_ERR_FLAG = 0x20000000
RECOVERY_READINGS = 200  # SafetyParams: good cycles in a row from SAFE to ACTIVE


def _ip(*args: str) -> None:
    subprocess.run(["ip", "link", "set", "vcan0", *args], check=True, timeout=10)


def _meas(k: int) -> Measurements:
    t = k * CONTROL_PERIOD_S
    return Measurements(0.8 * math.sin(2 * math.pi * 2 * t), 0.001 * math.sin(t),
                        1e-4 * math.sin(2 * math.pi * 3 * t), 1e5 * math.sin(2 * math.pi * 2 * t),
                        0.004 * math.sin(2 * math.pi * 1.3 * t))


class Bench:
    """Plant and controller on vcan0, one step per call, as the lockstep loop runs them."""

    def __init__(self, path: str) -> None:
        self.plant = open_plant_link("socketcan:vcan0", path=path)
        self.ecu = open_ecu_link("socketcan:vcan0", path=path)
        cfg = load_config(None)
        self.app = ControllerApp(cfg.controller, cfg.safety, period_s=CONTROL_PERIOD_S)
        self.k = 0

    def step(self):
        k = self.k
        self.k += 1
        for frame_id, data in self.plant.sensor_frames(_meas(k), k, k % 15):
            self.plant.send(frame_id, data)
        self.ecu.wait(0.02)
        reading, fault = self.ecu.take()
        out = self.app.cycle(reading, fault)
        self.ecu.send_command(out.spool_command_m, out.mode, out.echo_step)
        # the plant reads the answer (or gives up while the interface is down)
        self.plant.wait_command(out.echo_step, time.monotonic_ns() + 20_000_000)
        return out

    def close(self) -> None:
        self.plant.close()
        self.ecu.close()


@pytest.fixture(params=["lean", "python-can"])
def bench(request):
    b = Bench(request.param)
    yield b
    b.close()
    _ip("up")


def _run_until(bench: Bench, mode: Mode, limit: int) -> int:
    for n in range(1, limit + 1):
        if bench.step().mode is mode:
            return n
    raise AssertionError(f"not {mode.name} within {limit} cycles")


def test_interface_down_and_up_goes_safe_counts_and_recovers(bench: Bench) -> None:
    _run_until(bench, Mode.ACTIVE, 400)
    for _ in range(50):
        assert bench.step().mode is Mode.ACTIVE
    _ip("down")
    modes = [bench.step().mode for _ in range(20)]
    assert Mode.SAFE in modes
    assert modes.index(Mode.SAFE) <= 6, modes
    counts = bench.ecu.counters
    assert counts["tx_error"] > 0 or counts["rx_error"] > 0, counts
    assert bench.plant.counters["tx_error"] > 0, bench.plant.counters
    _ip("up")
    n = _run_until(bench, Mode.ACTIVE, RECOVERY_READINGS + 100)
    assert n >= RECOVERY_READINGS - 10  # recovery is 200 good readings, never a shortcut
    for _ in range(20):
        assert bench.step().mode is Mode.ACTIVE


def test_error_frames_are_counted_and_ignored(bench: Bench) -> None:
    _run_until(bench, Mode.ACTIVE, 400)
    raw = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    try:
        raw.bind(("vcan0",))
        before = bench.ecu.counters["rx_error_frames"]
        for k in range(30):  # a bus-error report: CAN_ERR_FLAG | CAN_ERR_BUSERROR, 8 bytes
            raw.send(struct.pack("=IB3x8s", CAN_ERR_FLAG | 0x80, 8, bytes(8)))
            assert bench.step().mode is Mode.ACTIVE, k
    finally:
        raw.close()
    assert bench.ecu.counters["rx_error_frames"] - before == 30
