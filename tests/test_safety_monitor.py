"""The safety monitor on its own (firmware_py.core.safety): its limits at their boundaries, the
accelerometer-rail rule, the command's slew limit, the latch window, the rate check's clock and
its parameters, driven cycle by cycle through the calls ControllerApp makes (plausibility,
decide, authority, limit). docs/SAFETY.md states every number tested here."""

from __future__ import annotations

import math
from pathlib import Path

import cantools
import pytest

from firmware_py.core.errors import ConfigError
from firmware_py.core.safety import SafetyDecision, SafetyMonitor, SafetyParams
from firmware_py.core.signals import FaultCode, Measurements, Mode
from firmware_py.runtime.timing import CONTROL_PERIOD_S

P = SafetyParams()
DT = CONTROL_PERIOD_S  # one control cycle
DBC = cantools.database.load_file(Path(__file__).resolve().parents[1] / "dbc" / "seat.dbc")
STROKE = DBC.get_message_by_name("SEAT_SENSORS_B").get_signal_by_name("Stroke")
PRESSURE = DBC.get_message_by_name("SEAT_SENSORS_B").get_signal_by_name("PressureDrop")
ACCEL = DBC.get_message_by_name("SEAT_SENSORS_A").get_signal_by_name("SprungAccel")
SLEW_STEP = P.slew_rate_limit_m_per_s * DT  # the most the command moves in one control cycle
RAMP_STEP = P.ramp_rate_m_per_s * DT  # the most it moves in one cycle outside control


def meas(*, stroke_m: float = 0.0, pressure_pa: float = 0.0, accel: float = 0.0,
         spool_m: float = 0.0, roll_rad: float = 0.0) -> Measurements:
    return Measurements(sprung_accel_mps2=accel, roll_rad=roll_rad, spool_position_m=spool_m,
                        pressure_drop_pa=pressure_pa, stroke_m=stroke_m)


def live(k: int, **channels: float) -> Measurements:
    """Reading number k: a few LSB of noise on every channel (so none looks frozen), with the
    given channels (meas' names) offset by that noise."""
    noise = {"stroke_m": 5e-6 * (k % 5), "pressure_pa": 1e3 * (k % 4),
             "accel": 0.01 * (k % 3), "spool_m": 1e-6 * (k % 2)}
    return meas(**{name: channels.get(name, 0.0) + n for name, n in noise.items()},
                roll_rad=channels.get("roll_rad", 0.0))


def decoded(signal: cantools.database.Signal, raw: int) -> float:
    """What the firmware's decoder makes of raw value `raw` (cantools' own conversion)."""
    return float(signal.conversion.raw_to_scaled(raw, False))


def monitor(params: SafetyParams = P) -> SafetyMonitor:
    return SafetyMonitor(params, period_s=DT)


def good_cycles(mon: SafetyMonitor, n: int) -> None:
    """n cycles, each with a fresh plausible reading; the command follows the law's zero."""
    for _ in range(n):
        mon.limit(0.0, mon.decide(True, FaultCode.NONE), DT)


def active_monitor(params: SafetyParams = P) -> SafetyMonitor:
    mon = monitor(params)
    good_cycles(mon, params.init_good_cycles)
    assert mon.mode is Mode.ACTIVE
    return mon


# --- the CAN resolutions are the DBC's --------------------------------------------------------


def test_resolutions_and_accelerometer_range_are_the_dbc_s() -> None:
    assert P.stroke_resolution_m == STROKE.scale
    assert P.pressure_resolution_pa == PRESSURE.scale
    assert P.accel_full_scale_mps2 == ACCEL.maximum == -ACCEL.minimum


# --- limits at their boundaries (Found 5) -----------------------------------------------------

STROKE_LIMIT_RAW = round(P.stroke_limit_m / STROKE.scale)  # 24000 = 0.12 m
PRESSURE_LIMIT_RAW = round(1.1 * P.supply_pressure_pa / PRESSURE.scale)  # 11377: holds 1.1 P_s


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(("raw_offset", "fault"), [
    (-1, FaultCode.NONE), (0, FaultCode.NONE), (1, FaultCode.IMPLAUSIBLE)])
