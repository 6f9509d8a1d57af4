#!/usr/bin/env python3
"""What one steady-state control cycle costs without a socket, beside the lean reference cycle.

    python scripts/cycle_cost.py                      # the build this interpreter imports
    .venv-compiled/bin/python scripts/cycle_cost.py   # a compiled build (docs/TIMING.md)

The cycle is the real one (`runtime.loop.Cycle.run`: take the reading, `ControllerApp.cycle`,
encode and send the command, a status frame every 10th cycle) on the real `EcuLink`, fed the
two sensor frames of each step that the real `PlantLink` encoded beforehand
(plant_emulator.memory_bus.MemoryCycle: the transport is a list in memory), so this times the
firmware's own code, back to back and warm, the way `../shared/bench/lean_cycle.py` (run right
after, in a child process) times its stand-in. It measures the firmware the interpreter
imports: an installed build if there is one, else this checkout; the first line names which
("mypyc" or "python" core).
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

if importlib.util.find_spec("firmware_py") is None:  # an installed build (a compiled one) wins
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py import core_build  # noqa: E402
from firmware_py.runtime.timing import percentiles  # noqa: E402
from plant_emulator.memory_bus import MemoryCycle  # noqa: E402

LEAN_CYCLE = Path(__file__).resolve().parents[2] / "shared" / "bench" / "lean_cycle.py"
WARM = 3000  # INIT, the ramp-in, well into ACTIVE


def cycle_cost(cycles: int) -> dict[str, float]:
    rig = MemoryCycle(WARM + cycles)
    step = rig.step
    samples = []
    gc.collect()
    gc.freeze()
    for k in range(WARM + cycles):
        t0 = time.perf_counter_ns()
        step()
        dt = time.perf_counter_ns() - t0
        if k >= WARM:
            samples.append(dt / 1e3)
    mode = rig.app.safety.mode.name
    if mode != "ACTIVE":
        raise SystemExit(f"cycle_cost: the cycle ended in {mode}, not ACTIVE")
    return percentiles(samples)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cycles", type=int, default=20000)
    p.add_argument("--lean-cycle", type=Path, default=LEAN_CYCLE)
    args = p.parse_args()
    result: dict[str, object] = {"core_build": core_build(), "cycle_us": cycle_cost(args.cycles)}
    q = result["cycle_us"]
    assert isinstance(q, dict)
    print(f"{result['core_build']} core: cycle p50 {q['p50']:.1f} us, p99 {q['p99']:.1f} us "
          f"({args.cycles} cycles in memory)")
    if args.lean_cycle.exists():
        lean = subprocess.run([sys.executable, str(args.lean_cycle), str(args.cycles)],
                              capture_output=True, text=True, check=True).stdout.strip()
        result["lean_cycle"] = lean
        print(lean)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
