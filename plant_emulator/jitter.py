"""seat-bench: real-time figures of the 1 kHz loop against this machine's floor.

`seat-bench jitter --duration S --out DIR` runs, one after the other in the same invocation,
at the same period (1 ms), SCHED_FIFO priority and CPU:

1. cyclictest (Debian's rt-tests) for S seconds: the machine's wake-up latency floor;
2. the HIL: seat-controller (realtime, deadline wake by default) and seat-plant (realtime,
   paced on absolute deadlines) as separate processes on the real CAN link (python-can's
   udp_multicast inside a private network namespace, so no packet leaves the machine), for
   S seconds of plant time.

3. the transport floor: a bare ping-pong between two processes over the same bus, CPUs and
   priorities, no work (plant_emulator.pingpong), for S seconds;
4. the lean reference cycle (`../shared/bench/lean_cycle.py`, or --lean-cycle FILE): what one
   plain CPython cycle of the same work costs on this CPU at this priority;
5. the HIL again on the generic python-can path (`--link python-can` in both processes), for the
   lean path's compute against python-can's as a ratio (--no-compare-python-can skips it).

They run one after the other, not together: on the same CPU at the same priority each would
delay the other (the controller's cycle would land in cyclictest's figures).

Per cycle it records wake-up latency (actual start - deadline), compute time (first frame read
-> command sent), missed deadlines (a command sent after its period ended) from the controller,
and sensor-to-command latency (plant sends sensors -> plant receives the answer, on the plant's
clock) from the plant. DIR/jitter.json holds p50, p90, p99, p99.9 and max of each, miss counts
and rates, cyclictest's percentiles and its rate of latencies of 1 ms or more, the ratios of
ours to cyclictest's and the targets; DIR/jitter.png the two wake-up latency histograms on one
axis. Without root it still runs and lists what it could not set.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_py.core.errors import HilError, UnavailableError, UsageError
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    prepare_output_dir,
    run_command,
    write_atomic,
)
from firmware_py.runtime.timing import (
    CONTROL_PERIOD_NS,
    PERCENTILE_KEYS,
    PERCENTILES,
    percentiles,
)
from plant_emulator.harness import (
    Start,
    Step,
    Stop,
    Wait,
    WaitLine,
    netns_unavailable_reason,
    run_plan,
)
from plant_emulator.hil import READY_LINE

PERIOD_US = CONTROL_PERIOD_NS // 1000
DEFAULT_BUS = "udp_multicast:239.74.163.2"
HISTOGRAM_LIMIT_US = 10_000  # cyclictest -h: samples above land in its overflow count
# issue 14's targets (docs/TIMING.md)
COMPUTE_TARGET_P99_US = 50.0  # ... or at most LEAN_CYCLE_RATIO_TARGET x the lean cycle's p99
LEAN_CYCLE_RATIO_TARGET = 1.5
CPU_TARGET = 0.05  # of a core at 1 kHz
FLOOR_RATIO_TARGET = 1.5  # sensor-to-command over the transport floor, p50 and p99
LATE_RATE_TARGET = 0.001  # commands after the plant's window ... or at most
LATE_RATIO_TARGET = 2.0  # ... this times cyclictest's rate of waking later than the window
WAKE_RATIO_TARGET = 2.0
MISS_RATIO_TARGET = 2.0
PLANT_WINDOW_US = 800  # seat-plant's wait for the command (plant_process.py)
LEAN_CYCLE_DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "bench" / "lean_cycle.py"
LEAN_CYCLE_CYCLES = 20_000
FLOOR_PRIORITY = 80  # cyclictest's priority when the loop under test runs without one


# --- statistics ----------------------------------------------------------------------------
def histogram_percentiles(counts: np.ndarray, overflows: int, max_us: float) -> dict[str, float]:
    """Percentiles of a 1 us histogram (bin i = latencies in [i, i+1) us) whose `overflows`
    samples lie above its last bin, as cyclictest reports them: the value is the bin's lower
    edge (cyclictest truncates to whole us); a percentile among the overflows is `max_us`."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum()) + int(overflows)
    if total == 0:
        return {}
    cum = np.cumsum(counts)
    out: dict[str, float] = {}
    for p, key in zip(PERCENTILES, PERCENTILE_KEYS, strict=True):
        rank = int(np.ceil(p / 100.0 * total))
        idx = int(np.searchsorted(cum, rank))
        out[key] = float(idx) if idx < counts.size else float(max_us)
    out["max"] = float(max_us)
    out["n"] = total
    return out


