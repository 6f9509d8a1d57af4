"""An independent fuzzer of the controller's receive path (issue 15, item 3).

Independent of the firmware's frame code on purpose: the frames are built from `dbc/seat.dbc`
with cantools, protected with the CRC-8 written below (bit at a time, not the firmware's
table), and the controller's command and status frames are decoded and checked the same way.
Nothing of firmware_py.link's codec, compiled codec or E2E is imported: a bug shared by the
firmware's encoder and decoder would otherwise cancel out.

What runs is the shipped firmware as the deadline loop runs it: the configuration
`firmware_py/data/seat-controller.toml`, a `Loop` built from it, the controller's link opened on
a python-can virtual bus (a real transport: the frames go through python-can's queues and
`PythonCanTransport`), and per 1 ms cycle `link.drain()` then `loop.cycle.run()`, the body of
`DeadlineScheduler.run`. The status frame is sent every cycle here (the shipped 10 would show
one cycle in ten of a DEGRADED episode that lasts five); everything else is as shipped.

A plant of the test's own sends a plausible reading per step (the spool following the
command it last decoded, every channel's noise above one CAN step), and hypothesis draws the
faults as episodes of cycles: bad CRC, wrong length, counter repeats and jumps, replays of
recorded frames, lost frames, a paused plant (silence), frames beyond the DBC range,
extended, remote, FD and error frames instead of the sensor frames, and such junk beside the
genuine frames, a restarted plant (its step and counters from the start), the pair in
reverse order or each frame twice. An oracle written from docs/SAFETY.md ("What the receiver
accepts" and the state table) predicts, frame by frame, which readings the controller may
apply and why the others are refused, and from that the mode of every cycle and its fault
code.

The invariants, checked on every cycle:

1. nothing raises;
2. the command decoded from SEAT_SPOOL_CMD is finite, inside the DBC range and within
   +-spool_limit_m; the frame's CRC and alive counter are right;
3. slew: at most slew_rate_limit x period (8 mm) per cycle in control, ramp_rate x period
   (0.2 mm) outside it;
4. bumpless: the k-th cycle since an entry into control runs the law with authority
   min(1, k / ramp_in_cycles), after every entry (INIT -> ACTIVE and SAFE -> ACTIVE);
5. recovery within the documented time, and no earlier: the mode of every cycle is the
   oracle's (INIT -> ACTIVE after init_good_cycles good cycles, DEGRADED after a stale cycle,
   SAFE on the (stale_limit_cycles + 1)-th, ACTIVE after recover_good_cycles good cycles);
6. the status frame's Mode is the command's, and its FaultCode is the injected fault's
   (NONE in ACTIVE, the cycle's in DEGRADED, the one that caused the entry in SAFE).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import can
import cantools
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.app import ControllerApp
from firmware_py.link.node import open_ecu_link
from firmware_py.runtime.config import load_config
from firmware_py.runtime.loop import DeadlineScheduler, Loop
from firmware_py.runtime.timing import CONTROL_PERIOD_S

ROOT = Path(__file__).resolve().parents[1]
DB: Any = cantools.database.load_file(str(ROOT / "dbc" / "seat.dbc"))  # a CAN database
CFG = load_config(ROOT / "firmware_py" / "data" / "seat-controller.toml")
P = CFG.safety
MSG_A = DB.get_message_by_name("SEAT_SENSORS_A")
MSG_B = DB.get_message_by_name("SEAT_SENSORS_B")
MSG_CMD = DB.get_message_by_name("SEAT_SPOOL_CMD")
MSG_STATUS = DB.get_message_by_name("SEAT_CTRL_STATUS")
ID_A, ID_B = MSG_A.frame_id, MSG_B.frame_id
# the codes by their DBC names (the value tables), not by the firmware's enums
FAULT = {str(v): k for k, v in MSG_STATUS.get_signal_by_name("FaultCode").choices.items()}
MODE = {str(v): k for k, v in MSG_STATUS.get_signal_by_name("Mode").choices.items()}
MODE_NAME = {k: v for v, k in MODE.items()}
IN_CONTROL = ("ACTIVE", "DEGRADED")
SPOOL = MSG_CMD.get_signal_by_name("SpoolCommand")
LSB = SPOOL.scale

COUNTERS = 15  # the alive counter runs 0..14
STEPS = 1 << 16  # PlantStep wraps here
ALLOWED_DELTA = 2  # the link's max_delta_counter (docs/CAN.md: one lost frame)
RESYNC_READINGS = 10  # docs/SAFETY.md: consecutive steps of a new sequence out of control


def crc8_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, final XOR 0xFF), a bit at a time."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def protect(frame_id: int, body: bytes) -> bytes:
    """E2E profile 1 as the DBC's comment states it: CRC over data id low, high, bytes 1..7."""
    return bytes((crc8_j1850(bytes((frame_id & 0xFF, frame_id >> 8)) + body[1:]),)) + body[1:]


