"""FrameCodec against the real DBC: round trips, boundaries, rejects, typed helpers."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError, SeatError
from firmware_py.core.signals import FaultCode, Measurements, Mode
from firmware_py.link import codec as frames
from firmware_py.link.codec import (
    CTRL_STATUS,
    HIL_SYNC,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    DecodedFrame,
    FrameCodec,
    FrameEncodeError,
    RejectedFrame,
    RejectReason,
    load_database,
)
from firmware_py.link.e2e import e2e_p1_crc

DB = load_database()
CODEC = FrameCodec(DB)
MESSAGES = [m.name for m in DB.messages]


def _zero_signals(name: str) -> dict[str, float]:
    """Every application signal at 0 clamped into its range (a valid baseline)."""
    return {s: CODEC.signal_range(name, s).clamp(0.0) for s in CODEC.signal_names(name)}


def _decoded(frame_id: int, data: bytes) -> DecodedFrame:
    result = CODEC.decode(frame_id, data)
    assert isinstance(result, DecodedFrame), result
    return result


def _with_crc(frame_id: int, body: bytes) -> bytes:
    """A payload with a correct E2E CRC for arbitrary bytes 1..7."""
    return bytes((e2e_p1_crc(frame_id, body),)) + body


# --- table-driven round trips with boundary rows ------------------------------------------------
def _boundary_rows() -> list[tuple[str, str, float]]:
    rows: list[tuple[str, str, float]] = []
    for m in DB.messages:
        for sig in sorted(CODEC.signal_names(m.name)):
            rng = CODEC.signal_range(m.name, sig)
            values = {rng.minimum, rng.maximum, rng.clamp(0.0), rng.clamp(0.0) + rng.scale}
            if rng.minimum < 0:
                values.add(-rng.scale)
            rows.extend((m.name, sig, v) for v in sorted(values) if rng.minimum <= v <= rng.maximum)
    return rows


BOUNDARY_ROWS = _boundary_rows()


@pytest.mark.parametrize(("name", "signal", "value"), BOUNDARY_ROWS,
                         ids=[f"{n}.{s}={v:g}" for n, s, v in BOUNDARY_ROWS])
def test_round_trip_boundaries(name: str, signal: str, value: float) -> None:
    signals = {**_zero_signals(name), signal: value}
    frame_id, data = CODEC.encode(name, signals, counter=7)
    assert frame_id == CODEC.frame_id(name) and len(data) == 8
    frame = _decoded(frame_id, data)
    assert (frame.name, frame.counter) == (name, 7)
    lsb = CODEC.signal_range(name, signal).scale
    assert frame.signals[signal] == pytest.approx(value, abs=lsb * 1e-6)  # on the grid: exact
    assert set(frame.signals) == CODEC.signal_names(name)


@pytest.mark.parametrize(
    ("name", "signal", "value", "raw"),
    [
        (SPOOL_CMD, "SpoolCommand", 0.012, 12000),
        (SPOOL_CMD, "SpoolCommand", -1e-6, -1),
        (SENSORS_A, "SprungAccel", -320.0, -32000),
        (SENSORS_A, "RollAngle", 0.6, 30000),
        (SENSORS_B, "PressureDrop", 30e6, 30000),
        (SENSORS_B, "Stroke", -0.15, -30000),
        (SENSORS_B, "SpoolPosition", 5e-6, 5),
    ],
)
def test_raw_values_on_the_wire(name: str, signal: str, value: float, raw: int) -> None:
    """Hand-checked raw values: Intel order, two's complement, bytes 2..3 or 4..5 or 6..7."""
    _, data = CODEC.encode(name, {**_zero_signals(name), signal: value}, counter=0)
    start = {"SpoolCommand": 2, "SprungAccel": 2, "RollAngle": 4, "PressureDrop": 4,
             "Stroke": 6, "SpoolPosition": 2}[signal]
    assert int.from_bytes(data[start:start + 2], "little", signed=True) == raw


