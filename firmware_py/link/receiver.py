"""What every received frame goes through, and what the two nodes make of the frames.

`FrameReceiver.check` is the chain of checks, in this order, for the messages a node reads
(docs/SAFETY.md has the table with the counters):

1. a classic 11-bit data frame: error frames are counted (`rx_error_frames`); remote, FD and
   extended-identifier frames are refused (`rx_rejected_not_a_data_frame`) and do not touch
   any message's E2E state (on SocketCAN the kernel filter already keeps them out);
2. an identifier this node reads (else `rx_filtered`: the other node's frames, our own);
3. the DBC length (`rx_rejected_wrong_length`, no E2E state touched);
4. the E2E CRC (`rx_rejected_wrong_crc`), then a counter of 0..14 (`rx_rejected_bad_counter`);
5. every signal within its DBC range, judged in raw units (`rx_rejected_out_of_range`; the
   frame is authentic, so its counter is still checked to keep the sequence);
6. the E2E counter (e2e.E2EReceiver): only OK and OK_SOME_LOST are applied.

Each refusal of a sensor frame also sets the fault the cycle reports if it ends without a
usable reading: BAD_CRC for a frame that is not intact (CRC, length, counter 15),
BAD_COUNTER for a repeated or out-of-sequence counter, OUT_OF_RANGE for a signal beyond its
range. A cycle with no sensor frame at all reports SENSOR_STALE (the app's default).

`EcuReceiver` pairs SEAT_SENSORS_A with the SEAT_SENSORS_B of the same step (PlantStepLow) into
a `SensorReading`, and reads SEAT_HIL_SYNC (the plant's run id and whether it runs).
`PlantReceiver` keeps the newest SEAT_SPOOL_CMD with its arrival time. Neither allocates more
than the reading it hands on (no dict, no `can.Message`, no `dataclasses.replace`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import ClassVar

from firmware_py.core.errors import ConfigError
from firmware_py.core.signals import FaultCode, Measurements, SensorReading
from firmware_py.link.codec import (
    CTRL_STATUS,
    HIL_SYNC,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    STEP_LOW_MODULUS,
)
from firmware_py.link.compiled import MessagePlan
from firmware_py.link.e2e import E2EReceiver, E2EStatus
from firmware_py.link.transport import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE

# Enum members as module constants for the cycle: in Python 3.11 `Mode.ACTIVE` costs a
# metaclass __getattr__ dispatch (~180 ns, ten times a global's lookup) every time.
_E2E_OK = E2EStatus.OK
_E2E_OK_SOME_LOST = E2EStatus.OK_SOME_LOST
_E2E_REPEATED = E2EStatus.REPEATED
_FAULT_BAD_COUNTER = FaultCode.BAD_COUNTER
_FAULT_BAD_CRC = FaultCode.BAD_CRC
_FAULT_NONE = FaultCode.NONE
_FAULT_OUT_OF_RANGE = FaultCode.OUT_OF_RANGE

REJECT_REASONS = ("unknown_id", "wrong_length", "wrong_crc", "bad_counter", "undecodable",
                  "out_of_range", "not_a_data_frame")
_NOT_DATA = FLAG_REMOTE | FLAG_EXTENDED | FLAG_FD
_SENSOR_NAMES = frozenset({SENSORS_A, SENSORS_B})


def new_counters() -> dict[str, int]:
    """Every counter a link keeps, at zero (every key always present in the statistics)."""
    counts = {"rx_ok": 0, "rx_filtered": 0, "rx_error": 0, "rx_error_frames": 0,
              "tx_ok": 0, "tx_error": 0, "tx_queue_full": 0}
    for reason in REJECT_REASONS:
        counts[f"rx_rejected_{reason}"] = 0
    for status in E2EStatus:
        counts[f"rx_e2e_{status.value}"] = 0
    return counts


class FrameReceiver:
    """The checks of the module docstring for the messages `rx_names` of `plans`.

    Raises:
        ConfigError: a name in `rx_names` is not in the database.
    """

    def __init__(self, plans: dict[str, MessagePlan], rx_names: Iterable[str], *,
                 max_delta_counter: int = 2, counts: dict[str, int] | None = None) -> None:
        names = list(rx_names)
        unknown = sorted(n for n in names if n not in plans)
        if unknown:
            raise ConfigError(f"rx_names: must be messages of the CAN database, got {unknown}")
        self.plans = plans
        self.counts = counts if counts is not None else new_counters()
        # per identifier: (plan, its E2E receiver, its name)
        self._rx = {plans[n].frame_id: (plans[n], E2EReceiver(max_delta_counter), n)
                    for n in names}
        self.fault = _FAULT_NONE  # why the last sensor frame was refused, since take()

    def e2e(self, name: str) -> E2EReceiver:
        """The E2E receiver of received message `name`."""
        return self._rx[self.plans[name].frame_id][1]

    def check(self, can_id: int, flags: int, data: bytes) -> tuple[str, tuple] | None:
        """(message name, physical values) of a frame that passed every check, else None (the
        refusal counted, and the fault noted for sensor frames)."""
        c = self.counts
        if flags:
            if flags & FLAG_ERROR:
                c["rx_error_frames"] += 1
                return None
            if flags & _NOT_DATA:
                if can_id in self._rx or flags & FLAG_EXTENDED:
                    c["rx_rejected_not_a_data_frame"] += 1
                else:
                    c["rx_filtered"] += 1
                return None
        entry = self._rx.get(can_id)
        if entry is None:
            c["rx_filtered"] += 1
            return None
        plan, e2e, name = entry
        if len(data) != plan.length:
            c["rx_rejected_wrong_length"] += 1
            self._refused(name, _FAULT_BAD_CRC)
            return None
        if not plan.crc_ok(data):
            c["rx_rejected_wrong_crc"] += 1
            c["rx_e2e_wrong_crc"] += 1
            self._refused(name, _FAULT_BAD_CRC)
            return None
        counter = data[1] & 0x0F
        if counter > 14:
            c["rx_rejected_bad_counter"] += 1
            self._refused(name, _FAULT_BAD_CRC)
            return None
        values = plan.decode(data)
        status = e2e.check(counter, True)
        # counted by `is` (an enum's hash runs Python code): OK first, it is the common case
        if status is _E2E_OK:
            c["rx_e2e_ok"] += 1
        elif status is _E2E_OK_SOME_LOST:
            c["rx_e2e_ok_some_lost"] += 1
        elif status is _E2E_REPEATED:
            c["rx_e2e_repeated"] += 1
        else:
            c["rx_e2e_wrong_sequence"] += 1
        if values is None:
            c["rx_rejected_out_of_range"] += 1
            self._refused(name, _FAULT_OUT_OF_RANGE)
            return None
        if status is not _E2E_OK and status is not _E2E_OK_SOME_LOST:
            self._refused(name, _FAULT_BAD_COUNTER)
            return None
        c["rx_ok"] += 1
        return name, values

    def _refused(self, name: str, fault: FaultCode) -> None:
        if name in _SENSOR_NAMES:
            self.fault = fault

    def end_period(self, names: Iterable[str]) -> None:
        """Once per control period: tell each of `names`' E2E receivers whether the period
        brought one of its frames (NO_NEW_DATA widens its counter window)."""
        c = self.counts
        for name in names:
            if self.e2e(name).end_period() is not None:
                c["rx_e2e_no_new_data"] += 1




class EcuReceiver(FrameReceiver):
    """The controller's side: sensor readings paired, the plant's sync frame read."""

    RX: ClassVar[tuple[str, ...]] = (SENSORS_A, SENSORS_B, HIL_SYNC)

    def __init__(self, plans: dict[str, MessagePlan], *, max_delta_counter: int = 2,
                 counts: dict[str, int] | None = None) -> None:
        super().__init__(plans, self.RX, max_delta_counter=max_delta_counter, counts=counts)
        a, b, sync = plans[SENSORS_A], plans[SENSORS_B], plans[HIL_SYNC]
        self._ia = tuple(a.index(n) for n in ("SprungAccel", "RollAngle", "PlantStep"))
        self._ib = tuple(b.index(n) for n in ("PlantStepLow", "SpoolPosition", "PressureDrop",
                                              "Stroke"))
        self._isync = tuple(sync.index(n) for n in ("RunId", "Running"))
        self._a: tuple | None = None
        self._b: tuple | None = None
        self.unpaired = 0  # sensor frames replaced before their partner came
        self.reading: SensorReading | None = None  # the newest complete reading, not taken
        self.reading_t_ns = 0  # arrival of its second frame (CLOCK_MONOTONIC)
        self.run_id: int | None = None  # SEAT_HIL_SYNC.RunId, once one arrived
        self.plant_running = True  # False once the plant said Running = 0

    def feed(self, can_id: int, flags: int, data: bytes, t_ns: int) -> bool:
        """Offer one received frame; True when it completed a reading."""
        checked = self.check(can_id, flags, data)
        if checked is None:
            return False
        name, values = checked
        if name == SENSORS_A:
            if self._a is not None:
                self.unpaired += 1
            self._a = values
        elif name == SENSORS_B:
            if self._b is not None:
                self.unpaired += 1
            self._b = values
        else:
            self.run_id = int(values[self._isync[0]])
            self.plant_running = bool(values[self._isync[1]])
            return False
        a, b = self._a, self._b
        if a is None or b is None:
            return False
        ia, ib = self._ia, self._ib
        step = a[ia[2]]
        if step % STEP_LOW_MODULUS != b[ib[0]]:
            return False  # of different steps: each waits for its own partner
        self._a = self._b = None
        self.reading = SensorReading(
            Measurements(a[ia[0]], a[ia[1]], b[ib[1]], b[ib[2]], b[ib[3]]), step)
        self.reading_t_ns = t_ns
        return True

    def take(self) -> tuple[SensorReading | None, FaultCode]:
        """The cycle's input: the newest reading (or None) and why frames were refused since
        the last take; ends the control period for the sensor messages' E2E windows."""
        reading, self.reading = self.reading, None
        fault, self.fault = self.fault, _FAULT_NONE
        self.end_period((SENSORS_A, SENSORS_B))
        return reading, fault

    def discard(self) -> None:
        """Forget a waiting reading unanswered (the deadline grid's alignment)."""
        self.reading = None


