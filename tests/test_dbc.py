"""The CAN database itself: loads strictly, carries its attributes, fits the bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cantools
import pytest

from firmware_py.core.signals import FaultCode, Mode
from firmware_py.link.codec import load_database

REPO = Path(__file__).resolve().parents[1]
DBC = REPO / "dbc" / "seat.dbc"
PACKAGED = REPO / "firmware_py" / "data" / "seat.dbc"

EXPECTED = {  # name: (frame id, sender, cycle time ms)
    "SEAT_SPOOL_CMD": (0x080, "SEAT_ECU", 1),
    "SEAT_SENSORS_A": (0x100, "SEAT_PLANT", 1),
    "SEAT_SENSORS_B": (0x101, "SEAT_PLANT", 1),
    "SEAT_CTRL_STATUS": (0x300, "SEAT_ECU", 10),
    "SEAT_HIL_SYNC": (0x310, "SEAT_PLANT", 100),
}


@pytest.fixture(scope="module")
def db() -> Any:
    return cantools.database.load_file(str(DBC), strict=True)


def test_loads_strict_and_packaged_copy_is_the_same_file(
        db: Any) -> None:
    assert PACKAGED.resolve() == DBC.resolve()
    def layout(d: Any) -> list[tuple[str, int, list[str]]]:
        return [(m.name, m.frame_id, [s.name for s in m.signals]) for m in d.messages]

    assert layout(load_database()) == layout(db)  # the importlib.resources path


def test_messages_ids_senders_cycle_times(db: Any) -> None:
    got = {m.name: (m.frame_id, m.senders[0], m.cycle_time) for m in db.messages}
    assert got == EXPECTED
    assert {n.name for n in db.nodes} == {"SEAT_ECU", "SEAT_PLANT"}


def test_every_message_classic_8_byte_intel(db: Any) -> None:
    for m in db.messages:
        assert m.length == 8 and not m.is_extended_frame and not m.is_fd, m.name
        assert all(s.byte_order == "little_endian" for s in m.signals), m.name


def test_every_message_has_cycle_time_attribute_and_data_id(
        db: Any) -> None:
    for m in db.messages:
        assert m.dbc.attributes["GenMsgCycleTime"].value == m.cycle_time > 0, m.name
        assert m.dbc.attributes["E2EDataId"].value == m.frame_id, m.name


def test_database_attributes(db: Any) -> None:
    attrs = db.dbc.attributes
    assert attrs["BusType"].value == "CAN"
    assert attrs["DBName"].value == "SEAT"
    assert attrs["Baudrate"].value == 1_000_000


def test_every_fast_frame_has_counter_and_crc(db: Any) -> None:
    fast = [m for m in db.messages if m.cycle_time <= 1]
    assert {m.name for m in fast} == {"SEAT_SPOOL_CMD", "SEAT_SENSORS_A", "SEAT_SENSORS_B"}
    for m in db.messages:  # in fact every frame is protected
        crc, counter = m.get_signal_by_name("CRC"), m.get_signal_by_name("Counter")
        assert (crc.start, crc.length) == (0, 8), m.name
        assert (counter.start, counter.length, counter.minimum, counter.maximum) == (8, 4, 0, 14)


def test_every_signal_has_a_comment(db: Any) -> None:
    for m in db.messages:
        assert m.comment, m.name
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name}"


def test_value_tables_match_the_python_enums(db: Any) -> None:
    for name in ("SEAT_SPOOL_CMD", "SEAT_CTRL_STATUS"):
        choices = db.get_message_by_name(name).get_signal_by_name("Mode").choices
        assert {int(k): str(v) for k, v in choices.items()} == {m.value: m.name for m in Mode}
    fault = db.get_message_by_name("SEAT_CTRL_STATUS").get_signal_by_name("FaultCode").choices
    assert {int(k): str(v) for k, v in fault.items()} == {f.value: f.name for f in FaultCode}
    assert FaultCode.SENSOR_STALE == 1 and FaultCode.INTERNAL == 8


def test_signal_ranges_fit_their_raw_width(db: Any) -> None:
    """The DBC range of every signal must be representable in its bits (e.g. Stroke +-0.15 m
    at 5e-6 m/bit needs +-30000 <= 32767)."""
    for m in db.messages:
        for s in m.signals:
            lo_raw = -(1 << (s.length - 1)) if s.is_signed else 0
            hi_raw = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
            lo, hi = lo_raw * s.scale + s.offset, hi_raw * s.scale + s.offset
            assert lo <= s.minimum + 1e-12 and s.maximum <= hi + 1e-12, f"{m.name}.{s.name}"


def test_standard_section_order() -> None:
    """DBC editors expect the sections in the standard order."""
    # top-level keywords start a line (the NS_ entries are indented)
    lines = DBC.read_text().splitlines()
    order = ["VERSION ", "NS_ :", "BS_:", "BU_:", "VAL_TABLE_ ", "BO_ ", "CM_ ", "BA_DEF_ ",
             "BA_DEF_DEF_ ", "BA_ ", "VAL_ "]
    first = [next(i for i, line in enumerate(lines) if line.startswith(key)) for key in order]
    assert first == sorted(first)
    last_of = {key: max(i for i, line in enumerate(lines) if line.startswith(key)) for key in order}
    for before, after in zip(order, order[1:], strict=False):
        assert last_of[before] < first[order.index(after)], f"{before} after {after}"


# --- bus load -----------------------------------------------------------------------------------
def worst_case_frame_bits(dlc: int) -> int:
    """Bits on the wire of a classic CAN frame with an 11-bit id, worst-case bit stuffing.

    47 + 8*DLC bits (SOF, id, RTR, IDE, r0, DLC, data, CRC, delimiters, ACK, EOF, 3 bits of
    interframe space) plus floor((34 + 8*DLC - 1) / 4) stuff bits: 34 + 8*DLC bits are
    stuffable (SOF to the end of the CRC), and in the worst case every 4th after the first
    is a stuff bit.
    """
    assert 0 <= dlc <= 8, dlc
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def worst_case_bus_load(db: Any, bitrate_bps: float) -> float:
    """Fraction of a classic CAN bus at `bitrate_bps` used by every message of `db` sent at its
    GenMsgCycleTime, with worst-case bit stuffing (docs/CAN.md, "Bus load")."""
    bits_per_s = 0.0
    for message in db.messages:
        assert message.cycle_time, f"{message.name}: GenMsgCycleTime must be set"
        bits_per_s += worst_case_frame_bits(message.length) * 1000.0 / message.cycle_time
    return bits_per_s / bitrate_bps


# The frame lengths worked by hand: 55 bits for DLC 0, 65 for DLC 1, 135 for DLC 8.
@pytest.mark.parametrize(("dlc", "bits"), [(0, 55), (1, 65), (8, 135)])
def test_worst_case_frame_bits(dlc: int, bits: int) -> None:
    assert worst_case_frame_bits(dlc) == bits


def test_worst_case_bus_load_at_most_half_of_1_mbit(db: Any) -> None:
    load = worst_case_bus_load(db, db.dbc.attributes["Baudrate"].value)  # the DBC's 1 Mbit/s
    # 3 x 135 bit at 1 kHz + 135 bit at 100 Hz + 135 bit at 10 Hz = 419.85 kbit/s
    assert load == pytest.approx(0.41985)
    assert load <= 0.50
