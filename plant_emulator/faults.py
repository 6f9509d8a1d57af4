"""Fault injection in the plant emulator: what a bad bus or a bad sensor does to the frames.

Every fault is reproducible (its own seeded generator) and acts on what the plant sends:

* frame loss: `--drop-rate` (independent per frame) and `--drop-burst START:LEN` (steps);
* corruption: `--corrupt-crc-rate` flips a payload bit after the CRC was computed;
* duplication and reordering: `--duplicate-rate`, `--reorder-rate` (A and B swapped, and the
  previous step's pair re-sent: an old frame arriving late);
* delay: `--delay-rate` (P(a step's sensor frames are held back)) and `--delay-steps K`
  (they go out K steps later, after that step's own frames: late, out-of-date data);
* bus silence: `--silence START:LEN` (steps: nothing is sent);
* sensors: `--stuck SENSOR@STEP` (the value freezes), `--drift SENSOR:RATE` (units per s added);
* counters: `--counter-repeat-rate` (the alive counter does not advance).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from firmware_py.core.errors import ConfigError
from firmware_py.core.signals import Measurements
from firmware_py.link.e2e import next_counter
from firmware_py.runtime.timing import CONTROL_PERIOD_S

SENSORS = Measurements._fields


def _span(text: str, name: str) -> tuple[int, int]:
    try:
        start, length = (int(v) for v in text.split(":"))
    except ValueError:
        raise ConfigError(f"{name}: must be START:LEN in steps, got {text!r}") from None
    if start < 0 or length < 0:
        raise ConfigError(f"{name}: START and LEN must be >= 0, got {text!r}")
    return start, length


def _rate(value: float, name: str) -> float:
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"{name}: must be a probability in [0, 1], got {value!r}")
    return value


@dataclasses.dataclass
class FaultInjector:
    drop_rate: float = 0.0
    drop_burst: tuple[int, int] | None = None
    corrupt_crc_rate: float = 0.0
    duplicate_rate: float = 0.0
    reorder_rate: float = 0.0
    delay_rate: float = 0.0
    delay_steps: int = 1
    counter_repeat_rate: float = 0.0
    silence: tuple[int, int] | None = None
    stuck: tuple[str, int] | None = None
    drift: tuple[str, float] | None = None
    seed: int = 12345
    counts: dict[str, int] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("drop_rate", "corrupt_crc_rate", "duplicate_rate", "reorder_rate",
                     "counter_repeat_rate", "delay_rate"):
            _rate(getattr(self, name), name)
        if not (isinstance(self.delay_steps, int) and self.delay_steps >= 1):
            raise ConfigError(f"delay_steps: must be an integer >= 1, got {self.delay_steps!r}")
        for fault in (self.stuck, self.drift):
            if fault is not None and fault[0] not in SENSORS:
                raise ConfigError(f"sensor: must be one of {SENSORS}, got {fault[0]!r}")
        self._rng = np.random.default_rng(self.seed)
        self._counter = 0
        self._stuck_value: float | None = None
        self._previous: list[tuple[int, bytes]] = []
        self._held: dict[int, list[tuple[int, bytes]]] = {}  # release step -> frames
        self._counter_repeated_at = -1
        self._altered_at = -10
        self.last_was_intact = True

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def describe(self) -> dict[str, object]:
        d = {k: v for k, v in dataclasses.asdict(self).items()
             if k not in ("seed", "counts") and v not in (0.0, None)}
        if not self.delay_rate:
            d.pop("delay_steps", None)
        if self.counts:
            d["injected"] = dict(self.counts)
        return d

    @staticmethod
    def _in(span: tuple[int, int] | None, step: int) -> bool:
        return span is not None and span[0] <= step < span[0] + span[1]

    def counter(self, step: int) -> int:
        """The alive counter for this step's frames (repeated on purpose at the given rate)."""
        if step > 0 and not (self.counter_repeat_rate and
                             self._rng.random() < self.counter_repeat_rate):
            self._counter = next_counter(self._counter)
        elif step > 0:
            self._count("counter_repeated")
            self._counter_repeated_at = step
        return self._counter

    def measurement(self, meas: Measurements, step: int) -> Measurements:
        if self.stuck is not None and step >= self.stuck[1]:
            name = self.stuck[0]
            if self._stuck_value is None:
                self._stuck_value = getattr(meas, name)
            meas = meas._replace(**{name: self._stuck_value})
        if self.drift is not None:
            name, rate = self.drift
            meas = meas._replace(**{name: getattr(meas, name) + rate * step * CONTROL_PERIOD_S})
        return meas

    def frames(self, frames: list[tuple[int, bytes]], step: int) -> list[tuple[int, bytes]]:
        """What actually goes on the bus for this step's sensor frames (`last_was_intact`
        tells whether they went out unchanged)."""
        self.last_was_intact = False
        previously_altered, self._altered_at = self._altered_at, step  # until shown otherwise
        released = self._held.pop(step, [])  # lost with the step's own if it is silenced
        if self._in(self.silence, step):
            self._count("silenced")
            return []
        if self._in(self.drop_burst, step):
            self._count("burst_dropped")
            return []
        out = []
        for frame_id, data in frames:
            if self.drop_rate and self._rng.random() < self.drop_rate:
                self._count("dropped")
                continue
            if self.corrupt_crc_rate and self._rng.random() < self.corrupt_crc_rate:
                b = bytearray(data)
                b[2 + int(self._rng.integers(0, len(b) - 2))] ^= 1 << int(self._rng.integers(8))
                data = bytes(b)
                self._count("corrupted")
            out.append((frame_id, data))
            if self.duplicate_rate and self._rng.random() < self.duplicate_rate:
                out.append((frame_id, data))
                self._count("duplicated")
        if self.reorder_rate and self._previous and self._rng.random() < self.reorder_rate:
            out = out[::-1] + self._previous
            self._count("reordered")
        self._previous = list(frames)
        if self.delay_rate and out and self._rng.random() < self.delay_rate:
            self._held.setdefault(step + self.delay_steps, []).extend(out)
            self._count("delayed")
            out = []
        out = out + released
        # Intact: unchanged, and not right after an altered step: after two or more lost
        # frames the receiver may refuse the next good one (a counter jump beyond its allowed
        # delta is WRONG_SEQUENCE; it resynchronises on it), so no answer is owed then.
        is_unchanged = out == frames and self._counter_repeated_at != step
        self.last_was_intact = is_unchanged and previously_altered < step - 1
        if is_unchanged:
            self._altered_at = previously_altered
        return out


