"""The safety monitor's states, transitions and numbers (docs/SAFETY.md), table-driven, with
`ControllerApp` fed readings directly (no bus, no clock)."""

from __future__ import annotations

import math

import pytest

from firmware_py.app import ControllerApp
from firmware_py.core.controllers import ControllerConfig, SeatController, SineReference
from firmware_py.core.errors import ConfigError
from firmware_py.core.safety import SafetyMonitor, SafetyParams
from firmware_py.core.signals import STEP_MODULUS, FaultCode, Measurements, Mode, SensorReading
from firmware_py.runtime.timing import CONTROL_PERIOD_S

P = SafetyParams()
DT = CONTROL_PERIOD_S  # one control cycle


def meas(spool_m: float = 0.0, stroke_m: float = 0.0, accel: float = 0.0,
         pressure_pa: float = 0.0) -> Measurements:
    return Measurements(sprung_accel_mps2=accel, roll_rad=0.0, spool_position_m=spool_m,
                        pressure_drop_pa=pressure_pa, stroke_m=stroke_m)


class Bench:
    """An app with a perfect spool (x_v = last command) and a small floor vibration."""

    def __init__(self, params: SafetyParams = P) -> None:
        self.app = ControllerApp(safety=params, period_s=CONTROL_PERIOD_S)
        self.step = 0
        self.last = None

    def good(self, n: int = 1) -> None:
        for _ in range(n):
            a = 0.5 * math.sin(2 * math.pi * 2.0 * self.step * DT)
            cmd = self.last.spool_command_m if self.last else 0.0
            k = self.step  # sensor noise of a few LSB on every channel
            m = meas(spool_m=cmd + 1e-6 * (k % 3 - 1), accel=a, stroke_m=1e-5 * (k % 5),
                     pressure_pa=2e3 * (k % 4))
            self.last = self.app.cycle(SensorReading(m, self.step % STEP_MODULUS))
            self.step += 1

    def reading(self, m: Measurements, step: int | None = None) -> None:
        self.last = self.app.cycle(
            SensorReading(m, (self.step if step is None else step) % STEP_MODULUS))
        self.step += 1

    def stale(self, n: int = 1) -> None:
        for _ in range(n):
            self.step += 1  # time goes on; the frames are lost
            self.last = self.app.cycle(None)

    @property
    def mode(self) -> Mode:
        return self.last.mode


def active_bench(params: SafetyParams = P) -> Bench:
    b = Bench(params)
    b.good(params.init_good_cycles)
    assert b.mode is Mode.ACTIVE
    b.good(20)
    return b


def test_init_needs_init_good_cycles() -> None:
    b = Bench()
    b.good(P.init_good_cycles - 1)
    assert b.mode is Mode.INIT and b.last.spool_command_m == P.safe_command_m
    b.good()
    assert b.mode is Mode.ACTIVE


@pytest.mark.parametrize("stale", range(1, P.stale_limit_cycles + 1))
def test_up_to_stale_limit_is_degraded_then_back_to_active(stale: int) -> None:
    b = active_bench()
    b.stale(stale)
    assert b.mode is Mode.DEGRADED and b.last.fault is FaultCode.SENSOR_STALE
    b.good()
    assert b.mode is Mode.ACTIVE and b.last.fault is FaultCode.NONE


def test_one_cycle_beyond_the_stale_limit_is_safe() -> None:
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    assert b.mode is Mode.SAFE and b.last.fault is FaultCode.SENSOR_STALE


@pytest.mark.parametrize(("reading", "fault"), [
    (meas(stroke_m=0.13), FaultCode.IMPLAUSIBLE),  # beyond travel + margin
    (meas(pressure_pa=1.2 * P.supply_pressure_pa), FaultCode.IMPLAUSIBLE),
])
def test_implausible_reading_is_safe_at_once(reading: Measurements, fault: FaultCode) -> None:
    b = active_bench()
    b.reading(reading)
    assert b.mode is Mode.SAFE and b.last.fault is fault


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_reading_is_refused_and_degrades(bad: float) -> None:
    b = active_bench()
    b.reading(meas(accel=bad))
    assert b.mode is Mode.DEGRADED and b.last.fault is FaultCode.OUT_OF_RANGE
    for _ in range(P.stale_limit_cycles):
        b.reading(meas(stroke_m=bad))
    assert b.mode is Mode.SAFE