class PlantReceiver(FrameReceiver):
    """The plant's side: the newest valid SEAT_SPOOL_CMD, with its arrival time."""

    RX: ClassVar[tuple[str, ...]] = (SPOOL_CMD, CTRL_STATUS)

    def __init__(self, plans: dict[str, MessagePlan], *, max_delta_counter: int = 2,
                 counts: dict[str, int] | None = None) -> None:
        super().__init__(plans, self.RX, max_delta_counter=max_delta_counter, counts=counts)
        cmd = plans[SPOOL_CMD]
        self._icmd = tuple(cmd.index(n) for n in ("SpoolCommand", "Mode", "EchoStep"))
        self.commands = 0
        self.spool_m = 0.0
        self.mode = 0
        self.echo_step = -1
        self.received_ns = 0

    def feed(self, can_id: int, flags: int, data: bytes, t_ns: int) -> bool:
        """Offer one received frame; True when it was a valid spool command."""
        checked = self.check(can_id, flags, data)
        if checked is None or checked[0] != SPOOL_CMD:
            return False
        values = checked[1]
        i = self._icmd
        self.spool_m = values[i[0]]
        self.mode = int(values[i[1]])
        self.echo_step = int(values[i[2]])
        self.received_ns = t_ns
        self.commands += 1
        return True