def add_fault_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("fault injection")
    g.add_argument("--drop-rate", type=float, default=0.0, help="P(a sensor frame is lost)")
    g.add_argument("--drop-burst", help="START:LEN steps with no sensor frames")
    g.add_argument("--corrupt-crc-rate", type=float, default=0.0, help="P(a frame is corrupt)")
    g.add_argument("--duplicate-rate", type=float, default=0.0, help="P(a frame is sent twice)")
    g.add_argument("--reorder-rate", type=float, default=0.0,
                   help="P(this step's frames swapped and last step's re-sent)")
    g.add_argument("--delay-rate", type=float, default=0.0,
                   help="P(a step's sensor frames are held back --delay-steps steps)")
    g.add_argument("--delay-steps", type=int, default=1, help="how late a delayed step is")
    g.add_argument("--counter-repeat-rate", type=float, default=0.0,
                   help="P(the alive counter does not advance)")
    g.add_argument("--silence", help="START:LEN steps of bus silence")
    g.add_argument("--stuck", help=f"SENSOR@STEP: the sensor freezes ({', '.join(SENSORS)})")
    g.add_argument("--drift", help="SENSOR:RATE: the sensor drifts by RATE units per second")
    g.add_argument("--fault-seed", type=int, default=12345)


def faults_from_args(args: argparse.Namespace) -> FaultInjector:
    stuck = drift = None
    if args.stuck:
        name, _, step = args.stuck.partition("@")
        try:
            stuck = (name, int(step))
        except ValueError:
            raise ConfigError(f"--stuck: must be SENSOR@STEP, got {args.stuck!r}") from None
    if args.drift:
        name, _, rate = args.drift.partition(":")
        try:
            drift = (name, float(rate))
        except ValueError:
            raise ConfigError(f"--drift: must be SENSOR:RATE, got {args.drift!r}") from None
    return FaultInjector(
        drop_rate=args.drop_rate,
        drop_burst=_span(args.drop_burst, "--drop-burst") if args.drop_burst else None,
        corrupt_crc_rate=args.corrupt_crc_rate, duplicate_rate=args.duplicate_rate,
        reorder_rate=args.reorder_rate, delay_rate=args.delay_rate,
        delay_steps=args.delay_steps, counter_repeat_rate=args.counter_repeat_rate,
        silence=_span(args.silence, "--silence") if args.silence else None,
        stuck=stuck, drift=drift, seed=args.fault_seed)
