"""CRC-8 SAE J1850, the profile 1 CRC and the E2E receiver's state logic."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.link.e2e import (
    CRC8_SAE_J1850_POLY,
    CRC8_TABLE,
    E2EReceiver,
    E2EStatus,
    _build_table,
    crc8_sae_j1850,
    e2e_p1_crc,
    next_counter,
)

OK = E2EStatus.OK
REP = E2EStatus.REPEATED
LOST = E2EStatus.OK_SOME_LOST
SEQ = E2EStatus.WRONG_SEQUENCE
CRC = E2EStatus.WRONG_CRC
NND = E2EStatus.NO_NEW_DATA


def _crc8_bitwise(data: bytes, crc: int = 0xFF) -> int:
    """Reference: the textbook bit-at-a-time CRC, independent of the table."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (b"123456789", 0x4B),  # the catalogue check value
        # AUTOSAR SWS CRC Library, CRC8 (SAE J1850) example table
        (bytes.fromhex("00000000"), 0x59),
        (bytes.fromhex("F20183"), 0x37),
        (bytes.fromhex("0FAA0055"), 0x79),
        (bytes.fromhex("00FF5511"), 0xB8),
        (bytes.fromhex("332255AABBCCDDEEFF"), 0xCB),
        (bytes.fromhex("926B55"), 0x8C),
        (bytes.fromhex("FFFFFFFF"), 0x74),
        (b"", 0x00),  # 0xFF ^ 0xFF
    ],
)
def test_crc8_vectors(data: bytes, expected: int) -> None:
    assert crc8_sae_j1850(data) == expected


@given(st.binary(max_size=16), st.binary(max_size=16))
def test_crc8_matches_bitwise_and_chains(a: bytes, b: bytes) -> None:
    assert crc8_sae_j1850(a + b) == _crc8_bitwise(a + b)
    assert crc8_sae_j1850(b, crc8_sae_j1850(a) ^ 0xFF) == crc8_sae_j1850(a + b)


def test_p1_crc_covers_data_id_low_then_high() -> None:
    payload = bytes.fromhex("01020304050607")
    assert e2e_p1_crc(0x0100, payload) == crc8_sae_j1850(b"\x00\x01" + payload)
    # the data id matters, and its byte order matters
    assert e2e_p1_crc(0x0100, payload) != e2e_p1_crc(0x0001, payload)
    assert e2e_p1_crc(0x0080, payload) != e2e_p1_crc(0x0100, payload)


def test_p1_crc_rejects_wide_data_id() -> None:
    with pytest.raises(ConfigError, match="data_id"):
        e2e_p1_crc(0x10000, b"")


@pytest.mark.parametrize(("c", "n"), [(0, 1), (7, 8), (13, 14), (14, 0)])
def test_next_counter_wraps_at_14(c: int, n: int) -> None:
    assert next_counter(c) == n


@pytest.mark.parametrize("c", [-1, 15])
def test_next_counter_refuses_out_of_range(c: int) -> None:
    with pytest.raises(ConfigError, match="counter"):
        next_counter(c)


# Each row: a sequence of events, ("c", counter) = check(counter, crc_ok=True) and
# ("x", counter) = check(counter, crc_ok=False) of a frame in the current control period,
# "|" = end_period() (one per period: None when the period accepted a frame, NO_NEW_DATA and
# the window widened when not), and the results expected, in order. max_delta_counter = 2.
SEQUENCES = [
    ("first frame is OK", [("c", 5)], [OK]),
    ("consecutive", [("c", 0), "|", ("c", 1), "|", ("c", 2)], [OK, None, OK, None, OK]),
    ("wrap 14 -> 0", [("c", 13), "|", ("c", 14), "|", ("c", 0)], [OK, None, OK, None, OK]),
    ("repeated", [("c", 3), "|", ("c", 3), "|", ("c", 4)], [OK, None, REP, NND, OK]),
    ("one lost, within delta 2", [("c", 3), ("c", 5)], [OK, LOST]),
    ("one lost across the wrap", [("c", 14), ("c", 1)], [OK, LOST]),
    ("two lost, beyond delta 2", [("c", 3), ("c", 6)], [OK, SEQ]),
    # a wrong sequence keeps the reference: the genuine next frame is still OK ...
    ("an injected wrong counter does not move the reference", [("c", 3), ("c", 9), ("c", 4)],
     [OK, SEQ, OK]),
    # ... and two consecutive frames of a new sequence resynchronise
    ("a new sequence of two resynchronises", [("c", 3), ("c", 9), ("c", 10), ("c", 11)],
     [OK, SEQ, LOST, OK]),
    ("counter going backwards", [("c", 5), ("c", 4)], [OK, SEQ]),
    ("wrong crc keeps the reference", [("c", 3), ("x", 4), ("c", 5)], [OK, CRC, LOST]),
    ("counter 15 is never valid", [("c", 3), ("c", 15), ("c", 4)], [OK, CRC, OK]),
    ("no new data", [("c", 3), "|", "|"], [OK, None, NND]),
    # each silent period widens the allowed delta: 2 silent periods + delta 2 = jump of 4
    ("silent periods widen the delta", [("c", 3), "|", "|", "|", ("c", 7)],
     [OK, None, NND, NND, LOST]),
    ("... but not without bound", [("c", 3), "|", "|", ("c", 7)], [OK, None, NND, SEQ]),
    # junk within one period (bad CRCs, a repeated counter) does not widen it: only time does
    ("junk does not widen the delta", [("c", 3), "|", ("x", 4), ("c", 3), ("x", 6), ("c", 6)],
     [OK, None, CRC, REP, CRC, SEQ]),
    ("wrong crc before the first frame", [("x", 0), ("c", 0), ("c", 1)], [CRC, OK, OK]),
]