def test_stroke_spike_is_refused_not_safe() -> None:
    b = active_bench()
    b.reading(meas(stroke_m=0.05, spool_m=b.last.spool_command_m))  # 50 mm in 1 ms
    assert b.mode is Mode.DEGRADED and b.last.fault is FaultCode.OUT_OF_RANGE
    b.reading(meas(stroke_m=0.0, spool_m=b.last.spool_command_m))  # back: refused too
    b.good()
    assert b.mode is Mode.ACTIVE


def test_stuck_spool_is_implausible_after_tracking_cycles() -> None:
    b = active_bench()
    n = 0
    while b.mode is not Mode.SAFE and n < 1000:
        b.reading(meas(spool_m=b.last.spool_command_m + 2 * P.spool_tracking_tolerance_m))
        n += 1
    assert b.last.fault is FaultCode.IMPLAUSIBLE and n == P.spool_tracking_cycles


@pytest.mark.parametrize("channel", ["stroke_m", "pressure_drop_pa", "sprung_accel_mps2"])
def test_frozen_channel_is_implausible_after_frozen_sensor_cycles(channel: str) -> None:

    b = active_bench()
    frozen = meas(stroke_m=0.002, pressure_pa=3e5, accel=0.1)
    n = 0
    while n < 1000:
        n += 1
        k = b.step
        m = meas(spool_m=b.last.spool_command_m, stroke_m=1e-5 * (k % 5),
                 pressure_pa=2e3 * (k % 4), accel=0.01 * (k % 7))
        b.reading(m._replace(**{channel: getattr(frozen, channel)}))
        if b.mode is Mode.SAFE:
            break
    assert b.last.fault is FaultCode.IMPLAUSIBLE and n == P.frozen_sensor_cycles + 1  # repeats


@pytest.mark.parametrize("offset", [0, -1, -5, 40000])
def test_old_or_repeated_step_is_not_fresh(offset: int) -> None:
    b = active_bench()
    b.reading(meas(spool_m=b.last.spool_command_m), step=b.step - 1 + offset)
    assert b.mode is Mode.DEGRADED and b.last.fault is FaultCode.BAD_COUNTER
    assert b.app.counters.old_readings == 1


def test_recovery_needs_recover_good_cycles_and_resets_the_law() -> None:
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    b.good(P.recover_good_cycles - 1)
    assert b.mode is Mode.SAFE
    b.stale()  # one gap restarts the count
    b.good(P.recover_good_cycles - 1)
    assert b.mode is Mode.SAFE
    b.good()
    assert b.mode is Mode.ACTIVE and b.app.safety.authority() < 0.05


def test_entering_safe_ramps_the_command_at_the_stated_rate() -> None:
    mon = SafetyMonitor(period_s=CONTROL_PERIOD_S)
    mon.mode = Mode.ACTIVE
    for _ in range(math.ceil(P.spool_limit_m / (P.slew_rate_limit_m_per_s * DT))):
        mon.limit(P.spool_limit_m, mon.decide(True, FaultCode.NONE), DT)  # up at the slew limit
    assert mon.last_command_m == P.spool_limit_m
    d = mon.decide(True, FaultCode.IMPLAUSIBLE)
    assert d.mode is Mode.SAFE
    commands = [mon.limit(P.spool_limit_m, mon.decide(False, FaultCode.SENSOR_STALE), DT)
                for _ in range(60)]
    steps = [P.spool_limit_m - commands[0]] + [a - b for a, b in zip(commands, commands[1:],
                                                                     strict=False)]
    assert max(steps) <= P.ramp_rate_m_per_s * DT + 1e-12  # a ramp, never a jump
    # from the 9.5 mm limit to centre in ceil(9.5 mm / 0.2 mm per ms) = 48 cycles
    n_to_centre = next(i for i, c in enumerate(commands) if c == P.safe_command_m) + 1
    assert n_to_centre == math.ceil(P.spool_limit_m / (P.ramp_rate_m_per_s * DT) - 1e-9)