def rate_at_least(counts: np.ndarray, overflows: int, limit_us: int) -> tuple[int, float]:
    """(count, fraction) of histogram samples >= `limit_us` (overflows included)."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum()) + int(overflows)
    n = int(counts[limit_us:].sum()) + int(overflows) if limit_us < counts.size else int(overflows)
    return n, (n / total if total else 0.0)


def missed_deadlines(deadline_ns: np.ndarray, sent_ns: np.ndarray,
                     period_ns: int = CONTROL_PERIOD_NS) -> np.ndarray:
    """Per cycle: True when the command went out after the cycle's period ended."""
    return np.asarray(sent_ns) > np.asarray(deadline_ns) + period_ns


def ratios(ours: dict[str, float], floor: dict[str, float]) -> dict[str, float | None]:
    """ours / floor per percentile (None where the floor is 0 or missing)."""
    out: dict[str, float | None] = {}
    for k in (*PERCENTILE_KEYS, "max"):
        if k in ours and k in floor:
            out[k] = ours[k] / floor[k] if floor[k] > 0 else None
    return out


# --- cyclictest ------------------------------------------------------------------------------
@dataclass
class CyclictestResult:
    counts: np.ndarray
    overflows: int
    max_us: float
    min_us: float
    avg_us: float

    @property
    def total(self) -> int:
        return int(self.counts.sum()) + self.overflows


_HIST_LINE = re.compile(r"^(\d+)\s+(\d+)")


def parse_cyclictest_histogram(text: str) -> CyclictestResult:
    """Parse cyclictest's -h output (one thread): "%06d %06d" bins, then the "# Total",
    "# Min/Avg/Max Latencies" and "# Histogram Overflows" lines.

    Raises:
        HilError: no histogram in the text.
    """
    bins: dict[int, int] = {}
    summary: dict[str, float] = {}
    for line in text.splitlines():
        m = _HIST_LINE.match(line)
        if m:
            bins[int(m.group(1))] = int(m.group(2))
            continue
        m = re.match(r"^#\s*(Min|Avg|Max) Latencies:\s*([\d.]+)", line)
        if m:
            summary[m.group(1)] = float(m.group(2))
            continue
        m = re.match(r"^#\s*Histogram Overflows:\s*(\d+)", line)
        if m:
            summary["overflows"] = int(m.group(1))
    if not bins:
        raise HilError("cyclictest printed no histogram (was it run with -h?)")
    counts = np.zeros(max(bins) + 1, dtype=np.int64)
    for k, v in bins.items():
        counts[k] = v
    overflows = int(summary.get("overflows", 0))
    top = float(np.nonzero(counts)[0].max()) if counts.any() else 0.0
    return CyclictestResult(counts, overflows, summary.get("Max", top), summary.get("Min", 0.0),
                            summary.get("Avg", 0.0))


def cyclictest_command(duration_s: float, priority: int | None, cpu: int | None,
                       histfile: Path) -> list[str]:
    """cyclictest at our period, priority and CPU, memory locked, histogram to a file."""
    cmd = ["cyclictest", "-m", "-i", str(PERIOD_US), "-l", str(int(duration_s * 1e6 / PERIOD_US)),
           "-h", str(HISTOGRAM_LIMIT_US), "-q", f"--histfile={histfile}"]
    if priority is not None:
        cmd += ["-p", str(priority)]
    if cpu is not None:
        cmd += ["-a", str(cpu)]
    return cmd


# --- what this process may set -------------------------------------------------------------
@dataclass
class Privileges:
    is_root: bool
    can_fifo: bool
    can_lock: bool
    notes: list[str] = field(default_factory=list)


def probe_privileges(priority: int | None) -> Privileges:
    """What the real-time setup will get: SCHED_FIFO (tried on this process and undone) and
    memory locking (RLIMIT_MEMLOCK). Lists each thing that cannot be set and why."""
    import resource

    is_root = os.geteuid() == 0
    notes: list[str] = []
    can_fifo = False
    if priority is not None:
        try:
            before = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            os.sched_setscheduler(0, before[0], before[1])
            can_fifo = True
        except (OSError, AttributeError) as err:
            notes.append(f"SCHED_FIFO {priority}: {err} (run as root or with CAP_SYS_NICE / "
                         "RLIMIT_RTPRIO): controller, plant and cyclictest run without it; "
                         "cyclictest cannot run at all")
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    can_lock = is_root or soft == resource.RLIM_INFINITY
    if not can_lock:
        notes.append(f"mlockall: RLIMIT_MEMLOCK is {soft} bytes (needs CAP_IPC_LOCK or "
                     "LimitMEMLOCK=infinity): memory is not locked")
    return Privileges(is_root, can_fifo, can_lock, notes)