def test_header_layout_on_the_wire() -> None:
    frame_id, data = CODEC.encode_command(0.001, Mode.DEGRADED, echo_step=0x1234, counter=9)
    assert frame_id == 0x080
    assert data[1] == (Mode.DEGRADED << 4) | 9  # counter low nibble, mode high nibble
    assert data[0] == e2e_p1_crc(0x080, data[1:])
    assert data[4:6] == b"\x34\x12"


# --- properties -------------------------------------------------------------------------------
@st.composite
def in_range_frames(draw: st.DrawFn) -> tuple[str, dict[str, float], int]:
    name = draw(st.sampled_from(MESSAGES))
    signals: dict[str, float] = {}
    for sig in CODEC.signal_names(name):
        rng = CODEC.signal_range(name, sig)
        if float(rng.scale).is_integer() and float(rng.minimum).is_integer():
            signals[sig] = draw(st.integers(int(rng.minimum), int(rng.maximum)))
        else:
            signals[sig] = draw(st.floats(rng.minimum, rng.maximum, allow_nan=False))
    return name, signals, draw(st.integers(0, 14))


@given(in_range_frames())
def test_round_trip_within_one_lsb(case: tuple[str, dict[str, float], int]) -> None:
    name, signals, counter = case
    frame = _decoded(*CODEC.encode(name, signals, counter))
    assert frame.counter == counter
    for sig, value in signals.items():
        lsb = CODEC.signal_range(name, sig).scale
        assert abs(frame.signals[sig] - value) <= lsb, sig  # rounding: at most half an LSB


KNOWN_IDS = [m.frame_id for m in DB.messages]


@settings(max_examples=300)
@given(
    st.one_of(st.sampled_from(KNOWN_IDS), st.integers(0, 0x7FF), st.integers(-5, 1 << 30)),
    st.binary(min_size=0, max_size=8),
    st.booleans(),
)
def test_decode_never_raises(frame_id: int, data: bytes, fix_crc: bool) -> None:
    if fix_crc and len(data) >= 1:  # get past the CRC so cantools and the range checks run
        data = _with_crc(frame_id & 0xFFFF, data[1:]) if frame_id >= 0 else data
    result = CODEC.decode(frame_id, data)
    assert isinstance(result, (DecodedFrame, RejectedFrame))
    if isinstance(result, DecodedFrame):
        assert len(data) == 8 and frame_id in KNOWN_IDS


@pytest.mark.parametrize("index", range(8))
@pytest.mark.parametrize("mask", [0x01, 0x80, 0xFF])
def test_corrupted_byte_is_wrong_crc(index: int, mask: int) -> None:
    frame_id, data = CODEC.encode_command(-0.003, Mode.ACTIVE, echo_step=77, counter=4)
    bad = bytearray(data)
    bad[index] ^= mask
    result = CODEC.decode(frame_id, bytes(bad))
    assert isinstance(result, RejectedFrame)
    assert result.reason is RejectReason.WRONG_CRC
    assert result.name == SPOOL_CMD


def test_frame_moved_to_another_id_is_wrong_crc() -> None:
    """data id = frame id: the same bytes under another identifier fail the CRC."""
    _, data = CODEC.encode(SENSORS_A, _zero_signals(SENSORS_A), counter=0)
    result = CODEC.decode(CODEC.frame_id(SENSORS_B), data)
    assert isinstance(result, RejectedFrame) and result.reason is RejectReason.WRONG_CRC


# --- rejects ----------------------------------------------------------------------------------
def _reason(frame_id: int, data: bytes) -> RejectReason:
    result = CODEC.decode(frame_id, data)
    assert isinstance(result, RejectedFrame), result
    return result.reason


def test_reject_unknown_id() -> None:
    assert _reason(0x7FF, bytes(8)) is RejectReason.UNKNOWN_ID


@pytest.mark.parametrize("length", [0, 1, 7])
def test_reject_wrong_length(length: int) -> None:
    _, data = CODEC.encode(SENSORS_A, _zero_signals(SENSORS_A), counter=0)
    assert _reason(0x100, data[:length]) is RejectReason.WRONG_LENGTH


