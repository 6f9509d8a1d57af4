"""The 1 kHz loop: one shared cycle, one scheduler per wake mode.

`Cycle.run` is the one thing every mode does per period: take the link's reading, run
`ControllerApp.cycle`, send the command, record the cycle's times, and every
`status_every_cycles` cycles send SEAT_CTRL_STATUS and feed the systemd watchdog. The
schedulers only decide when a cycle runs (python-can's `BusABC` is the model: one public loop,
each backend overrides one hook):

* `LockstepScheduler`: the plant is the time master; each complete reading is one cycle,
  answered at once; no clock is involved, so a HIL run gives the same numbers on any machine.
* `FrameWakeScheduler` (realtime, wake = "frame", the default): each cycle starts when the
  plant's reading of a step is complete (the sensor frames are the sampling instant, sent on
  the plant's absolute 1 kHz deadlines), and the command goes out at once. An absolute
  deadline one period and a half after the last cycle is the watchdog: if it passes with no
  reading, a stale cycle runs (the safety monitor counts it: the 6th in a row is SAFE) and the
  next deadline is one period later on the same grid.
* `DeadlineScheduler` (realtime, wake = "deadline"): sleep to each absolute deadline
  (clock_nanosleep, optional spin), drain what has arrived, run one cycle; overrun policy skip
  (firmware_py.runtime.timing). With `align_ns` the deadline grid is first placed that long
  after the plant's sampling grid (it samples on its own absolute 1 kHz grid on the same
  CLOCK_MONOTONIC: no drift), instead of at a random phase.

Nothing in a cycle allocates beyond the reading the link hands on and the cycle's small
result (tests/test_allocations.py bounds it): the per-cycle records are preallocated `array`s.
"""

from __future__ import annotations

import resource
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from firmware_py.app import ControllerApp, CycleOutput
from firmware_py.core.signals import FaultCode, Mode, SensorReading
from firmware_py.runtime.timing import CONTROL_PERIOD_NS, RateKeeper

# Enum members as module constants for the cycle: in Python 3.11 `Mode.ACTIVE` costs a
# metaclass __getattr__ dispatch (~180 ns, ten times a global's lookup) every time.
_FAULT_INTERNAL = FaultCode.INTERNAL
_MODE_SAFE = Mode.SAFE

MAX_RECORDED_CYCLES = 1 << 22  # ~70 min at 1 kHz, preallocated (32 MiB for the five arrays)
GRID_READINGS = 200  # readings observed to place the deadline grid on the plant's (align)
GRID_QUANTILE = 0.95  # ... after this fraction of their arrivals
GRID_WARMUP = 300  # readings ignored first: the plant's first steps run late


class Link(Protocol):
    """What the loop needs of the controller's link (firmware_py.link.node.EcuLink)."""

    counts: dict[str, int]

    def wait(self, timeout_s: float) -> bool: ...
    def drain(self, max_frames: int = 256) -> None: ...
    def take(self) -> tuple[SensorReading | None, FaultCode]: ...
    def send_command(self, spool_command_m: float, mode: int, echo_step: int) -> bool: ...
    def send_status(self, mode: int, fault_code: int, boundary_layer: float,
                    sliding_surface: float, overrun_count: int) -> bool: ...


class CycleRecord:
    """Per cycle, preallocated: the deadline (its start), the wake-up latency, the compute time
    (first frame read -> command sent), when the command went out, the step it answered."""

    def __init__(self, capacity: int) -> None:
        zeros = bytes(8 * capacity)
        self.deadline_ns = array("q", zeros)
        self.wakeup_ns = array("q", zeros)
        self.compute_ns = array("q", zeros)
        self.sent_ns = array("q", zeros)
        self.echo_step = array("q", zeros)
        self.capacity = capacity
        self.n = 0

    def add(self, deadline_ns: int, wakeup_ns: int, compute_ns: int, sent_ns: int,
            echo_step: int) -> None:
        i = self.n
        if i < self.capacity:
            self.deadline_ns[i] = deadline_ns
            self.wakeup_ns[i] = wakeup_ns
            self.compute_ns[i] = compute_ns
            self.sent_ns[i] = sent_ns
            self.echo_step[i] = echo_step
            self.n = i + 1