# --- the run -------------------------------------------------------------------------------
@dataclass
class JitterOptions:
    duration_s: float = 30.0
    out: Path = Path("bench-jitter")
    bus: str = DEFAULT_BUS
    priority: int | None = 80
    cpu: int | None = 1
    plant_cpu: int | None = 0
    plant_priority: int | None = 79
    wake: str = "deadline"
    spin_us: int = 0
    align_us: int = 0
    lock_memory: bool = True
    gc_freeze: bool = True
    cyclictest: bool = True
    netns: bool = True
    label: str = ""
    link: str = "lean"
    transport_floor: bool = True
    lean_cycle: Path | None = LEAN_CYCLE_DEFAULT
    compare_python_can: bool = True


def _controller_args(o: JitterOptions, out: Path) -> list[str]:
    a = ["--mode", "realtime", "--wake", o.wake, "--link", o.link,
         "--duration", f"{o.duration_s + 30:g}",
         "--cycles-out", str(out / "cycles.npz"), "--spin-us", str(o.spin_us),
         "--lock-memory" if o.lock_memory else "--no-lock-memory",
         "--gc-freeze" if o.gc_freeze else "--no-gc-freeze"]
    if o.wake == "deadline":
        a += ["--align-us", str(o.align_us)]
    if o.priority is not None:
        a += ["--priority", str(o.priority)]
    if o.cpu is not None:
        a += ["--cpu", str(o.cpu)]
    return a


def _plant_args(o: JitterOptions) -> list[str]:
    a = ["--mode", "realtime", "--link", o.link, "--duration", f"{o.duration_s:g}"]
    if o.plant_priority is not None:
        a += ["--priority", str(o.plant_priority)]
    if o.plant_cpu is not None:
        a += ["--cpu", str(o.plant_cpu)]
    return a


def hil_plan(o: JitterOptions, out: Path) -> list[Step]:
    """The controller, then the plant once the controller's bus is open; both run to the end."""
    return [Start("controller", "controller", _controller_args(o, out)),
            WaitLine("controller", READY_LINE, 30.0),
            Start("plant", "plant", _plant_args(o)),
            Wait("plant", o.duration_s + 120.0),
            Wait("controller", 60.0)]


def _refusals_from_log(path: Path, who: str) -> list[str]:
    if not path.exists():
        return []
    m = re.search(r"not applied: (.*)", path.read_text())
    return [f"{who}: {r.strip()}" for r in m.group(1).split(";")] if m else []


def run_cyclictest(o: JitterOptions, out: Path) -> tuple[CyclictestResult | None, str]:
    if shutil.which("cyclictest") is None:
        return None, "cyclictest not found (Debian package rt-tests; scripts/ci-system-deps.sh)"
    hist = out / "cyclictest.hist"
    # the floor is always measured at a real-time priority, also when our loop runs without
    cmd = cyclictest_command(o.duration_s, o.priority or FLOOR_PRIORITY, o.cpu, hist)
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not hist.exists():
        msg = (proc.stderr or proc.stdout).strip().replace("\n", " ")
        return None, f"cyclictest could not run ({shlex.join(cmd)}): {msg}"
    return parse_cyclictest_histogram(hist.read_text()), ""


def _sched_args(priority: int | None, cpu: int | None) -> list[str]:
    return ([*(["--priority", str(priority)] if priority is not None else []),
             *(["--cpu", str(cpu)] if cpu is not None else [])])


def run_transport_floor(o: JitterOptions, out: Path) -> dict[str, object]:
    """The bare ping-pong (plant_emulator.pingpong): echo where the controller runs, ping where
    the plant runs, same bus and priorities; {} with the reason in "error" if it failed."""
    from plant_emulator.pingpong import READY_LINE as ECHO_READY

    floor_out = out / "transport-floor"
    floor_out.mkdir(exist_ok=True)
    result_file = floor_out / "pingpong.json"
    echo_file = floor_out / "echo.json"
    result_file.unlink(missing_ok=True)
    echo_file.unlink(missing_ok=True)
    plan: list[Step] = [
        Start("echo", "pingpong", ["echo", "--out", str(echo_file),
                                   *_sched_args(o.priority, o.cpu)]),
        WaitLine("echo", ECHO_READY, 30.0),
        Start("ping", "pingpong", ["ping", "--duration", f"{o.duration_s:g}", "--out",
                                   str(result_file), "--window-us", str(PLANT_WINDOW_US),
                                   *_sched_args(o.plant_priority, o.plant_cpu)]),
        Wait("ping", o.duration_s + 60.0),
        Stop("echo")]
    result = run_plan(floor_out, plan, bus=o.bus, netns=o.netns)
    if result.interrupted:
        raise KeyboardInterrupt
    if result.error is not None or not result_file.exists():
        return {"error": result.error or "no pingpong.json"}
    floor = dict(json.loads(result_file.read_text()))
    if echo_file.exists():  # the echo's CPU use: the floor beside the controller's
        floor["echo_cpu_use_at_1khz"] = json.loads(echo_file.read_text()).get("cpu_use_at_1khz")
    return floor