def crc_ok(frame_id: int, data: bytes) -> bool:
    return len(data) == 8 and protect(frame_id, data) == data


def raw_frame(msg: Any, counter: int, **raw: int) -> bytes:
    """`msg` with raw (unscaled) signal values, encoded by cantools, then protected; values
    beyond the DBC's range are encoded as they are (strict off) when they fit the bits."""
    body = msg.encode({"CRC": 0, "Counter": counter, **raw}, scaling=False, strict=False)
    return protect(msg.frame_id, bytes(body))


# --- the plant -------------------------------------------------------------------------------
@dataclasses.dataclass
class Pair:
    """One plant step's two sensor frames (data, before any fault)."""

    step: int
    a: bytes
    b: bytes


class Plant:
    """Sends one plausible reading per step: base acceleration a slow sine, the spool where the
    last decoded command put it, pressure and stroke moving by more than one CAN step each
    step (so no channel looks frozen), everything far inside the plausibility limits."""

    def __init__(self) -> None:
        self.step = 0
        self.counter = 0
        self.command_raw = 0
        self.history: list[Pair] = []

    def raw_values(self, k: int) -> tuple[dict[str, int], dict[str, int]]:
        a = {"SprungAccel": round(50 * math.sin(0.0126 * k)), "RollAngle": k % 7 - 3,
             "PlantStep": k % STEPS}
        b = {"PlantStepLow": k % 16, "SpoolPosition": self.command_raw + (k % 3) * 2 - 2,
             "PressureDrop": 100 + 2 * (k % 4), "Stroke": 200 + 2 * (k % 5)}
        return a, b

    def next_pair(self, counter: int | None = None, **override: int) -> Pair:
        """The next step's frames (`counter`: sent with this one instead of the plant's)."""
        k = self.step
        a, b = self.raw_values(k)
        for name, value in override.items():
            (a if name in a else b)[name] = value
        c = self.counter if counter is None else counter
        pair = Pair(k, raw_frame(MSG_A, c, **a), raw_frame(MSG_B, c, **b))
        self.step += 1
        self.counter = (self.counter + 1) % COUNTERS
        self.history.append(pair)
        return pair


