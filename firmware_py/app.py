"""The firmware's per-cycle logic without the bus: frames in, checked, controlled, command out.

`ControllerApp` is what the 1 kHz loop (`firmware_py.runtime.cli`) runs each cycle, and what the
in-process closed loop (`seat-sim run`) runs with the same objects, so the two differ only in
how frames travel. Pure: no clock (time is the plant's step count times the period), no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from firmware_py.core.controllers import ControllerConfig, ControllerDiagnostics, SeatController
from firmware_py.core.safety import SafetyMonitor, SafetyParams
from firmware_py.core.signals import FaultCode, Measurements, Mode, SensorReading
from firmware_py.link.codec import (
    HIL_SYNC,
    SENSORS_A,
    SENSORS_B,
    DecodedFrame,
    RejectedFrame,
    RejectReason,
    SensorAssembler,
)
from firmware_py.link.e2e import E2EStatus

_REJECT_FAULT = {
    RejectReason.WRONG_CRC: FaultCode.BAD_CRC,
    RejectReason.BAD_COUNTER: FaultCode.BAD_COUNTER,
    RejectReason.OUT_OF_RANGE: FaultCode.OUT_OF_RANGE,
}
_E2E_FAULT = {E2EStatus.WRONG_SEQUENCE: FaultCode.BAD_COUNTER,
              E2EStatus.REPEATED: FaultCode.BAD_COUNTER,
              E2EStatus.WRONG_CRC: FaultCode.BAD_CRC}


@dataclass(frozen=True, slots=True)
class CycleOutput:
    """What one cycle sends."""

    spool_command_m: float
    mode: Mode
    fault: FaultCode
    echo_step: int
    diagnostics: ControllerDiagnostics | None


@dataclass
class AppCounters:
    cycles: int = 0
    readings: int = 0
    stale_cycles: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    e2e_dropped: int = 0
    old_readings: int = 0  # readings whose PlantStep was not newer than the last applied
    internal_faults: int = 0  # the law raised or returned a non-finite command


class ControllerApp:
    """Safety monitor around the seat controller, fed with frames or with readings."""

    def __init__(self, controller: ControllerConfig | None = None,
                 safety: SafetyParams | None = None, *, period_s: float) -> None:
        self.controller = SeatController(controller)
        self.safety = SafetyMonitor(safety, period_s=period_s)
        self.period_s = period_s
        self.assembler = SensorAssembler()
        self.counters = AppCounters()
        self._pending: SensorReading | None = None
        self._pending_fault = FaultCode.NONE
        self._last_meas: Measurements | None = None
        self._last_step = 0
        self._newest_step: int | None = None
        self._refused_step: int | None = None
        # The reference's clock is the plant's: the newest fresh PlantStep, unwrapped from 16
        # bits, plus the cycles since it. Counting the controller's own cycles instead shifts a
        # sine reference against the plant (the cycles before the plant starts, the periods a
        # real-time plant skips). A plant restart restarts the clock with the plant; joining a
        # running plant, the clock knows its time only modulo 65.536 s (the counter's range).
        self._plant_steps = 0
        self._ref_steps = -1
        self.run_id: int | None = None

    # --- input ----------------------------------------------------------------------------
    def on_frame(self, frame: DecodedFrame | RejectedFrame) -> None:
        """Offer one received frame; bad frames are counted and refused, never applied."""
        if isinstance(frame, RejectedFrame):
            key = frame.reason.value
            self.counters.rejected[key] = self.counters.rejected.get(key, 0) + 1
            if frame.name in (SENSORS_A, SENSORS_B):
                self._pending_fault = _REJECT_FAULT.get(frame.reason, FaultCode.OUT_OF_RANGE)
            return
        if frame.name == HIL_SYNC:
            return
        if frame.e2e is not None and not frame.e2e.is_data_usable:
            self.counters.e2e_dropped += 1
            self._pending_fault = _E2E_FAULT.get(frame.e2e, FaultCode.BAD_COUNTER)
            return
        reading = self.assembler.push(frame)
        if reading is not None:
            self._pending = reading

    def on_reading(self, reading: SensorReading) -> None:
        """Offer a complete reading directly (the in-process loop: no frames)."""
        self._pending = reading

    @property
    def has_reading(self) -> bool:
        """A complete reading is waiting for the next cycle (the frame-wake loop starts one)."""
        return self._pending is not None

    def discard_reading(self) -> None:
        """Forget the waiting reading unanswered (grid alignment before the loop starts)."""
        self._pending = None

    # --- one cycle --------------------------------------------------------------------------
    def cycle(self) -> CycleOutput:
        """Run one control period on the newest reading since the last cycle (if any)."""
        c = self.counters
        c.cycles += 1
        reading, self._pending = self._pending, None
        fault = self._pending_fault
        self._pending_fault = FaultCode.NONE
        if reading is not None and not self._is_fresh(reading.step):
            c.old_readings += 1
            reading, fault = None, FaultCode.BAD_COUNTER
        self._ref_steps = self._plant_steps if reading is not None else self._ref_steps + 1
        if reading is not None:
            c.readings += 1
            fault = self.safety.plausibility(reading.measurements, self.safety.last_command_m)
            if fault is FaultCode.NONE:
                self._last_meas = reading.measurements
                self._last_step = reading.step
        else:
            c.stale_cycles += 1
            if fault is FaultCode.NONE:
                fault = FaultCode.SENSOR_STALE
        decision = self.safety.decide(reading is not None, fault)
        if decision.reset_controller:
            self.controller.reset()
        wanted = self.safety.params.safe_command_m
        diag = None
        meas = self._last_meas
        t_s = self._ref_steps * self.period_s
        if meas is not None:
            try:
                if decision.use_controller:
                    wanted, diag = self.controller.step(meas, t_s, self.period_s,
                                                        self.safety.authority())
                    if not math.isfinite(wanted):
                        raise FloatingPointError(f"spool command {wanted!r}")
                elif decision.mode is Mode.INIT and reading is not None:
                    self.controller.estimator.step(meas, self.period_s)  # warm up, no output
            except Exception:  # noqa: BLE001 - the loop must not die of the law's bug
                # An internal fault is a defined state, not a crash: SAFE at once, and the
                # law is reset before control resumes (SAFE -> ACTIVE resets it).
                c.internal_faults += 1
                wanted, diag = self.safety.params.safe_command_m, None
                decision = self.safety.decide_internal_fault()
        command = self.safety.limit(wanted, decision, self.period_s)
        # echo the newest fresh step even when its reading was refused: the answer to it
        echo = self._newest_step if self._newest_step is not None else self._last_step
        return CycleOutput(command, decision.mode, decision.fault, echo, diag)

    def _is_fresh(self, step: int) -> bool:
        """True when PlantStep `step` is newer than the last one applied (mod 2^16, by less
        than half the range). A late or repeated reading is refused; two refused readings of
        consecutive steps are a new sequence (the plant restarted) and are followed."""
        newest = self._newest_step
        if newest is not None and 1 <= (step - newest) % 65536 < 32768:
            self._plant_steps += (step - newest) % 65536
        elif newest is None or (self._refused_step is not None
                                and (step - self._refused_step) % 65536 == 1):
            self._plant_steps = step  # the first reading, or the plant restarted
        else:
            self._refused_step = step
            return False
        self._newest_step, self._refused_step = step, None
        return True