def test_reject_counter_15() -> None:
    _, data = CODEC.encode(SENSORS_A, _zero_signals(SENSORS_A), counter=0)
    body = bytes((data[1] | 0x0F,)) + data[2:]
    result = CODEC.decode(0x100, _with_crc(0x100, body))
    assert isinstance(result, RejectedFrame) and result.reason is RejectReason.BAD_COUNTER
    assert result.counter == 15


@pytest.mark.parametrize(
    ("frame_id", "byte", "value", "signal"),
    [
        (0x080, 1, 0x70, "Mode"),  # mode 7 > SAFE
        (0x080, 3, 0x7F, "SpoolCommand"),  # raw 0x7F00 = 32.5 mm > 12 mm
        (0x100, 3, 0x80, "SprungAccel"),  # raw -32768 = -65.5 m/s^2
    ],
)
def test_reject_out_of_range_with_good_crc(frame_id: int, byte: int, value: int,
                                           signal: str) -> None:
    body = bytearray(7)
    body[byte - 1] = value
    result = CODEC.decode(frame_id, _with_crc(frame_id, bytes(body)))
    assert isinstance(result, RejectedFrame) and result.reason is RejectReason.OUT_OF_RANGE
    assert signal in result.detail


def test_reject_garbage_types_without_raising() -> None:
    result = CODEC.decode("0x80", b"")  # type: ignore[arg-type]
    assert isinstance(result, RejectedFrame) and result.reason is RejectReason.UNDECODABLE