_LEAN_LINE = re.compile(r"p50 ([\d.]+) us, p99 ([\d.]+) us, p99\.9 ([\d.]+) us \((\d+) cycles")


def run_lean_cycle(o: JitterOptions) -> tuple[dict[str, float] | None, str]:
    """The lean reference cycle on the controller's CPU at its priority."""
    path = o.lean_cycle
    if path is None:
        return None, "lean reference cycle: skipped (--no-lean-cycle)"
    if not path.is_file():
        return None, f"lean reference cycle: {path} not found (--lean-cycle FILE)"
    priority, cpu = o.priority, o.cpu

    def place() -> None:  # in the child, before exec
        if cpu is not None:
            os.sched_setaffinity(0, {cpu})
        if priority is not None:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    proc = subprocess.run([sys.executable, str(path), str(LEAN_CYCLE_CYCLES)],
                          capture_output=True, text=True, check=False, preexec_fn=place,
                          timeout=300)
    m = _LEAN_LINE.search(proc.stdout)
    if proc.returncode != 0 or m is None:
        return None, f"lean reference cycle failed: {(proc.stderr or proc.stdout)[-300:]}"
    return {"p50": float(m.group(1)), "p99": float(m.group(2)), "p99_9": float(m.group(3)),
            "n": int(m.group(4))}, ""


def run_hil(o: JitterOptions, out: Path) -> None:
    """The HIL half of the benchmark through the one harness (plant_emulator.harness)."""
    result = run_plan(out, hil_plan(o, out), bus=o.bus, netns=o.netns)
    if result.interrupted:
        raise KeyboardInterrupt
    if result.error is not None or not (out / "controller.json").exists():
        raise HilError(f"the HIL run failed: {result.error or 'no controller.json'} "
                       + " ".join(t[-400:] for t in result.log_tails.values()))


def summarise(o: JitterOptions, out: Path, ct: CyclictestResult | None,
              not_set: list[str]) -> dict[str, object]:
    """jitter.json from the run's files (controller.json, cycles.npz, plant/plant.json)."""
    ctl = json.loads((out / "controller.json").read_text())
    cyc = np.load(out / "cycles.npz")
    plant_path = out / "plant" / "plant.json"
    plant = json.loads(plant_path.read_text()) if plant_path.exists() else {}
    # the cycles before the plant's first reading (INIT on the watchdog deadline while the
    # plant starts, which can take seconds) are not the loop under test: judged from the
    # cycle before the first one that answered a later step than the first record's
    echo = cyc["echo_step"] if "echo_step" in cyc.files else np.zeros(0, dtype=np.int64)
    changed = np.nonzero(echo != echo[0])[0] if echo.size else np.zeros(0, dtype=np.int64)
    first = max(int(changed[0]) - 1, 0) if changed.size else 0
    wake_us = cyc["wakeup_ns"][first:] / 1e3
    compute_us = cyc["compute_ns"][first:] / 1e3
    is_missed = missed_deadlines(cyc["deadline_ns"][first:], cyc["sent_ns"][first:])
    n = int(is_missed.size)
    steps = int(plant.get("steps", 0))
    lost = int(plant.get("frames_lost", 0))
    ours: dict[str, object] = {
        "cycles": n,
        "cycles_before_the_plant": first,
        "wakeup_latency_us": percentiles(wake_us) if o.wake == "deadline" else {},
        "compute_us": percentiles(compute_us),
        "sensor_to_command_us": plant.get("command_latency_us", {}),
        "missed_deadlines": int(is_missed.sum()),
        "miss_rate": float(is_missed.mean()) if n else 0.0,
        "skipped_periods": ctl.get("overruns", 0),
        "stale_cycles": ctl.get("stale_cycles", 0),
        "plant_steps": steps,
        "plant_commands_late_or_lost": lost,
        "plant_late_rate": lost / steps if steps else None,
        "plant_overruns": plant.get("overruns"),
        "final_mode": ctl.get("final_mode"),
        "core_build": ctl.get("core_build"),
        "process": ctl.get("process", {}),
        "cpu_use_at_1khz": ctl.get("process", {}).get("cpu_fraction"),
    }
    floor: dict[str, object] = {}
    if ct is not None:
        over_n, over_rate = rate_at_least(ct.counts, ct.overflows, PERIOD_US)
        floor = {"wakeup_latency_us": histogram_percentiles(ct.counts, ct.overflows, ct.max_us),
                 "avg_us": ct.avg_us, "cycles": ct.total,
                 "latencies_at_least_1ms": over_n, "rate_at_least_1ms": over_rate}
    if ct is not None:
        late_n, late_rate = rate_at_least(ct.counts, ct.overflows, PLANT_WINDOW_US)
        floor["latencies_later_than_window"] = late_n
        floor["rate_later_than_window"] = late_rate
    result: dict[str, object] = {"settings": _settings(o), "not_set": not_set,
                                 "controller": ours, "cyclictest": floor}
    result["ratios"] = _ratios(ours, floor)
    return result


