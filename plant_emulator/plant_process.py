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
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from firmware_py.core.errors import HilError, SeatError
from firmware_py.core.signals import Mode
from firmware_py.link.codec import (
    PLANT_RX_NAMES,
    SPOOL_CMD,
    DecodedFrame,
    FrameCodec,
    decode_command,
    load_database,
)
from firmware_py.runtime.timing import (
    CONTROL_PERIOD_NS,
    CONTROL_PERIOD_S,
    RateKeeper,
    setup_realtime,
)
from plant_emulator.faults import FaultInjector, add_fault_arguments, faults_from_args
from plant_emulator.scenario import (
    PASSIVE_MODES,
    PlantRun,
    add_scenario_arguments,
    scenario_from_args,
)

if TYPE_CHECKING:  # typing only: `can` is imported by canlink alone, at run time
    from firmware_py.link.canlink import CanLink

SYNC_EVERY_STEPS = 100  # SEAT_HIL_SYNC at 100 ms


@dataclass
class CommandState:
    """The newest valid command and what the plant knows of it."""

    spool_m: float = 0.0
    mode: Mode = Mode.INIT
    echo_step: int = -1
    received_ns: int = 0
    received: int = 0


@dataclass
class PlantStats:
    steps: int = 0
    commands_on_time: int = 0
    commands_lost: int = 0
    command_timeouts: int = 0
    safe_steps: int = 0
    latency_ns: list[int] = field(default_factory=list)

    def report(self) -> dict[str, object]:
        lat = np.asarray(self.latency_ns, dtype=float) / 1e3
        pct: dict[str, float] = {}
        if lat.size:
            q = np.percentile(lat, [50, 90, 99, 99.9])
            pct = {"p50": float(q[0]), "p90": float(q[1]), "p99": float(q[2]),
                   "p99_9": float(q[3]), "max": float(lat.max()), "n": int(lat.size)}
        return {"steps": self.steps, "commands_on_time": self.commands_on_time,
                "frames_lost": self.commands_lost, "command_timeouts": self.command_timeouts,
                "safe_steps": self.safe_steps, "command_latency_us": pct}


class PlantProcess:
    def __init__(self, plant_run: PlantRun, link: CanLink, lockstep: bool, run_id: int,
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
        self.cmd = CommandState()
        self.stats = PlantStats()
        self.running = True
        self.sent_ns = 0

    def _send_sync(self, is_running: bool) -> None:
        self.link.send_sync(self.run_id, self.lockstep, is_running, self.plant_run.scenario.code,
                            CONTROL_PERIOD_S)

    def _take(self, item: tuple[float, DecodedFrame], step: int) -> bool:
        """Apply a received command frame; True when it answers `step`."""
        _, frame = item
        if frame.name != SPOOL_CMD:
            return False
        c = decode_command(frame)
        now = time.monotonic_ns()
        self.cmd = CommandState(c.command.spool_command_m, Mode(c.mode), c.echo_step, now,
                                self.cmd.received + 1)
        if c.echo_step == step % 65536:
            self.stats.latency_ns.append(now - self.sent_ns)
            return True
        return False

    def _wait_for(self, step: int, until_ns: int) -> bool:
        while True:
            remaining = until_ns - time.monotonic_ns()
            if remaining <= 0:
                return False
            item = self.link.recv(remaining / 1e9)
            if item is not None and self._take(item, step):
                return True

    def run(self) -> None:
        plant_run = self.plant_run
        rk = RateKeeper(period_ns=CONTROL_PERIOD_NS)
        rk.start()
        self._send_sync(True)
        last_good_step = 0
        while self.running and not plant_run.is_done:
            n = plant_run.step_index
            if not self.lockstep:
                rk.wait()
            tick = time.monotonic_ns()
            meas = self.faults.measurement(plant_run.measure(), n)
            previous = self.cmd.spool_m
            self.sent_ns = time.monotonic_ns()
            for frame_id, data in self.faults.frames(self.link.codec.encode_sensors(
                    meas, n % 65536, self.faults.counter(n)), n):
                self.link.send(frame_id, data)
            if n % SYNC_EVERY_STEPS == 0:
                self._send_sync(True)
            if self.lockstep:
                # a step whose frames a fault removed or damaged gets no answer: wait briefly
                wait_s = self.lockstep_timeout_s if self.faults.last_was_intact else 0.05
                on_time = self._wait_for(n, time.monotonic_ns() + int(wait_s * 1e9))
                if not on_time and self.faults.last_was_intact:
                    raise HilError(f"lockstep: no command for step {n} within "
                                    f"{self.lockstep_timeout_s} s: is seat-controller running "
                                    "on the same bus, in lockstep mode?")
                switch_s = 0.0
            else:
                on_time = self._wait_for(n, tick + self.window_ns)
                switch_s = min(max((self.cmd.received_ns - tick) / 1e9, 0.0), CONTROL_PERIOD_S)
            if on_time:
                self.stats.commands_on_time += 1
                last_good_step = n
            else:
                self.stats.commands_lost += 1
            timed_out = n - last_good_step > self.timeout_steps
            if timed_out:
                self.stats.command_timeouts += 1
            safe = timed_out or self.cmd.mode in PASSIVE_MODES
            self.stats.safe_steps += int(safe)
            if on_time and not self.lockstep:
                plant_run.apply(self.cmd.spool_m, safe, previous, switch_s)
            else:
                plant_run.apply(self.cmd.spool_m, safe)
            self.stats.steps += 1
            if not self.lockstep:
                rk.finish_cycle()
        for _ in range(5):
            self._send_sync(False)
            time.sleep(0.002)
        self.overruns = rk.overruns


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seat-plant", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bus", required=True, help="bus spec (socketcan:vcan0, udp_multicast:...)")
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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = scenario_from_args(args)
        faults = faults_from_args(args)
        from firmware_py.link.canlink import CanLink

        link = CanLink.open(args.bus, FrameCodec(load_database()), PLANT_RX_NAMES)
    except SeatError as err:
        print(f"seat-plant: {err}", file=sys.stderr)
        return err.exit_code
    plant_run = PlantRun(scenario)
    proc = PlantProcess(plant_run, link, args.mode == "lockstep", args.run_id,
                        args.command_window_us * 1000, args.command_timeout_ms, faults,
                        args.lockstep_timeout)

    def stop(signum: int, frame: object) -> None:
        proc.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    rt = setup_realtime(args.priority, args.cpu, lock_memory=args.priority is not None)
    print(f"seat-plant: {scenario.label()}, {scenario.duration_s:g} s, bus {args.bus}, "
          f"mode {args.mode}; real-time: {rt.summary()}", file=sys.stderr, flush=True)
    rc = 0
    try:
        proc.run()
    except SeatError as err:
        print(f"seat-plant: {err}", file=sys.stderr)
        rc = err.exit_code
    finally:
        report = proc.stats.report()
        report.update(mode=args.mode, bus=args.bus, overruns=getattr(proc, "overruns", 0),
                      link=link.counters, faults=faults.describe(),
                      endstop_hits=plant_run.endstop_hits)
        link.close()
        if args.out is not None and plant_run.log.count > 10:
            args.out.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(args.out / "truth.npz", **plant_run.log.columns())  # type: ignore[arg-type]
            (args.out / "metrics.json").write_text(json.dumps(plant_run.metrics(), indent=2) + "\n")
            (args.out / "plant.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"seat-plant: {report['steps']} steps, {report['frames_lost']} commands lost, "
          f"{report['command_timeouts']} timeout steps", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
