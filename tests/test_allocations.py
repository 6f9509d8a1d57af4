"""A steady-state control cycle allocates almost nothing (issue 14 item 3).

The cycle is the real one (`runtime.loop.Cycle`: take the reading, `ControllerApp.cycle`, encode
and send the command, record, a status frame every 10th cycle) on the real `EcuLink` and
receiver, fed frames the real `PlantLink` encoded beforehand; only the transport is a list in
memory, so the test measures the firmware, not the socket. Two bounds:

* nothing accumulates: over 2000 cycles in ACTIVE the memory tracemalloc sees live grows by
  less than `GROWTH_BYTES` (one small object kept per cycle would be 64 kB or more);
  `sys.getallocatedblocks` is no use here, as CPython's free lists keep freed blocks;
* the transient memory of a cycle (tracemalloc's peak over the cycle above what was live
  before it) stays under `PEAK_BYTES` in the median cycle. The cycle's own NamedTuples,
  floats and the two frames' bytes peak at about 700 bytes here (CPython 3.11); one numpy
  array per cycle makes it about 1250, one dict built from a frame's signals 890, one
  `dataclasses.replace` of a parameter set 1770, so each of those fails the bound.
"""

from __future__ import annotations

import gc
import math
import tracemalloc

from firmware_py.app import ControllerApp
from firmware_py.core.signals import Measurements, Mode
from firmware_py.link.node import EcuLink, PlantLink
from firmware_py.link.transport import TX_OK
from firmware_py.runtime.config import load_config
from firmware_py.runtime.loop import Cycle, CycleRecord
from firmware_py.runtime.timing import CONTROL_PERIOD_S

PEAK_BYTES = 800
GROWTH_BYTES = 512
WARM_CYCLES = 3000  # INIT, the ramp-in, and well into ACTIVE
MEASURED_CYCLES = 2000


class ListTransport:
    """Frames from a list, None marking the end of a period; sends discarded."""

    last_tx_error = None

    def __init__(self, frames: list) -> None:
        self.frames = frames
        self.i = 0

    def send(self, can_id: int, data: bytes) -> int:
        return TX_OK

    def poll(self, timeout_s: float):
        frame = self.frames[self.i]
        if frame is None:
            return None
        self.i += 1
        return frame

    def close(self) -> None:
        pass


def _frames(n: int) -> list:
    """n plant steps of a rough ride, encoded by the plant's own link."""
    plant = PlantLink(ListTransport([None]))
    frames: list = []
    for k in range(n):
        t = k * CONTROL_PERIOD_S
        meas = Measurements(
            sprung_accel_mps2=(0.8 * math.sin(2 * math.pi * 2 * t)
                               + 0.3 * math.sin(2 * math.pi * 7 * t)),
            roll_rad=0.002 * math.sin(t),
            spool_position_m=1e-4 * math.sin(2 * math.pi * 3 * t),
            pressure_drop_pa=2e5 * math.sin(2 * math.pi * 2 * t),
            stroke_m=0.005 * math.sin(2 * math.pi * 1.3 * t))
        for frame_id, data in plant.sensor_frames(meas, k, k % 15):
            frames.append((frame_id, 0, data, k * 1_000_000))
        frames.append(None)
    return frames


def _steady_cycle():
    n = WARM_CYCLES + 2 * MEASURED_CYCLES + 10
    transport = ListTransport(_frames(n))
    link = EcuLink(transport)
    cfg = load_config(None)
    app = ControllerApp(cfg.controller, cfg.safety, period_s=CONTROL_PERIOD_S)
    cycle = Cycle(app, link, CycleRecord(n))

    def one():
        link.drain()
        transport.i += 1  # past this period's end marker
        return cycle.run(0, 0, 0)

    for _ in range(WARM_CYCLES):
        out = one()
    assert out.mode == Mode.ACTIVE and out.spool_command_m != 0.0
    return one


def test_a_steady_cycle_accumulates_nothing():
    one = _steady_cycle()
    gc.collect()
    tracemalloc.start()
    try:
        for _ in range(100):  # tracemalloc's own first traces, the status frame's first run
            one()
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(MEASURED_CYCLES):
            one()
        gc.collect()
        growth = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert growth < GROWTH_BYTES, f"{growth} B stayed allocated over {MEASURED_CYCLES} cycles"


def test_a_steady_cycle_allocates_under_the_bound():
    one = _steady_cycle()
    peaks = []
    gc.collect()
    tracemalloc.start()
    try:
        for _ in range(MEASURED_CYCLES):
            tracemalloc.reset_peak()
            live = tracemalloc.get_traced_memory()[0]
            one()
            peaks.append(tracemalloc.get_traced_memory()[1] - live)
    finally:
        tracemalloc.stop()
    peaks.sort()
    median = peaks[len(peaks) // 2]
    assert median <= PEAK_BYTES, (
        f"a cycle's transient memory: median {median} B, max {peaks[-1]} B "
        f"(bound {PEAK_BYTES} B)")