def compute_ratio(lean: dict, generic: dict) -> dict[str, float | None]:
    """python-can's compute over the lean path's, per percentile (the same run)."""
    return ratios(generic.get("compute_us", {}), lean.get("compute_us", {}))


def add_references(result: dict, transport_floor: dict, lean_cycle: dict | None,
                   python_can: dict | None) -> dict:
    """The references run beside the HIL, their ratios, and the targets judged on them."""
    ours = result["controller"]
    result["transport_floor"] = transport_floor
    result["lean_cycle_us"] = lean_cycle or {}
    result["python_can"] = python_can or {}
    ratios_ = result["ratios"]
    floor_lat = transport_floor.get("latency_us") or {}
    s2c = ours.get("sensor_to_command_us") or {}
    if floor_lat and s2c:
        ratios_["sensor_to_command_over_transport_floor"] = ratios(s2c, floor_lat)
    if lean_cycle:
        ratios_["compute_over_lean_cycle"] = ratios(ours["compute_us"], lean_cycle)
    if python_can:
        ratios_["python_can_compute_over_lean"] = compute_ratio(ours, python_can)
    echo_cpu, cpu = transport_floor.get("echo_cpu_use_at_1khz"), ours.get("cpu_use_at_1khz")
    if echo_cpu and cpu is not None:
        ratios_["cpu_use_over_transport_floor_echo"] = cpu / echo_cpu
    result["targets"] = targets(ours, result["cyclictest"], floor_lat, lean_cycle)
    return result


def _settings(o: JitterOptions) -> dict[str, object]:
    return {"label": o.label, "duration_s": o.duration_s, "period_us": PERIOD_US, "bus": o.bus,
            "priority": o.priority, "cpu": o.cpu, "plant_priority": o.plant_priority,
            "plant_cpu": o.plant_cpu, "wake": o.wake, "spin_us": o.spin_us,
            "align_us": o.align_us if o.wake == "deadline" else None, "link": o.link,
            "lock_memory": o.lock_memory, "gc_freeze": o.gc_freeze,
            "order": "cyclictest, the transport floor, the lean cycle, the HIL on python-can, "
                     "the HIL on the chosen link; same CPUs, period and priorities"}


def _ratios(ours: dict, floor: dict) -> dict[str, object]:
    if not floor:
        return {}
    out: dict[str, object] = {"wakeup_latency": ratios(ours["wakeup_latency_us"],
                                                       floor["wakeup_latency_us"])}
    rate = floor["rate_at_least_1ms"]
    out["miss_rate_over_cyclictest_1ms_rate"] = ours["miss_rate"] / rate if rate else None
    return out


