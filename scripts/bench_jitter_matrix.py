#!/usr/bin/env python3
"""Run `seat-bench jitter` over the settings matrix of docs/TIMING.md and tabulate it.

Each row adds one setting to the one before (the last rows change one thing of the full
setup), and each row runs cyclictest and the HIL back to back, so every ratio is a same-run
ratio. Writes OUT/<label>/jitter.json|png, OUT/matrix.json and OUT/matrix.md.

    python scripts/bench_jitter_matrix.py --duration 20 --out bench-matrix
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

NO_RT = ["--priority", "none", "--plant-priority", "none", "--cpu", "none", "--plant-cpu",
         "none", "--no-lock-memory", "--no-gc-freeze"]
FULL = ["--priority", "80", "--plant-priority", "79", "--cpu", "1", "--plant-cpu", "0",
        "--lock-memory", "--gc-freeze"]
MATRIX: list[tuple[str, list[str]]] = [
    ("plain (SCHED_OTHER, GC on)", NO_RT),
    ("+ SCHED_FIFO 80 (plant 79)", ["--priority", "80", "--plant-priority", "79", "--cpu",
                                     "none", "--plant-cpu", "none", "--no-lock-memory",
                                     "--no-gc-freeze"]),
    ("+ pinned (ctl cpu1, plant cpu0)", ["--priority", "80", "--plant-priority", "79", "--cpu",
                                         "1", "--plant-cpu", "0", "--no-lock-memory",
                                         "--no-gc-freeze"]),
    ("+ mlockall + pre-fault", [*FULL[:8], "--lock-memory", "--no-gc-freeze"]),
    ("+ GC frozen (full setup)", FULL),
    ("full + spin 50 us", [*FULL, "--spin-us", "50"]),
    ("full, plant above ctl (85/80)", [*FULL[:2], "--plant-priority", "85", *FULL[4:]]),
    ("full, both on cpu1", [*FULL[:6], "--plant-cpu", "1", *FULL[8:]]),
    ("full, wake on CAN socket", [*FULL, "--wake", "frame"]),
]


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label).strip("_").lower()[:40]


def _f(x: object, fmt: str = "{:.0f}") -> str:
    return "-" if x is None else fmt.format(x)


def row(label: str, r: dict) -> str:
    c, f, rt = r["controller"], r["cyclictest"], r.get("ratios", {})
    w, cp, sc = c["wakeup_latency_us"], c["compute_us"], c["sensor_to_command_us"]
    fw = f.get("wakeup_latency_us", {})
    wr = rt.get("wakeup_latency", {})
    cells = [label, _f(w.get("p50")), _f(w.get("p99")), _f(w.get("p99_9")), _f(fw.get("p99")),
             _f(wr.get("p99"), "{:.2f}"), _f(cp.get("p50")), _f(cp.get("p99")),
             _f(sc.get("p50")), _f(sc.get("p99")),
             f"{100 * c['miss_rate']:.3f}", _f(100 * f["rate_at_least_1ms"], "{:.3f}")
             if f else "-", _f(rt.get("miss_rate_over_cyclictest_1ms_rate"), "{:.1f}"),
             _f(100 * c["plant_late_rate"] if c["plant_late_rate"] is not None else None,
                "{:.1f}"),
             _f(100 * c["cpu_use_at_1khz"] if c["cpu_use_at_1khz"] else None, "{:.0f}")]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| setting | wake p50 | wake p99 | wake p99.9 | cyclictest p99 | wake p99 ratio | "
          "compute p50 | compute p99 | sensor-to-cmd p50 | sensor-to-cmd p99 | miss % | "
          "cyclictest >= 1 ms % | miss ratio | plant late % | CPU % |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--out", type=Path, default=Path("bench-matrix"))
    p.add_argument("--only", help="run only the rows whose label contains this")
    args = p.parse_args()
    results: dict[str, dict] = {}
    for label, extra in MATRIX:
        if args.only and args.only not in label:
            continue
        out = args.out / _slug(label)
        # seat-bench by this interpreter, not by name from PATH
        cmd = [sys.executable, "-m", "plant_emulator.jitter", "jitter",
               "--duration", f"{args.duration:g}", "--out", str(out), "--label", label, *extra]
        print("==>", " ".join(cmd), flush=True)
        proc = subprocess.run(cmd, check=False)
        if proc.returncode != 0:
            print(f"    failed (rc {proc.returncode})", flush=True)
            continue
        results[label] = json.loads((out / "jitter.json").read_text())
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "matrix.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [HEADER] + [row(k, v) for k, v in results.items()]
    (args.out / "matrix.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
