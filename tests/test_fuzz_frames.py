"""Hypothesis-generated frame streams through the controller's real receive path.

Raw frames (random identifiers, lengths, payloads, counters, CRCs; CRC-valid random payloads;
replays; bursts; silence) go through the python-can path's transport and the link's receiver
(filter, decode, E2E, pairing) into the loop's one cycle (`runtime.loop.Cycle`: take, the
app, the command), one list of frames per 1 ms cycle, exactly as the deadline scheduler
drains them. The properties:

* nothing raises; every command is finite and within +-spool_limit_m; outside control
  (INIT, SAFE) it moves by at most ramp_rate * dt per cycle;
* on invalid data the seat is SAFE within stale_limit_cycles + 1 cycles and the spool
  centred at most ceil(spool_limit / (ramp_rate dt)) cycles later;
* on valid data it is ACTIVE again after exactly recover_good_cycles good cycles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.app import ControllerApp, CycleOutput
from firmware_py.core.safety import SafetyParams
from firmware_py.core.signals import STEP_MODULUS, Measurements, Mode, SensorReading
from firmware_py.link.canlink import PythonCanTransport
from firmware_py.link.codec import (
    SENSORS_A,
    SENSORS_B,
    FrameCodec,
    load_database,
)
from firmware_py.link.e2e import e2e_p1_crc
from firmware_py.link.node import EcuLink
from firmware_py.runtime.loop import Cycle, CycleRecord
from firmware_py.runtime.timing import CONTROL_PERIOD_S

CODEC = FrameCodec(load_database())
ID_A, ID_B = CODEC.frame_id(SENSORS_A), CODEC.frame_id(SENSORS_B)
P = SafetyParams()
DT = CONTROL_PERIOD_S  # one control cycle
RAMP_STEP = P.ramp_rate_m_per_s * DT + 1e-12
RAMP_CYCLES = math.ceil(P.spool_limit_m / (P.ramp_rate_m_per_s * DT) - 1e-9)


class ListBus(can.BusABC):
    """A python-can bus that returns queued frames (no socket, no clock)."""

    def __init__(self) -> None:
        self.queue: list[can.Message] = []
        self.sent = 0
        super().__init__(channel="fuzz")
        self._is_shutdown = True  # nothing to release: no "not properly shut down" warning

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self.queue.pop(0) if self.queue else None), False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1


@dataclass
class Rig:
    """Controller side of a bus; `plant_frames` makes the valid frames of the next step."""

    bus: ListBus
    link: EcuLink
    app: ControllerApp
    loop_cycle: Cycle
    step: int = 0
    counter: int = 0
    last: CycleOutput | None = None
    last_valid: list[tuple[int, bytes]] | None = None  # the last pair delivered intact

    @classmethod
    def new(cls) -> Rig:
        bus = ListBus()
        link = EcuLink(PythonCanTransport(bus, frozenset()))
        app = ControllerApp(safety=P, period_s=CONTROL_PERIOD_S)
        return cls(bus, link, app, Cycle(app, link, CycleRecord(1 << 14)))

    def plant_frames(self) -> list[tuple[int, bytes]]:
        """This step's A and B, a plausible reading with a perfect spool (x_v = command)."""
        cmd = self.last.spool_command_m if self.last is not None else 0.0
        k = self.step
        m = Measurements(sprung_accel_mps2=0.5 * math.sin(0.0126 * k), roll_rad=0.0,
                         spool_position_m=cmd + 1e-6 * (k % 3 - 1),  # sensor noise > 1 LSB
                         pressure_drop_pa=1e5 + 2e3 * (k % 4), stroke_m=0.001 + 1e-5 * (k % 5))
        frames = CODEC.encode_sensors(m, self.step % STEP_MODULUS, self.counter)
        self.step += 1
        self.counter = (self.counter + 1) % 15
        return frames

    def cycle(self, frames: list[tuple[int, bytes]]) -> CycleOutput:
        for frame_id, data in frames:
            self.bus.queue.append(can.Message(arbitration_id=frame_id, data=data,
                                              is_extended_id=False, timestamp=1.0))
        self.link.drain()
        before = self.last
        out = self.loop_cycle.run(0, 0, 0)
        check_output(out, before)
        self.last = out
        return out

    def good(self, n: int) -> None:
        for _ in range(n):
            self.last_valid = self.plant_frames()
            self.cycle(self.last_valid)


def check_output(out: CycleOutput, before: CycleOutput | None) -> None:
    cmd = out.spool_command_m
    assert isinstance(cmd, float) and math.isfinite(cmd)
    assert abs(cmd) <= P.spool_limit_m
    previous = before.spool_command_m if before is not None else P.safe_command_m
    if out.mode in (Mode.INIT, Mode.SAFE):
        assert abs(cmd - previous) <= RAMP_STEP, (out, before)


# --- strategies -------------------------------------------------------------------------------
raw_frame = st.tuples(st.integers(0, 0x7FF), st.binary(min_size=0, max_size=8))
sensor_id = st.sampled_from([ID_A, ID_B])


@st.composite
def crc_valid_random(draw: st.DrawFn) -> tuple[int, bytes]:
    """A sensor frame with a correct CRC around random bytes: any counter, any values."""
    frame_id = draw(sensor_id)
    body = draw(st.binary(min_size=7, max_size=7))
    return frame_id, bytes((e2e_p1_crc(frame_id, body),)) + body


