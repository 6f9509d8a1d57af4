"""CRC-8 SAE J1850, the profile 1 CRC and the E2E receiver's state logic."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.link.e2e import (
    E2EReceiver,
    E2EStatus,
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


def _crc8_bitwise(data: bytes) -> int:
    """Reference: the textbook bit-at-a-time CRC, independent of the table."""
    crc = 0xFF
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


# Each row: a sequence of events, ("c", counter) = check(counter, crc_ok=True),
# ("x", counter) = check(counter, crc_ok=False), ("n", None) = no_new_data(),
# and the statuses expected, in order. max_delta_counter = 2.
SEQUENCES = [
    ("first frame is OK", [("c", 5)], [OK]),
    ("consecutive", [("c", 0), ("c", 1), ("c", 2)], [OK, OK, OK]),
    ("wrap 14 -> 0", [("c", 13), ("c", 14), ("c", 0), ("c", 1)], [OK, OK, OK, OK]),
    ("repeated", [("c", 3), ("c", 3), ("c", 4)], [OK, REP, OK]),
    ("one lost, within delta 2", [("c", 3), ("c", 5)], [OK, LOST]),
    ("one lost across the wrap", [("c", 14), ("c", 1)], [OK, LOST]),
    ("two lost, beyond delta 2", [("c", 3), ("c", 6)], [OK, SEQ]),
    ("resync after wrong sequence", [("c", 3), ("c", 9), ("c", 10)], [OK, SEQ, OK]),
    ("counter going backwards", [("c", 5), ("c", 4)], [OK, SEQ]),
    ("wrong crc keeps the reference", [("c", 3), ("x", 4), ("c", 5)], [OK, CRC, LOST]),
    ("counter 15 is never valid", [("c", 3), ("c", 15), ("c", 4)], [OK, CRC, OK]),
    ("no new data", [("c", 3), ("n", None)], [OK, NND]),
    # each reported gap widens the allowed delta: 2 missing periods + delta 2 = jump of 4
    ("reported gaps widen the delta", [("c", 3), ("n", None), ("n", None), ("c", 7)],
     [OK, NND, NND, LOST]),
    ("... but not without bound", [("c", 3), ("n", None), ("c", 7)], [OK, NND, SEQ]),
    ("wrong crc before the first frame", [("x", 0), ("c", 0), ("c", 1)], [CRC, OK, OK]),
]


@pytest.mark.parametrize(("events", "expected"), [row[1:] for row in SEQUENCES],
                         ids=[row[0] for row in SEQUENCES])
def test_receiver_transitions(events: list[tuple[str, int | None]],
                              expected: list[E2EStatus]) -> None:
    rx = E2EReceiver(max_delta_counter=2)
    got = []
    for kind, counter in events:
        if kind == "n":
            got.append(rx.no_new_data())
        else:
            assert counter is not None
            got.append(rx.check(counter, crc_ok=(kind == "c")))
    assert got == expected
    assert rx.last_status is expected[-1]


def test_lost_frames_counted() -> None:
    rx = E2EReceiver(max_delta_counter=4)
    rx.check(0, True)
    assert rx.check(4, True) is LOST
    assert rx.lost_frames == 3
    assert rx.check(5, True) is OK
    assert rx.lost_frames == 0


def test_allowed_delta_saturates_at_14() -> None:
    rx = E2EReceiver(max_delta_counter=2)
    rx.check(0, True)
    for _ in range(40):
        rx.no_new_data()
    # delta 14 is the largest distinguishable jump; after a long gap it is accepted
    assert rx.check(14, True) is LOST
    assert rx.no_new_or_repeated == 0


def test_window_valid_after_consecutive_good() -> None:
    rx = E2EReceiver(valid_after=3, invalid_after=5)
    assert not rx.is_valid
    rx.check(0, True)
    rx.check(1, True)
    assert not rx.is_valid
    rx.check(2, True)
    assert rx.is_valid


def test_window_good_streak_restarts_after_a_bad_one() -> None:
    rx = E2EReceiver(valid_after=3, invalid_after=5)
    rx.check(0, True)
    rx.check(1, True)
    rx.check(2, False)  # breaks the streak
    rx.check(2, True)
    rx.check(3, True)
    assert not rx.is_valid
    rx.check(4, True)
    assert rx.is_valid


@pytest.mark.parametrize(
    "bad",
    [
        lambda rx, i: rx.no_new_data(),
        lambda rx, i: rx.check(0, crc_ok=False),
        lambda rx, i: rx.check(4, crc_ok=True),  # repeats the last counter
    ],
    ids=["missing", "wrong_crc", "repeated"],
)
def test_window_invalid_after_five_consecutive_bad(bad) -> None:  # type: ignore[no-untyped-def]
    rx = E2EReceiver()
    for c in range(5):
        rx.check(c, True)
    assert rx.is_valid
    for i in range(4):
        bad(rx, i)
        assert rx.is_valid, f"went invalid after {i + 1} bad updates"
    bad(rx, 4)
    assert not rx.is_valid


def test_window_bad_streak_restarts_after_a_good_one() -> None:
    rx = E2EReceiver()
    for c in range(3):
        rx.check(c, True)
    for _ in range(4):
        rx.no_new_data()
    rx.check(3, True)  # gap was reported, so it is OK_SOME_LOST at worst: a good update
    for _ in range(4):
        rx.no_new_data()
    assert rx.is_valid


def test_reset_forgets_everything() -> None:
    rx = E2EReceiver()
    for c in range(5):
        rx.check(c, True)
    rx.reset()
    assert not rx.is_valid
    assert rx.check(9, True) is OK  # first frame again


@pytest.mark.parametrize(
    "kwargs",
    [{"max_delta_counter": 0}, {"max_delta_counter": 15}, {"valid_after": 0},
     {"invalid_after": 0}],
)
def test_receiver_parameters_validated(kwargs: dict[str, int]) -> None:
    with pytest.raises(ConfigError):
        E2EReceiver(**kwargs)
