#!/usr/bin/env python3
"""The controller's per-cycle cost on each frame path, on one bus, as a ratio (issue 14 item 5).

    python scripts/link_cost.py --bus socketcan:vcan0            # inside scripts/vcan-vm
    python scripts/link_cost.py --bus udp_multicast:239.74.163.2 # inside a network namespace

A plant link and the controller's link on the same bus in this process, both on the path
under test; per cycle the plant sends its two sensor frames and then, timed, the controller
does what its loop does: drain, take the reading, run `ControllerApp.cycle`, encode and send
the command. Prints p50/p99 per path and python-can's over lean. In the emulated VM only
the ratio means anything (CPython runs ~15-20x slower under TCG). It measures the firmware
the interpreter imports: an installed build if there is one (a compiled build: docs/TIMING.md,
"The compiled core"), else this checkout; the last line names which ("mypyc"/"python" core).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

if importlib.util.find_spec("firmware_py") is None:  # an installed build (a compiled one) wins
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py import core_build  # noqa: E402
from firmware_py.app import ControllerApp  # noqa: E402
from firmware_py.core.signals import Measurements  # noqa: E402
from firmware_py.link.node import open_ecu_link, open_plant_link  # noqa: E402
from firmware_py.runtime.config import load_config  # noqa: E402
from firmware_py.runtime.timing import CONTROL_PERIOD_S, percentiles  # noqa: E402


def cost(bus: str, path: str, cycles: int, warm: int) -> dict[str, float]:
    plant, ecu = open_plant_link(bus, path=path), open_ecu_link(bus, path=path)
    cfg = load_config(None)
    app = ControllerApp(cfg.controller, cfg.safety, period_s=CONTROL_PERIOD_S)
    samples = []
    try:
        for k in range(warm + cycles):
            t = k * CONTROL_PERIOD_S
            meas = Measurements(0.8 * math.sin(2 * math.pi * 2 * t), 0.001 * math.sin(t),
                                1e-4 * math.sin(2 * math.pi * 3 * t),
                                1e5 * math.sin(2 * math.pi * 2 * t),
                                0.004 * math.sin(2 * math.pi * 1.3 * t))
            for frame_id, data in plant.sensor_frames(meas, k, k % 15):
                plant.send(frame_id, data)
            time.sleep(0.0005)  # the frames are in the controller's socket, as at a wake-up
            t0 = time.perf_counter_ns()
            ecu.drain()
            reading, fault = ecu.take()
            out = app.cycle(reading, fault)
            ecu.send_command(out.spool_command_m, out.mode, out.echo_step)
            dt = time.perf_counter_ns() - t0
            plant.wait_command(out.echo_step, time.monotonic_ns() + 20_000_000)
            if k >= warm:
                samples.append(dt / 1e3)
    finally:
        plant.close()
        ecu.close()
    return percentiles(samples)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bus", required=True)
    p.add_argument("--cycles", type=int, default=3000)
    p.add_argument("--warm", type=int, default=500)
    args = p.parse_args()
    result = {path: cost(args.bus, path, args.cycles, args.warm)
              for path in ("lean", "python-can")}
    lean, generic = result["lean"], result["python-can"]
    result["python_can_over_lean"] = {k: generic[k] / lean[k] for k in ("p50", "p99")}
    for path in ("lean", "python-can"):
        q = result[path]
        print(f"{path:10s} cycle p50 {q['p50']:8.1f} us  p99 {q['p99']:8.1f} us")
    r = result["python_can_over_lean"]
    result["core_build"] = core_build()
    print(f"python-can / lean: p50 {r['p50']:.2f}x, p99 {r['p99']:.2f}x ({args.bus}, "
          f"{result['core_build']} core)")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
