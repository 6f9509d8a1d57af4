#!/usr/bin/env python3
"""Scale figures of the study engine (docs/STUDIES.md "Scale"): a benchmark, not a test.

    python scripts/bench_study.py --out docs/studies/bench.json

Measures, on the embedded LocalCluster:
* runs per second with 1 and 2 local workers over the same runs (smc_qft on the shipped
  robustness set's first --runs draws, --duration s each), clusters started and warmed before
  the clock starts, the Parquet dataset written as in a study;
* a run's own compute time (run_s, measured inside the worker) and the same runs in this
  process without Dask (the floor any engine can reach);
* the scheduler's overhead: (wall x workers - sum of run_s) / sum of run_s at each worker
  count (includes the tail, where a worker waits for the last run of another), and the wall
  time per task of --noop no-op tasks through the same submit / as_completed path, as a
  fraction of a run's time;
* the figures a 10^5-run plan needs: the Parquet bytes per row.

Every figure is printed with the 1-minute load average before and after it: a figure measured
while other work loads the machine is not final (the lead re-measures on a quiet machine).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path


def load() -> float:
    return round(os.getloadavg()[0], 2)


def measure_engine(workers: int, specs: list, noop: int) -> dict:
    from plant_emulator.study.dataset import RunDataset
    from plant_emulator.study.engine import Engine, scheduler_overhead

    with Engine(workers=workers, progress=False) as engine, \
            tempfile.TemporaryDirectory() as tmp:
        engine.open()  # start and warm the workers before the clock
        before = load()
        started = time.perf_counter()
        dataset = RunDataset(Path(tmp) / "runs")
        rows = engine.run(specs, dataset)
        wall = time.perf_counter() - started
        after = load()
        run_s = [r["run_s"] for r in rows.values()]
        # one part for all rows, as a finished study's is: its size per row still carries the
        # file's fixed metadata, so it bounds a large study's from above
        dataset.compact(min_parts=1)
        parts = list((Path(tmp) / "runs").glob("part-*.parquet"))
        bytes_per_row = sum(p.stat().st_size for p in parts) / max(len(rows), 1)
        overhead_before = load()
        noop_figures = scheduler_overhead(engine, noop)
        noop_figures["load_before"], noop_figures["load_after"] = overhead_before, load()
    busy = sum(run_s)
    return {
        "workers": workers, "runs": len(specs), "wall_s": wall,
        "runs_per_s": len(specs) / wall, "run_s_mean": busy / len(run_s),
        "overhead_fraction": (wall * workers - busy) / busy,
        "not_ok": sum(r["status"] != "ok" for r in rows.values()),
        "parquet_bytes_per_row": bytes_per_row, "noop": noop_figures,
        "load_before": before, "load_after": after}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--runs", type=int, default=24)
    p.add_argument("--duration", type=float, default=10.0, help="simulated s per run")
    p.add_argument("--workers", default="1,2", help="worker counts to measure")
    p.add_argument("--noop", type=int, default=2000, help="no-op tasks for the overhead")
    p.add_argument("--inline", type=int, default=4, help="runs in this process, no Dask")
    p.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = p.parse_args(argv)

    import dataclasses

    from plant_emulator.study.runs import RunSpec, execute_run
    from plant_emulator.study.sets import load_set
    from plant_emulator.study.worker import warm_up

    base = load_set("robustness")
    draws = [dataclasses.replace(d, duration_s=args.duration, road="iso")
             for d in base.draws()[: args.runs]]
    specs = [RunSpec(d, "smc_qft") for d in draws]

    warm_up()
    before = load()
    inline = [execute_run(s)["run_s"] for s in specs[: args.inline]]
    result = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
              "runs": args.runs, "duration_s": args.duration,
              "inline": {"runs": len(inline), "run_s_mean": sum(inline) / len(inline),
                         "load_before": before, "load_after": load()},
              "engine": [measure_engine(int(w), specs, args.noop)
                         for w in args.workers.split(",")]}
    one = next((e for e in result["engine"] if e["workers"] == 1), None)
    for e in result["engine"]:
        e["speedup_vs_1"] = e["runs_per_s"] / one["runs_per_s"] if one else None
        e["noop_fraction_of_run"] = e["noop"]["per_task_s"] / e["run_s_mean"]

    print(f"{args.runs} runs of smc_qft, {args.duration:g} s simulated each "
          f"(in this process, no Dask: {result['inline']['run_s_mean']:.3f} s per run, "
          f"load {result['inline']['load_before']} -> {result['inline']['load_after']})\n")
    print("| workers | runs/s | speed-up | run_s mean | overhead (busy) | no-op task ms | "
          "no-op / run | load before -> after |")
    print("|---|---|---|---|---|---|---|---|")
    for e in result["engine"]:
        print(f"| {e['workers']} | {e['runs_per_s']:.3f} | {e['speedup_vs_1'] or 0:.2f}x | "
              f"{e['run_s_mean']:.3f} s | {100 * e['overhead_fraction']:.1f} % | "
              f"{1e3 * e['noop']['per_task_s']:.2f} | {100 * e['noop_fraction_of_run']:.2f} % "
              f"| {e['load_before']} -> {e['load_after']} |")
    last = result["engine"][-1]
    print(f"\nParquet: {last['parquet_bytes_per_row']:.0f} bytes per row in one part of "
          f"{args.runs} rows (an upper bound: 10^5 runs <= "
          f"{last['parquet_bytes_per_row'] * 1e5 / 1e6:.0f} MB)")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