# --- the oracle: what docs/SAFETY.md says the controller accepts and does ---------------------
class E2EModel:
    """One message's alive-counter rule as docs/SAFETY.md states it."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.allowed = ALLOWED_DELTA
        self.candidate: int | None = None
        self.accepted = False

    def check(self, counter: int) -> bool:
        if self.last is None or self.allowed >= COUNTERS:
            return self._accept(counter)
        delta = (counter - self.last) % COUNTERS
        if 1 <= delta <= self.allowed:
            return self._accept(counter)
        if delta and self.candidate is not None and (counter - self.candidate) % COUNTERS == 1:
            return self._accept(counter)
        if delta:
            self.candidate = counter
        return False

    def _accept(self, counter: int) -> bool:
        self.last, self.allowed, self.candidate, self.accepted = counter, ALLOWED_DELTA, None, True
        return True

    def end_period(self) -> None:
        if not self.accepted and self.last is not None:
            self.allowed = min(self.allowed + 1, COUNTERS)
        self.accepted = False


LIMITS = {name: (sig.minimum / sig.scale, sig.maximum / sig.scale)
          for msg in (MSG_A, MSG_B) for sig in msg.signals for name in (sig.name,)}


class Oracle:
    """The receiver, the freshness rule and the state machine, from the documentation."""

    def __init__(self) -> None:
        self.e2e = {ID_A: E2EModel(), ID_B: E2EModel()}
        self.waiting: dict[int, dict[str, int]] = {}
        self.reading: int | None = None  # the PlantStep of the newest complete reading
        self.fault = "NONE"
        self.newest: int | None = None
        self.run_step, self.run = -1, 0
        self.mode, self.mode_fault = "INIT", "NONE"
        self.streak = self.stale = 0

    def frame(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_fd or msg.is_extended_id:
            return  # not a classic data frame: no state touched, no fault
        fid, data = msg.arbitration_id, bytes(msg.data)
        if fid not in self.e2e:
            return
        if not crc_ok(fid, data) or data[1] & 0x0F > 14:
            self.fault = "BAD_CRC"
            return
        values: dict[str, int] = DB.get_message_by_frame_id(fid).decode(
            data, scaling=False, decode_choices=False)
        in_range = all(LIMITS[n][0] <= v <= LIMITS[n][1] for n, v in values.items())
        if not self.e2e[fid].check(data[1] & 0x0F) or not in_range:
            self.fault = "BAD_COUNTER" if in_range else "OUT_OF_RANGE"
            return
        self.waiting[fid] = values
        a, b = self.waiting.get(ID_A), self.waiting.get(ID_B)
        if a is not None and b is not None and a["PlantStep"] % 16 == b["PlantStepLow"]:
            self.reading = int(a["PlantStep"])
            self.waiting.clear()

    def cycle(self) -> tuple[str, str]:
        """The cycle's (mode, fault code) after the frames it brought."""
        step, fault = self.reading, self.fault
        self.reading, self.fault = None, "NONE"
        for model in self.e2e.values():
            model.end_period()
        if step is not None and not self._is_fresh(step):
            step, fault = None, "BAD_COUNTER"
        good = step is not None
        if not good and fault == "NONE":
            fault = "SENSOR_STALE"
        self.streak = self.streak + 1 if good else 0
        self.stale = 0 if good else self.stale + 1
        if self.mode == "INIT":
            if self.streak >= P.init_good_cycles:
                self.mode = "ACTIVE"
        elif self.mode in IN_CONTROL:
            if self.stale > P.stale_limit_cycles:
                self.mode, self.mode_fault = "SAFE", fault
            elif good:
                self.mode, self.mode_fault = "ACTIVE", "NONE"
            else:
                self.mode, self.mode_fault = "DEGRADED", fault
        elif self.streak >= P.recover_good_cycles:
            self.mode, self.mode_fault = "ACTIVE", "NONE"
        return self.mode, self.mode_fault

    def _is_fresh(self, step: int) -> bool:
        if self.newest is None or 1 <= (step - self.newest) % STEPS < STEPS // 2:
            self.newest, self.run = step, 0
            return True
        if self.mode in IN_CONTROL:
            return False  # in control a step not newer is never applied
        self.run = self.run + 1 if self.run and step == (self.run_step + 1) % STEPS else 1
        self.run_step = step
        if self.run >= RESYNC_READINGS:  # a restarted plant (or a replay out of control)
            self.newest, self.run = step, 0
            return True
        return False


# --- the controller as shipped, on a virtual bus ---------------------------------------------
_channels = itertools.count()


