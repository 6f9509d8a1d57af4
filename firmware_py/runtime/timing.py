"""Timing has one home: the periods, the rate keeper and the real-time setup.

The rate keeper schedules on absolute deadlines (next += period, never sleep(period)), so the
loop does not drift. Overrun policy: **skip** (ros2_control style). When a cycle ends after one
or more later deadlines have already passed, those periods are not run late one after another
(that would send a burst of stale commands); the next deadline is moved to the first one still
in the future and the skipped periods are counted. A cycle that starts late but within its
period is counted as late, not as an overrun.

The real-time setup (SCHED_FIFO, CPU affinity, mlockall, pre-faulting, the garbage collector
kept out of the loop) is applied where the system permits and reports what it could not do,
instead of failing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

#: The one period of the project: the 1 kHz control loop (paper section 8), which is also the
#: plant emulator's step and the sample rate of every log. Everything else derives from it.
CONTROL_PERIOD_NS = 1_000_000
CONTROL_PERIOD_S = CONTROL_PERIOD_NS / 1e9
CONTROL_RATE_HZ = 1e9 / CONTROL_PERIOD_NS
STATUS_PERIOD_S = 10e-3  # SEAT_CTRL_STATUS cycle time (dbc/seat.dbc)
HIL_SYNC_PERIOD_S = 100e-3  # SEAT_HIL_SYNC cycle time (dbc/seat.dbc)

MCL_CURRENT = 1
MCL_FUTURE = 2

PERCENTILES = (50.0, 90.0, 99.0, 99.9)
PERCENTILE_KEYS = ("p50", "p90", "p99", "p99_9")  # their names in every report


def percentiles(values: object) -> dict[str, float]:
    """p50, p90, p99, p99.9, max and n of a sample (any sequence numpy takes; {} when empty):
    the one shape every timing figure of the project is reported in."""
    import numpy as np

    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {}
    q = np.percentile(a, PERCENTILES)
    out = {key: float(v) for key, v in zip(PERCENTILE_KEYS, q, strict=True)}
    return {**out, "max": float(a.max()), "n": int(a.size)}


@dataclass
class RateKeeper:
    """Absolute-deadline scheduler with the skip overrun policy (see module docstring).

    `clock_ns` and `sleep_until_ns` are injected so tests use a fake clock.
    `spin_ns`: sleep until this long before the deadline, then busy-wait the rest (0 = pure
    sleep). A short spin trades CPU for a tighter wake-up when the kernel's wake-up is late.
    """

    period_ns: int = CONTROL_PERIOD_NS
    clock_ns: Callable[[], int] = time.monotonic_ns
    sleep_until_ns: Callable[[int], None] | None = None
    spin_ns: int = 0
    next_deadline_ns: int = 0
    cycles: int = 0
    overruns: int = 0  # periods skipped because a cycle ran past them
    late_wakeups: int = 0  # cycles that started after their deadline (but within the period)
    last_wakeup_latency_ns: int = 0

    def start(self) -> None:
        self.next_deadline_ns = self.clock_ns() + self.period_ns
        if self.sleep_until_ns is None:
            self.sleep_until_ns = _default_sleep_until

    def wait(self) -> int:
        """Sleep until the next deadline; returns the deadline [ns] this cycle belongs to."""
        deadline = self.next_deadline_ns
        assert self.sleep_until_ns is not None, "call start() first"
        if self.spin_ns > 0:
            self.sleep_until_ns(deadline - self.spin_ns)
            while self.clock_ns() < deadline:
                pass
        else:
            self.sleep_until_ns(deadline)
        now = self.clock_ns()
        self.last_wakeup_latency_ns = now - deadline
        self.cycles += 1
        if now - deadline > 0:
            self.late_wakeups += 1
        self.next_deadline_ns = deadline + self.period_ns
        return deadline

    def finish_cycle(self) -> int:
        """Call after the cycle's work: skips and counts any deadline already passed."""
        now = self.clock_ns()
        skipped = 0
        if now >= self.next_deadline_ns:
            skipped = (now - self.next_deadline_ns) // self.period_ns + 1
            self.next_deadline_ns += skipped * self.period_ns
            self.overruns += skipped
        return skipped