@st.composite
def corrupt(draw: st.DrawFn, frames: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
    """This step's frames with one bit flipped in each (CRC-8 catches every 1-bit error)."""
    out = []
    for frame_id, data in frames:
        b = bytearray(data)
        b[draw(st.integers(0, len(b) - 1))] ^= 1 << draw(st.integers(0, 7))
        out.append((frame_id, bytes(b)))
    return out


garbage_cycle = st.lists(st.one_of(raw_frame, crc_valid_random()), max_size=6)


# --- properties -------------------------------------------------------------------------------
FAST = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FAST
@given(st.lists(st.tuples(st.sampled_from(["good", "garbage", "silence", "mix", "dup"]),
                          garbage_cycle), min_size=1, max_size=300))
def test_any_stream_never_crashes_nor_leaves_the_limits(script: list) -> None:
    rig = Rig.new()
    for kind, garbage in script:
        if kind == "good":
            rig.cycle(rig.plant_frames())
        elif kind == "garbage":
            rig.cycle(garbage)
        elif kind == "silence":
            rig.cycle([])
        elif kind == "dup":
            frames = rig.plant_frames()
            rig.cycle(frames + frames)
        else:
            frames = rig.plant_frames()
            rig.cycle(garbage[:3] + frames[::-1] + garbage[3:])


@st.composite
def invalid_cycle(draw: st.DrawFn, rig: Rig) -> list[tuple[int, bytes]]:
    """One cycle of data that must never count as a fresh valid reading."""
    kind = draw(st.sampled_from(["silence", "corrupt", "wrong_id", "wrong_len", "replay",
                                 "only_a", "repeat_counter"]))
    if kind == "silence":
        return []
    if kind == "corrupt":
        return draw(corrupt(rig.plant_frames()))
    if kind == "wrong_id":
        ids = st.integers(0, 0x7FF).filter(lambda i: i not in (ID_A, ID_B))
        return [(draw(ids), data) for _, data in rig.plant_frames()]
    if kind == "wrong_len":
        frames = rig.plant_frames()
        n = draw(st.integers(0, 7))
        return [(i, d[:n]) for i, d in frames]
    assert rig.last_valid is not None
    if kind == "replay":
        return list(rig.last_valid)  # the last intact pair again: old step, repeated counter
    if kind == "only_a":
        return rig.plant_frames()[:1]
    # a new step with the counter of the last intact pair: REPEATED
    counter, rig.counter = rig.counter, rig.last_valid[0][1][1] & 0x0F
    frames = rig.plant_frames()
    rig.counter = counter
    return frames


@FAST
@given(st.data(), st.integers(0, 300))
def test_invalid_data_reaches_safe_in_time_and_valid_data_recovers(data: st.DataObject,
                                                                   active_cycles: int) -> None:
    rig = Rig.new()
    rig.good(P.init_good_cycles + active_cycles)
    assert rig.last.mode is Mode.ACTIVE
    start_cmd = rig.last.spool_command_m
    n = 0
    while rig.last.mode is not Mode.SAFE:
        rig.cycle(data.draw(invalid_cycle(rig)))
        n += 1
        assert rig.last.mode is Mode.DEGRADED or rig.last.mode is Mode.SAFE
        assert n <= P.stale_limit_cycles + 1
    # centred by a ramp within the stated time, while the invalid data goes on
    for _ in range(RAMP_CYCLES):
        if rig.last.spool_command_m == P.safe_command_m:
            break
        rig.cycle(data.draw(invalid_cycle(rig)))
    assert rig.last.spool_command_m == P.safe_command_m, start_cmd
    assert rig.last.mode is Mode.SAFE and rig.last.fault != 0
    # the first valid pair after a loss may be refused by the E2E window (a counter jump
    # beyond the allowed delta resynchronises): allow a few cycles to re-lock, then count
    rig.good(5)
    streak = rig.app.safety.good_streak
    rig.good(P.recover_good_cycles - streak - 1)
    assert rig.last.mode is Mode.SAFE
    rig.good(1)
    assert rig.last.mode is Mode.ACTIVE


@FAST
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.integers(0, 4), st.integers(0, 70000)), min_size=1, max_size=200))
def test_readings_with_nan_inf_and_wild_values_never_leave_the_limits(
        values: list[tuple[float, int, int]]) -> None:
    """The in-process path (`on_reading`) has no codec to saturate: NaN, inf, 1e308."""
    app = ControllerApp(safety=P, period_s=CONTROL_PERIOD_S)
    before = None
    base = Measurements(0.0, 0.0, 0.0, 0.0, 0.0)
    for i, (value, field, step) in enumerate(values):
        names = ("sprung_accel_mps2", "roll_rad", "spool_position_m", "pressure_drop_pa",
                 "stroke_m")
        m = base._replace(**{names[field]: value})
        out = app.cycle(SensorReading(m, (i if step > 65535 else step) % STEP_MODULUS))
        check_output(out, before)
        before = out


def test_a_burst_of_bad_crc_frames_is_counted_and_never_applied() -> None:
    rig = Rig.new()
    rig.good(P.init_good_cycles + 10)
    for _ in range(20):
        frames = rig.plant_frames()
        rig.cycle([(i, bytes((d[0] ^ 0x5A,)) + d[1:]) for i, d in frames])
    assert rig.last.mode is Mode.SAFE
    assert rig.link.counters["rx_rejected_wrong_crc"] == 40
    assert rig.app.counters.readings == P.init_good_cycles + 10