# --- encode errors ----------------------------------------------------------------------------
def test_command_out_of_range_names_signal_limit_and_value() -> None:
    with pytest.raises(FrameEncodeError) as info:
        CODEC.encode_command(0.0125, Mode.ACTIVE, echo_step=0, counter=0)
    text = str(info.value)
    assert "SEAT_SPOOL_CMD.SpoolCommand" in text and "0.012" in text and "0.0125" in text
    assert isinstance(info.value, SeatError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("value", [math.nan, math.inf, "1"])
def test_command_not_finite_raises(value: object) -> None:
    with pytest.raises(FrameEncodeError, match="finite"):
        CODEC.encode_command(value, Mode.ACTIVE, echo_step=0, counter=0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("signals", "match"),
    [
        ({"SpoolCommand": 0.0, "Mode": 1}, "missing"),
        ({"SpoolCommand": 0.0, "Mode": 1, "EchoStep": 0, "Spool": 1}, "unknown"),
        ({"SpoolCommand": 0.0, "Mode": 1, "EchoStep": 0, "Counter": 3}, "unknown"),
    ],
)
def test_encode_wants_exactly_the_application_signals(signals: dict[str, float],
                                                      match: str) -> None:
    with pytest.raises(FrameEncodeError, match=match):
        CODEC.encode(SPOOL_CMD, signals, counter=0)


@pytest.mark.parametrize("counter", [-1, 15, 1.0])
def test_encode_counter_range(counter: object) -> None:
    with pytest.raises(FrameEncodeError, match="Counter"):
        CODEC.encode(SPOOL_CMD, {"SpoolCommand": 0.0, "Mode": 1, "EchoStep": 0},
                     counter=counter)  # type: ignore[arg-type]


def test_unknown_message_name() -> None:
    with pytest.raises(FrameEncodeError, match="SEAT_NOPE"):
        CODEC.encode("SEAT_NOPE", {}, counter=0)


@pytest.mark.parametrize("mode", [4, -1])
def test_command_mode_range(mode: int) -> None:
    with pytest.raises(FrameEncodeError, match="Mode"):
        CODEC.encode_command(0.0, mode, echo_step=0, counter=0)


# --- sensors ----------------------------------------------------------------------------------
MEAS = Measurements(sprung_accel_mps2=-3.217, roll_rad=0.0123, spool_position_m=-0.004321,
                    pressure_drop_pa=2.5e6, stroke_m=0.0421)


def test_sensors_round_trip() -> None:
    a, b = CODEC.encode_sensors(MEAS, step=65537, counter=2)
    reading = frames.decode_sensors(_decoded(*a), _decoded(*b))
    assert reading is not None and reading.step == 1  # wraps at 65536
    got, want = reading.measurements, MEAS
    assert got.sprung_accel_mps2 == pytest.approx(want.sprung_accel_mps2, abs=0.005)
    assert got.roll_rad == pytest.approx(want.roll_rad, abs=1e-5)
    assert got.spool_position_m == pytest.approx(want.spool_position_m, abs=5e-7)
    assert got.pressure_drop_pa == pytest.approx(want.pressure_drop_pa, abs=500)
    assert got.stroke_m == pytest.approx(want.stroke_m, abs=2.5e-6)


def test_sensors_saturate_like_a_sensor() -> None:
    wild = Measurements(sprung_accel_mps2=999.0, roll_rad=-2.0, spool_position_m=0.5,
                        pressure_drop_pa=-1e9, stroke_m=0.2)
    a, b = CODEC.encode_sensors(wild, step=3, counter=0)
    reading = frames.decode_sensors(_decoded(*a), _decoded(*b))
    assert reading is not None
    m = reading.measurements
    assert (m.sprung_accel_mps2, m.roll_rad, m.spool_position_m, m.pressure_drop_pa,
            m.stroke_m) == pytest.approx((320.0, -0.6, 0.012, -30e6, 0.15))


def test_sensors_nan_is_an_error_not_a_saturation() -> None:
    bad = Measurements(math.nan, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(FrameEncodeError, match="SprungAccel"):
        CODEC.encode_sensors(bad, step=0, counter=0)


def test_sensors_of_different_steps_do_not_pair() -> None:
    a, _ = CODEC.encode_sensors(MEAS, step=10, counter=0)
    _, b = CODEC.encode_sensors(MEAS, step=11, counter=1)
    assert frames.decode_sensors(_decoded(*a), _decoded(*b)) is None
    with pytest.raises(TypeError):
        frames.decode_sensors(_decoded(*b), _decoded(*a))  # arguments swapped: a caller bug


# --- command, status, sync --------------------------------------------------------------------
def test_command_round_trip() -> None:
    frame = frames.decode_command(_decoded(*CODEC.encode_command(-0.0071, Mode.SAFE, 70000, 3)))
    assert frame.command.spool_command_m == pytest.approx(-0.0071, abs=5e-7)
    assert (frame.mode, frame.echo_step, frame.counter) == (Mode.SAFE, 70000 - 65536, 3)


@pytest.mark.parametrize("phi", [1e-6, 1e-5, 3.3e-4, 0.1, 1.0, 150.0])
@pytest.mark.parametrize("s", [0.0, 1e-5, -1e-5, 0.0123, -0.5, 3.0])
def test_status_log_coding(phi: float, s: float) -> None:
    data = CODEC.encode_status(Mode.ACTIVE, FaultCode.OVERRUN, phi, s, 12, counter=5)
    st_ = frames.decode_status(_decoded(*data))
    assert st_.boundary_layer == pytest.approx(phi, rel=0.0024)  # half of 10^0.002 - 1
    if s == 0.0:
        assert st_.sliding_surface == 0.0
    else:
        assert st_.sliding_surface == pytest.approx(s, rel=0.0047)
        assert math.copysign(1.0, st_.sliding_surface) == math.copysign(1.0, s)
    assert (st_.mode, st_.fault_code, st_.overrun_count) == (Mode.ACTIVE, FaultCode.OVERRUN, 12)


def test_status_saturates_and_tiny_s_is_zero_but_small_s_is_not() -> None:
    data = CODEC.encode_status(Mode.INIT, FaultCode.NONE, 1e-9, 5e-7, 10**6, counter=0)
    st_ = frames.decode_status(_decoded(*data))
    assert st_.overrun_count == 0xFFFF
    assert st_.boundary_layer == pytest.approx(1e-6)
    assert st_.sliding_surface == 0.0
    data = CODEC.encode_status(Mode.INIT, FaultCode.NONE, 1e3, -1.0004e-6, 0, counter=0)
    st_ = frames.decode_status(_decoded(*data))
    assert st_.boundary_layer == pytest.approx(10**2.19)
    assert st_.sliding_surface < 0.0  # just above the floor: not rounded to zero


def test_status_not_finite_raises() -> None:
    with pytest.raises(FrameEncodeError, match="BoundaryLayer"):
        CODEC.encode_status(Mode.ACTIVE, FaultCode.NONE, math.nan, 0.0, 0, counter=0)


def test_sync_round_trip() -> None:
    data = CODEC.encode_sync(run_id=4321, is_lockstep=True, is_running=False, scenario_code=17,
                             step_period_s=0.001, counter=14)
    sync = frames.decode_sync(_decoded(*data))
    assert (sync.run_id, sync.is_lockstep, sync.is_running, sync.scenario_code,
            sync.counter) == (4321, True, False, 17, 14)
    assert sync.step_period_s == pytest.approx(0.001)


def test_typed_decoders_refuse_other_messages() -> None:
    frame = _decoded(*CODEC.encode_command(0.0, Mode.INIT, 0, 0))
    for decode in (frames.decode_status, frames.decode_sync):
        with pytest.raises(TypeError):
            decode(frame)
    sync = _decoded(*CODEC.encode_sync(1, False, True, 0, 0.001, 0))
    with pytest.raises(TypeError):
        frames.decode_command(sync)


# --- database handling ------------------------------------------------------------------------
def test_load_database_bad_path_is_config_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="nope.dbc"):
        load_database(str(tmp_path / "nope.dbc"))
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ this is not a dbc\n")
    with pytest.raises(ConfigError, match="bad.dbc"):
        load_database(str(bad))


def test_codec_refuses_a_message_without_e2e_header(tmp_path) -> None:  # type: ignore[no-untyped-def]
    dbc = tmp_path / "plain.dbc"
    dbc.write_text('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n'
                   'BO_ 1 PLAIN: 8 A\n SG_ X : 0|16@1+ (1,0) [0|65535] "" A\n\n')
    with pytest.raises(ConfigError, match="PLAIN"):
        FrameCodec(load_database(str(dbc)))


def test_names_and_ids() -> None:
    assert CODEC.name_of(0x300) == CTRL_STATUS and CODEC.name_of(0x123) is None
    assert CODEC.frame_id(HIL_SYNC) == 0x310
    assert {SENSORS_A, SENSORS_B, HIL_SYNC} == frames.ECU_RX_NAMES
    assert {SPOOL_CMD, CTRL_STATUS} == frames.PLANT_RX_NAMES


# --- the fast bit packing equals cantools' own ---------------------------------------------
from hypothesis import given as _given  # noqa: E402
from hypothesis import settings as _settings  # noqa: E402
from hypothesis import strategies as _st  # noqa: E402

_DB = frames.load_database()


@_settings(max_examples=300, deadline=None)
@_given(index=_st.integers(0, len(_DB.messages) - 1), payload=_st.binary(min_size=8, max_size=8))
def test_fast_decode_equals_cantools(index: int, payload: bytes) -> None:
    message = _DB.messages[index]
    layout = frames._Layout(message)
    assert layout.decode(payload) == pytest.approx(
        message.decode(payload, decode_choices=False, scaling=True))


@_settings(max_examples=300, deadline=None)
@_given(index=_st.integers(0, len(_DB.messages) - 1), data=_st.data())
def test_fast_encode_equals_cantools(index: int, data) -> None:
    message = _DB.messages[index]
    values = {}
    for sig in message.signals:
        lo, hi = sig.minimum, sig.maximum
        values[sig.name] = data.draw(_st.floats(lo, hi) if sig.scale != 1 else
                                     _st.integers(int(lo), int(hi)))
    assert frames._Layout(message).encode(values) == message.encode(
        values, scaling=True, padding=False, strict=True)
