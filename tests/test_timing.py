"""The rate keeper on a fake clock: absolute deadlines, no drift, the skip overrun policy."""

from __future__ import annotations

from firmware_py.runtime.timing import RateKeeper, setup_realtime


class FakeClock:
    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        return self.now

    def sleep_until(self, deadline: int) -> None:
        self.now = max(self.now, deadline)


def _keeper(clock: FakeClock) -> RateKeeper:
    rk = RateKeeper(period_ns=1_000_000, clock_ns=clock, sleep_until_ns=clock.sleep_until)
    rk.start()
    return rk


def test_deadlines_are_absolute_and_do_not_drift() -> None:
    clock = FakeClock()
    rk = _keeper(clock)
    deadlines = []
    for _ in range(1000):
        deadlines.append(rk.wait())
        clock.now += 300_000  # 0.3 ms of work each cycle
        rk.finish_cycle()
    assert deadlines[-1] == 1000 * 1_000_000  # no accumulation of the work time
    assert rk.overruns == 0


def test_overrun_skips_missed_periods_and_counts_them() -> None:
    clock = FakeClock()
    rk = _keeper(clock)
    rk.wait()  # deadline 1 ms
    clock.now += 3_500_000  # a 3.5 ms stall: deadlines 2, 3, 4 ms have passed
    assert rk.finish_cycle() == 3
    assert rk.overruns == 3
    assert rk.wait() == 5_000_000  # the next deadline still in the future, on the grid


def test_late_wakeup_is_counted_not_an_overrun() -> None:
    clock = FakeClock()
    rk = _keeper(clock)

    def late_sleep(deadline: int) -> None:
        clock.now = deadline + 200_000

    rk.sleep_until_ns = late_sleep
    rk.wait()
    assert rk.last_wakeup_latency_ns == 200_000
    assert rk.late_wakeups == 1
    rk.finish_cycle()
    assert rk.overruns == 0


def test_realtime_setup_reports_instead_of_raising() -> None:
    rep = setup_realtime(priority=None, cpu=None, lock_memory=False, freeze_gc=False)
    assert rep.summary() == "no real-time setup requested"