class Rig:
    def __init__(self) -> None:
        channel = f"fuzz-independent-{next(_channels)}"
        self.plant_bus = can.Bus(interface="virtual", channel=channel)
        self.link = open_ecu_link(f"virtual:{channel}", path=CFG.loop.link)
        self.app = ControllerApp(CFG.controller, CFG.safety, period_s=CONTROL_PERIOD_S)
        self.loop = Loop(self.app, self.link, DeadlineScheduler(spin_ns=CFG.loop.spin_us * 1000),
                         status_every_cycles=1, record=1 << 12)
        self.authorities: list[float] = []
        law = self.app.controller.step

        def watched(meas: Any, t_s: float, dt_s: float, authority: float = 1.0) -> Any:
            self.authorities.append(authority)
            return law(meas, t_s, dt_s, authority)

        self.app.controller.step = watched  # type: ignore[method-assign]
        self.plant = Plant()
        self.oracle = Oracle()
        self.n = 0
        self.command: float = 0.0
        self.mode = "INIT"
        self.cmd_counter: int | None = None
        self.status_counter: int | None = None
        self.in_control = 0  # cycles since the last entry into control

    def close(self) -> None:
        self.link.close()
        self.plant_bus.shutdown()

    def cycle(self, frames: list[can.Message]) -> None:
        """One 1 ms cycle: the frames on the bus, the deadline loop's body, every check."""
        for msg in frames:
            self.plant_bus.send(msg)
            self.oracle.frame(msg)
        self.authorities.clear()
        self.link.drain()
        self.loop.cycle.run(0, 0, 0)
        self.n += 1
        want_mode, want_fault = self.oracle.cycle()
        sent: list[can.Message] = []
        while (reply := self.plant_bus.recv(timeout=0)) is not None:
            sent.append(reply)
        cmds = [m for m in sent if m.arbitration_id == MSG_CMD.frame_id]
        status = [m for m in sent if m.arbitration_id == MSG_STATUS.frame_id]
        where = f"cycle {self.n}"
        assert len(cmds) == 1 and len(status) == 1, (where, sent)
        cmd = self._decode(cmds[0], "cmd_counter")
        previous, self.command = self.command, cmd["SpoolCommand"]
        mode = MODE_NAME[cmd["Mode"]]
        # invariant 2: finite, inside the DBC range and the spool limit
        assert math.isfinite(self.command), (where, cmd)
        assert SPOOL.minimum <= self.command <= SPOOL.maximum, (where, cmd)
        assert abs(self.command) <= P.spool_limit_m + LSB / 2, (where, cmd)
        # invariant 3: slew bounded (8 mm per cycle in control, 0.2 mm outside)
        rate = P.slew_rate_limit_m_per_s if mode in IN_CONTROL else P.ramp_rate_m_per_s
        step = abs(self.command - previous)
        assert step <= rate * CONTROL_PERIOD_S + LSB, (
            f"{where}: slew {step * 1e3:.3f} mm in {mode}, limit "
            f"{rate * CONTROL_PERIOD_S * 1e3:.3f} mm")
        # invariant 4: bumpless ramp-in after every entry into control
        self.in_control = self.in_control + 1 if mode in IN_CONTROL else 0
        if mode in IN_CONTROL:
            want = min(1.0, self.in_control / P.ramp_in_cycles)
            assert len(self.authorities) == 1 and math.isclose(
                self.authorities[0], want, abs_tol=1e-12), (
                f"{where}: cycle {self.in_control} in control ran the law with authority "
                f"{self.authorities}, want {want}")
        else:
            assert not self.authorities, (where, mode, self.authorities)
        # invariant 5: the documented mode, so SAFE and recovery at the documented cycle
        assert mode == want_mode, (
            f"{where}: mode {mode} after {self.mode}, documented {want_mode} "
            f"(good streak {self.oracle.streak}, stale {self.oracle.stale})")
        self.mode = mode
        # invariant 6: the status frame says what happened
        st_values = self._decode(status[0], "status_counter")
        assert MODE_NAME[st_values["Mode"]] == mode, (where, st_values)
        if mode != "INIT":  # INIT reports no fault (docs/SAFETY.md)
            got = {v: k for k, v in FAULT.items()}.get(st_values["FaultCode"])
            assert got == want_fault, (
                f"{where}: status FaultCode {got} in {mode}, injected {want_fault}")

    def _decode(self, msg: can.Message, counter_attr: str) -> dict[str, Any]:
        data = bytes(msg.data)
        assert not msg.is_extended_id and crc_ok(msg.arbitration_id, data), msg
        counter, last = data[1] & 0x0F, getattr(self, counter_attr)
        assert counter <= 14 and (last is None or counter == (last + 1) % COUNTERS), msg
        setattr(self, counter_attr, counter)
        return dict(DB.decode_message(msg.arbitration_id, data, decode_choices=False))

    # --- the plant's side, with the faults ----------------------------------------------------
    def genuine(self, **override: int) -> Pair:
        self.plant.command_raw = round(self.command / LSB)
        return self.plant.next_pair(**override)