def targets(ours: dict, floor: dict, transport_floor: dict | None = None,
            lean_cycle: dict | None = None) -> dict[str, object]:
    """Issue 14's targets, each with the figures it was judged on (met None: not judged)."""
    t: dict[str, object] = {}
    comp = ours["compute_us"]
    comp_p99 = comp.get("p99")
    limit = COMPUTE_TARGET_P99_US
    if lean_cycle and lean_cycle.get("p99"):
        # the noisier the machine, the higher the lean cycle's p99: the larger of the two
        limit = max(limit, LEAN_CYCLE_RATIO_TARGET * lean_cycle["p99"])
    t["compute_p99"] = {"value_us": comp_p99, "limit_us": limit,
                        "rule": f"<= {COMPUTE_TARGET_P99_US:g} us or <= "
                                f"{LEAN_CYCLE_RATIO_TARGET:g} x the lean cycle's p99",
                        "met": None if comp_p99 is None else comp_p99 <= limit}
    cpu = ours.get("cpu_use_at_1khz")
    t["cpu_use_at_1khz"] = {"value": cpu, "limit": CPU_TARGET,
                            "met": None if cpu is None else cpu <= CPU_TARGET}
    s2c = ours.get("sensor_to_command_us") or {}
    if transport_floor and s2c:
        for k in ("p50", "p99"):
            lim = FLOOR_RATIO_TARGET * transport_floor[k]
            t[f"sensor_to_command_{k}_le_1.5x_transport_floor"] = {
                "value_us": s2c[k], "limit_us": lim, "met": s2c[k] <= lim}
    late = ours.get("plant_late_rate")
    if late is not None:
        lim = LATE_RATE_TARGET
        if floor:
            lim = max(lim, LATE_RATIO_TARGET * floor["rate_later_than_window"])
        t["commands_after_window"] = {
            "value": late, "limit": lim,
            "rule": f"<= {100 * LATE_RATE_TARGET:g} % or <= {LATE_RATIO_TARGET:g} x cyclictest's "
                    f"rate of waking more than {PLANT_WINDOW_US} us late",
            "met": late <= lim}
    wake = ours["wakeup_latency_us"].get("p99")
    if floor and wake is not None:
        lim = WAKE_RATIO_TARGET * floor["wakeup_latency_us"]["p99"]
        t["wakeup_p99_le_2x_cyclictest"] = {"value_us": wake, "limit_us": lim,
                                            "met": wake <= lim}
    if floor:
        # a rate of 0 in cyclictest: one of its cycles is the resolution of the comparison
        ct_rate = max(floor["rate_at_least_1ms"], 1.0 / max(floor["cycles"], 1))
        lim = MISS_RATIO_TARGET * ct_rate
        t["miss_rate_le_2x_cyclictest_1ms_rate"] = {"value": ours["miss_rate"], "limit": lim,
                                                    "met": ours["miss_rate"] <= lim}
    return t


