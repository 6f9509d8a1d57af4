"""The safety monitor's states, transitions and numbers (docs/SAFETY.md), table-driven, with
`ControllerApp` fed readings directly (no bus, no clock)."""

from __future__ import annotations

import math

import pytest

from firmware_py.app import ControllerApp
from firmware_py.core.controllers import ControllerConfig, SineReference
from firmware_py.core.errors import ConfigError
from firmware_py.core.safety import SafetyMonitor, SafetyParams
from firmware_py.core.signals import FaultCode, Measurements, Mode, SensorReading
from firmware_py.runtime.timing import CONTROL_PERIOD_S

P = SafetyParams()
DT = 0.001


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
            self.last = self.app.cycle(SensorReading(m, self.step % 65536))
            self.step += 1

    def reading(self, m: Measurements, step: int | None = None) -> None:
        self.last = self.app.cycle(
            SensorReading(m, (self.step if step is None else step) % 65536))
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
    d = mon.decide(True, FaultCode.NONE)
    mon.limit(P.spool_limit_m, d, DT)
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
