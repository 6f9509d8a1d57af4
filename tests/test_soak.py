"""Soak: controller + plant at 1 kHz in realtime (SCHED_FIFO) with the field logger beside them
for SEAT_SOAK_S seconds (default 600). Only with SEAT_SOAK=1 (.ci/run decides).

Checks: both processes end cleanly, the plant ran every step, the log holds every frame the
two processes sent (and the logger dropped none), and the controller's memory is flat after
warm-up. The figures go to SEAT_SOAK_OUT (JSON) when set; docs/SAFETY.md quotes them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import can
import pytest
from hil_util import Monitor, Sleep, Start, Wait, WaitLine, hil_skip_reason, run_hil

pytestmark = [pytest.mark.slow, pytest.mark.hil]
if os.environ.get("SEAT_SOAK") != "1":
    pytestmark.append(pytest.mark.skip(reason="soak runs only with SEAT_SOAK=1"))
elif hil_skip_reason():
    pytestmark.append(pytest.mark.skip(reason=str(hil_skip_reason())))

SOAK_S = float(os.environ.get("SEAT_SOAK_S", "600"))
RT = ["--mode", "realtime", "--priority", "60"]
FLAT_KB = 4096  # allowed RSS growth from the first sample after warm-up to the end


def test_soak(tmp_path: Path) -> None:
    r = run_hil(tmp_path, [
        # the logger listens before any frame, one FIFO level below the loops
        Start("log", "logger", ["--summary-s", "60", "--priority", "50"]), Sleep(2.5),
        Start("ctl", "controller", RT), WaitLine("ctl", "seat-controller: bus"),
        Start("plant", "plant", [*RT, "--duration", str(SOAK_S), "--road", "iso"]),
        Monitor(SOAK_S + 2.0, every_s=10.0),
        # the real-time plant skips the periods it overran (it does not catch up), so on a
        # loaded machine its wall time runs past SOAK_S: every step still runs, so allow it
        # up to 2x (seen here: with a host stealing the CPUs the plant did 580 629 of 600 000
        # steps in 1.7x its time)
        Wait("plant", 120.0 + 1.0 * SOAK_S), Wait("ctl", 30.0), Sleep(1.0)],
        timeout_s=2.1 * SOAK_S + 300)
    c, p = r.controller("ctl"), r.plant("plant")
    rec = json.loads((tmp_path / "log" / "recorder.json").read_text())
    logged = sum(1 for f in rec["files"] for _ in can.LogReader(f))
    sent = p["link"]["tx_ok"] + c["link"]["tx_ok"]
    rss = r.rss_kb.get("ctl", [])
    warm = rss[min(3, len(rss) - 1)] if rss else 0
    figures = {
        "duration_s": SOAK_S, "plant_steps": p["steps"], "controller_cycles": c["cycles"],
        "controller_readings": c["readings"], "stale_cycles": c["stale_cycles"],
        "overruns": c["overruns"], "safe_entries": c["safe_entries"],
        "final_mode": c["final_mode"], "commands_lost_at_plant": p["frames_lost"],
        "plant_overruns": p.get("overruns"),
        "command_timeouts": p["command_timeouts"], "plant_safe_steps": p["safe_steps"],
        "frames_sent": sent, "frames_logged": logged, "logger_dropped": rec["dropped"],
        "log_files": len(rec["files"]), "compute_us": c["compute_us"],
        "command_latency_us": p["command_latency_us"],
        "controller_rss_kb": {"first": rss[0] if rss else None, "after_warmup": warm,
                              "last": rss[-1] if rss else None, "max": max(rss, default=0),
                              "samples": len(rss)},
        "logger_rss_kb": {"first": (r.rss_kb.get("log") or [None])[0],
                          "last": (r.rss_kb.get("log") or [None])[-1]},
        "seat_aw_mps2": r.metrics("plant")["seat_aw_mps2"],
        "summary_rows": len((tmp_path / "log" / "summary.jsonl").read_text().splitlines()),
    }
    out = os.environ.get("SEAT_SOAK_OUT")
    if out:
        Path(out).write_text(json.dumps(figures, indent=2) + "\n")
    assert r.returncodes["plant"] == 0 and r.returncodes["ctl"] == 0, r.log_tails
    assert p["steps"] >= int(SOAK_S * 1000) - 1, figures
    assert rec["dropped"] == 0 and logged == sent, figures
    assert rss and rss[-1] - warm <= FLAT_KB, figures
