"""Frame protection in the style of AUTOSAR E2E profile 1: CRC-8 SAE J1850 and a 4-bit counter.

Pure: no clock, no I/O. The layout every frame of `dbc/seat.dbc` follows:

* byte 0: CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the data id, low byte then
  high byte, then bytes 1..7 of the payload (profile 1, data id mode "both").
* low nibble of byte 1: alive counter 0..14, +1 per frame, 14 wraps to 0 (15 is never sent).
* data id = the 11-bit frame identifier (so a frame copied onto another identifier fails the CRC).

`E2EReceiver` is profile 1's receiver check: the outcome (OK, OK_SOME_LOST, REPEATED,
WRONG_SEQUENCE, WRONG_CRC, NO_NEW_DATA) of each frame, and which frames' data may be applied.
"""

from __future__ import annotations

import enum

from firmware_py.core.errors import require, require_int

CRC8_SAE_J1850_POLY = 0x1D
CRC8_SAE_J1850_INIT = 0xFF
CRC8_SAE_J1850_XOROUT = 0xFF

#: Largest alive-counter value; the counter runs 0..14 and 15 is reserved (profile 1).
COUNTER_MAX = 14
#: Number of distinct counter values (the modulus of the counter arithmetic).
COUNTER_MODULUS = COUNTER_MAX + 1


def _build_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


#: The CRC-8 SAE J1850 lookup table (shared with the compiled codec).
CRC8_TABLE = _build_table(CRC8_SAE_J1850_POLY)

#: The E2E header's signals in every frame (CRC in byte 0, Counter in the low nibble of byte 1).
E2E_SIGNALS = frozenset({"CRC", "Counter"})


def crc8_sae_j1850(data: bytes, crc: int = CRC8_SAE_J1850_INIT) -> int:
    """CRC-8 SAE J1850 of `data` (poly 0x1D, MSB first, final XOR 0xFF); check value 0x4B.

    `crc` is the initial register value (0xFF for SAE J1850). To continue a CRC over a second
    chunk, pass the previous result XOR 0xFF: `crc8(b, crc8(a) ^ 0xFF) == crc8(a + b)`.

    Raises:
        ConfigError: `crc` is not in 0..255.
    """
    require(0 <= crc <= 0xFF, "crc", "in 0..255", crc)
    table = CRC8_TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ CRC8_SAE_J1850_XOROUT


def e2e_p1_crc(data_id: int, payload_without_crc: bytes) -> int:
    """Profile 1 CRC: CRC-8 SAE J1850 over data id low byte, data id high byte, then the payload.

    `payload_without_crc` is the frame's payload with the CRC byte removed (bytes 1..7 here).

    Raises:
        ConfigError: `data_id` is not in 0..0xFFFF.
    """
    require(0 <= data_id <= 0xFFFF, "data_id", "in 0..0xFFFF", data_id)
    return crc8_sae_j1850(bytes((data_id & 0xFF, data_id >> 8)) + bytes(payload_without_crc))


def next_counter(counter: int) -> int:
    """The alive counter after `counter`: +1, and 14 wraps to 0.

    Raises:
        ConfigError: `counter` is not in 0..14.
    """
    require(0 <= counter <= COUNTER_MAX, "counter", f"in 0..{COUNTER_MAX}", counter)
    return 0 if counter == COUNTER_MAX else counter + 1


class E2EStatus(enum.Enum):
    """Outcome of one receiver check (profile 1's E2E_P01CheckStatusType, without INITIAL/SYNC)."""

    OK = "ok"  # new data, counter +1 (also the first good frame: profile 1's INITIAL)
    REPEATED = "repeated"  # same counter as the last accepted frame: the sender repeated itself
    OK_SOME_LOST = "ok_some_lost"  # counter advanced by 2..max delta: some frames were lost
    WRONG_SEQUENCE = "wrong_sequence"  # counter jumped beyond the allowed delta
    WRONG_CRC = "wrong_crc"  # CRC mismatch (or a counter value of 15): the data is not trusted
    NO_NEW_DATA = "no_new_data"  # nothing arrived in the period the caller checks

    @property
    def is_data_usable(self) -> bool:
        """True for outcomes whose data may be applied (OK, OK_SOME_LOST)."""
        return self in (_E2E_OK, _E2E_OK_SOME_LOST)


# (this module's own enum, as constants for the cycle: see the note above)
_E2E_NO_NEW_DATA = E2EStatus.NO_NEW_DATA
_E2E_OK = E2EStatus.OK
_E2E_OK_SOME_LOST = E2EStatus.OK_SOME_LOST
_E2E_REPEATED = E2EStatus.REPEATED
_E2E_WRONG_CRC = E2EStatus.WRONG_CRC
_E2E_WRONG_SEQUENCE = E2EStatus.WRONG_SEQUENCE