def test_law_exception_is_an_internal_fault_not_a_crash() -> None:
    b = active_bench()

    def boom(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("law bug")

    b.app.controller.step = boom  # type: ignore[method-assign]
    b.good()
    assert b.mode is Mode.SAFE and b.last.fault is FaultCode.INTERNAL
    assert abs(b.last.spool_command_m) <= P.spool_limit_m
    assert b.app.counters.internal_faults == 1


def test_law_nan_is_an_internal_fault() -> None:
    b = active_bench()
    b.app.controller.step = lambda *a, **k: (math.nan, None)  # type: ignore[method-assign]
    before = b.last.spool_command_m
    b.good()
    assert b.mode is Mode.SAFE and b.last.fault is FaultCode.INTERNAL
    assert abs(b.last.spool_command_m - before) <= P.ramp_rate_m_per_s * DT + 1e-12


@pytest.mark.parametrize(("field", "value"), [
    ("stale_limit_cycles", 0), ("ramp_rate_m_per_s", -1.0), ("safe_command_m", 0.02),
    ("stroke_rate_limit_m_per_s", math.nan), ("recover_good_cycles", 1.5),
])
def test_params_are_validated(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        SafetyParams(**{field: value})


def test_repeated_implausible_entries_latch_safe_until_restart() -> None:
    """A sensor implausible again and again must not toggle the seat between SAFE and ACTIVE:
    the latch_after_entries-th IMPLAUSIBLE entry within the window keeps it SAFE."""
    b = active_bench()
    for entry in range(P.latch_after_entries):
        b.reading(meas(stroke_m=0.5))  # beyond the travel: IMPLAUSIBLE, SAFE at once
        assert b.mode is Mode.SAFE and b.last.fault is FaultCode.IMPLAUSIBLE
        b.good(P.recover_good_cycles + 2)  # the stroke's jump back costs refused readings
        if entry < P.latch_after_entries - 1:
            assert b.mode is Mode.ACTIVE, entry
    assert b.mode is Mode.SAFE and b.app.safety.is_latched
    b.good(5 * P.recover_good_cycles)
    assert b.mode is Mode.SAFE


def test_stale_entries_do_not_latch() -> None:
    """Bus gaps are not the sensor's fault: any number of them recover."""
    b = active_bench()
    for _ in range(P.latch_after_entries + 2):
        b.stale(P.stale_limit_cycles + 1)
        assert b.mode is Mode.SAFE
        b.good(P.recover_good_cycles)
        assert b.mode is Mode.ACTIVE
    assert not b.app.safety.is_latched



SINE = SineReference(0.05, 0.5)


def sine_bench() -> Bench:
    b = Bench()
    b.app = ControllerApp(ControllerConfig(reference=SINE), period_s=CONTROL_PERIOD_S)
    return b


def reference_at_last_cycle(b: Bench) -> float:
    assert b.last.diagnostics is not None
    return b.last.diagnostics.reference_m


def test_reference_runs_on_the_plant_clock_not_the_cycle_count() -> None:
    """Cycles without a plant (before it starts, or periods it skipped) do not shift the
    sine; across the 16-bit wrap the clock goes on; a stale cycle advances it by one period."""
    b = sine_bench()
    for _ in range(700):
        b.last = b.app.cycle(None)  # no plant yet
    b.step = 65536 - P.init_good_cycles - 3
    b.good(P.init_good_cycles + 10)  # the step counter wraps at 65536 during these
    assert b.mode is Mode.ACTIVE and b.step > 65536
    assert reference_at_last_cycle(b) == pytest.approx(SINE.at((b.step - 1) * DT).position_m)
    b.step += 6  # the plant skipped six periods
    b.good()
    assert reference_at_last_cycle(b) == pytest.approx(SINE.at((b.step - 1) * DT).position_m)
    b.stale()  # DEGRADED: the law runs on, one period later
    assert b.mode is Mode.DEGRADED
    assert reference_at_last_cycle(b) == pytest.approx(SINE.at((b.step - 1) * DT).position_m)


# --- bumpless entry into control (issue 15, Found 1) ---------------------------------------


class ForceSpy:
    """The law demands a constant LAW_FORCE_N every cycle it runs (its diagnostics are the real
    law's); records the share of that demand which reaches the force loop."""

    LAW_FORCE_N = 100.0

    def __init__(self, app: ControllerApp) -> None:
        self.shares: list[float] = []
        law = app.controller.law
        assert law is not None
        law_step, loop_step = law.step, app.controller.force_loop.step

        def constant_law(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
            _, d = law_step(*args, **kwargs)
            return self.LAW_FORCE_N, d

        def spy_loop(force_n: float, *args: object, **kwargs: object):  # type: ignore[no-untyped-def]
            self.shares.append(force_n / self.LAW_FORCE_N)
            return loop_step(force_n, *args, **kwargs)

        law.step = constant_law  # type: ignore[method-assign]
        app.controller.force_loop.step = spy_loop  # type: ignore[method-assign]


def _assert_ramps_in(shares: list[float], n: int) -> None:
    """The k-th control cycle (k = 1..n) passes k/n of the law's force, then all of it."""
    expected = [min(1.0, k / n) for k in range(1, len(shares) + 1)]
    assert shares == pytest.approx(expected, abs=1e-12), [round(s, 3) for s in shares[:5]]


def test_force_demand_ramps_in_after_init() -> None:
    b = Bench()
    spy = ForceSpy(b.app)
    b.good(P.init_good_cycles)
    assert b.mode is Mode.ACTIVE
    b.good(P.ramp_in_cycles + 20)
    assert len(spy.shares) == P.ramp_in_cycles + 21  # the law ran on every control cycle
    _assert_ramps_in(spy.shares, P.ramp_in_cycles)


def test_force_demand_ramps_in_after_every_safe_recovery() -> None:
    """60 nominal pairs, 6 empty cycles (SAFE), 200 nominal: the cycle that re-enters ACTIVE
    runs the law with authority 1/ramp_in_cycles, not with what the cycles outside control
    would have accumulated; the same again after a second recovery."""
    b = Bench()
    spy = ForceSpy(b.app)
    b.good(60)
    for _ in range(2):
        b.stale(P.stale_limit_cycles + 1)
        assert b.mode is Mode.SAFE
        spy.shares.clear()
        b.good(P.recover_good_cycles)
        assert b.mode is Mode.ACTIVE
        b.good(P.ramp_in_cycles + 10)
        _assert_ramps_in(spy.shares, P.ramp_in_cycles)


def test_leaving_safe_starts_the_law_afresh() -> None:
    """The SAFE -> ACTIVE cycle runs the law as a newly built one would on the same reading
    (estimator, boundary layer, force-loop integral and follow filter all reset), with
    authority 1/ramp_in_cycles; while SAFE the law does not run at all."""
    b = active_bench()
    b.good(300)  # the law has a history now
    b.stale(P.stale_limit_cycles + 1)
    assert b.mode is Mode.SAFE
    calls = []
    law_step = b.app.controller.step

    def counting_step(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
        calls.append(b.mode)
        return law_step(*args, **kwargs)

    b.app.controller.step = counting_step  # type: ignore[method-assign]
    b.good(P.recover_good_cycles - 1)
    assert b.mode is Mode.SAFE and calls == []
    m = meas(spool_m=0.0, stroke_m=3e-4, accel=0.4, pressure_pa=1.5e5)
    b.reading(m)
    assert b.mode is Mode.ACTIVE and len(calls) == 1
    fresh = SeatController(ControllerConfig())
    t_s = (b.step - 1) * CONTROL_PERIOD_S
    spool, diag = fresh.step(m, t_s, CONTROL_PERIOD_S, 1 / P.ramp_in_cycles)
    assert b.last.diagnostics == diag
    assert b.last.spool_command_m == pytest.approx(spool)


def test_recovery_cycle_reports_no_fault() -> None:
    """The status frame's FaultCode is an integer on every cycle, NONE once control resumes."""
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    b.good(P.recover_good_cycles)
    assert b.mode is Mode.ACTIVE
    assert b.last.fault is FaultCode.NONE and int(b.last.fault) == 0


def test_law_exception_ramps_the_spool_down_and_stays_safe() -> None:
    """With a command of 6 mm standing, a law that raises: the spool is ramped to centre at the
    safe rate (30 cycles), never jumped; the law is not run again while SAFE; control resumes
    after recover_good_cycles, with the law reset."""
    b = active_bench()
    real_step = b.app.controller.step
    b.app.controller.step = lambda *a, **k: (0.006, None)  # type: ignore[method-assign]
    b.good(10)
    assert b.last.spool_command_m == pytest.approx(0.006)
    calls = []

    def boom(*args: object, **kwargs: object) -> None:
        calls.append(1)
        raise ZeroDivisionError("law bug")

    b.app.controller.step = boom  # type: ignore[method-assign]
    sent = []
    for _ in range(40):
        b.good()
        assert b.mode is Mode.SAFE and b.last.fault is FaultCode.INTERNAL
        sent.append(b.last.spool_command_m)
    step = P.ramp_rate_m_per_s * DT
    expected = [max(0.0, 0.006 - step * (k + 1)) for k in range(40)]
    assert sent == pytest.approx(expected, abs=1e-12)
    assert calls == [1] and b.app.counters.internal_faults == 1
    b.app.controller.step = real_step  # type: ignore[method-assign]
    b.good(P.recover_good_cycles - 40)  # the fault's own cycle was not a good one
    assert b.mode is Mode.SAFE
    b.good()
    assert b.mode is Mode.ACTIVE and b.last.fault is FaultCode.NONE


def test_a_railed_accelerometer_takes_the_seat_to_safe() -> None:
    """+320 m/s^2 (the rail) is accepted for accel_rail_cycles readings, as a floor peak can
    be; the next one is IMPLAUSIBLE: SAFE at once."""
    b = active_bench()
    for k in range(P.accel_rail_cycles + 1):
        cmd = b.last.spool_command_m
        b.reading(meas(spool_m=cmd + 1e-6 * (k % 3 - 1), stroke_m=1e-5 * (k % 5),
                       pressure_pa=2e3 * (k % 4), accel=P.accel_full_scale_mps2))
        if k < P.accel_rail_cycles:
            assert b.mode is Mode.ACTIVE, k
    assert b.mode is Mode.SAFE and b.last.fault is FaultCode.IMPLAUSIBLE


def test_a_law_gone_wild_is_slew_limited_in_control() -> None:
    """A law alternating between +-9.5 mm: the sent command moves one slew step per cycle,
    and the monitor counts every cycle it held back."""
    b = active_bench()
    flip = [1.0]

    def wild(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
        flip[0] = -flip[0]
        return flip[0] * P.spool_limit_m, None

    b.app.controller.step = wild  # type: ignore[method-assign]
    previous = b.last.spool_command_m
    for _ in range(30):
        b.good()
        assert abs(b.last.spool_command_m - previous) <= P.slew_rate_limit_m_per_s * DT + 1e-15
        previous = b.last.spool_command_m
    assert b.app.safety.slew_limited_cycles == 30
