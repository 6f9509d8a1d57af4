"""What the frames of a field log say: traffic counts, the seat acceleration estimated from
what the bus carries, and the per-period summary the recorder writes every minute.

Shared by the recorder (`record`, one period at a time) and the offline summarizer
(`summarize`, the whole run at once). Both see the same numbers because both stream through
the same objects: `SeatAccelEstimator` gives the same samples whether it is fed a minute or
an hour at a time, and the Wk filters of `PeriodSummary` keep their state from one period to
the next (`ComfortAccumulator.reset_totals`), so a minute's a_w is the a_w of that minute of
the whole run's weighted signal, not of a filter restarted at the minute's first sample.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.core.signals import FaultCode, Mode
from firmware_py.fieldlog import comfort
from firmware_py.link.codec import (
    CTRL_STATUS,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    STEP_LOW_MODULUS,
    STEP_MODULUS,
    DecodedFrame,
)
from firmware_py.runtime.timing import CONTROL_RATE_HZ

FS_HZ = CONTROL_RATE_HZ  # one sensor reading per plant step
SMOOTH_SAMPLES = 8  # of the seat estimate (docs/FIELD-LOGGING.md: measured against the truth)


# --- the seat's acceleration, estimated ---------------------------------------------------------
def _raw_seat_estimate(sprung_accel: np.ndarray, stroke: np.ndarray, k: int) -> np.ndarray:
    """a_base + d^2(stroke)/dt^2 through matched filters, without the edge hold (see
    `SeatAccelEstimator`). Sample i depends on the inputs i-12..i+11 only (k = 8): the
    centred k-box (i-k/2..i+k/2-1), the second difference over +-k, the triangle of 2k-1 taps."""
    n = stroke.size
    box = np.ones(k) / k
    s = np.convolve(stroke, box, mode="same")
    h = k / FS_HZ
    dd = np.zeros(n)
    dd[k:-k] = (s[2 * k:] - 2.0 * s[k:-k] + s[:-2 * k]) / h**2
    triangle = np.convolve(np.ones(k), np.ones(k)) / k**2  # 2k-1 taps, sum 1
    base = np.convolve(np.convolve(sprung_accel, box, mode="same"), triangle, mode="same")
    return base + dd


class SeatAccelEstimator:
    """Seat acceleration from what the bus carries, a_base + d^2(stroke)/dt^2, m/s^2, streamed.

    The seat's acceleration is a small difference of two large ones (the base moves, the seat
    is isolated from it), so both terms must see the same filter. The stroke is smoothed by a
    centred `smooth`-sample moving average and twice differenced over +-`smooth` samples; a
    second difference over h is the second derivative seen through a triangle of half-width h,
    so the base acceleration gets the same moving average and that triangle. Together a low
    pass near FS / (2 smooth) (about 60 Hz at 8): the stroke's 5 um resolution and noise would
    swamp a one-sample second difference. The first and last 2 `smooth` samples, where the
    filters run off the record, hold the nearest good value; a record shorter than
    8 `smooth` samples is returned as the base acceleration.

    `push` hands out the samples that no later input can change (all but the newest
    `3 smooth`, which wait for their right-hand neighbours), `finish` the rest: fed in chunks
    of any size, the output equals that of the whole record at once, exactly.
    """

    def __init__(self, smooth: int = SMOOTH_SAMPLES) -> None:
        self.k = int(smooth)
        self._context = 3 * self.k  # > the 12-sample reach of `_raw_seat_estimate` at k = 8
        self._accel = np.empty(0)
        self._stroke = np.empty(0)
        self._start = 0  # stream index of _accel[0]
        self._emitted = 0  # samples handed out so far
        self._finished = False

    @property
    def _total(self) -> int:
        return self._start + self._accel.size

    def push(self, sprung_accel: np.ndarray, stroke: np.ndarray) -> np.ndarray:
        """Add the next samples (base acceleration m/s^2, stroke m, same length); returns the
        estimates that are now final, in order."""
        if self._finished:
            raise RuntimeError("SeatAccelEstimator: push after finish")
        self._accel = np.concatenate([self._accel, np.asarray(sprung_accel, dtype=float)])
        self._stroke = np.concatenate([self._stroke, np.asarray(stroke, dtype=float)])
        final_end = self._total - self._context
        if self._total < 8 * self.k + self._context or final_end <= self._emitted:
            return np.empty(0)
        out = self._take(_raw_seat_estimate(self._accel, self._stroke, self.k), final_end)
        keep = final_end - self._context - self._start  # left context of the next sample
        self._accel, self._stroke = self._accel[keep:], self._stroke[keep:]
        self._start += keep
        return out

    def finish(self) -> np.ndarray:
        """The remaining estimates (the record has ended)."""
        self._finished = True
        if self._total < 8 * self.k:
            out = self._accel[self._emitted - self._start:].copy()
        else:
            raw = _raw_seat_estimate(self._accel, self._stroke, self.k)
            edge = 2 * self.k
            tail_from = self._total - edge
            raw[tail_from - self._start:] = raw[tail_from - 1 - self._start]
            out = self._take(raw, self._total)
        self._emitted = self._total
        return out

    def _take(self, raw: np.ndarray, end: int) -> np.ndarray:
        """raw[stream indices emitted..end), with the head hold at the record's start."""
        out = raw[self._emitted - self._start:end - self._start].copy()
        edge = 2 * self.k
        if self._emitted < edge:  # only while the buffer still starts at the record's start
            out[:edge - self._emitted] = raw[edge]
        self._emitted = end
        return out