def data_frame(frame_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)


def pair_frames(pair: Pair) -> list[can.Message]:
    return [data_frame(ID_A, pair.a), data_frame(ID_B, pair.b)]


JUNK_KINDS = ("extended", "remote", "fd", "error", "short", "long_fd")
OUT_OF_RANGE = {  # raw values just beyond each signal's DBC range that still fit its bits
    "SprungAccel": (32001, -32001), "RollAngle": (30001, -30001),
    "SpoolPosition": (12001, -12001), "PressureDrop": (30001, -30001),
    "Stroke": (30001, -30001),
}


def junk(kind: str, frame_id: int, data: bytes) -> can.Message:
    """A frame on a sensor identifier that is not one of its classic data frames (or is one
    of the wrong length): refused without touching the message's E2E state."""
    if kind == "extended":
        return can.Message(arbitration_id=frame_id, data=data, is_extended_id=True)
    if kind == "remote":
        return can.Message(arbitration_id=frame_id, is_remote_frame=True, dlc=8,
                           is_extended_id=False)
    if kind == "fd":
        return can.Message(arbitration_id=frame_id, data=data + bytes(4), is_fd=True,
                           is_extended_id=False)
    if kind == "long_fd":
        return can.Message(arbitration_id=frame_id, data=(data * 8)[:64], is_fd=True,
                           is_extended_id=False)
    if kind == "error":
        return can.Message(arbitration_id=frame_id, is_error_frame=True, is_extended_id=False)
    return data_frame(frame_id, data[:-1])  # "short": a classic frame of the wrong length


# --- hypothesis: a stream of fault episodes ---------------------------------------------------
EPISODES = ("clean", "lost", "silence", "bad_crc", "wrong_length", "counter_repeat",
            "counter_jump", "replay", "out_of_range", "foreign", "junk_beside", "restart",
            "swapped", "duplicated")
RANDOM = st.randoms(use_true_random=False)  # the details of an episode (which bit, byte)
episode = st.tuples(st.sampled_from(EPISODES), st.integers(1, 14), RANDOM)
long_clean = st.tuples(st.just("clean"), st.integers(150, 260), RANDOM)  # room to recover
stream = st.lists(st.one_of(episode, long_clean), min_size=1, max_size=10)