def test_stroke_limit_boundary(sign: int, raw_offset: int, fault: FaultCode) -> None:
    """limit - LSB and the limit itself (raw 24000, decoded 0.12000000000000001) are within the
    travel; one LSB beyond it is IMPLAUSIBLE."""
    stroke = decoded(STROKE, sign * (STROKE_LIMIT_RAW + raw_offset))
    assert monitor().plausibility(meas(stroke_m=stroke), 0.0) is fault


def test_the_stroke_limit_decodes_above_its_nominal_value() -> None:
    """The case the tolerance exists for: a strict comparison against 0.12 would refuse it."""
    assert decoded(STROKE, STROKE_LIMIT_RAW) > P.stroke_limit_m


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(("raw_offset", "fault"), [
    (-1, FaultCode.NONE), (0, FaultCode.NONE), (1, FaultCode.IMPLAUSIBLE)])
def test_pressure_limit_boundary(sign: int, raw_offset: int, fault: FaultCode) -> None:
    """1.1 P_s = 11.37675 MPa lies inside the step of raw 11377 (11.3765-11.3775 MPa): that
    reading and the one below are plausible, the next step up is not."""
    pressure = decoded(PRESSURE, sign * (PRESSURE_LIMIT_RAW + raw_offset))
    assert monitor().plausibility(meas(pressure_pa=pressure), 0.0) is fault


def test_limits_scale_with_their_params() -> None:
    """The limits are the parameters', not constants: a 0.05 m travel limit trips at 0.06 m."""
    mon = monitor(SafetyParams(stroke_limit_m=0.05, supply_pressure_pa=1e6))
    assert mon.plausibility(meas(stroke_m=0.04), 0.0) is FaultCode.NONE
    assert mon.plausibility(meas(stroke_m=0.06), 0.0) is FaultCode.IMPLAUSIBLE
    mon = monitor(SafetyParams(supply_pressure_pa=1e6))
    assert mon.plausibility(meas(pressure_pa=1.09e6), 0.0) is FaultCode.NONE
    assert mon.plausibility(meas(pressure_pa=1.11e6), 0.0) is FaultCode.IMPLAUSIBLE


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("channel", ["sprung_accel_mps2", "roll_rad", "spool_position_m",
                                     "pressure_drop_pa", "stroke_m"])
def test_every_channel_must_be_finite(channel: str, bad: float) -> None:
    m = meas()
    m = m._replace(**{channel: bad})
    assert monitor().plausibility(m, 0.0) is FaultCode.OUT_OF_RANGE


# --- the accelerometer's rail (Found 6b) ------------------------------------------------------

RAIL = P.accel_rail_fraction * P.accel_full_scale_mps2  # 304 m/s^2


@pytest.mark.parametrize("level", [RAIL, -RAIL, P.accel_full_scale_mps2,
                                   -P.accel_full_scale_mps2])
def test_a_sustained_railed_accelerometer_is_implausible(level: float) -> None:
    """accel_rail_cycles readings in a row at (or beyond) 95 % of the range are accepted (real
    floor peaks), the next one is a railed sensor."""
    mon = monitor()
    for i in range(P.accel_rail_cycles):
        assert mon.plausibility(meas(accel=level), 0.0) is FaultCode.NONE, i
        mon.decide(True, FaultCode.NONE)
    assert mon.plausibility(meas(accel=level), 0.0) is FaultCode.IMPLAUSIBLE


