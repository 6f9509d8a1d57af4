"""A bus in memory, for running the controller's real cycle without a socket.

The plant's sensor frames of a rough ride are encoded beforehand by the plant's own link
(`PlantLink.sensor_frames`) and handed to a controller's `EcuLink` one period at a time; what
the controller sends is kept. `MemoryCycle` is the real `Cycle` on the real `EcuLink` with the
shipped configuration, fed that way: tests/test_allocations.py bounds its allocations,
tests/test_compiled_core.py traces it under both builds, scripts/cycle_cost.py times it.
Imports only the firmware (scripts/aarch64-check copies it beside firmware_py).
"""

from __future__ import annotations

import math
from collections.abc import Container

from firmware_py.app import ControllerApp, CycleOutput
from firmware_py.core.signals import Measurements
from firmware_py.link.node import EcuLink, PlantLink
from firmware_py.link.receiver import SENSORS_B
from firmware_py.link.transport import TX_OK
from firmware_py.runtime.config import load_config
from firmware_py.runtime.loop import Cycle, CycleRecord
from firmware_py.runtime.timing import CONTROL_PERIOD_S


class ListTransport:
    """Frames from a list, None marking the end of a period (`next_period` steps past it);
    sends are kept in `sent` when `keep_sent`, else discarded."""

    last_tx_error = None

    def __init__(self, frames: list, *, keep_sent: bool = False) -> None:
        self.frames = frames
        self.i = 0
        self.sent: list[bytes] | None = [] if keep_sent else None

    def send(self, can_id: int, data: bytes) -> int:
        if self.sent is not None:
            self.sent.append(bytes(data))
        return TX_OK

    def poll(self, timeout_s: float):
        frame = self.frames[self.i]
        if frame is None:
            return None
        self.i += 1
        return frame

    def next_period(self) -> None:
        self.i += 1  # past this period's end marker

    def close(self) -> None:
        pass


def ride(k: int) -> Measurements:
    """Plant step k of a rough ride (sums of sines on every channel)."""
    t = k * CONTROL_PERIOD_S
    return Measurements(
        sprung_accel_mps2=(0.8 * math.sin(2 * math.pi * 2 * t)
                           + 0.3 * math.sin(2 * math.pi * 7 * t)),
        roll_rad=0.002 * math.sin(t),
        spool_position_m=1e-4 * math.sin(2 * math.pi * 3 * t),
        pressure_drop_pa=2e5 * math.sin(2 * math.pi * 2 * t),
        stroke_m=0.005 * math.sin(2 * math.pi * 1.3 * t))


def ride_frames(n: int, *, gap: Container[int] = (), damaged: Container[int] = ()) -> list:
    """n plant steps of `ride` as (id, flags, data, t_ns) frames, each period ended by None;
    the steps in `gap` send nothing, those in `damaged` a SEAT_SENSORS_B with a wrong CRC."""
    plant = PlantLink(ListTransport([None]))
    b_id = plant.plans[SENSORS_B].frame_id
    frames: list = []
    for k in range(n):
        if k not in gap:
            for frame_id, data in plant.sensor_frames(ride(k), k, k % 15):
                if k in damaged and frame_id == b_id:
                    data = bytes([data[0] ^ 0x5A]) + data[1:]
                frames.append((frame_id, 0, data, k * 1_000_000))
        frames.append(None)
    return frames


class MemoryCycle:
    """The real cycle (`runtime.loop.Cycle`: take the reading, `ControllerApp.cycle`, encode
    and send the command, a status frame every 10th cycle) on the real `EcuLink` with the
    shipped configuration, fed `ride_frames(n, ...)`; `step()` runs one period."""

    def __init__(self, n: int, *, gap: Container[int] = (), damaged: Container[int] = (),
                 keep_sent: bool = False) -> None:
        self.transport = ListTransport(ride_frames(n, gap=gap, damaged=damaged),
                                       keep_sent=keep_sent)
        self.link = EcuLink(self.transport)
        cfg = load_config(None)
        self.app = ControllerApp(cfg.controller, cfg.safety, period_s=CONTROL_PERIOD_S)
        self.cycle = Cycle(self.app, self.link, CycleRecord(n))

    def step(self) -> CycleOutput:
        """One period: this step's frames drained, the cycle run on them."""
        self.link.drain()
        self.transport.next_period()
        return self.cycle.run(0, 0, 0)
