"""seat-plant: the plant emulator process on a CAN bus (seat, truck, hydraulics, road, sensors).

Each step n it samples the sensors at t_n and sends SEAT_SENSORS_A/B (PlantStep = n), then
advances the plant to t_n+1 with the commands it has:

* lockstep: it waits for the SEAT_SPOOL_CMD echoing step n and applies it over the whole
  period. The plant is the time master; numbers do not depend on the machine's speed.
* realtime: paced on absolute 1 kHz deadlines. It waits for the command echoing step n until
  `--command-window-us` after the tick; the previous command is held until the new frame's
  arrival time on the plant's clock and the new one after it, so the emulated valve sees the
  real command latency. A command that misses the window counts as lost for that step and the
  previous one is held.

The newest valid command is applied; a command older than --command-timeout-ms, or Mode INIT
or SAFE, puts the valve driver in its safe state (spool centred, seat bypass open).
At the end it writes --out/truth.npz, metrics.json (comfort and effort) and plant.json
(steps, commands lost, latency percentiles, link counters).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.core.errors import HilError, UsageError
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    atomic_path,
    prepare_output_dir,
    run_command,
    write_atomic,
)
from firmware_py.runtime.timing import (
    CONTROL_PERIOD_NS,
    CONTROL_PERIOD_S,
    RateKeeper,
    percentiles,
    setup_realtime,
)
from plant_emulator.faults import FaultInjector, add_fault_arguments, faults_from_args
from plant_emulator.scenario import (
    PASSIVE_MODES,
    PlantRun,
    add_scenario_arguments,
    scenario_from_args,
)

log = logging.getLogger("seat.plant")
SYNC_EVERY_STEPS = 100  # SEAT_HIL_SYNC at 100 ms


class PlantStats:
    """What the plant counted over the run."""

    def __init__(self, steps: int) -> None:
        self.steps = 0
        self.commands_on_time = 0
        self.commands_lost = 0
        self.command_timeouts = 0
        self.safe_steps = 0
        self.latency_ns = np.zeros(max(steps, 1), dtype=np.int64)  # preallocated, per step
        self.n_latency = 0

    def report(self) -> dict[str, object]:
        return {"steps": self.steps, "commands_on_time": self.commands_on_time,
                "frames_lost": self.commands_lost, "command_timeouts": self.command_timeouts,
                "safe_steps": self.safe_steps,
                "command_latency_us": percentiles(self.latency_ns[:self.n_latency] / 1e3)}


class PlantProcess:
    def __init__(self, plant_run: PlantRun, link: Any, lockstep: bool, run_id: int,
                 window_ns: int, timeout_steps: int, faults: FaultInjector,
                 lockstep_timeout_s: float = 5.0) -> None:
        self.plant_run = plant_run
        self.link = link
        self.lockstep = lockstep
        self.run_id = run_id
        self.window_ns = window_ns
        self.timeout_steps = timeout_steps
        self.faults = faults
        self.lockstep_timeout_s = lockstep_timeout_s
        self.stats = PlantStats(plant_run.scenario.steps)
        self.running = True
        self.overruns = 0

    def _send_sync(self, is_running: bool) -> None:
        self.link.send_sync(self.run_id, self.lockstep, is_running,
                            self.plant_run.scenario.code, CONTROL_PERIOD_S)

    def run(self) -> None:
        run, link, faults, stats = self.plant_run, self.link, self.faults, self.stats
        rx = link.receiver
        rk = RateKeeper(period_ns=CONTROL_PERIOD_NS)
        rk.start()
        self._send_sync(True)
        last_good_step = 0
        while self.running and not run.is_done:
            n = run.step_index
            if not self.lockstep:
                rk.wait()
            tick = time.monotonic_ns()
            meas = faults.measurement(run.measure(), n)
            previous = rx.spool_m
            sent_ns = time.monotonic_ns()
            for frame_id, data in faults.frames(link.sensor_frames(meas, n, faults.counter(n)),
                                                n):
                link.send(frame_id, data)
            if n % SYNC_EVERY_STEPS == 0:
                self._send_sync(True)
            if self.lockstep:
                # a step whose frames a fault removed or damaged gets no answer: wait briefly
                wait_s = self.lockstep_timeout_s if faults.last_was_intact else 0.05
                on_time = link.wait_command(n, time.monotonic_ns() + int(wait_s * 1e9))
                if not on_time and faults.last_was_intact:
                    raise HilError(f"lockstep: no command for step {n} within "
                                   f"{self.lockstep_timeout_s} s: is seat-controller running "
                                   "on the same bus, in lockstep mode?")
                switch_s = 0.0
            else:
                on_time = link.wait_command(n, tick + self.window_ns)
                switch_s = min(max((rx.received_ns - tick) / 1e9, 0.0), CONTROL_PERIOD_S)
            if on_time:
                stats.commands_on_time += 1
                stats.latency_ns[stats.n_latency] = rx.received_ns - sent_ns
                stats.n_latency += 1
                last_good_step = n
            else:
                stats.commands_lost += 1
            timed_out = n - last_good_step > self.timeout_steps
            if timed_out:
                stats.command_timeouts += 1
            safe = timed_out or rx.mode in PASSIVE_MODES
            stats.safe_steps += int(safe)
            if on_time and not self.lockstep:
                run.apply(rx.spool_m, safe, previous, switch_s)
            else:
                run.apply(rx.spool_m, safe)
            stats.steps += 1
            if not self.lockstep:
                rk.finish_cycle()
        for _ in range(5):
            self._send_sync(False)
            time.sleep(0.002)
        self.overruns = rk.overruns


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="seat-plant", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    p.add_argument("--bus", required=True, help="bus spec (socketcan:vcan0, udp_multicast:...)")
    p.add_argument("--link", choices=("lean", "python-can"), default="lean",
                   help="frame path: raw sockets and the compiled codec, or python-can")
    p.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    add_scenario_arguments(p)
    p.add_argument("--run-id", type=int, default=1)
    p.add_argument("--command-window-us", type=int, default=800,
                   help="realtime: how long after a tick the plant waits for that step's command")
    p.add_argument("--command-timeout-ms", type=int, default=20,
                   help="no valid command for this long: valve driver safe state")
    p.add_argument("--lockstep-timeout", type=float, default=5.0,
                   help="lockstep: give up when the controller has not answered for this long")
    p.add_argument("--priority", type=int, help="SCHED_FIFO priority")
    p.add_argument("--cpu", type=int, help="pin to this CPU")
    p.add_argument("--out", type=Path, help="write truth.npz, metrics.json, plant.json here")
    add_fault_arguments(p)
    return p


def _check(args: argparse.Namespace) -> None:
    if not 0 <= args.run_id <= 0xFFFF:
        raise UsageError(f"--run-id: must be in 0..65535, got {args.run_id}")
    if not 0 < args.command_window_us < 1000:
        raise UsageError(f"--command-window-us: must be in 1..999, got {args.command_window_us}")
    if args.command_timeout_ms < 1:
        raise UsageError(f"--command-timeout-ms: must be >= 1, got {args.command_timeout_ms}")
    if not args.lockstep_timeout > 0:
        raise UsageError(f"--lockstep-timeout: must be > 0 s, got {args.lockstep_timeout}")


def _write_outputs(out: Path, plant_run: PlantRun, report: dict[str, Any]) -> None:
    tmp = atomic_path(out / "truth.npz")
    np.savez_compressed(tmp, **plant_run.log.columns())  # type: ignore[arg-type]
    os.replace(tmp, out / "truth.npz")
    write_atomic(out / "metrics.json", json.dumps(plant_run.metrics(), indent=2) + "\n")
    write_atomic(out / "plant.json", json.dumps(report, indent=2) + "\n")


def _run(args: argparse.Namespace) -> int:
    _check(args)
    scenario = scenario_from_args(args)
    faults = faults_from_args(args)
    out = prepare_output_dir(args.out, "--out") if args.out is not None else None
    from firmware_py.link.node import open_plant_link

    link = open_plant_link(args.bus, path=args.link)
    plant_run = PlantRun(scenario)
    proc = PlantProcess(plant_run, link, args.mode == "lockstep", args.run_id,
                        args.command_window_us * 1000, args.command_timeout_ms, faults,
                        args.lockstep_timeout)

    def stop(signum: int, frame: object) -> None:
        proc.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    rt = setup_realtime(args.priority, args.cpu, lock_memory=args.priority is not None)
    log.info("%s, %g s, bus %s (%s link), mode %s; real-time: %s", scenario.label(),
             scenario.duration_s, link.description, args.link, args.mode, rt.summary())
    try:
        proc.run()
    finally:
        # the run is over: a late SIGTERM must not kill it while it writes its outputs
        # (firmware_py.runtime.cli says why ignoring, not handling)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        report = proc.stats.report()
        report.update(mode=args.mode, bus=link.description, link_path=args.link,
                      overruns=proc.overruns, link=link.counters, faults=faults.describe(),
                      endstop_hits=plant_run.endstop_hits, interrupted=not proc.running,
                      steps_planned=scenario.steps)
        link.close()
        if out is not None and plant_run.log.count > 10:
            _write_outputs(out, plant_run, report)
        log.info("%d steps, %d commands lost, %d timeout steps", report["steps"],
                 report["frames_lost"], report["command_timeouts"])
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-plant", build_parser, _run, argv, handle_sigterm=False)


if __name__ == "__main__":
    sys.exit(main())
