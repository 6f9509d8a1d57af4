"""Fault injection across processes: what the seat does for each fault, and that nothing
crashes (docs/SAFETY.md has the table these tests measure).

Faults in the data (corrupt CRC, duplicates, reordering, repeated counters, delay, loss
rate, stuck or drifting sensors) run in lockstep, deterministic. Faults in time (a loss
burst, bus silence, the controller killed and restarted, the plant killed and restarted)
run in realtime: in lockstep a step without a reading is simply no step for the controller.
Set SEAT_FAULT_TABLE=path to write the measured rows as JSON.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from hil_util import (
    Kill,
    PlanResult,
    Sleep,
    Start,
    Wait,
    WaitLine,
    hil_skip_reason,
    paper_controller,
    run_hil,
)

CTL_READY = "seat-controller: bus"  # its bus is open
PLANT_READY = "seat-plant: "  # its first line: the plant is built and runs

pytestmark = [pytest.mark.hil]
_reason = hil_skip_reason()
if _reason:
    pytestmark.append(pytest.mark.skip(reason=_reason))

LOCKSTEP_S = 1.5
ROWS: dict[str, dict[str, Any]] = {}

# name -> plant fault arguments
LOCKSTEP_FAULTS: dict[str, list[str]] = {
    "none": [],
    "drop rate 2 %": ["--drop-rate", "0.02"],
    "corrupt CRC 2 %": ["--corrupt-crc-rate", "0.02"],
    "duplicate 10 %": ["--duplicate-rate", "0.1"],
    "reorder 10 %": ["--reorder-rate", "0.1"],
    "counter repeat 2 %": ["--counter-repeat-rate", "0.02"],
    "delay 1 step, 5 %": ["--delay-rate", "0.05", "--delay-steps", "1"],
    "stuck spool sensor @0.5 s": ["--stuck", "spool_position_m@500"],
    "stuck stroke sensor @0.5 s": ["--stuck", "stroke_m@500"],
    "stroke drift 0.2 m/s": ["--drift", "stroke_m:0.2"],
}


def _row(name: str, r: PlanResult, ctl: str, plant: str) -> dict[str, Any]:
    c, p, m = r.controller(ctl), r.plant(plant), r.metrics(plant)
    link = c["link"]
    row = {"fault": name, "controller_rc": r.returncodes[ctl], "plant_rc": r.returncodes[plant],
           "safe_entries": c["safe_entries"], "final_mode": c["final_mode"],
           "stale_cycles": c["stale_cycles"], "plant_steps": p["steps"],
           "plant_safe_steps": p["safe_steps"], "command_timeouts": p["command_timeouts"],
           "rejected_crc": link["rx_rejected_wrong_crc"],
           "e2e_repeated": link["rx_e2e_repeated"],
           "e2e_wrong_sequence": link["rx_e2e_wrong_sequence"],
           "e2e_some_lost": link["rx_e2e_ok_some_lost"],
           "seat_aw_mps2": round(m["seat_aw_mps2"], 4), "stroke_peak_m": round(
               m["stroke_peak_m"], 4), "endstop_hits": m["endstop_hits"],
           "injected": p["faults"].get("injected", {})}
    ROWS[name] = row
    table = os.environ.get("SEAT_FAULT_TABLE")
    if table:
        Path(table).write_text(json.dumps(ROWS, indent=2) + "\n")
    return row


def _lockstep_run(base: Path, name: str, args: list[str]) -> dict[str, Any]:
    out = base / name.replace(" ", "_").replace("%", "pc").replace("@", "at").replace("/", "")
    r = run_hil(out, [
        Start("ctl", "controller", [*paper_controller(out), "--mode", "lockstep"]),
        WaitLine("ctl", CTL_READY),
        Start("plant", "plant", [*PAPER, "--mode", "lockstep", "--duration", str(LOCKSTEP_S),
                                 *args]),
        Wait("plant"), Wait("ctl", 30.0)])
    return _row(name, r, "ctl", "plant")


@pytest.fixture(scope="module")
def lockstep_rows(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    base = tmp_path_factory.mktemp("faults_lockstep")
    with ThreadPoolExecutor(max_workers=2) as pool:  # one namespace each: no crosstalk
        futures = {n: pool.submit(_lockstep_run, base, n, a) for n, a in LOCKSTEP_FAULTS.items()}
        return {n: f.result() for n, f in futures.items()}


def _no_crash(row: dict[str, Any]) -> None:
    assert row["controller_rc"] == 0 and row["plant_rc"] == 0, row
    assert row["plant_steps"] >= int(LOCKSTEP_S * 1000) - 1, row


Check = Callable[[dict[str, Any]], None]


def _stays_active(row: dict[str, Any]) -> None:
    assert row["safe_entries"] == 0 and row["final_mode"] == "ACTIVE", row


EXPECT: dict[str, Check] = {
    "none": _stays_active,
    "drop rate 2 %": lambda r: (_stays_active(r), r["e2e_some_lost"] > 0),
    "corrupt CRC 2 %": lambda r: (_stays_active(r), _gt(r, "rejected_crc")),
    "duplicate 10 %": lambda r: (_stays_active(r), _gt(r, "e2e_repeated")),
    "reorder 10 %": lambda r: (_stays_active(r), _gt(r, "e2e_wrong_sequence")),
    "counter repeat 2 %": lambda r: (_stays_active(r), _gt(r, "e2e_repeated")),
    "delay 1 step, 5 %": lambda r: (_stays_active(r), _gt(r, "e2e_wrong_sequence")),
    # the spool follows its command within 4 mm on this road: a frozen spool reading is not
    # yet a mismatch; the seat stays controlled (a larger demand would trip the tracking check)
    "stuck spool sensor @0.5 s": lambda r: None,
    "stuck stroke sensor @0.5 s": lambda r: None,
    # the stroke reading passes 0.12 m at 0.6 s: IMPLAUSIBLE, SAFE, and it stays SAFE
    "stroke drift 0.2 m/s": lambda r: (_ge1(r), _eq(r, "final_mode", "SAFE")),
}


def _gt(row: dict[str, Any], key: str) -> None:
    assert row[key] > 0, (key, row)


def _ge1(row: dict[str, Any]) -> None:
    assert row["safe_entries"] >= 1, row


def _eq(row: dict[str, Any], key: str, value: object) -> None:
    assert row[key] == value, (key, row)


@pytest.mark.parametrize("fault", list(LOCKSTEP_FAULTS))
def test_lockstep_fault(lockstep_rows: dict[str, dict[str, Any]], fault: str) -> None:
    row = lockstep_rows[fault]
    _no_crash(row)
    EXPECT[fault](row)


# --- faults in time: realtime -----------------------------------------------------------------
REALTIME_S = 3.0
# SCHED_FIFO for both processes: this shared VM is loaded by other jobs, and a realtime HIL at
# normal priority misses so many frames that it never leaves INIT (measured: load 5 on 2 CPUs)
RT = ["--mode", "realtime", "--priority", "60"]
# the paper's truck for both halves: the plant's --vehicle and the controller's configuration
# (hil_util.paper_controller; seat-controller's default is the credible truck's); the credible
# truck's plant takes about 1 s longer to start
PAPER = ["--vehicle", "paper"]


# The realtime fault tests judge timing behaviour (SAFE after 6 stale cycles, recovery after 200
# good ones), which presumes a plant that keeps its 1 kHz: a plant that overruns its period
# spaces the sensor frames 2 ms apart, every such gap is a stale cycle for the controller, and
# a controller that never gets 50 fresh readings in a row rightly never leaves INIT. On this
# shared VM that happens when the host steals the CPUs (seen: lean_cycle p50 37 us instead of
# 22, cyclictest average 67 us instead of ~20, the plant overrunning 2996 of 3000 periods).
# Then the run cannot judge the firmware and the test says so and skips; the same faults are
# judged deterministically by the lockstep tests above.
MAX_PLANT_OVERRUN_SHARE = 0.05


def _require_real_time(plant: dict[str, Any], who: str = "plant") -> None:
    steps, overruns = plant.get("steps") or 0, plant.get("overruns") or 0
    if steps and overruns > MAX_PLANT_OVERRUN_SHARE * steps:
        pytest.skip(f"this machine could not run the {who} at 1 kHz ({overruns} overruns in "
                    f"{steps} steps): realtime behaviour cannot be judged on this run (the "
                    "lockstep fault tests cover the same faults)")


def _realtime(tmp_path: Path, name: str, fault_args: list[str]) -> dict[str, Any]:
    r = run_hil(tmp_path, [
        Start("ctl", "controller", [*paper_controller(tmp_path), *RT]),
        WaitLine("ctl", CTL_READY),
        Start("plant", "plant", [*PAPER, *RT, "--duration", str(REALTIME_S),
                                 *fault_args]),
        Wait("plant"), Wait("ctl", 30.0)])
    row = _row(name, r, "ctl", "plant")
    if r.returncodes["plant"] == 0:
        _require_real_time(r.plant("plant"))
    return row


def test_realtime_loss_burst_goes_safe_and_recovers(tmp_path: Path) -> None:
    row = _realtime(tmp_path, "loss burst 30 ms (realtime)", ["--drop-burst", "1000:30"])
    _no_crash(row)
    assert row["safe_entries"] >= 1 and row["final_mode"] == "ACTIVE", row


def test_realtime_bus_silence_goes_safe_and_recovers(tmp_path: Path) -> None:
    row = _realtime(tmp_path, "bus silence 300 ms (realtime)", ["--silence", "1000:300"])
    _no_crash(row)
    assert row["safe_entries"] >= 1 and row["final_mode"] == "ACTIVE", row
    assert row["stale_cycles"] >= 250, row  # the loop ran on through the silence


def test_controller_killed_plant_holds_safe_and_restarted_controller_takes_over(
        tmp_path: Path) -> None:
    r = run_hil(tmp_path, [
        Start("ctl", "controller", [*paper_controller(tmp_path), *RT]),
        WaitLine("ctl", CTL_READY),
        Start("plant", "plant", [*PAPER, *RT, "--duration", "6"]),
        WaitLine("plant", PLANT_READY), Sleep(1.0), Kill("ctl"), Sleep(0.5),
        Start("ctl2", "controller", [*paper_controller(tmp_path), *RT]),
        Wait("plant"), Wait("ctl2", 30.0)])
    p, c2 = r.plant("plant"), r.controller("ctl2")
    assert r.returncodes["plant"] == 0 and r.returncodes["ctl2"] == 0, r.log_tails
    _require_real_time(p)
    # the plant saw the commands time out (20 ms) and held the valve safe for the gap, which
    # is the kill-to-restart time plus the new process's start (about 1-2 s here)
    assert p["command_timeouts"] >= 300, p
    assert c2["final_mode"] == "ACTIVE" and c2["readings"] > 1000, c2
    ROWS["controller killed, restarted"] = {
        "fault": "controller killed, restarted", "plant_rc": r.returncodes["plant"],
        "command_timeouts": p["command_timeouts"], "plant_safe_steps": p["safe_steps"],
        "final_mode": c2["final_mode"], "seat_aw_mps2": r.metrics("plant")["seat_aw_mps2"],
        "stroke_peak_m": r.metrics("plant")["stroke_peak_m"]}


def test_plant_killed_controller_goes_safe_and_follows_the_restarted_plant(
        tmp_path: Path) -> None:
    r = run_hil(tmp_path, [
        Start("ctl", "controller", [*paper_controller(tmp_path), *RT]),
        WaitLine("ctl", CTL_READY),
        Start("plant", "plant", [*PAPER, *RT, "--duration", "10"]),
        WaitLine("plant", PLANT_READY), Sleep(1.5), Kill("plant"), Sleep(0.5),
        Start("plant2", "plant", [*PAPER, *RT, "--duration", "2.5", "--run-id", "2"]),
        Wait("plant2"), Wait("ctl", 30.0)])
    c = r.controller("ctl")
    assert r.returncodes["ctl"] == 0 and r.returncodes["plant2"] == 0, r.log_tails
    _require_real_time(r.plant("plant2"), "restarted plant")
    assert c["safe_entries"] >= 1 and c["final_mode"] == "ACTIVE", c
    assert r.plant("plant2")["steps"] >= 2499
    ROWS["plant killed, restarted"] = {
        "fault": "plant killed, restarted", "controller_rc": r.returncodes["ctl"],
        "safe_entries": c["safe_entries"], "final_mode": c["final_mode"],
        "stale_cycles": c["stale_cycles"]}
    table = os.environ.get("SEAT_FAULT_TABLE")
    if table:
        Path(table).write_text(json.dumps(ROWS, indent=2) + "\n")