class Cycle:
    """The one cycle every scheduler runs (module docstring)."""

    def __init__(self, app: ControllerApp, link: Link, record: CycleRecord, *,
                 status_every_cycles: int = 10,
                 watchdog: Callable[[], None] | None = None,
                 overruns: Callable[[], int] = lambda: 0) -> None:
        self.app = app
        self.link = link
        self.record = record
        self.status_every = status_every_cycles
        self.watchdog = watchdog
        self.overruns = overruns
        self.missed_deadlines = 0  # commands sent after their period ended
        self.last: CycleOutput | None = None
        self._status_countdown = status_every_cycles

    def run(self, t0_ns: int, wake_latency_ns: int, deadline_ns: int) -> CycleOutput:
        """One cycle; `deadline_ns` is the instant it was due (its period ends one period
        later: a command sent after that is a missed deadline)."""
        reading, fault = self.link.take()
        out = self.app.cycle(reading, fault)
        self.link.send_command(out.spool_command_m, out.mode, out.echo_step)
        sent = time.monotonic_ns()
        if sent > deadline_ns + CONTROL_PERIOD_NS:
            self.missed_deadlines += 1
        self.record.add(deadline_ns, wake_latency_ns, sent - t0_ns, sent, out.echo_step)
        self._status_countdown -= 1
        if self._status_countdown <= 0:
            self._status_countdown = self.status_every
            d = out.diagnostics
            phi, s = (d.phi, d.s) if d is not None else (0.0, 0.0)
            self.link.send_status(out.mode, out.fault, phi, s, self.overruns())
            if self.watchdog is not None and not (
                    out.mode is _MODE_SAFE and out.fault is _FAULT_INTERNAL):
                # fed only while the law is sound: a SAFE for an INTERNAL fault starves it,
                # so systemd restarts the process; a SAFE for the bus or a sensor does not (a
                # restart cannot mend the wiring, and the loop is doing its job)
                self.watchdog()
        self.last = out
        return out


class Stop:
    """When a run ends: asked to (`running` False), time up, or the plant said it stopped."""

    def __init__(self, end_ns: int | None, plant_running: Callable[[], bool]) -> None:
        self.running = True
        self.end_ns = end_ns
        self.plant_running = plant_running

    def __call__(self) -> bool:
        return (not self.running or not self.plant_running()
                or (self.end_ns is not None and time.monotonic_ns() >= self.end_ns))


class Scheduler(Protocol):
    @property
    def overruns(self) -> int: ...

    def run(self, cycle: Cycle, link: Any, done: Stop) -> None: ...


@dataclass
class LockstepScheduler:
    timeout_s: float = 2.0
    overruns: int = 0

    def run(self, cycle: Cycle, link: Any, done: Stop) -> None:
        readings = 0
        while not done():
            if not link.wait(self.timeout_s):
                if readings > 0:
                    return  # the plant has gone quiet: the run is over
                continue
            t0 = time.monotonic_ns()
            readings += 1
            cycle.run(t0, 0, t0)


@dataclass
class FrameWakeScheduler:
    overruns: int = 0

    def run(self, cycle: Cycle, link: Any, done: Stop) -> None:
        period = CONTROL_PERIOD_NS
        deadline = time.monotonic_ns() + period + period // 2
        while not done():
            now = time.monotonic_ns()
            if now >= deadline:
                # the watchdog deadline passed without a reading: a stale cycle on the grid
                late = now - deadline
                skipped = late // period
                self.overruns += skipped
                due = deadline + skipped * period
                deadline += (skipped + 1) * period
                cycle.run(now, late, due)
                continue
            if link.wait((deadline - now) / 1e9):
                t0 = time.monotonic_ns()
                link.drain()
                cycle.run(t0, 0, t0)
                deadline = t0 + period + period // 2


