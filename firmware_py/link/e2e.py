"""Frame protection in the style of AUTOSAR E2E profile 1: CRC-8 SAE J1850 and a 4-bit counter.

Pure: no clock, no I/O. The layout every frame of `dbc/seat.dbc` follows:

* byte 0: CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the data id, low byte then
  high byte, then bytes 1..7 of the payload (profile 1, data id mode "both").
* low nibble of byte 1: alive counter 0..14, +1 per frame, 14 wraps to 0 (15 is never sent).
* data id = the 11-bit frame identifier (so a frame copied onto another identifier fails the CRC).

`E2EReceiver` is profile 1's receiver state machine plus a window that turns the per-frame
outcomes into a VALID / INVALID decision for the signal's consumer (openpilot's CAN parser does
the same: a bad checksum or counter is not applied; the bus goes invalid after 5 consecutive
bad or missing updates).
"""

from __future__ import annotations

import enum

from firmware_py.core.errors import require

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


_CRC8_TABLE = _build_table(CRC8_SAE_J1850_POLY)


def crc8_sae_j1850(data: bytes, crc: int = CRC8_SAE_J1850_INIT) -> int:
    """CRC-8 SAE J1850 of `data` (poly 0x1D, MSB first, final XOR 0xFF); check value 0x4B.

    `crc` is the initial register value (0xFF for SAE J1850). To continue a CRC over a second
    chunk, pass the previous result XOR 0xFF: `crc8(b, crc8(a) ^ 0xFF) == crc8(a + b)`.

    Raises:
        ConfigError: `crc` is not in 0..255.
    """
    require(0 <= crc <= 0xFF, "crc", "in 0..255", crc)
    table = _CRC8_TABLE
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
        return self in (E2EStatus.OK, E2EStatus.OK_SOME_LOST)


class E2EReceiver:
    """Profile 1 receiver state for one message, plus a VALID/INVALID window.

    Counter logic (AUTOSAR E2E_P01Check, R4.x):
      * delta = (counter - last accepted counter) mod 15;
      * delta 0: REPEATED; delta 1: OK; 2..allowed: OK_SOME_LOST; beyond: WRONG_SEQUENCE;
      * the allowed delta starts at `max_delta_counter` after each accepted frame and widens by
        one with every NO_NEW_DATA, REPEATED or WRONG_CRC outcome, up to 14: frames that the
        caller already reported missing through `no_new_data()` do not count as a wrong
        sequence.

    Two documented differences from the AUTOSAR text:
      * AUTOSAR increments MaxDeltaCounter at the start of every call, so the frame right after
        an accepted one may jump by max_delta + 1. Here the widening happens after a call that
        accepted nothing, so `max_delta_counter` is exactly the largest jump accepted between
        back-to-back frames.
      * After WRONG_SEQUENCE the received counter becomes the new reference (resynchronise, as
        profile 1's SyncCounter does from R4.2). AUTOSAR R4.0 kept the old reference, which at
        a constant send rate only recovers once the counter wraps, 15 frames later. The window
        below is what makes the consumer wait for consecutive good frames after a resync.

    Window (`is_valid`): starts INVALID; becomes VALID after `valid_after` consecutive
    usable outcomes (OK, OK_SOME_LOST); becomes INVALID after `invalid_after` consecutive
    unusable ones (REPEATED, WRONG_SEQUENCE, WRONG_CRC, NO_NEW_DATA). A usable outcome resets
    the bad streak and an unusable one resets the good streak. Defaults: `valid_after = 2`
    (one good frame is not yet a stream), `invalid_after = 5` (openpilot's CAN parser).

    Args:
        max_delta_counter: largest counter jump accepted between back-to-back frames, 1..14;
            2 accepts one lost frame.
        valid_after: consecutive usable outcomes that make the stream VALID, >= 1.
        invalid_after: consecutive unusable outcomes that make it INVALID, >= 1.

    Raises:
        ConfigError: a parameter is out of its range.
    """

    def __init__(self, max_delta_counter: int = 2, valid_after: int = 2, invalid_after: int = 5):
        require(1 <= max_delta_counter <= COUNTER_MAX, "max_delta_counter", "in 1..14",
                max_delta_counter)
        require(valid_after >= 1, "valid_after", ">= 1", valid_after)
        require(invalid_after >= 1, "invalid_after", ">= 1", invalid_after)
        self.max_delta_counter = max_delta_counter
        self.valid_after = valid_after
        self.invalid_after = invalid_after
        self.reset()

    def reset(self) -> None:
        """Back to the state after construction: wait for the first frame, INVALID."""
        self._waiting_for_first = True
        self._last_counter = 0
        self._allowed_delta = self.max_delta_counter
        self._good_streak = 0
        self._bad_streak = 0
        self._is_valid = False
        self.last_status: E2EStatus | None = None
        self.lost_frames = 0  # frames skipped by the last OK_SOME_LOST (delta - 1)
        self.no_new_or_repeated = 0  # consecutive NO_NEW_DATA/REPEATED calls, saturating at 14

    @property
    def is_valid(self) -> bool:
        """The window's decision: True = VALID (apply the data), False = INVALID."""
        return self._is_valid

    def check(self, counter: int, crc_ok: bool) -> E2EStatus:
        """Check one received frame's `counter` (0..14) given whether its CRC matched."""
        if not crc_ok or not 0 <= counter <= COUNTER_MAX:
            return self._record(E2EStatus.WRONG_CRC)
        if self._waiting_for_first:
            self._waiting_for_first = False
            return self._accept(counter, E2EStatus.OK)
        delta = (counter - self._last_counter) % COUNTER_MODULUS
        if delta == 0:
            self.no_new_or_repeated = min(self.no_new_or_repeated + 1, COUNTER_MAX)
            return self._record(E2EStatus.REPEATED)
        if delta == 1:
            return self._accept(counter, E2EStatus.OK)
        if delta <= self._allowed_delta:
            self.lost_frames = delta - 1
            return self._accept(counter, E2EStatus.OK_SOME_LOST)
        # Resynchronise on the received counter (see the class docstring).
        self._last_counter = counter
        self._allowed_delta = self.max_delta_counter
        self.no_new_or_repeated = 0
        self._streak(usable=False)
        self.last_status = E2EStatus.WRONG_SEQUENCE
        return E2EStatus.WRONG_SEQUENCE

    def no_new_data(self) -> E2EStatus:
        """Report that no frame arrived in the period the caller checks."""
        self.no_new_or_repeated = min(self.no_new_or_repeated + 1, COUNTER_MAX)
        return self._record(E2EStatus.NO_NEW_DATA)

    def _accept(self, counter: int, status: E2EStatus) -> E2EStatus:
        self._last_counter = counter
        self._allowed_delta = self.max_delta_counter
        self.no_new_or_repeated = 0
        if status is E2EStatus.OK:
            self.lost_frames = 0
        self._streak(usable=True)
        self.last_status = status
        return status

    def _record(self, status: E2EStatus) -> E2EStatus:
        """An outcome that accepts nothing: widen the allowed delta, count a bad update."""
        self._allowed_delta = min(self._allowed_delta + 1, COUNTER_MAX)
        self._streak(usable=False)
        self.last_status = status
        return status

    def _streak(self, usable: bool) -> None:
        if usable:
            self._good_streak = min(self._good_streak + 1, self.valid_after)
            self._bad_streak = 0
            if self._good_streak >= self.valid_after:
                self._is_valid = True
        else:
            self._bad_streak = min(self._bad_streak + 1, self.invalid_after)
            self._good_streak = 0
            if self._bad_streak >= self.invalid_after:
                self._is_valid = False