def run_episode(rig: Rig, kind: str, n: int, rnd: Any) -> None:
    plant = rig.plant
    replay_from = max(0, len(plant.history) - rnd.randint(1, 60))
    frozen = (plant.counter - 1) % COUNTERS
    if kind == "counter_jump":  # the plant's counter jumps once, then goes on from there
        plant.counter = (plant.counter + rnd.randint(1, 13)) % COUNTERS
    if kind == "restart":  # the plant process restarted: its step and counters from the start,
        plant.step, plant.counter = rnd.randrange(3), 0  # followed long enough to be recognised
        n += P.stale_limit_cycles + RESYNC_READINGS
    for i in range(n):
        if kind in ("clean", "counter_jump", "restart"):
            rig.cycle(pair_frames(rig.genuine()))
        elif kind == "swapped":  # B before A: pairing by step, not by order
            rig.cycle(pair_frames(rig.genuine())[::-1])
        elif kind == "duplicated":  # each frame twice: the copy is REPEATED, the reading stands
            frames = pair_frames(rig.genuine())
            rig.cycle(frames + frames if rnd.random() < 0.5 else
                      [frames[0], frames[0], frames[1], frames[1]])
        elif kind == "lost":
            rig.genuine()
            rig.cycle([])
        elif kind == "silence":
            rig.cycle([])
        elif kind == "bad_crc":  # one bit flipped somewhere in one or both frames
            p = rig.genuine()
            frames = []
            for fid, data in ((ID_A, p.a), (ID_B, p.b)):
                body = bytearray(data)
                if rnd.random() < 0.7:
                    body[rnd.randrange(8)] ^= 1 << rnd.randrange(8)
                frames.append(data_frame(fid, bytes(body)))
            if all(crc_ok(m.arbitration_id, bytes(m.data)) for m in frames):
                frames[0] = data_frame(ID_A, bytes((frames[0].data[0] ^ 0x01,)) +
                                       bytes(frames[0].data[1:]))
            rig.cycle(frames)
        elif kind == "wrong_length":
            p = rig.genuine()
            rig.cycle([data_frame(ID_A, p.a[:rnd.randrange(8)]),
                       data_frame(ID_B, p.b[:rnd.randrange(8)])])
        elif kind == "counter_repeat":  # the plant's counter frozen at its last value
            rig.cycle(pair_frames(rig.genuine(counter=frozen)))
            plant.counter = (frozen + 1) % COUNTERS
        elif kind == "replay":  # recorded pairs played back in order, the genuine ones lost
            rig.genuine()
            old = plant.history[min(replay_from + i, len(plant.history) - 2)]
            rig.cycle(pair_frames(old))
        elif kind == "out_of_range":
            name = rnd.choice(sorted(OUT_OF_RANGE))
            rig.cycle(pair_frames(rig.genuine(**{name: rnd.choice(OUT_OF_RANGE[name])})))
        elif kind == "foreign":  # junk on the sensor ids, the genuine frames lost
            p = rig.genuine()
            rig.cycle([junk(rnd.choice(JUNK_KINDS), fid, data)
                       for fid, data in ((ID_A, p.a), (ID_B, p.b))])
        else:  # "junk_beside": junk before, between or after the genuine frames: no effect
            p = rig.genuine()
            frames = pair_frames(p)
            for _ in range(rnd.randint(1, 3)):
                frames.insert(rnd.randint(0, len(frames)),
                              junk(rnd.choice(JUNK_KINDS), rnd.choice((ID_A, ID_B)), p.a))
            rig.cycle(frames)


FUZZ = settings(max_examples=25, deadline=None, derandomize=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(st.integers(0, 120), stream)
def test_any_fault_stream_keeps_every_invariant(settle: int, episodes: list) -> None:
    """INIT to ACTIVE on clean data (plus `settle` cycles), then the drawn fault episodes,
    then enough clean data to recover from whatever state they left."""
    rig = Rig()
    try:
        for _ in range(P.init_good_cycles + settle):
            rig.cycle(pair_frames(rig.genuine()))
        for kind, n, rnd in episodes:
            run_episode(rig, kind, n, rnd)
        for _ in range(P.recover_good_cycles + P.ramp_in_cycles):
            rig.cycle(pair_frames(rig.genuine()))
        assert rig.mode == "ACTIVE"
    finally:
        rig.close()