class E2EReceiver:
    """Profile 1's receiver for one message: the outcome of each frame's counter and CRC.

    Counter logic (AUTOSAR E2E_P01Check, with the differences below):
      * delta = (counter - last accepted counter) mod 15;
      * delta 0: REPEATED; delta 1: OK; 2..allowed: OK_SOME_LOST; beyond: WRONG_SEQUENCE;
      * the allowed delta is `max_delta_counter` after each accepted frame and widens by one for
        every control period that brought no accepted frame of this message (`end_period`),
        so frames lost on the bus are not taken for a wrong sequence: after k silent periods a
        jump of up to max_delta_counter + k is accepted. Once it reaches 15 the counter has
        wrapped and can no longer tell lost from repeated: the next frame is accepted whatever
        its counter (the plant's step, checked by the application, is then the freshness test).

    Differences from the AUTOSAR text, each on purpose:
      * The window widens per silent period, not per call: a received frame that is refused
        (a bad CRC, a repeated counter, a remote, FD or wrong-length frame, which never reach
        `check` at all) does not widen it. So junk on a sensor's identifier cannot open the
        counter window faster than time does.
      * After WRONG_SEQUENCE the reference stays where it was, and the frame's counter is kept
        as a candidate: the next frame resynchronises the receiver only if it continues the
        candidate (counter + 1), i.e. two consecutive frames of a new sequence (AUTOSAR R4.2
        resynchronises on the first, which lets one injected or replayed frame with a valid
        CRC and a wrong counter throw the genuine stream out of step). This is also how a
        stream whose periods the receiver did not see (lockstep: no cycle runs without a
        reading) gets back in step: one frame refused, then accepted.

    The VALID/INVALID decision (profile 1's state machine over these outcomes) is not made
    here: the safety monitor's count of stale cycles is the one freshness verdict
    (firmware_py.core.safety, docs/SAFETY.md).

    Args:
        max_delta_counter: largest counter jump accepted between back-to-back frames, 1..14;
            2 accepts one lost frame.

    Raises:
        ConfigError: a parameter is out of its range.
    """

    def __init__(self, max_delta_counter: int = 2) -> None:
        require_int("max_delta_counter", max_delta_counter, 1, COUNTER_MAX)
        self.max_delta_counter = max_delta_counter
        self.reset()

    def reset(self) -> None:
        """Back to the state after construction: the next frame is the first."""
        self._waiting_for_first = True
        self._last_counter = 0
        self._allowed_delta = self.max_delta_counter
        self._accepted_this_period = False
        self._candidate: int | None = None
        self.last_status: E2EStatus | None = None
        self.lost_frames = 0  # frames skipped by the last OK_SOME_LOST (delta - 1)

    @property
    def allowed_delta(self) -> int:
        """The largest counter jump the next frame may make (15: any)."""
        return self._allowed_delta

    def check(self, counter: int, crc_ok: bool) -> E2EStatus:
        """The outcome of one received frame's `counter` (0..14) given whether its CRC matched;
        OK and OK_SOME_LOST accept it (the caller may apply its data)."""
        if not crc_ok or not 0 <= counter <= COUNTER_MAX:
            self.last_status = _E2E_WRONG_CRC
            return _E2E_WRONG_CRC
        if self._waiting_for_first:
            self._waiting_for_first = False
            return self._accept(counter, _E2E_OK, 0)
        delta = (counter - self._last_counter) % COUNTER_MODULUS
        if self._allowed_delta >= COUNTER_MODULUS:  # the counter has wrapped in the silence
            return self._accept(counter, _E2E_OK_SOME_LOST, 0)
        if delta == 0:
            self.last_status = _E2E_REPEATED
            return _E2E_REPEATED
        if delta == 1:
            return self._accept(counter, _E2E_OK, 0)
        if delta <= self._allowed_delta:
            return self._accept(counter, _E2E_OK_SOME_LOST, delta - 1)
        candidate = self._candidate
        if candidate is not None and (counter - candidate) % COUNTER_MODULUS == 1:
            return self._accept(counter, _E2E_OK_SOME_LOST, delta - 1)  # resynchronised
        self._candidate = counter
        self.last_status = _E2E_WRONG_SEQUENCE
        return _E2E_WRONG_SEQUENCE

    def end_period(self) -> E2EStatus | None:
        """Call once per control period: NO_NEW_DATA (and the window widened by one) when the
        period accepted no frame of this message, else None."""
        if self._accepted_this_period:
            self._accepted_this_period = False
            return None
        if not self._waiting_for_first:
            self._allowed_delta = min(self._allowed_delta + 1, COUNTER_MODULUS)
        self.last_status = _E2E_NO_NEW_DATA
        return _E2E_NO_NEW_DATA

    def _accept(self, counter: int, status: E2EStatus, lost: int) -> E2EStatus:
        self._last_counter = counter
        self._allowed_delta = self.max_delta_counter
        self._accepted_this_period = True
        self._candidate = None
        self.lost_frames = lost
        self.last_status = status
        return status