@pytest.mark.parametrize(("events", "expected"), [row[1:] for row in SEQUENCES],
                         ids=[row[0] for row in SEQUENCES])
def test_receiver_transitions(events: list, expected: list[E2EStatus | None]) -> None:
    rx = E2EReceiver(max_delta_counter=2)
    got: list[E2EStatus | None] = []
    for event in events:
        if event == "|":
            got.append(rx.end_period())
        else:
            kind, counter = event
            got.append(rx.check(counter, crc_ok=(kind == "c")))
    assert got == expected


def test_a_period_with_an_accepted_frame_is_not_no_new_data() -> None:
    rx = E2EReceiver()
    rx.check(0, True)
    assert rx.end_period() is None
    assert rx.end_period() is NND


def test_lost_frames_counted() -> None:
    rx = E2EReceiver(max_delta_counter=4)
    rx.check(0, True)
    assert rx.check(4, True) is LOST
    assert rx.lost_frames == 3
    assert rx.check(5, True) is OK
    assert rx.lost_frames == 0


@pytest.mark.parametrize("lost", [5, 6, 12])
def test_lost_frames_within_the_widened_window_are_accepted(lost: int) -> None:
    """The fuzzer's case: `lost` silent periods, then the plant's next frame (a jump of
    lost + 1): accepted, not refused as a wrong sequence."""
    rx = E2EReceiver(max_delta_counter=2)
    rx.check(14, True)
    rx.end_period()
    for _ in range(lost):
        assert rx.end_period() is NND
    assert rx.check((14 + lost + 1) % 15, True) is LOST


@pytest.mark.parametrize("jump", [0, 1, 7, 14])
def test_after_a_silence_longer_than_the_counter_any_counter_is_accepted(jump: int) -> None:
    """Once the window reaches 15 the counter has wrapped in the silence: any counter, also
    the 'repeated' one, is accepted (the plant's step then decides freshness)."""
    rx = E2EReceiver(max_delta_counter=2)
    rx.check(0, True)
    rx.end_period()
    for _ in range(13):
        rx.end_period()
    assert rx.allowed_delta == 15
    assert rx.check(jump, True) is LOST
    assert rx.allowed_delta == 2


def test_reset_forgets_everything() -> None:
    rx = E2EReceiver()
    for c in range(5):
        rx.check(c, True)
    rx.reset()
    assert rx.check(9, True) is OK  # first frame again


@pytest.mark.parametrize("value", [0, 15, 2.0, True])
def test_receiver_parameters_validated(value: object) -> None:
    with pytest.raises(ConfigError, match="max_delta_counter"):
        E2EReceiver(max_delta_counter=value)  # type: ignore[arg-type]


# --- what mutation testing found unpinned (docs/SAFETY.md, "Mutation testing") ---------------
def test_the_crc_table_generator_is_the_textbook_register_for_any_polynomial() -> None:
    """The table is built at import, out of mutmut's reach unless a test builds one: entry b is
    the register after shifting byte b through eight steps, and with poly 0x07 (CRC-8/SMBUS:
    init 0, no final XOR) it gives that catalogue's check value 0xF4."""
    for poly in (CRC8_SAE_J1850_POLY, 0x07):
        table = _build_table(poly)
        assert len(table) == 256
        for byte in range(256):
            crc = byte
            for _ in range(8):
                crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
            assert table[byte] == crc
    assert _build_table(CRC8_SAE_J1850_POLY) == CRC8_TABLE
    smbus = _build_table(0x07)
    crc = 0
    for byte in b"123456789":
        crc = smbus[crc ^ byte]
    assert crc == 0xF4