def test_just_below_the_rail_is_never_implausible() -> None:
    mon = monitor()
    below = decoded(ACCEL, round(RAIL / ACCEL.scale) - 3)  # 303.97 (+ up to 0.02 of noise)
    for k in range(10 * P.accel_rail_cycles):
        assert mon.plausibility(live(k, accel=below * (-1) ** (k // 7)), 0.0) is FaultCode.NONE
        mon.limit(0.0, mon.decide(True, FaultCode.NONE), DT)
    assert mon.mode is Mode.ACTIVE


def test_one_reading_off_the_rail_starts_the_count_again() -> None:
    mon = monitor()
    for _ in range(3):
        for _ in range(P.accel_rail_cycles):
            assert mon.plausibility(meas(accel=RAIL), 0.0) is FaultCode.NONE
        assert mon.plausibility(meas(accel=100.0), 0.0) is FaultCode.NONE


def test_a_railed_accelerometer_blocks_init_and_recovery() -> None:
    """The rule holds in every state: a railed sensor keeps INIT from entering ACTIVE (and the
    same counts in SAFE, so it blocks a recovery too)."""
    mon = monitor()
    for _ in range(P.init_good_cycles + P.accel_rail_cycles + 10):
        fault = mon.plausibility(meas(accel=-P.accel_full_scale_mps2), 0.0)
        mon.limit(0.0, mon.decide(True, fault), DT)
    assert mon.mode is Mode.INIT and fault is FaultCode.IMPLAUSIBLE


def test_rail_cycles_is_a_parameter() -> None:
    mon = monitor(SafetyParams(accel_rail_cycles=2, accel_rail_fraction=0.5))
    assert [mon.plausibility(meas(accel=160.0), 0.0) for _ in range(3)] == [
        FaultCode.NONE, FaultCode.NONE, FaultCode.IMPLAUSIBLE]


# --- the stroke-rate check's clock ------------------------------------------------------------


@pytest.mark.parametrize("stale_cycles", [0, 1, 4])
@pytest.mark.parametrize(("share", "fault"), [(0.9, FaultCode.NONE),
                                              (1.1, FaultCode.OUT_OF_RANGE)])
def test_stroke_rate_is_judged_over_the_time_since_the_previous_reading(
        stale_cycles: int, share: float, fault: FaultCode) -> None:
    """The stroke may move stroke_rate_limit_m_per_s times the time since the previous
    reading (one cycle, plus one per cycle without a reading): 90 % of that is accepted,
    110 % refused."""
    mon = monitor()
    assert mon.plausibility(meas(stroke_m=0.0), 0.0) is FaultCode.NONE
    mon.decide(True, FaultCode.NONE)
    for _ in range(stale_cycles):
        mon.decide(False, FaultCode.SENSOR_STALE)
    elapsed_s = (stale_cycles + 1) * DT
    step = share * P.stroke_rate_limit_m_per_s * elapsed_s
    assert mon.plausibility(meas(stroke_m=step), 0.0) is fault


def test_a_refused_rate_reading_still_becomes_the_previous_one() -> None:
    """A spike is refused, and so is the jump back from it (docs/SAFETY.md: one spike costs two
    refused readings), then the readings are good again."""
    mon = monitor()
    faults = []
    for stroke in (0.0, 0.05, 0.0, 0.0):
        faults.append(mon.plausibility(meas(stroke_m=stroke), 0.0))
        mon.decide(True, faults[-1])
    assert faults == [FaultCode.NONE, FaultCode.OUT_OF_RANGE, FaultCode.OUT_OF_RANGE,
                      FaultCode.NONE]


# --- frozen channels: only while controlling, 0 = off -----------------------------------------


def _steady(mon: SafetyMonitor) -> FaultCode:
    """One cycle with exactly the same reading on every channel."""
    fault = mon.plausibility(meas(stroke_m=0.01, pressure_pa=2e5, accel=0.3), mon.last_command_m)
    mon.limit(0.0, mon.decide(True, fault), DT)
    return fault


def test_a_steady_reading_does_not_block_init() -> None:
    """In INIT (and SAFE) the seat is passive and may sit still: the frozen check waits for
    control, then counts."""
    params = SafetyParams(frozen_sensor_cycles=10)
    mon = monitor(params)
    for _ in range(params.init_good_cycles):
        assert _steady(mon) is FaultCode.NONE
    assert mon.mode is Mode.ACTIVE
    faults = [_steady(mon) for _ in range(params.frozen_sensor_cycles)]
    assert faults[-1] is FaultCode.IMPLAUSIBLE and mon.mode is Mode.SAFE
    assert faults[:-1] == [FaultCode.NONE] * (params.frozen_sensor_cycles - 1)


def test_a_steady_reading_does_not_block_recovery_from_safe() -> None:
    params = SafetyParams(frozen_sensor_cycles=10)
    mon = active_monitor(params)
    mon.decide(False, FaultCode.IMPLAUSIBLE)
    assert mon.mode is Mode.SAFE
    for _ in range(params.recover_good_cycles):
        assert _steady(mon) is FaultCode.NONE
    assert mon.mode is Mode.ACTIVE


def test_frozen_sensor_cycles_zero_switches_the_check_off() -> None:
    mon = active_monitor(SafetyParams(frozen_sensor_cycles=0))
    for _ in range(5 * P.frozen_sensor_cycles):
        assert _steady(mon) is FaultCode.NONE
    assert mon.mode is Mode.ACTIVE


def test_roll_is_exempt_from_the_frozen_check() -> None:
    """Roll sits still on a flat road within its noise and the law does not use it."""
    mon = active_monitor()
    for k in range(3 * P.frozen_sensor_cycles):
        fault = mon.plausibility(live(k, roll_rad=0.01), mon.last_command_m)
        mon.limit(0.0, mon.decide(True, fault), DT)
        assert fault is FaultCode.NONE


# --- the spool-tracking check -----------------------------------------------------------------


def test_spool_tracking_tolerance_boundary_and_reset() -> None:
    """A spool exactly at the tolerance from its command is tracking; beyond it for
    spool_tracking_cycles readings is IMPLAUSIBLE; one tracking reading starts the count again."""
    mon = active_monitor()
    off = P.spool_tracking_tolerance_m

    def reading(spool_m: float, k: int) -> FaultCode:
        m = live(k)  # the spool exactly spool_m off its command (0), on alternate sides
        m = Measurements(m.sprung_accel_mps2, m.roll_rad, spool_m * (-1) ** k,
                         m.pressure_drop_pa, m.stroke_m)
        fault = mon.plausibility(m, 0.0)
        mon.limit(0.0, mon.decide(True, fault), DT)
        return fault

    for k in range(3 * P.spool_tracking_cycles):
        assert reading(off, k) is FaultCode.NONE
    for k in range(P.spool_tracking_cycles - 1):
        assert reading(2 * off, k) is FaultCode.NONE
    assert reading(0.0, 0) is FaultCode.NONE  # back on track: the count restarts
    faults = [reading(2 * off, k) for k in range(P.spool_tracking_cycles)]
    assert faults[:-1] == [FaultCode.NONE] * (P.spool_tracking_cycles - 1)
    assert faults[-1] is FaultCode.IMPLAUSIBLE and mon.mode is Mode.SAFE


def test_spool_tracking_is_judged_against_the_command_sent() -> None:
    """A spool standing at a 5 mm command is tracking it; the same spool with the command at
    0.5 mm is 4.5 mm off, beyond the tolerance, and held spool_tracking_cycles is IMPLAUSIBLE."""
    mon = active_monitor()
    for k in range(3 * P.spool_tracking_cycles):
        assert mon.plausibility(live(k, spool_m=0.005), 0.005) is FaultCode.NONE
        mon.decide(True, FaultCode.NONE)
    faults = []
    for k in range(P.spool_tracking_cycles):
        faults.append(mon.plausibility(live(k, spool_m=0.005), 0.0005))
        mon.decide(True, faults[-1])
    assert faults[-1] is FaultCode.IMPLAUSIBLE and FaultCode.IMPLAUSIBLE not in faults[:-1]


def test_spool_tracking_is_not_judged_outside_control() -> None:
    """In INIT the valve driver centres the spool whatever the monitor last sent."""
    mon = monitor()
    for k in range(P.init_good_cycles - 1):
        assert mon.plausibility(live(k, spool_m=0.009), 0.0) is FaultCode.NONE
        mon.decide(True, FaultCode.NONE)
    assert mon.mode is Mode.INIT
    mon.decide(True, FaultCode.IMPLAUSIBLE)  # INIT stays INIT; and in SAFE:
    mon = active_monitor()
    mon.decide(True, FaultCode.IMPLAUSIBLE)
    for k in range(P.recover_good_cycles - 1):
        assert mon.plausibility(live(k, spool_m=0.009), 0.0) is FaultCode.NONE
        mon.decide(True, FaultCode.NONE)
    assert mon.mode is Mode.SAFE


# --- the command: slew limit in control, ramp outside it (Found 6a) ---------------------------


def test_slew_limit_in_control_and_its_counter() -> None:
    """In control the command moves at most slew_rate_limit_m_per_s * dt per cycle towards the
    law's (8 mm per 1 ms cycle); each cycle it held back is counted, a step within it is not."""
    mon = active_monitor()
    up = [mon.limit(P.spool_limit_m, mon.decide(True, FaultCode.NONE), DT) for _ in range(3)]
    assert up == pytest.approx([SLEW_STEP, P.spool_limit_m, P.spool_limit_m])
    assert mon.slew_limited_cycles == 1 and round(SLEW_STEP, 12) == 0.008
    down = [mon.limit(-P.spool_limit_m, mon.decide(True, FaultCode.NONE), DT) for _ in range(3)]
    assert down == pytest.approx([P.spool_limit_m - SLEW_STEP, P.spool_limit_m - 2 * SLEW_STEP,
                                  -P.spool_limit_m])
    assert mon.slew_limited_cycles == 3


def test_a_step_of_exactly_the_slew_limit_is_not_held_back() -> None:
    params = SafetyParams(slew_rate_limit_m_per_s=1.0)  # 1 mm per cycle
    mon = active_monitor(params)
    sent = [mon.limit(0.0035, mon.decide(True, FaultCode.NONE), DT) for _ in range(5)]
    assert sent == pytest.approx([0.001, 0.002, 0.003, 0.0035, 0.0035])
    assert mon.slew_limited_cycles == 3
    mon.limit(0.0025, mon.decide(True, FaultCode.NONE), DT)  # exactly one step down
    assert mon.last_command_m == pytest.approx(0.0025) and mon.slew_limited_cycles == 3


def test_a_law_alternating_between_the_limits_moves_the_spool_one_slew_step_a_cycle() -> None:
    """A corrupted law asking for +-9.5 mm on alternate cycles (17 mm a cycle was seen from a
    fuzzed stream) gets a command that never jumps more than one slew step."""
    mon = active_monitor()
    previous = mon.last_command_m
    for k in range(50):
        wanted = P.spool_limit_m if k % 2 else -P.spool_limit_m
        command = mon.limit(wanted, mon.decide(True, FaultCode.NONE), DT)
        assert abs(command - previous) <= SLEW_STEP + 1e-15
        assert abs(command) <= P.spool_limit_m
        previous = command
    assert mon.slew_limited_cycles == 50


def test_outside_control_the_command_ramps_at_the_safe_rate() -> None:
    mon = active_monitor()
    for _ in range(10):
        mon.limit(P.spool_limit_m, mon.decide(True, FaultCode.NONE), DT)
    start = mon.last_command_m
    d = mon.decide(True, FaultCode.IMPLAUSIBLE)
    assert d.mode is Mode.SAFE and not d.use_controller
    sent = [mon.limit(P.spool_limit_m, d, DT)] + [
        mon.limit(P.spool_limit_m, mon.decide(False, FaultCode.SENSOR_STALE), DT)
        for _ in range(4)]
    assert sent == pytest.approx([start - RAMP_STEP * (k + 1) for k in range(5)])
    assert mon.slew_limited_cycles == math.ceil(P.spool_limit_m / SLEW_STEP) - 1  # SAFE: none


def test_the_slew_limit_scales_with_the_period() -> None:
    mon = active_monitor()
    assert mon.limit(P.spool_limit_m, mon.decide(True, FaultCode.NONE), DT / 2) == pytest.approx(
        SLEW_STEP / 2)


@pytest.mark.parametrize("wanted", [math.nan, math.inf, -math.inf])
def test_a_non_finite_wish_holds_the_command(wanted: float) -> None:
    """limit()'s own guard: a non-finite command from the law is never sent, nor clamped into a
    full-scale one; the previous command is held (the app reports INTERNAL)."""
    mon = active_monitor()
    for _ in range(3):
        mon.limit(0.002, mon.decide(True, FaultCode.NONE), DT)
    assert mon.last_command_m == pytest.approx(0.002)
    assert mon.limit(wanted, mon.decide(True, FaultCode.NONE), DT) == pytest.approx(0.002)


def test_the_command_never_leaves_the_spool_limit() -> None:
    params = SafetyParams(slew_rate_limit_m_per_s=1000.0)  # the slew limit out of the way
    mon = active_monitor(params)
    for wanted in (1.0, -1.0, 0.02, -0.02):
        assert abs(mon.limit(wanted, mon.decide(True, FaultCode.NONE), DT)) == P.spool_limit_m


# --- the ramp-in (Found 1), the internal fault and the recovery --------------------------------


def test_a_decision_is_what_the_cycle_does() -> None:
    mon = monitor()
    assert mon.decide(True, FaultCode.NONE) == SafetyDecision(Mode.INIT, FaultCode.NONE,
                                                               False, False)
    good_cycles(mon, P.init_good_cycles)
    assert mon.decide(True, FaultCode.NONE) == SafetyDecision(Mode.ACTIVE, FaultCode.NONE,
                                                               True, False)
    assert mon.decide(False, FaultCode.BAD_CRC) == SafetyDecision(Mode.DEGRADED,
                                                                  FaultCode.BAD_CRC, True, False)
    assert mon.decide(True, FaultCode.IMPLAUSIBLE) == SafetyDecision(
        Mode.SAFE, FaultCode.IMPLAUSIBLE, False, False)


def test_authority_counts_control_cycles_only() -> None:
    mon = monitor()
    shares = []
    for _ in range(P.init_good_cycles + 3):
        mon.decide(True, FaultCode.NONE)
        shares.append(mon.authority())
    assert shares[:P.init_good_cycles - 1] == [0.0] * (P.init_good_cycles - 1)
    assert shares[P.init_good_cycles - 1:] == pytest.approx(
        [k / P.ramp_in_cycles for k in (1, 2, 3, 4)])
    mon.decide(False, FaultCode.SENSOR_STALE)  # DEGRADED is control: the ramp goes on
    assert mon.authority() == pytest.approx(5 / P.ramp_in_cycles)


def test_recovery_cycle_resets_the_law_and_clears_the_fault() -> None:
    mon = active_monitor()
    mon.decide(True, FaultCode.IMPLAUSIBLE)
    decisions = [mon.decide(True, FaultCode.NONE) for _ in range(P.recover_good_cycles)]
    assert [d.mode for d in decisions[:-1]] == [Mode.SAFE] * (P.recover_good_cycles - 1)
    assert all(d.fault is FaultCode.IMPLAUSIBLE and not d.reset_controller
               for d in decisions[:-1])
    last = decisions[-1]
    assert last.mode is Mode.ACTIVE and last.use_controller and last.reset_controller
    assert last.fault is FaultCode.NONE
    assert mon.authority() == pytest.approx(1 / P.ramp_in_cycles)


def test_init_entry_does_not_reset_the_law() -> None:
    """The estimator warmed up during INIT: entering ACTIVE from INIT keeps it."""
    mon = monitor()
    decisions = [mon.decide(True, FaultCode.NONE) for _ in range(P.init_good_cycles + 1)]
    assert decisions[-2].mode is Mode.ACTIVE and not any(d.reset_controller for d in decisions)


def test_internal_fault_needs_a_whole_recovery_and_counts_once() -> None:
    mon = active_monitor()
    transitions = mon.transitions
    d = mon.decide_internal_fault()
    assert (d.mode, d.fault, d.use_controller, d.reset_controller) == (
        Mode.SAFE, FaultCode.INTERNAL, False, False)
    assert mon.transitions == transitions + 1 and mon.safe_entries == 1
    d = mon.decide_internal_fault()  # already SAFE: no new entry
    assert d.mode is Mode.SAFE and mon.transitions == transitions + 1 and mon.safe_entries == 1
    modes = [mon.decide(True, FaultCode.NONE).mode for _ in range(P.recover_good_cycles)]
    assert modes[-2] is Mode.SAFE and modes[-1] is Mode.ACTIVE


def test_internal_fault_mid_recovery_restarts_the_count() -> None:
    mon = active_monitor()
    mon.decide_internal_fault()
    good_cycles(mon, P.recover_good_cycles - 1)
    mon.decide_internal_fault()
    good_cycles(mon, P.recover_good_cycles - 1)
    assert mon.mode is Mode.SAFE
    good_cycles(mon, 1)
    assert mon.mode is Mode.ACTIVE


def test_degraded_reports_why() -> None:
    mon = active_monitor()
    assert mon.decide(False, FaultCode.NONE).fault is FaultCode.SENSOR_STALE
    assert mon.decide(False, FaultCode.BAD_CRC).fault is FaultCode.BAD_CRC
    d = mon.decide(True, FaultCode.NONE)
    assert d.mode is Mode.ACTIVE and d.fault is FaultCode.NONE
    assert mon.transitions == 3  # INIT -> ACTIVE -> DEGRADED -> ACTIVE


def test_stale_entry_into_safe_reports_sensor_stale() -> None:
    mon = active_monitor()
    for _ in range(P.stale_limit_cycles):
        assert mon.decide(False, FaultCode.NONE).mode is Mode.DEGRADED
    d = mon.decide(False, FaultCode.NONE)
    assert d.mode is Mode.SAFE and d.fault is FaultCode.SENSOR_STALE


# --- the latch window -------------------------------------------------------------------------


def _entries_at(gaps: list[int], window: int) -> SafetyMonitor:
    """IMPLAUSIBLE SAFE entries whose cycles are `gaps` apart (each gap long enough to recover:
    recover_good_cycles + some ACTIVE cycles), with latch_window_cycles = window."""
    mon = active_monitor(SafetyParams(latch_window_cycles=window))
    mon.decide(True, FaultCode.IMPLAUSIBLE)
    for gap in gaps:
        good_cycles(mon, gap - 1)
        assert mon.mode is Mode.ACTIVE
        mon.decide(True, FaultCode.IMPLAUSIBLE)
        assert mon.mode is Mode.SAFE
    return mon


def test_three_entries_within_the_window_latch() -> None:
    window = 1000
    assert _entries_at([300, window - 1 - 300], window).is_latched  # 3rd at window - 1


def test_entries_older_than_the_window_expire() -> None:
    """An entry exactly latch_window_cycles ago is outside the window: the 3rd entry then finds
    only one other and does not latch; much later ones neither."""
    window = 1000
    assert not _entries_at([300, window - 300], window).is_latched
    assert not _entries_at([600, 600, 600, 600], window).is_latched


def test_latched_safe_never_recovers() -> None:
    mon = _entries_at([300, 300], 10_000)
    assert mon.is_latched and mon.safe_entries == 3
    good_cycles(mon, 10 * P.recover_good_cycles)
    assert mon.mode is Mode.SAFE and mon.fault is FaultCode.IMPLAUSIBLE


def test_latch_after_entries_is_a_parameter() -> None:
    mon = active_monitor(SafetyParams(latch_after_entries=1))
    mon.decide(True, FaultCode.IMPLAUSIBLE)
    assert mon.is_latched


def test_stale_entries_never_latch() -> None:
    mon = active_monitor(SafetyParams(latch_after_entries=1))
    for _ in range(P.stale_limit_cycles + 1):
        mon.decide(False, FaultCode.SENSOR_STALE)
    assert mon.mode is Mode.SAFE and not mon.is_latched


# --- parameters -------------------------------------------------------------------------------

INT_FIELDS = ("init_good_cycles", "stale_limit_cycles", "recover_good_cycles",
              "latch_after_entries", "latch_window_cycles", "spool_tracking_cycles",
              "ramp_in_cycles", "accel_rail_cycles")
POSITIVE_FIELDS = ("ramp_rate_m_per_s", "spool_limit_m", "stroke_limit_m", "supply_pressure_pa",
                   "spool_tracking_tolerance_m", "stroke_rate_limit_m_per_s",
                   "stroke_resolution_m", "pressure_resolution_pa", "slew_rate_limit_m_per_s",
                   "accel_full_scale_mps2")


@pytest.mark.parametrize("field", INT_FIELDS)
def test_cycle_counts_are_integers_of_at_least_one(field: str) -> None:
    assert getattr(SafetyParams(**{field: 1}), field) == 1
    for bad in (0, 2.0, True):
        with pytest.raises(ConfigError, match=rf"^{field}: must be an integer >= 1, got "):
            SafetyParams(**{field: bad})


def test_frozen_sensor_cycles_may_be_zero_not_negative() -> None:
    assert SafetyParams(frozen_sensor_cycles=0).frozen_sensor_cycles == 0
    with pytest.raises(ConfigError, match=r"^frozen_sensor_cycles: must be an integer >= 0, "):
        SafetyParams(frozen_sensor_cycles=-1)


@pytest.mark.parametrize("field", POSITIVE_FIELDS)
def test_rates_limits_and_resolutions_are_finite_and_positive(field: str) -> None:
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigError, match=rf"^{field}: must be a finite number > 0, got "):
            SafetyParams(**{field: bad})


def test_rail_fraction_is_a_share_of_the_range() -> None:
    assert SafetyParams(accel_rail_fraction=1.0).accel_rail_fraction == 1.0
    for bad in (0.0, 1.01, math.nan):
        with pytest.raises(ConfigError, match=rf"^accel_rail_fraction: must be in \(0, 1\], "
                                              rf"got {bad!r}$"):
            SafetyParams(accel_rail_fraction=bad)


def test_safe_command_within_the_spool_limit() -> None:
    assert SafetyParams(safe_command_m=-P.spool_limit_m).safe_command_m == -P.spool_limit_m
    with pytest.raises(ConfigError, match=r"^safe_command_m: must be within \+-spool_limit_m "
                                          r"\(0.0095\), got 0.01$"):
        SafetyParams(safe_command_m=0.01)


def test_monitor_needs_a_period() -> None:
    with pytest.raises(ConfigError, match="^period_s: "):
        SafetyMonitor(period_s=0.0)
    mon = SafetyMonitor(period_s=0.002)
    assert mon.params == P and mon.mode is Mode.INIT and mon.fault is FaultCode.NONE
    assert mon.last_command_m == P.safe_command_m


def test_a_nonzero_safe_command_is_where_init_and_safe_go() -> None:
    params = SafetyParams(safe_command_m=0.001)
    mon = SafetyMonitor(params, period_s=DT)
    assert mon.last_command_m == 0.001
    d = mon.decide(True, FaultCode.NONE)
    assert mon.limit(0.005, d, DT) == 0.001  # INIT: the law's wish is not sent


# --- what mutation testing found unpinned after the thresholds were precomputed --------------
FIELD = {"accel": "sprung_accel_mps2", "spool_m": "spool_position_m",
         "pressure_pa": "pressure_drop_pa", "stroke_m": "stroke_m"}


def _frozen_reading(mon: SafetyMonitor, k: int, channel: str, value: float) -> FaultCode:
    """One cycle whose reading has noise on every channel but `channel`, held at `value`."""
    m = live(k)._replace(**{FIELD[channel]: value})
    fault = mon.plausibility(m, mon.last_command_m)
    mon.limit(0.0, mon.decide(True, fault), DT)
    return fault


@pytest.mark.parametrize("channel", sorted(FIELD))
def test_each_channel_frozen_in_control_trips_exactly_after_its_count(channel: str) -> None:
    """Reading 1 has no predecessor; readings 2..50 repeat it; reading 51 differs, which
    starts the count again; readings 52.. repeat it, and the 100th repeat (reading 151) is
    IMPLAUSIBLE. The spool channel too: its value sits within the tracking tolerance."""
    mon = active_monitor()
    first_implausible = None
    for k in range(1, 200):
        fault = _frozen_reading(mon, k, channel, 1e-3 if k <= 50 else 2e-3)
        if fault is FaultCode.IMPLAUSIBLE:
            first_implausible = k
            break
        assert fault is FaultCode.NONE
    assert first_implausible == 51 + P.frozen_sensor_cycles


@pytest.mark.parametrize("channel", sorted(FIELD))
def test_a_frozen_count_starts_again_after_control_was_left(channel: str) -> None:
    """60 repeats in ACTIVE, SAFE on stale data, a recovery with the channel still at the same
    value (not judged outside control), then 60 more repeats in control: 60 < 100, plausible."""
    mon = active_monitor()
    readings = iter(range(1, 10_000))
    for _ in range(60):
        assert _frozen_reading(mon, next(readings), channel, 1e-3) is FaultCode.NONE
    for _ in range(P.stale_limit_cycles + 1):
        mon.limit(0.0, mon.decide(False, FaultCode.SENSOR_STALE), DT)
    assert mon.mode is Mode.SAFE
    for _ in range(P.recover_good_cycles):
        assert _frozen_reading(mon, next(readings), channel, 1e-3) is FaultCode.NONE
    assert mon.mode is Mode.ACTIVE
    for _ in range(60):
        assert _frozen_reading(mon, next(readings), channel, 1e-3) is FaultCode.NONE
    assert mon.mode is Mode.ACTIVE


@pytest.mark.parametrize("bad", [None, "0.1", object()])
def test_a_channel_that_is_not_a_number_is_out_of_range_not_an_exception(bad: object) -> None:
    for channel in FIELD.values():
        m = meas()._replace(**{channel: bad})  # type: ignore[arg-type]
        assert monitor().plausibility(m, 0.0) is FaultCode.OUT_OF_RANGE
