"""Safety monitor: every input suspect, every fault a defined state (pure).

States and transitions (one evaluation per control cycle, 1 ms; docs/SAFETY.md has the table):

    INIT ──(init_good_cycles good cycles in a row)──> ACTIVE
    ACTIVE ──(a cycle without a fresh, valid reading)──> DEGRADED
    DEGRADED ──(a fresh valid reading)──> ACTIVE
    DEGRADED ──(more than stale_limit_cycles without one)──> SAFE
    ACTIVE/DEGRADED ──(an implausible reading, or an internal fault)──> SAFE
    SAFE ──(recover_good_cycles good cycles in a row)──> ACTIVE (controller reset first)

* A reading is *valid* when its frames passed identifier, length, CRC, alive-counter and
  range checks (firmware_py.link), it is *fresh* (firmware_py.app) and the measurements pass
  the plausibility checks here: all finite (else OUT_OF_RANGE); the stroke within the
  mechanical travel plus margin and |P_L| <= 1.1 P_s, each judged with half a CAN step of
  tolerance (else IMPLAUSIBLE: straight to SAFE); the accelerometer off its rail (a reading
  at or beyond accel_rail_fraction of its range for more than accel_rail_cycles readings in a
  row is IMPLAUSIBLE: a railed or failed sensor); the stroke moving no faster than
  stroke_rate_limit_m_per_s since the previous reading (else OUT_OF_RANGE: the reading is
  refused, a single spike costs two cycles of DEGRADED); the spool following its command
  (|x_v - command| <= spool_tracking_tolerance_m, a mismatch held for spool_tracking_cycles
  cycles is IMPLAUSIBLE, so a stuck spool is caught); and no channel frozen (the same bits
  frozen_sensor_cycles readings in a row while controlling is IMPLAUSIBLE: a stuck sensor).
* Freshness is counted in cycles: a cycle that brings no fresh valid reading is stale.
  DEGRADED coasts on the last valid reading for at most stale_limit_cycles (default 5 =
  5 ms, five missed frames, as openpilot declares a bus invalid after 5 bad or missing
  updates); the 6th stale cycle enters SAFE.
* SAFE: the command goes to `safe_command_m` (0: spool centred) by a ramp of at most
  ramp_rate_m_per_s (default 0.2 m/s: from the 9.5 mm limit to centre in 47.5 ms), never a
  jump, and the Mode field tells the valve driver to open the seat's bypass, so the seat
  falls back to its passive spring/damper. The status frame carries the fault that caused
  the entry (kept until control resumes).
* Entering control (INIT -> ACTIVE, SAFE -> ACTIVE), the law's force demand is ramped in:
  the k-th cycle in control passes k/ramp_in_cycles of it (`authority`), so the hand-over is
  bumpless in force; cycles outside control never count.
* In control the command's rate of change is limited to slew_rate_limit_m_per_s (as panda
  limits the rate of change of torque), a limit the law's own commands on the comfort sweep
  never reach (docs/SAFETY.md has the measurement); outside control the tighter safe-state
  ramp applies.
* Whatever happens, the command is finite and within +-spool_limit_m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from firmware_py.core.errors import require, require_finite_positive, require_int
from firmware_py.core.signals import FaultCode, Measurements, Mode

# Enum members as module constants for the cycle: in Python 3.11 `Mode.ACTIVE` costs a
# metaclass __getattr__ dispatch (~180 ns, ten times a global's lookup) every time.
_FAULT_IMPLAUSIBLE = FaultCode.IMPLAUSIBLE
_FAULT_INTERNAL = FaultCode.INTERNAL
_FAULT_NONE = FaultCode.NONE
_FAULT_OUT_OF_RANGE = FaultCode.OUT_OF_RANGE
_FAULT_SENSOR_STALE = FaultCode.SENSOR_STALE
_MODE_ACTIVE = Mode.ACTIVE
_MODE_DEGRADED = Mode.DEGRADED
_MODE_INIT = Mode.INIT
_MODE_SAFE = Mode.SAFE


@dataclass(frozen=True, slots=True)
class SafetyParams:
    init_good_cycles: int = 50  # 50 ms of good data before the first ACTIVE (estimator warm-up)
    stale_limit_cycles: int = 5  # DEGRADED for at most 5 ms, then SAFE
    recover_good_cycles: int = 200  # 200 ms of good data before control resumes after SAFE
    ramp_rate_m_per_s: float = 0.2  # to SAFE: 10 mm of spool in 50 ms
    ramp_in_cycles: int = 100  # from INIT/SAFE to ACTIVE: force demand ramped over 100 ms
    safe_command_m: float = 0.0  # spool centred; the Mode SAFE opens the bypass
    spool_limit_m: float = 0.0095  # 95 % of the 10 mm spool (force_loop.ForceLoopParams)
    stroke_limit_m: float = 0.12  # mechanical travel 0.10 m + margin
    supply_pressure_pa: float = 10.3425e6
    # The CAN steps of the channels judged against a limit (dbc/seat.dbc scale factors; a test
    # holds them to the DBC). A reading is beyond its limit only when it is beyond it by more
    # than half a step: no value that rounds to the reading then lies within the limit. So the
    # stroke's raw 24000, which is 0.12 m by the DBC but decodes to 0.12000000000000001, is at
    # the limit, not beyond it, and the pressure's raw 11377 (11.377 MPa) is the step that holds
    # 1.1 P_s = 11.37675 MPa.
    stroke_resolution_m: float = 5e-6  # SEAT_SENSORS_B.Stroke
    pressure_resolution_pa: float = 1000.0  # SEAT_SENSORS_B.PressureDrop
    spool_tracking_tolerance_m: float = 0.004
    spool_tracking_cycles: int = 50
    # Relative seat-to-base speed bound for the rate check. The valve's no-load flow at full
    # spool over the piston area is about 3.2 m/s (docs/SAFETY.md); 5 m/s leaves margin.
    stroke_rate_limit_m_per_s: float = 5.0
    # A channel whose reading repeats its previous bits this many times in a row while
    # controlling is frozen (IMPLAUSIBLE). Every channel's noise exceeds one CAN LSB
    # (plant_emulator/physics/sensors.py), so 100 equal readings do not happen by chance; 0 = off.
    frozen_sensor_cycles: int = 100
    # The command's slew limit in control (outside control: ramp_rate_m_per_s), per second of
    # cycle period: 8 mm per 1 ms cycle. Chosen from the law's own commands on the comfort
    # sweep (scripts/safety-margins, docs/SAFETY.md): the largest change from one cycle to the
    # next of smc_qft and skyhook is 4.9 mm (smc_qft, class D, 90 km/h, 100 kg, one force
    # spike in 20 s; 2.1 mm at the 99.99th percentile of that run, at most 1.0 mm on classes B
    # and C), so normal control never reaches 8 mm, while a law gone wild (17 mm a cycle was
    # seen from a fuzzed stream; +-9.5 mm is 19 mm) needs three cycles to cross the spool.
    slew_rate_limit_m_per_s: float = 8.0
    # The accelerometer's range (SEAT_SENSORS_A.SprungAccel, +-320 m/s^2) and its rail: more
    # than accel_rail_cycles readings in a row at or beyond accel_rail_fraction of the range
    # are a railed or failed sensor (IMPLAUSIBLE). 10 cycles (10 ms) is how long a sine at the
    # axle-hop frequency (11 Hz, the slowest mode that could carry such accelerations) stays
    # above 95 % of its peak (arccos(0.95)/pi of a period = 9.2 ms); the floor's real peaks
    # near the rail last 1-2 cycles (docs/SAFETY.md: the paper's truck on class D at 90 km/h).
    accel_full_scale_mps2: float = 320.0
    accel_rail_fraction: float = 0.95
    accel_rail_cycles: int = 10

    # a sensor that is implausible again and again (stuck, drifting) must not toggle the seat
    # between SAFE and ACTIVE: the 3rd such SAFE entry within 10 s latches SAFE until restart
    latch_after_entries: int = 3
    latch_window_cycles: int = 10_000

    def __post_init__(self) -> None:
        for name in ("init_good_cycles", "stale_limit_cycles", "recover_good_cycles",
                     "latch_after_entries", "latch_window_cycles",
                     "spool_tracking_cycles", "ramp_in_cycles", "accel_rail_cycles"):
            require_int(name, getattr(self, name), minimum=1)
        require_int("frozen_sensor_cycles", self.frozen_sensor_cycles, minimum=0)  # 0: off
        for name in ("ramp_rate_m_per_s", "spool_limit_m", "stroke_limit_m",
                     "supply_pressure_pa", "spool_tracking_tolerance_m",
                     "stroke_rate_limit_m_per_s", "stroke_resolution_m",
                     "pressure_resolution_pa", "slew_rate_limit_m_per_s",
                     "accel_full_scale_mps2"):
            require_finite_positive(name, getattr(self, name))
        require(0.0 < self.accel_rail_fraction <= 1.0, "accel_rail_fraction", "in (0, 1]",
                self.accel_rail_fraction)
        require(abs(self.safe_command_m) <= self.spool_limit_m, "safe_command_m",
                f"within +-spool_limit_m ({self.spool_limit_m})", self.safe_command_m)


#: Faults that leave ACTIVE/DEGRADED for SAFE in the same cycle (no coasting on old data).
_IMMEDIATE_SAFE = frozenset({_FAULT_IMPLAUSIBLE, _FAULT_INTERNAL})


class SafetyDecision(NamedTuple):  # built every cycle: a NamedTuple
    mode: Mode
    fault: FaultCode
    use_controller: bool  # run the law this cycle (ACTIVE or DEGRADED)
    reset_controller: bool  # entering ACTIVE from SAFE: forget the past, ramp in


class SafetyMonitor:
    """Decides each cycle whether the law runs, and limits and ramps what is sent."""

    def __init__(self, params: SafetyParams | None = None, *, period_s: float) -> None:
        """`period_s`: the cycle period the monitor is evaluated at (its owner's; the rate
        check turns cycles between readings into seconds with it)."""
        require_finite_positive("period_s", period_s)
        self.params = params or SafetyParams()
        self.period_s = period_s
        self.mode = _MODE_INIT
        self.fault = _FAULT_NONE
        self.good_streak = 0
        self.stale_cycles = 0
        self.spool_mismatch_cycles = 0
        self.last_command_m = self.params.safe_command_m
        self.transitions = 0
        self.safe_entries = 0
        self.is_latched = False  # SAFE until restart (latch_after_entries)
        self._hard_entries: list[int] = []
        self._cycle = 0
        self.cycles_in_control = 0  # cycles since control was entered (the ramp-in's count)
        self.slew_limited_cycles = 0  # control cycles whose command the slew limit held back
        self._rail_readings = 0  # accelerometer readings on its rail in a row
        self._previous_stroke_m: float | None = None
        self._previous_values: tuple[float, ...] | None = None
        self._frozen_counts = [0, 0, 0, 0, 0]
        self._cycles_since_reading = 1
        # the checks' thresholds, once. A reading is beyond a limit only when |value| exceeds it
        # by more than half a CAN step (the channel's resolution): then no value the sensor
        # could have rounded to this reading lies within the limit (docs/SAFETY.md)
        p = self.params
        self._rail_mps2 = p.accel_rail_fraction * p.accel_full_scale_mps2
        self._stroke_beyond_m = p.stroke_limit_m + 0.5 * p.stroke_resolution_m
        self._pressure_beyond_pa = 1.1 * p.supply_pressure_pa + 0.5 * p.pressure_resolution_pa

    def plausibility(self, meas: Measurements, previous_command_m: float) -> FaultCode:
        """FaultCode.NONE when the reading is plausible, else why not (call once per
        received reading, before `decide` of the same cycle)."""
        p = self.params
        accel, roll, spool, pressure, stroke = meas
        try:  # every channel a number, neither NaN nor infinite (x - x is 0 only for those)
            is_finite = (accel - accel == 0 and roll - roll == 0 and spool - spool == 0
                         and pressure - pressure == 0 and stroke - stroke == 0)
        except TypeError:  # not a number at all
            is_finite = False
        if not is_finite:
            return _FAULT_OUT_OF_RANGE
        previous_stroke, self._previous_stroke_m = self._previous_stroke_m, stroke
        elapsed_s = self._cycles_since_reading * self.period_s
        self._cycles_since_reading = 0
        is_on_rail = abs(accel) >= self._rail_mps2
        self._rail_readings = self._rail_readings + 1 if is_on_rail else 0
        if (abs(stroke) > self._stroke_beyond_m or abs(pressure) > self._pressure_beyond_pa
                or self._rail_readings > p.accel_rail_cycles):
            return _FAULT_IMPLAUSIBLE
        if previous_stroke is not None and abs(stroke - previous_stroke) > (
                p.stroke_rate_limit_m_per_s * elapsed_s):
            return _FAULT_OUT_OF_RANGE  # refused, not SAFE: a spike is one bad reading
        if self._is_frozen(meas):
            return _FAULT_IMPLAUSIBLE
        mode = self.mode
        if (mode is _MODE_ACTIVE or mode is _MODE_DEGRADED) and abs(
                spool - previous_command_m) > p.spool_tracking_tolerance_m:
            self.spool_mismatch_cycles += 1
            if self.spool_mismatch_cycles >= p.spool_tracking_cycles:
                return _FAULT_IMPLAUSIBLE
        else:
            self.spool_mismatch_cycles = 0
        return _FAULT_NONE

    def _is_frozen(self, values: Measurements) -> bool:
        """True when some channel (roll excepted: it sits still on a flat road within its
        noise, and the law does not use it) has repeated itself frozen_sensor_cycles times
        while controlling."""
        previous, self._previous_values = self._previous_values, values
        limit = self.params.frozen_sensor_cycles
        mode = self.mode
        counts = self._frozen_counts
        if not limit or previous is None or not (mode is _MODE_ACTIVE or mode is _MODE_DEGRADED):
            counts[0] = counts[1] = counts[2] = counts[3] = counts[4] = 0
            return False
        a, _, c, d, e = values  # the five channels, unrolled (roll, [1], never counts)
        pa, _, pc, pd, pe = previous
        counts[0] = counts[0] + 1 if a == pa else 0
        counts[2] = counts[2] + 1 if c == pc else 0
        counts[3] = counts[3] + 1 if d == pd else 0
        counts[4] = counts[4] + 1 if e == pe else 0
        return max(counts) >= limit

    def decide(self, has_fresh_reading: bool, reading_fault: FaultCode) -> SafetyDecision:
        """One cycle's state transition. `reading_fault` explains a missing/invalid reading
        (SENSOR_STALE, BAD_CRC, BAD_COUNTER, OUT_OF_RANGE, IMPLAUSIBLE) or an internal fault
        of the law (INTERNAL), or is NONE. IMPLAUSIBLE and INTERNAL enter SAFE at once."""
        p = self.params
        before = self.mode
        self._cycle += 1
        self._cycles_since_reading = min(self._cycles_since_reading + 1, 1_000_000)
        is_good = has_fresh_reading and reading_fault is _FAULT_NONE
        self.good_streak = self.good_streak + 1 if is_good else 0
        self.stale_cycles = 0 if is_good else self.stale_cycles + 1
        reset = False
        if self.mode is _MODE_INIT:
            if self.good_streak >= p.init_good_cycles:
                self.mode = _MODE_ACTIVE  # the estimator ran during INIT: nothing to forget
        elif self.mode is _MODE_ACTIVE or self.mode is _MODE_DEGRADED:
            if (reading_fault is _FAULT_IMPLAUSIBLE or reading_fault is _FAULT_INTERNAL
                    or self.stale_cycles > p.stale_limit_cycles):  # _IMMEDIATE_SAFE, unrolled
                self._enter_safe(reading_fault)
            elif is_good:
                self.mode = _MODE_ACTIVE
                self.fault = _FAULT_NONE
            else:
                self.mode = _MODE_DEGRADED
                self.fault = reading_fault if reading_fault is not _FAULT_NONE else (
                    _FAULT_SENSOR_STALE)
        elif (self.mode is _MODE_SAFE and not self.is_latched
              and self.good_streak >= p.recover_good_cycles):
            self.mode, reset = _MODE_ACTIVE, True
            self.fault = _FAULT_NONE
        if self.mode is not before:
            self.transitions += 1
        use_controller = self.mode is _MODE_ACTIVE or self.mode is _MODE_DEGRADED
        # the ramp-in counts this cycle before the law reads `authority`: the first cycle in
        # control runs with 1/ramp_in_cycles; any cycle outside control starts it again
        self.cycles_in_control = self.cycles_in_control + 1 if use_controller else 0
        return SafetyDecision(self.mode, self.fault, use_controller, reset)

    def decide_internal_fault(self) -> SafetyDecision:
        """The law failed this cycle (raised, or returned a non-finite command): SAFE now,
        whatever `decide` said, with FaultCode.INTERNAL; recovery as from any SAFE."""
        if self.mode is not _MODE_SAFE:
            self.transitions += 1
            self._enter_safe(_FAULT_INTERNAL)
        self.good_streak = 0
        return SafetyDecision(self.mode, self.fault, False, False)

    def _enter_safe(self, reading_fault: FaultCode) -> None:
        self.mode = _MODE_SAFE
        self.safe_entries += 1
        if reading_fault in _IMMEDIATE_SAFE:
            p = self.params
            now = self._cycle
            self._hard_entries = [c for c in self._hard_entries
                                  if now - c < p.latch_window_cycles] + [now]
            if len(self._hard_entries) >= p.latch_after_entries:
                self.is_latched = True
        self.spool_mismatch_cycles = 0
        self.fault = reading_fault if reading_fault is not _FAULT_NONE else (
            _FAULT_SENSOR_STALE)

    def limit(self, wanted_m: float, decision: SafetyDecision, dt_s: float) -> float:
        """The command actually sent [m]: towards the law's `wanted_m` in control (at most
        slew_rate_limit_m_per_s), else towards the safe command (at most ramp_rate_m_per_s);
        always finite and within +-spool_limit_m. A non-finite `wanted_m` holds the previous
        command (the caller reports it as INTERNAL: firmware_py.app)."""
        p = self.params
        target = wanted_m if decision.use_controller else p.safe_command_m
        if not (isinstance(target, (int, float)) and math.isfinite(target)):
            target = self.last_command_m
        target = max(-p.spool_limit_m, min(p.spool_limit_m, target))
        rate = p.slew_rate_limit_m_per_s if decision.use_controller else p.ramp_rate_m_per_s
        step = rate * dt_s
        previous = self.last_command_m
        command = previous + max(-step, min(step, target - previous))
        if decision.use_controller and command != target:
            self.slew_limited_cycles += 1
        command = max(-p.spool_limit_m, min(p.spool_limit_m, command))
        self.last_command_m = command
        return command

    def authority(self) -> float:
        """Share of the law's force demand passed on this cycle, 0..1: k/ramp_in_cycles on the
        k-th cycle since control was entered (INIT/SAFE -> ACTIVE), so the hand-over is
        bumpless in force. Call after this cycle's `decide`. The spool is not ramped the same
        way: it must stay free to cancel the stroke's flow A d_h', or the closed cylinder would
        build pressure; only the slew limit of `limit` bounds it."""
        return min(1.0, self.cycles_in_control / self.params.ramp_in_cycles)