def _default_sleep_until(deadline_ns: int) -> None:
    _clock_nanosleep_abs(deadline_ns)


_libc = None
_timespec = None


def _load_libc():  # noqa: ANN202
    global _libc, _timespec
    if _libc is None:
        name = ctypes.util.find_library("c") or "libc.so.6"
        _libc = ctypes.CDLL(name, use_errno=True)

        class Timespec(ctypes.Structure):
            _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]

        _timespec = Timespec
        _libc.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int,
                                          ctypes.POINTER(Timespec), ctypes.c_void_p]
    return _libc, _timespec


CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1


class AbsoluteSleeper:
    """clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) through libc, with a preallocated
    timespec so the loop allocates nothing per sleep (time.sleep has no absolute form)."""

    def __init__(self) -> None:
        libc, timespec = _load_libc()
        self._call = libc.clock_nanosleep
        self._ts = timespec()
        self._ref = ctypes.byref(self._ts)

    def __call__(self, deadline_ns: int) -> None:
        self._ts.tv_sec, self._ts.tv_nsec = divmod(deadline_ns, 1_000_000_000)
        while self._call(CLOCK_MONOTONIC, TIMER_ABSTIME, self._ref, None) == 4:  # EINTR
            pass


_sleeper: AbsoluteSleeper | None = None


def _clock_nanosleep_abs(deadline_ns: int) -> None:
    global _sleeper
    if _sleeper is None:
        try:
            _sleeper = AbsoluteSleeper()
        except (OSError, AttributeError):
            delay = (deadline_ns - time.monotonic_ns()) / 1e9
            if delay > 0:
                time.sleep(delay)
            return
    _sleeper(deadline_ns)


@dataclass
class RealtimeReport:
    """What the real-time setup did and could not do."""

    applied: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)

    def summary(self) -> str:
        parts = []
        if self.applied:
            parts.append("applied: " + ", ".join(self.applied))
        if self.refused:
            parts.append("not applied: " + "; ".join(self.refused))
        return " | ".join(parts) or "no real-time setup requested"


def setup_realtime(
    priority: int | None = None,
    cpu: int | None = None,
    lock_memory: bool = True,
    prefault_bytes: int = 8 << 20,
    freeze_gc: bool = True,
) -> RealtimeReport:
    """Apply what the system permits: SCHED_FIFO `priority`, affinity to `cpu`, mlockall and a
    pre-faulted stack/heap region, and the GC frozen and disabled. Never raises for a refusal;
    each refusal is in the report with its reason (run as root or with CAP_SYS_NICE /
    LimitMEMLOCK=infinity / RLIMIT_RTPRIO to get them)."""
    rep = RealtimeReport()
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            rep.applied.append(f"affinity cpu {cpu}")
        except (OSError, AttributeError, ValueError) as err:
            rep.refused.append(f"affinity cpu {cpu}: {err}")
    if lock_memory:
        try:
            libc, _ = _load_libc()
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                e = ctypes.get_errno()
                raise OSError(e, os.strerror(e))
            rep.applied.append("mlockall")
            if prefault_bytes > 0:
                _prefault(prefault_bytes)
                rep.applied.append(f"prefaulted {prefault_bytes >> 20} MiB")
        except OSError as err:
            rep.refused.append(f"mlockall: {err} (needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)")
    if freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
        rep.applied.append("gc frozen+disabled")
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            rep.applied.append(f"SCHED_FIFO {priority}")
        except (OSError, AttributeError) as err:
            rep.refused.append(f"SCHED_FIFO {priority}: {err} (needs root or CAP_SYS_NICE)")
    return rep


def _prefault(n_bytes: int) -> None:
    """Touch a heap block so its pages are resident (and locked, with mlockall) before the loop."""
    block = bytearray(n_bytes)
    for i in range(0, n_bytes, 4096):
        block[i] = 1
    del block