@dataclass
class DeadlineScheduler:
    spin_ns: int = 0
    align_ns: int | None = None
    grid_arrival_us: dict[str, float] | None = None

    def __post_init__(self) -> None:
        self.rate = RateKeeper(period_ns=CONTROL_PERIOD_NS, spin_ns=self.spin_ns)

    @property
    def overruns(self) -> int:
        return self.rate.overruns

    def run(self, cycle: Cycle, link: Any, done: Stop) -> None:
        origin_ns = self._plant_grid_origin(link, done) if self.align_ns is not None else None
        rate = self.rate
        rate.start()
        if origin_ns is not None and self.align_ns is not None:
            now = time.monotonic_ns()
            k = (now - origin_ns - self.align_ns) // CONTROL_PERIOD_NS + 1
            rate.next_deadline_ns = origin_ns + k * CONTROL_PERIOD_NS + self.align_ns
        while not done():
            deadline = rate.wait()
            t0 = time.monotonic_ns()
            link.drain()
            cycle.run(t0, rate.last_wakeup_latency_ns, deadline)
            rate.finish_cycle()

    def _plant_grid_origin(self, link: Any, done: Stop) -> int | None:
        """Where the plant's readings land on our clock, as a time on their 1 ms grid: the
        GRID_QUANTILE of the arrival phases of GRID_READINGS readings, after GRID_WARMUP
        readings (the plant's first steps are late and skip periods). A reading that arrives
        after our wake-up is answered a period late, so the grid sits after most arrivals,
        not after the earliest. None: the run ended first."""
        period = CONTROL_PERIOD_NS
        arrivals: list[int] = []
        seen = 0
        while len(arrivals) < GRID_READINGS and not done():
            if not link.wait(0.1):
                continue
            link.receiver.discard()  # not answered: the loop has not started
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


class Loop:
    """The controller process's loop: a scheduler driving the shared cycle, with the process's
    figures (CPU, faults, context switches) over the run."""

    def __init__(self, app: ControllerApp, link: Any, scheduler: Scheduler, *,
                 status_every_cycles: int = 10, watchdog: Callable[[], None] | None = None,
                 record: int = MAX_RECORDED_CYCLES) -> None:
        self.app = app
        self.link = link
        self.scheduler = scheduler
        self.record = CycleRecord(min(record, MAX_RECORDED_CYCLES))
        self.cycle = Cycle(app, link, self.record, status_every_cycles=status_every_cycles,
                           watchdog=watchdog, overruns=lambda: scheduler.overruns)
        receiver = getattr(link, "receiver", None)
        self.stop = Stop(None, (lambda: receiver.plant_running) if receiver is not None
                         else (lambda: True))
        self.started_ns = 0
        self.stopped_ns = 0
        self._usage: tuple[Any, Any, float, float] | None = None

    def run(self, duration_s: float | None = None) -> None:
        self.started_ns = time.monotonic_ns()
        self.stop.end_ns = None if duration_s is None else self.started_ns + int(duration_s * 1e9)
        u0, cpu0 = resource.getrusage(resource.RUSAGE_SELF), time.process_time()
        try:
            self.scheduler.run(self.cycle, self.link, self.stop)
        finally:
            self._usage = (u0, resource.getrusage(resource.RUSAGE_SELF), cpu0,
                           time.process_time())
            self.stopped_ns = time.monotonic_ns()

    def process_usage(self) -> dict[str, float]:
        """CPU time, page faults and context switches of the whole process over the loop."""
        if self._usage is None:
            return {}
        u0, u1, cpu0, cpu1 = self._usage
        elapsed = (self.stopped_ns - self.started_ns) / 1e9
        if elapsed <= 0:
            return {}
        return {"cpu_s": cpu1 - cpu0, "cpu_fraction": (cpu1 - cpu0) / elapsed,
                "user_s": u1.ru_utime - u0.ru_utime, "system_s": u1.ru_stime - u0.ru_stime,
                "minor_faults": u1.ru_minflt - u0.ru_minflt,
                "major_faults": u1.ru_majflt - u0.ru_majflt,
                "voluntary_switches": u1.ru_nvcsw - u0.ru_nvcsw,
                "involuntary_switches": u1.ru_nivcsw - u0.ru_nivcsw}