@pytest.mark.parametrize("init", [0, 0x5A, 0xFF])
def test_crc8_accepts_every_initial_register_value(init: int) -> None:
    assert crc8_sae_j1850(b"\x12", init) == _crc8_bitwise(b"\x12", init)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: crc8_sae_j1850(b"", 256), "crc: must be in 0..255, got 256"),
    (lambda: crc8_sae_j1850(b"", -1), "crc: must be in 0..255, got -1"),
    (lambda: e2e_p1_crc(-1, b""), "data_id: must be in 0..0xFFFF, got -1"),
    (lambda: e2e_p1_crc(0x10000, b""), "data_id: must be in 0..0xFFFF, got 65536"),
    (lambda: next_counter(15), "counter: must be in 0..14, got 15"),
    (lambda: E2EReceiver(0), "max_delta_counter: must be an integer in 1..14, got 0"),
    (lambda: E2EReceiver(15), "max_delta_counter: must be an integer in 1..14, got 15"),
])
def test_argument_errors_name_the_field_the_rule_and_the_value(call: object,
                                                                message: str) -> None:
    """A configuration error must say which field, what it must be and what it got."""
    with pytest.raises(ConfigError) as err:
        call()  # type: ignore[operator]
    assert str(err.value) == message


def test_data_ids_at_both_ends_of_their_range_are_protected() -> None:
    assert e2e_p1_crc(0, b"\x01") == crc8_sae_j1850(b"\x00\x00\x01")
    assert e2e_p1_crc(0xFFFF, b"\x01") == crc8_sae_j1850(b"\xff\xff\x01")


def test_the_default_window_accepts_one_lost_frame_and_not_two() -> None:
    """max_delta_counter 2 by default (docs/CAN.md: one lost frame)."""
    rx = E2EReceiver()
    rx.check(0, True)
    assert rx.check(2, True) is LOST
    assert rx.check(5, True) is SEQ


def test_a_window_of_one_accepts_no_lost_frame() -> None:
    rx = E2EReceiver(max_delta_counter=1)
    rx.check(0, True)
    assert rx.check(2, True) is SEQ
    assert rx.check(1, True) is OK


def test_a_new_receiver_has_no_outcome_and_nothing_lost() -> None:
    """Before any frame: no status, no lost frames; a period with nothing in it is
    NO_NEW_DATA, and it does not widen the window (no reference yet); the first frame is OK
    with nothing lost. The same after reset()."""
    rx = E2EReceiver()
    for _ in range(2):
        assert rx.last_status is None and rx.lost_frames == 0
        assert rx.allowed_delta == 2
        assert rx.end_period() is NND
        assert rx.last_status is NND and rx.allowed_delta == 2
        assert rx.check(9, True) is OK
        assert rx.lost_frames == 0 and rx.last_status is OK
        rx.check(11, True)
        assert rx.lost_frames == 1
        rx.reset()


@pytest.mark.parametrize(("events", "status"), [
    ([(3, True), (3, False)], CRC),
    ([(3, True), (3, True)], REP),
    ([(3, True), (9, True)], SEQ),
    ([(3, True), (4, True)], OK),
    ([(3, True), (5, True)], LOST),
])
def test_last_status_is_the_outcome_of_the_last_check(events: list[tuple[int, bool]],
                                                       status: E2EStatus) -> None:
    rx = E2EReceiver()
    for counter, crc_ok in events:
        got = rx.check(counter, crc_ok)
    assert got is status and rx.last_status is status


def test_a_resynchronisation_counts_the_frames_between_the_old_and_the_new_sequence() -> None:
    """Reference 3, a new sequence 9, 10: the receiver follows it, and 10 - 3 - 1 = 6 frames
    were lost between them; the next frame continues it as OK."""
    rx = E2EReceiver()
    rx.check(3, True)
    assert rx.check(9, True) is SEQ
    assert rx.check(10, True) is LOST
    assert rx.lost_frames == 6
    assert rx.check(11, True) is OK and rx.lost_frames == 0


def test_after_the_counter_wrapped_in_a_silence_the_stream_goes_on_from_the_new_frame() -> None:
    """The frame accepted after a silence of 15 periods or more becomes the reference (how
    many frames were lost cannot be known: reported 0), so the next one is OK."""
    rx = E2EReceiver()
    rx.check(0, True)
    rx.end_period()
    for _ in range(14):
        rx.end_period()
    assert rx.check(6, True) is LOST and rx.lost_frames == 0
    assert rx.check(7, True) is OK
    assert rx.check(7, True) is REP
