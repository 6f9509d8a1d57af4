"""The receiver's freshness rule (firmware_py/app.py, docs/SAFETY.md "What the receiver
accepts"): the plant's step is the freshness value; replays are refused; a restarted plant is
followed only through SAFE and a new sequence of RESYNC_READINGS consecutive steps."""

from __future__ import annotations

import pytest
from test_safety import DT, SINE, P, active_bench, meas, reference_at_last_cycle, sine_bench

from firmware_py.app import RESYNC_READINGS
from firmware_py.core.signals import STEP_MODULUS, FaultCode, Mode, SensorReading


def test_frames_replayed_15_steps_later_are_refused_two_cycles_in_a_row() -> None:
    """The fuzzer's replay: a reading recorded 15 steps earlier has a matching 4-bit E2E
    counter again; replayed two cycles in a row, both are refused, neither is applied."""
    b = active_bench()
    recorded = [SensorReading(meas(spool_m=b.last.spool_command_m),
                              (b.step - 15 + i) % STEP_MODULUS) for i in range(2)]
    before = b.app._last_meas
    for r in recorded:
        b.last = b.app.cycle(r)
        b.step += 1
        assert b.last.fault is FaultCode.BAD_COUNTER and b.mode is Mode.DEGRADED
    assert b.app.counters.old_readings == 2 and b.app._last_meas is before
    b.good()
    assert b.mode is Mode.ACTIVE


def test_in_control_an_old_sequence_is_never_adopted() -> None:
    """However long a consistent old sequence runs, in control it only goes stale -> SAFE."""
    b = active_bench()
    old = b.step - 1000
    for i in range(P.stale_limit_cycles + 1):
        b.last = b.app.cycle(SensorReading(meas(), (old + i) % STEP_MODULUS))
        b.step += 1
    assert b.mode is Mode.SAFE and b.app.counters.restarts == 0


def test_a_restarted_plant_is_followed_through_safe_and_a_new_sequence() -> None:
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    assert b.mode is Mode.SAFE
    b.step = 0  # the plant restarted: PlantStep 0, 1, 2, ...
    b.good(RESYNC_READINGS - 1)
    assert b.app.counters.restarts == 0 and b.app.counters.old_readings == RESYNC_READINGS - 1
    b.good()  # the 10th consecutive step: the new sequence is the reference, a good cycle
    assert b.app.counters.restarts == 1 and b.mode is Mode.SAFE
    b.good(P.recover_good_cycles - 2)
    assert b.mode is Mode.SAFE
    b.good()
    assert b.mode is Mode.ACTIVE


def test_a_broken_new_sequence_starts_its_count_again() -> None:
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    b.step = 0
    b.good(RESYNC_READINGS - 1)
    b.step += 1  # one step missing: not consecutive
    b.good(RESYNC_READINGS - 1)
    assert b.app.counters.restarts == 0
    b.good()
    assert b.app.counters.restarts == 1


def test_live_frames_keep_the_reference_while_replays_are_interleaved() -> None:
    """In SAFE, a replayer interleaving an old consistent sequence with the live plant cannot
    make it the reference: every live (newer) reading resets the candidate."""
    b = active_bench()
    b.stale(P.stale_limit_cycles + 1)
    old = b.step - 500
    for i in range(3 * RESYNC_READINGS):
        b.last = b.app.cycle(SensorReading(meas(), (old + i) % STEP_MODULUS))
        b.good()
    assert b.app.counters.restarts == 0


def test_refused_readings_are_answered_with_their_own_step() -> None:
    """Lockstep needs an answer for every complete reading, accepted or refused."""
    b = active_bench()
    out = b.app.cycle(SensorReading(meas(), (b.step - 3) % STEP_MODULUS))
    assert out.echo_step == (b.step - 3) % STEP_MODULUS and out.fault is FaultCode.BAD_COUNTER


def test_reference_clock_restarts_with_the_plant() -> None:
    b = sine_bench()
    b.good(P.init_good_cycles + 500)
    b.stale(P.stale_limit_cycles + 1)
    b.step = 0  # the plant restarted
    b.good(RESYNC_READINGS + P.recover_good_cycles + 2)
    assert b.mode is Mode.ACTIVE
    assert reference_at_last_cycle(b) == pytest.approx(SINE.at((b.step - 1) * DT).position_m)
