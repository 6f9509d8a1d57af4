"""The firmware's per-cycle logic without the bus: a reading in, checked, controlled, a command
out.

`ControllerApp.cycle` is what the 1 kHz loop (firmware_py.runtime.loop) runs each period with
what the link took off the bus, and what the in-process closed loop (`seat-sim run`) runs with
the plant's readings directly, so the two differ only in how the reading travels. Pure: no
clock (time is the plant's step count times the period), no I/O.

Freshness (docs/SAFETY.md, "What the receiver accepts"): a reading is applied only when its
PlantStep is newer than the newest one applied (mod 2^16, by less than half the range): the
plant's step is the freshness value, as AUTOSAR SecOC uses one. An older or repeated step is
refused (fault BAD_COUNTER), whatever its E2E counter says (a frame recorded 15 steps ago has a
matching counter again). A plant that really restarted is recognised by what a replay cannot
fake cheaply: its old sequence stops, so the controller goes SAFE on stale data first (6 ms),
and only while not in control (INIT or SAFE) does a new sequence of `RESYNC_READINGS`
consecutive steps replace the old reference; control then resumes after the usual recovery
(`recover_good_cycles`). A replayed frame in control is refused and can at most make the seat
go SAFE, never be applied.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from firmware_py.core.controllers import ControllerConfig, ControllerDiagnostics, SeatController
from firmware_py.core.safety import SafetyMonitor, SafetyParams
from firmware_py.core.signals import STEP_MODULUS, FaultCode, Measurements, Mode, SensorReading

# Enum members as module constants for the cycle: in Python 3.11 `Mode.ACTIVE` costs a
# metaclass __getattr__ dispatch (~180 ns, ten times a global's lookup) every time.
_FAULT_BAD_COUNTER = FaultCode.BAD_COUNTER
_FAULT_NONE = FaultCode.NONE
_FAULT_SENSOR_STALE = FaultCode.SENSOR_STALE
_MODE_INIT = Mode.INIT
_MODE_SAFE = Mode.SAFE

#: Consecutive plant steps of a new sequence (each the previous + 1, all refused as not newer)
#: that replace the freshness reference while out of control: a restarted plant. Ten steps
#: are 10 ms of a plant that is there, against the 6 ms that a stale stream takes to SAFE.
RESYNC_READINGS = 10


class CycleOutput(NamedTuple):
    """What one cycle sends (a NamedTuple: built every cycle, it must be cheap)."""

    spool_command_m: float
    mode: Mode
    fault: FaultCode
    echo_step: int  # the PlantStep this command answers (0..65535)
    diagnostics: ControllerDiagnostics | None


_COUNTER_NAMES = ("cycles", "readings", "stale_cycles", "old_readings", "internal_faults",
                  "restarts")


class AppCounters:
    """What the app counted since it started (plain attributes: incremented every cycle)."""

    __slots__ = _COUNTER_NAMES

    def __init__(self) -> None:
        self.cycles = 0
        self.readings = 0
        self.stale_cycles = 0
        self.old_readings = 0  # readings whose PlantStep was not newer than the newest applied
        self.internal_faults = 0  # the law raised or returned a non-finite command
        self.restarts = 0  # new plant sequences adopted (RESYNC_READINGS)

    def as_dict(self) -> dict[str, int]:
        # the names, not self.__slots__: a compiled build's class has no __slots__ attribute
        return {k: getattr(self, k) for k in _COUNTER_NAMES}


class ControllerApp:
    """The safety monitor around the seat controller, one cycle at a time."""

    def __init__(self, controller: ControllerConfig | None = None,
                 safety: SafetyParams | None = None, *, period_s: float) -> None:
        self.controller = SeatController(controller)
        self.safety = SafetyMonitor(safety, period_s=period_s)
        self.period_s = period_s
        self.counters = AppCounters()
        self._last_meas: Measurements | None = None
        self._newest_step: int | None = None
        self._echo_step = 0
        self._candidate_step = -1
        self._candidate_run = 0
        # The reference's clock is the plant's: the newest fresh PlantStep, unwrapped from 16
        # bits, plus one period per cycle without one. Counting the controller's own cycles
        # instead shifts a sine reference against the plant (the cycles before the plant
        # starts, the periods a real-time plant skips). A restart restarts the clock with the
        # plant; joining a running plant, the clock knows its time only modulo 65.536 s.
        self._plant_steps = 0
        self._ref_steps = -1

    def cycle(self, reading: SensorReading | None,
              link_fault: FaultCode = _FAULT_NONE) -> CycleOutput:
        """One control period on the newest reading since the last one (None: none came;
        `link_fault` says why frames were refused, if they were)."""
        c = self.counters
        c.cycles += 1
        safety = self.safety
        fault = link_fault
        if reading is not None:
            self._echo_step = reading.step
            if not self._is_fresh(reading.step):
                c.old_readings += 1
                reading, fault = None, _FAULT_BAD_COUNTER
        self._ref_steps = self._plant_steps if reading is not None else self._ref_steps + 1
        if reading is not None:
            c.readings += 1
            fault = safety.plausibility(reading.measurements, safety.last_command_m)
            if fault is _FAULT_NONE:
                self._last_meas = reading.measurements
        else:
            c.stale_cycles += 1
            if fault is _FAULT_NONE:
                fault = _FAULT_SENSOR_STALE
        decision = safety.decide(reading is not None, fault)
        if decision.reset_controller:
            self.controller.reset()
        wanted = safety.params.safe_command_m
        diag = None
        meas = self._last_meas
        if meas is not None:
            try:
                if decision.use_controller:
                    wanted, diag = self.controller.step(
                        meas, self._ref_steps * self.period_s, self.period_s,
                        safety.authority())
                    if not math.isfinite(wanted):
                        raise FloatingPointError(f"spool command {wanted!r}")
                elif decision.mode is _MODE_INIT and reading is not None:
                    self.controller.estimator.step(meas, self.period_s)  # warm up, no output
            except Exception:  # noqa: BLE001 - the loop must not die of the law's bug
                # An internal fault is a defined state, not a crash: SAFE at once, and the
                # law is reset before control resumes (SAFE -> ACTIVE resets it).
                c.internal_faults += 1
                wanted, diag = safety.params.safe_command_m, None
                decision = safety.decide_internal_fault()
        command = safety.limit(wanted, decision, self.period_s)
        return CycleOutput(command, decision.mode, decision.fault, self._echo_step, diag)

    def _is_fresh(self, step: int) -> bool:
        """PlantStep `step` is newer than the newest applied (module docstring)."""
        newest = self._newest_step
        if newest is None:
            self._adopt(step)
            return True
        delta = (step - newest) % STEP_MODULUS
        if 1 <= delta < STEP_MODULUS // 2:
            self._plant_steps += delta
            self._newest_step = step
            self._candidate_run = 0
            return True
        mode = self.safety.mode
        if mode is _MODE_INIT or mode is _MODE_SAFE:
            if self._candidate_run and step == (self._candidate_step + 1) % STEP_MODULUS:
                self._candidate_run += 1
            else:
                self._candidate_run = 1
            self._candidate_step = step
            if self._candidate_run >= RESYNC_READINGS:
                self.counters.restarts += 1
                self._adopt(step)
                return True
        return False

    def _adopt(self, step: int) -> None:
        self._newest_step = step
        self._plant_steps = step  # the plant's clock restarts with it
        self._candidate_run = 0
