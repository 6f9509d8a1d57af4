"""seat-controller: the 1 kHz firmware loop on a CAN bus.

Modes (`[loop] mode`, or --mode):

* realtime, wake = "frame" (default): each cycle starts when the plant's sensor reading of a
  step is complete (the sensor frames are the sampling instant, sent on the plant's absolute
  1 kHz deadlines), and the command goes out at once. An absolute deadline one period and a
  half after the last cycle is the watchdog: if it passes with no reading, a stale cycle runs
  (the safety monitor counts it; five in a row and the seat goes SAFE), and the next deadline
  is one period later on the same grid.
* realtime, wake = "deadline": sleep to each absolute deadline (clock_nanosleep, optional
  spin), drain what has arrived without blocking, run one cycle. Overrun policy: skip (see
  firmware_py.runtime.timing).
* lockstep: the plant is the time master; each complete reading is one step and is answered
  at once; no clock is involved, so a HIL run gives the same numbers on any machine.

At exit (SIGTERM, SIGINT, --duration, or the plant's sync frame saying it stopped) it writes
--stats-out (JSON): cycles, overruns, stale cycles, missed deadlines, counters, compute-time and
wake-up latency percentiles, CPU use, page faults and context switches during the loop; and
--cycles-out (.npz): per cycle the deadline, the wake-up latency, the compute time (first frame
read -> command sent), the send time and the miss flag (command sent after the period ended).
All times are CLOCK_MONOTONIC, so they line up with the plant's on the same machine.
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from firmware_py.app import ControllerApp, CycleOutput
from firmware_py.core.errors import SeatError
from firmware_py.core.signals import FaultCode, Mode
from firmware_py.link.codec import (
    ECU_RX_NAMES,
    HIL_SYNC,
    FrameCodec,
    load_database,
)
from firmware_py.runtime.config import FirmwareConfig, load_config
from firmware_py.runtime.sdnotify import Notifier
from firmware_py.runtime.timing import (
    CONTROL_PERIOD_NS,
    CONTROL_PERIOD_S,
    RateKeeper,
    setup_realtime,
)

if TYPE_CHECKING:  # typing only: `can` is imported by canlink alone, at run time
    from firmware_py.link.canlink import CanLink

MAX_RECORDED_CYCLES = 1 << 22  # ~70 min at 1 kHz of compute-time samples, preallocated
GRID_READINGS = 200  # readings observed to place the deadline grid on the plant's (--align-us)
GRID_QUANTILE = 0.95  # ... after this fraction of their arrivals
GRID_WARMUP = 300  # readings ignored first: the plant's first steps run late


class Loop:
    """The controller process's loop around `ControllerApp` and a `CanLink`."""

    def __init__(self, config: FirmwareConfig, link: CanLink, record: int = MAX_RECORDED_CYCLES):
        self.config = config
        self.link = link
        self.app = ControllerApp(config.controller, config.safety, period_s=CONTROL_PERIOD_S)
        self.running = True
        self.compute_ns = np.zeros(min(record, MAX_RECORDED_CYCLES), dtype=np.int64)
        self.wakeup_ns = np.zeros_like(self.compute_ns)
        self.deadline_ns = np.zeros_like(self.compute_ns)  # the cycle's deadline (its start)
        self.sent_ns = np.zeros_like(self.compute_ns)  # when its command went out
        self.echo_step = np.zeros(self.compute_ns.size, dtype=np.int32)
        self.missed_deadlines = 0  # commands sent after their period ended
        self.align_ns: int | None = None  # deadline wake: grid this long after the readings
        self.grid_arrival_us: dict[str, float] = {}  # reading arrivals, relative to the earliest
        self._usage0: resource.struct_rusage | None = None
        self._usage1: resource.struct_rusage | None = None
        self._cpu0_s = 0.0
        self._cpu1_s = 0.0
        self.stopped_ns = 0
        self.n_recorded = 0
        self.plant_stopped = False
        self.notifier = Notifier() if config.loop.watchdog else None
        self.rate: RateKeeper | None = None
        self.status_counter = 0
        self.started_ns = 0

    # --- one cycle ----------------------------------------------------------------------------
    def _offer(self, frames: list) -> None:
        for _, frame in frames:
            if frame.name == HIL_SYNC and not frame.signals.get("Running", 1):
                self.plant_stopped = True
            self.app.on_frame(frame)

    def _run_cycle(self, t0_ns: int, wake_latency_ns: int, deadline_ns: int) -> CycleOutput:
        """One cycle; `deadline_ns` is the instant the cycle was due (its period ends one
        period later: a command sent after that is a missed deadline)."""
        out = self.app.cycle()
        self.link.send_command(out.spool_command_m, int(out.mode), out.echo_step % 65536)
        sent = time.monotonic_ns()
        if sent > deadline_ns + CONTROL_PERIOD_NS:
            self.missed_deadlines += 1
        i = self.n_recorded
        if i < self.compute_ns.size:
            self.compute_ns[i] = sent - t0_ns
            self.wakeup_ns[i] = wake_latency_ns
            self.deadline_ns[i] = deadline_ns
            self.sent_ns[i] = sent
            self.echo_step[i] = out.echo_step
            self.n_recorded = i + 1
        self.status_counter += 1
        if self.status_counter >= self.config.loop.status_every_cycles:
            self.status_counter = 0
            d = out.diagnostics
            phi = d.phi if d is not None and d.phi == d.phi else 0.0
            s = d.s if d is not None and d.s == d.s else 0.0
            overruns = self.rate.overruns if self.rate is not None else 0
            self.link.send_status(int(out.mode), int(out.fault), phi, s, min(overruns, 65535))
            if self.notifier is not None and self._is_healthy(out):
                self.notifier.watchdog()
        return out

    def _is_healthy(self, out: CycleOutput) -> bool:
        """The watchdog is fed only while the loop runs and its own law is sound: a SAFE for an
        INTERNAL fault (the law raised or gave a non-finite force) starves it, so systemd
        restarts the process; a SAFE caused by the bus or the sensors does not (a restart
        cannot mend the wiring, and the loop is doing its job: holding the seat safe)."""
        return self.running and not (out.mode is Mode.SAFE and out.fault is FaultCode.INTERNAL)

    # --- the three modes --------------------------------------------------------------------
    def run(self, duration_s: float | None = None) -> None:
        mode = self.config.loop.mode
        self.started_ns = time.monotonic_ns()
        end_ns = None if duration_s is None else self.started_ns + int(duration_s * 1e9)
        if self.notifier is not None:
            self.notifier.ready()
        self._usage0 = resource.getrusage(resource.RUSAGE_SELF)
        self._cpu0_s = time.process_time()
        try:
            if mode == "lockstep":
                self._run_lockstep(end_ns)
            elif self.config.loop.wake == "frame":
                self._run_frame_wake(end_ns)
            else:
                self._run_deadline(end_ns)
        finally:
            self._cpu1_s = time.process_time()
            self._usage1 = resource.getrusage(resource.RUSAGE_SELF)
            self.stopped_ns = time.monotonic_ns()

    def _done(self, end_ns: int | None) -> bool:
        return (not self.running or self.plant_stopped
                or (end_ns is not None and time.monotonic_ns() >= end_ns))

    def _run_lockstep(self, end_ns: int | None) -> None:
        timeout = self.config.loop.lockstep_timeout_s
        while not self._done(end_ns):
            item = self.link.recv(timeout)
            if item is None:
                if self.app.counters.readings > 0:
                    break  # the plant has gone quiet: the run is over
                continue
            t0 = time.monotonic_ns()
            self._offer([item])
            if self.app.has_reading:
                self._run_cycle(t0, 0, t0)

    def _run_frame_wake(self, end_ns: int | None) -> None:
        period = CONTROL_PERIOD_NS
        self.rate = RateKeeper(period_ns=period)  # counts only; deadlines kept here
        deadline = time.monotonic_ns() + period + period // 2
        while not self._done(end_ns):
            now = time.monotonic_ns()
            if now >= deadline:
                # watchdog deadline passed without a reading: a stale cycle on the grid
                late = now - deadline
                skipped = late // period
                if skipped:
                    self.rate.overruns += skipped
                due = deadline + skipped * period
                deadline += (skipped + 1) * period
                self._run_cycle(now, late, due)
                continue
            item = self.link.recv((deadline - now) / 1e9)
            if item is None:
                continue
            t0 = time.monotonic_ns()
            self._offer([item])
            if self.app.has_reading:
                self._offer(self.link.drain())
                self._run_cycle(t0, 0, t0)
                deadline = t0 + period + period // 2

    def _run_deadline(self, end_ns: int | None) -> None:
        loop = self.config.loop
        self.rate = RateKeeper(period_ns=CONTROL_PERIOD_NS, spin_ns=loop.spin_us * 1000)
        origin_ns = self._plant_grid_origin(end_ns) if self.align_ns is not None else None
        self.rate.start()
        if origin_ns is not None and self.align_ns is not None:
            # the plant samples on its own absolute 1 kHz grid (same CLOCK_MONOTONIC, same
            # period, so no drift): put ours a fixed offset after it, not at a random phase
            now = time.monotonic_ns()
            k = (now - origin_ns - self.align_ns) // CONTROL_PERIOD_NS + 1
            self.rate.next_deadline_ns = origin_ns + k * CONTROL_PERIOD_NS + self.align_ns
        while not self._done(end_ns):
            deadline = self.rate.wait()
            t0 = time.monotonic_ns()
            self._offer(self.link.drain())
            self._run_cycle(t0, self.rate.last_wakeup_latency_ns, deadline)
            self.rate.finish_cycle()

    def _plant_grid_origin(self, end_ns: int | None) -> int | None:
        """Where the plant's readings land on our clock, as a time on their 1 ms grid: the
        GRID_QUANTILE of the arrival phases of GRID_READINGS readings, after GRID_WARMUP
        readings (the plant's first steps are late and skip periods). A reading that arrives
        after our wake-up is answered a period late, so the grid sits after most arrivals,
        not after the earliest. None: the run ended first."""
        period = CONTROL_PERIOD_NS
        arrivals: list[int] = []
        seen = 0
        while len(arrivals) < GRID_READINGS and not self._done(end_ns):
            item = self.link.recv(0.1)
            if item is None:
                continue
            self._offer([item])
            if self.app.has_reading:
                self.app.discard_reading()  # not answered: the loop has not started
                seen += 1
                if seen > GRID_WARMUP:
                    arrivals.append(time.monotonic_ns())
        if not arrivals:
            return None
        # phases on the grid, centred twice so that none straddles the wrap at one period
        ref = arrivals[0]
        for _ in range(2):
            phases = sorted((t - ref + period // 2) % period - period // 2 for t in arrivals)
            ref += phases[len(phases) // 2]
        base = phases[0]
        self.grid_arrival_us = {f"p{int(q * 100)}": (phases[int(q * (len(phases) - 1))] - base)
                                / 1e3 for q in (0.5, 0.9, 0.99)}
        return ref - phases[len(phases) // 2] + phases[int(GRID_QUANTILE * (len(phases) - 1))]

    # --- report ---------------------------------------------------------------------------
    def stats(self) -> dict[str, object]:
        n = self.n_recorded
        comp = self.compute_ns[:n] / 1e3
        wake = self.wakeup_ns[:n] / 1e3

        def pct(a: np.ndarray) -> dict[str, float]:
            if a.size == 0:
                return {}
            q = np.percentile(a, [50, 90, 99, 99.9])
            return {"p50": float(q[0]), "p90": float(q[1]), "p99": float(q[2]),
                    "p99_9": float(q[3]), "max": float(a.max())}

        c = self.app.counters
        end = self.stopped_ns or time.monotonic_ns()
        elapsed = (end - self.started_ns) / 1e9 if self.started_ns else 0.0
        return {
            "mode": self.config.loop.mode, "wake": self.config.loop.wake,
            "elapsed_s": elapsed, "cycles": c.cycles, "readings": c.readings,
            "stale_cycles": c.stale_cycles, "e2e_dropped": c.e2e_dropped,
            "overruns": self.rate.overruns if self.rate is not None else 0,
            "missed_deadlines": self.missed_deadlines,
            "safe_entries": self.app.safety.safe_entries, "final_mode": self.app.safety.mode.name,
            "compute_us": pct(comp), "wakeup_latency_us": pct(wake),
            "link": self.link.counters,
            "process": self._process_usage(elapsed),
            "grid_arrival_us": self.grid_arrival_us,
        }

    def _process_usage(self, elapsed_s: float) -> dict[str, float]:
        """CPU time, page faults and context switches of the whole process over the loop."""
        u0, u1 = self._usage0, self._usage1
        if u0 is None or u1 is None or elapsed_s <= 0:
            return {}
        cpu_s = self._cpu1_s - self._cpu0_s
        return {"cpu_s": cpu_s, "cpu_fraction": cpu_s / elapsed_s,
                "user_s": u1.ru_utime - u0.ru_utime, "system_s": u1.ru_stime - u0.ru_stime,
                "minor_faults": u1.ru_minflt - u0.ru_minflt,
                "major_faults": u1.ru_majflt - u0.ru_majflt,
                "voluntary_switches": u1.ru_nvcsw - u0.ru_nvcsw,
                "involuntary_switches": u1.ru_nivcsw - u0.ru_nivcsw}

    def save_cycles(self, path: Path) -> None:
        """Per-cycle arrays (ns, CLOCK_MONOTONIC) to an .npz."""
        n = self.n_recorded
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path, deadline_ns=self.deadline_ns[:n], wakeup_ns=self.wakeup_ns[:n],
            compute_ns=self.compute_ns[:n], sent_ns=self.sent_ns[:n],
            echo_step=self.echo_step[:n],
            is_missed=self.sent_ns[:n] > self.deadline_ns[:n] + CONTROL_PERIOD_NS,
            period_ns=np.int64(CONTROL_PERIOD_NS))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seat-controller", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bus", help="bus spec (socketcan:vcan0, udp_multicast:239.74.163.2, "
                   "virtual:name, auto); overrides the config file's bus")
    p.add_argument("--config", type=Path, help="TOML config (firmware_py/data/seat-controller"
                   ".toml documents every field); defaults when absent")
    p.add_argument("--mode", choices=("realtime", "lockstep"), help="override [loop] mode")
    p.add_argument("--wake", choices=("frame", "deadline"), help="override [loop] wake")
    p.add_argument("--priority", type=int, help="SCHED_FIFO priority (override [loop])")
    p.add_argument("--cpu", type=int, help="pin to this CPU (override [loop])")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--stats-out", type=Path, help="write loop statistics (JSON) here at exit")
    p.add_argument("--cycles-out", type=Path, help="write per-cycle arrays (.npz) here at exit")
    p.add_argument("--spin-us", type=int, help="deadline wake: busy-wait this long before "
                   "each deadline (override [loop] spin_us)")
    p.add_argument("--align-us", type=int, help="deadline wake: put the deadline grid this "
                   "long after the first sensor reading's arrival (default: free phase)")
    p.add_argument("--lock-memory", action=argparse.BooleanOptionalAction, default=None,
                   help="mlockall and pre-fault (override [loop] lock_memory)")
    p.add_argument("--gc-freeze", action=argparse.BooleanOptionalAction, default=True,
                   help="freeze and disable the garbage collector before the loop")
    return p


def _apply_overrides(cfg: FirmwareConfig, args: argparse.Namespace) -> FirmwareConfig:
    from dataclasses import replace

    loop = cfg.loop
    changes = {k: getattr(args, k) for k in ("mode", "wake", "priority", "cpu", "spin_us",
                                              "lock_memory")
               if getattr(args, k, None) is not None}
    if changes:
        loop = replace(loop, **changes)
    return replace(cfg, loop=loop, bus=args.bus or cfg.bus)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = _apply_overrides(load_config(args.config), args)
        from firmware_py.link.canlink import CanLink

        link = CanLink.open(cfg.bus, FrameCodec(load_database()), ECU_RX_NAMES)
    except SeatError as err:
        print(f"seat-controller: {err}", file=sys.stderr)
        return err.exit_code
    loop = Loop(cfg, link)
    if args.align_us is not None:
        loop.align_ns = args.align_us * 1000

    def stop(signum: int, frame: object) -> None:
        loop.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    rt = setup_realtime(cfg.loop.priority, cfg.loop.cpu, cfg.loop.lock_memory,
                        freeze_gc=args.gc_freeze)
    print(f"seat-controller: bus {cfg.bus}, mode {cfg.loop.mode}"
          f"{'' if cfg.loop.mode == 'lockstep' else ', wake ' + cfg.loop.wake}; "
          f"real-time: {rt.summary()}", file=sys.stderr, flush=True)
    try:
        loop.run(args.duration)
    except SeatError as err:
        print(f"seat-controller: {err}", file=sys.stderr)
        return err.exit_code
    finally:
        if loop.notifier is not None:
            loop.notifier.stopping()  # STOPPING=1: systemd sees a stop, not a hang, while we write
        stats = loop.stats()
        stats["realtime"] = {"applied": rt.applied, "refused": rt.refused}
        link.close()
        if args.stats_out is not None:
            args.stats_out.parent.mkdir(parents=True, exist_ok=True)
            args.stats_out.write_text(json.dumps(stats, indent=2) + "\n")
        if args.cycles_out is not None:
            loop.save_cycles(args.cycles_out)
    print(f"seat-controller: stopped after {stats['cycles']} cycles, "
          f"{stats['overruns']} overruns, {stats['missed_deadlines']} missed deadlines, "
          f"final mode {stats['final_mode']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