def plot(out: Path, wake_us: np.ndarray | None, ct: CyclictestResult | None,
         title: str) -> Path | None:
    """Wake-up latency histograms, ours and cyclictest's, on one log-count axis."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    if ct is None and (wake_us is None or wake_us.size == 0):
        return None
    fig, ax = plt.subplots(figsize=(8, 4.5))
    top = 0.0
    if ct is not None:
        k = np.nonzero(ct.counts)[0]
        top = max(top, float(k.max()) if k.size else 0.0)
    if wake_us is not None and wake_us.size:
        top = max(top, float(np.percentile(wake_us, 99.99)))
    top = min(max(top * 1.1, 50.0), 2.0 * PERIOD_US)
    edges = np.arange(0.0, top + 2.0, 2.0)
    if ct is not None:
        c = ct.counts[: int(edges[-1])]
        per_bin = np.add.reduceat(c, np.arange(0, c.size, 2)) if c.size else c
        ax.stairs(per_bin[: edges.size - 1], edges[: per_bin[: edges.size - 1].size + 1],
                  label=f"cyclictest ({ct.total} cycles)", color="tab:gray", fill=True, alpha=0.6)
    if wake_us is not None and wake_us.size:
        h, _ = np.histogram(np.clip(wake_us, 0, None), bins=edges)
        ax.stairs(h, edges, label=f"seat-controller ({wake_us.size} cycles)", color="tab:red",
                  linewidth=1.5)
    ax.set_yscale("log")
    ax.set_xlabel("wake-up latency: actual start - deadline [us] (2 us bins)")
    ax.set_ylabel("cycles")
    ax.set_title(title)
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    path = out / "jitter.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_jitter(o: JitterOptions) -> dict[str, object]:
    out = o.out
    out.mkdir(parents=True, exist_ok=True)
    for name in ("controller.json", "cycles.npz", "cyclictest.hist", "jitter.json"):
        (out / name).unlink(missing_ok=True)
    priv = probe_privileges(o.priority)
    not_set = list(priv.notes)
    if not priv.can_fifo:
        o.priority = None
        o.plant_priority = None
    ct: CyclictestResult | None = None
    if o.cyclictest:
        ct, why = run_cyclictest(o, out)
        if ct is None:
            not_set.append(why)
    if o.netns and netns_unavailable_reason() is not None:
        raise UnavailableError(f"{netns_unavailable_reason()}: needed for the private network "
                         "namespace; pass --no-netns only on a bus that cannot leave the machine")
    floor_result: dict[str, object] = {}
    lean: dict[str, float] | None = None
    generic: dict | None = None
    try:
        if o.transport_floor:
            floor_result = run_transport_floor(o, out)
            if "error" in floor_result:
                not_set.append(f"transport floor: {floor_result['error']}")
        lean, why = run_lean_cycle(o)
        if lean is None:
            not_set.append(why)
        if o.compare_python_can and o.link == "lean":
            other = dataclasses.replace(o, link="python-can", out=out / "python-can")
            other.out.mkdir(exist_ok=True)
            run_hil(other, other.out)
            generic = dict(summarise(other, other.out, None, [])["controller"])  # type: ignore[call-overload]
        run_hil(o, out)
    except KeyboardInterrupt:
        # an interrupted run leaves its report, marked so, with what it had (no loop figures:
        # the controller's files are written only at its end)
        write_atomic(out / "jitter.json", json.dumps(
            {"interrupted": True, "label": o.label, "duration_s": o.duration_s,
             "cyclictest_max_us": ct.max_us if ct is not None else None,
             "transport_floor": floor_result, "lean_cycle_us": lean or {},
             "not_set": not_set}, indent=2) + "\n")
        raise
    not_set += _refusals_from_log(out / "controller.log", "seat-controller")
    not_set += _refusals_from_log(out / "plant.log", "seat-plant")
    result = summarise(o, out, ct, sorted(set(not_set), key=not_set.index))
    add_references(result, floor_result, lean, generic)
    cyc = np.load(out / "cycles.npz")
    first = int(result["controller"]["cycles_before_the_plant"])  # type: ignore[index]
    wake = cyc["wakeup_ns"][first:] / 1e3 if o.wake == "deadline" else None
    png = plot(out, wake, ct, f"1 kHz wake-up latency, {o.duration_s:g} s each"
               + (f" ({o.label})" if o.label else ""))
    result["histogram_png"] = str(png) if png else None
    result["interrupted"] = False
    write_atomic(out / "jitter.json", json.dumps(result, indent=2) + "\n")
    return result


def format_summary(r: dict) -> str:
    c, f = r["controller"], r["cyclictest"]
    lines = []

    def row(name: str, d: dict) -> None:
        if d:
            g = {k: d.get(k, float("nan")) for k in (*PERCENTILE_KEYS, "max")}
            lines.append(f"  {name:28s} p50 {g['p50']:8.1f}  p90 {g['p90']:8.1f}  "
                         f"p99 {g['p99']:8.1f}  p99.9 {g['p99_9']:8.1f}  max {g['max']:9.1f} us")

    row("wake-up latency", c["wakeup_latency_us"])
    if f:
        row("cyclictest latency", f["wakeup_latency_us"])
    row("compute", c["compute_us"])
    row("sensor-to-command (plant)", c["sensor_to_command_us"])
    tf = r.get("transport_floor", {}).get("latency_us") or {}
    row("transport floor (ping-pong)", tf)
    lean = r.get("lean_cycle_us") or {}
    if lean:
        lines.append(f"  {'lean reference cycle':28s} p50 {lean['p50']:8.1f}  "
                     f"p99 {lean['p99']:8.1f}  p99.9 {lean['p99_9']:8.1f} us")
    pc = r.get("python_can") or {}
    if pc:
        row("compute, python-can path", pc["compute_us"])
    for name, key in (("sensor-to-command / floor", "sensor_to_command_over_transport_floor"),
                      ("compute / lean cycle", "compute_over_lean_cycle"),
                      ("python-can / lean compute", "python_can_compute_over_lean")):
        q = r["ratios"].get(key)
        if q:
            lines.append(f"  {name:28s} p50 {q.get('p50') or 0:.2f}x  p99 {q.get('p99') or 0:.2f}x")
    lines.append(f"  missed deadlines {c['missed_deadlines']} of {c['cycles']} "
                 f"({100 * c['miss_rate']:.3f} %); plant: {c['plant_commands_late_or_lost']} "
                 f"commands late or lost of {c['plant_steps']}")
    if f:
        lines.append(f"  cyclictest >= 1 ms: {f['latencies_at_least_1ms']} of {f['cycles']} "
                     f"({100 * f['rate_at_least_1ms']:.3f} %)")
    if c["cpu_use_at_1khz"] is not None:
        echo_cpu = r.get("transport_floor", {}).get("echo_cpu_use_at_1khz")
        lines.append(f"  controller CPU use at 1 kHz: {100 * c['cpu_use_at_1khz']:.1f} %"
                     + (f" (the transport floor's echo: {100 * echo_cpu:.1f} %)"
                        if echo_cpu is not None else ""))
    for k, t in r["targets"].items():
        lines.append(f"  target {k}: {t}")
    for n in r["not_set"]:
        lines.append(f"  not set: {n}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="seat-bench", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    sub = p.add_subparsers(dest="command", required=True)
    j = sub.add_parser("jitter", help="1 kHz loop against the plant, beside cyclictest",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    j.add_argument("--duration", type=float, default=30.0, help="seconds of each run")
    j.add_argument("--out", type=Path, required=True, help="directory for jitter.json/png")
    j.add_argument("--bus", default=DEFAULT_BUS, help=f"bus spec (default {DEFAULT_BUS})")
    j.add_argument("--priority", type=_priority, default=80,
                   help="SCHED_FIFO priority of the controller and cyclictest ('none': leave "
                   "the scheduler alone)")
    j.add_argument("--cpu", type=_cpu, default=1, help="CPU of the controller and cyclictest "
                   "('none': not pinned)")
    j.add_argument("--plant-priority", type=_priority, default=79,
                   help="SCHED_FIFO priority of the plant ('none')")
    j.add_argument("--plant-cpu", type=_cpu, default=0, help="CPU of the plant ('none')")
    j.add_argument("--wake", choices=("deadline", "frame"), default="deadline",
                   help="controller wake: absolute deadline, or on the CAN socket")
    j.add_argument("--spin-us", type=int, default=0, help="busy-wait before each deadline")
    j.add_argument("--align-us", type=int, default=0,
                   help="deadline wake: our deadlines this long after the plant's sampling")
    j.add_argument("--lock-memory", action=argparse.BooleanOptionalAction, default=True)
    j.add_argument("--gc-freeze", action=argparse.BooleanOptionalAction, default=True)
    j.add_argument("--cyclictest", action=argparse.BooleanOptionalAction, default=True,
                   help="run cyclictest first (default)")
    j.add_argument("--netns", action=argparse.BooleanOptionalAction, default=True,
                   help="run the HIL in a private network namespace (default; needed for "
                   "udp_multicast so that no packet leaves the machine)")
    j.add_argument("--label", default="", help="a name for this setting (the matrix)")
    j.add_argument("--link", choices=("lean", "python-can"), default="lean",
                   help="frame path of the HIL under test (default lean)")
    j.add_argument("--transport-floor", action=argparse.BooleanOptionalAction, default=True,
                   help="run the bare ping-pong over the same bus (default)")
    j.add_argument("--lean-cycle", type=Path, default=LEAN_CYCLE_DEFAULT, metavar="FILE",
                   help=f"the lean reference cycle to run beside (default {LEAN_CYCLE_DEFAULT})")
    j.add_argument("--no-lean-cycle", dest="lean_cycle", action="store_const", const=None,
                   help="do not run the lean reference cycle")
    j.add_argument("--compare-python-can", action=argparse.BooleanOptionalAction, default=True,
                   help="also run the HIL on the python-can path, for the compute ratio")
    add_common_options(j, is_subcommand=True)
    return p


def _priority(text: str) -> int | None:
    if text.lower() == "none":
        return None
    v = int(text)
    if not 1 <= v <= 99:
        raise argparse.ArgumentTypeError(f"priority must be 1..99 or 'none', got {v}")
    return v


def _cpu(text: str) -> int | None:
    return None if text.lower() == "none" else int(text)


def _run(args: argparse.Namespace) -> int:
    if args.duration <= 0:
        raise UsageError(f"--duration: must be > 0 s, got {args.duration:g}")
    prepare_output_dir(args.out, "--out")
    o = JitterOptions(duration_s=args.duration, out=args.out, bus=args.bus,
                      priority=args.priority, cpu=args.cpu, plant_cpu=args.plant_cpu,
                      plant_priority=args.plant_priority, wake=args.wake, spin_us=args.spin_us,
                      align_us=args.align_us, lock_memory=args.lock_memory,
                      gc_freeze=args.gc_freeze, cyclictest=args.cyclictest, netns=args.netns,
                      label=args.label, link=args.link, transport_floor=args.transport_floor,
                      lean_cycle=args.lean_cycle, compare_python_can=args.compare_python_can)
    t0 = time.monotonic()
    result = run_jitter(o)
    print(f"seat-bench jitter: {o.out / 'jitter.json'} ({time.monotonic() - t0:.0f} s)")
    print(format_summary(result))
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-bench", build_parser, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
