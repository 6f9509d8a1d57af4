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
import tracemalloc

from firmware_py.core.signals import Mode
from plant_emulator.memory_bus import MemoryCycle

PEAK_BYTES = 800
GROWTH_BYTES = 512
WARM_CYCLES = 3000  # INIT, the ramp-in, and well into ACTIVE
MEASURED_CYCLES = 2000


def _steady_cycle():
    one = MemoryCycle(WARM_CYCLES + 2 * MEASURED_CYCLES + 10).step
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