def seat_accel_estimate(sprung_accel: np.ndarray, stroke: np.ndarray,
                        smooth: int = SMOOTH_SAMPLES) -> np.ndarray:
    """`SeatAccelEstimator` over a whole record, m/s^2."""
    est = SeatAccelEstimator(smooth)
    return np.concatenate([est.push(sprung_accel, stroke), est.finish()])


# --- traffic ------------------------------------------------------------------------------------
def _name(enum_type: type, value: int) -> str:
    try:
        return enum_type(value).name  # type: ignore[call-arg, no-any-return]
    except ValueError:
        return str(value)


@dataclass
class TrafficStats:
    """What the frames of a period say; `add` takes a decoded frame, or anything else for a
    frame that was refused (by the codec, or not a classic data frame)."""

    frames: int = 0
    refused: int = 0
    commands: int = 0
    modes: dict[str, int] = field(default_factory=dict)
    faults: dict[str, int] = field(default_factory=dict)
    overrun_count: int = 0
    steps_lost: int = 0
    _last_step: int | None = None
    # the newest SENSORS_A not yet paired with its SENSORS_B: (PlantStep % 16, accel)
    _a: tuple[int, float] | None = None
    # one entry per paired sensor step (typed arrays: an hour is 3.6 M steps)
    accel: array[float] = field(default_factory=lambda: array("d"))
    stroke: array[float] = field(default_factory=lambda: array("d"))

    def add(self, frame: object) -> None:
        self.frames += 1
        if not isinstance(frame, DecodedFrame):
            self.refused += 1
            return
        s = frame.signals
        if frame.name == SENSORS_A:
            step = int(s["PlantStep"])
            if self._last_step is not None:
                gap = (step - self._last_step) % STEP_MODULUS
                if 1 < gap < STEP_MODULUS // 2:
                    self.steps_lost += gap - 1
            self._last_step = step
            self._a = (step % STEP_LOW_MODULUS, float(s["SprungAccel"]))
        elif frame.name == SENSORS_B:
            if self._a is not None and self._a[0] == int(s["PlantStepLow"]):
                self.accel.append(self._a[1])
                self.stroke.append(float(s["Stroke"]))
                self._a = None
        elif frame.name == SPOOL_CMD:
            self.commands += 1
        elif frame.name == CTRL_STATUS:
            mode = _name(Mode, int(s["Mode"]))
            fault = _name(FaultCode, int(s["FaultCode"]))
            self.modes[mode] = self.modes.get(mode, 0) + 1
            if fault != "NONE":
                self.faults[fault] = self.faults.get(fault, 0) + 1
            self.overrun_count = int(s["OverrunCount"])

    def next_period(self) -> TrafficStats:
        """A fresh period that continues this one's step sequence and pairing."""
        return TrafficStats(_last_step=self._last_step, _a=self._a)


class PeriodSummary:
    """The recorder's per-period rows: traffic of the period, seat and floor a_w of the period
    and so far, the seat's crest factor of the period, seat VDV so far.

    One Wk filter per signal and kind of total, never restarted: the period accumulators are
    reset with `reset_totals`, which keeps the filter state, so the 0.4 Hz band limit does not
    start from rest at each period (ISO 2631-1's weighting has a settling time of seconds).
    """

    def __init__(self) -> None:
        self.period = TrafficStats()
        self._seat = SeatAccelEstimator()
        self._seat_period = comfort.ComfortAccumulator(FS_HZ)
        self._seat_total = comfort.ComfortAccumulator(FS_HZ)
        self._floor_period = comfort.ComfortAccumulator(FS_HZ)
        self._floor_total = comfort.ComfortAccumulator(FS_HZ)

    def close_period(self, *, last: bool = False) -> dict[str, Any]:
        """The row of the period that ends now; the next one starts. `last`: the record ends
        (the seat estimate's newest samples, held back for their neighbours, are counted)."""
        p = self.period
        accel = np.frombuffer(p.accel, dtype=float) if len(p.accel) else np.empty(0)
        stroke = np.frombuffer(p.stroke, dtype=float) if len(p.stroke) else np.empty(0)
        seat = self._seat.push(accel, stroke)
        if last:
            seat = np.concatenate([seat, self._seat.finish()])
        self._floor_period.update(accel)
        self._floor_total.update(accel)
        self._seat_period.update(seat)
        self._seat_total.update(seat)
        row = {"frames": p.frames, "refused": p.refused, "commands": p.commands,
               "sensor_steps": int(accel.size), "sensor_steps_lost": p.steps_lost,
               "sensor_s_period": round(self._floor_period.duration_s, 3),
               "seat_aw_mps2_period": round(self._seat_period.a_w, 6),
               # ISO 2631-1 clause 6.2.1: above 9 the r.m.s. understates shocks (see VDV)
               "seat_crest_factor_period": round(self._seat_period.crest_factor, 3),
               "floor_aw_mps2_period": round(self._floor_period.a_w, 6),
               "seat_aw_mps2_so_far": round(self._seat_total.a_w, 6),
               "floor_aw_mps2_so_far": round(self._floor_total.a_w, 6),
               "seat_vdv_so_far": round(self._seat_total.vdv, 6),
               "seat_samples_period": int(seat.size),
               "modes": p.modes, "faults": p.faults, "overrun_count": p.overrun_count}
        self._seat_period.reset_totals()
        self._floor_period.reset_totals()
        self.period = p.next_period()
        return row
