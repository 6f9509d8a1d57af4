"""DBC-driven frame encoding and decoding with E2E protection (pure: imports cantools, never `can`).

The contract is `dbc/seat.dbc` (shipped as `firmware_py/data/seat.dbc`); docs/CAN.md has the
frame table. Every message carries the E2E profile 1 header of `firmware_py.link.e2e`: CRC in
byte 0, alive counter in the low nibble of byte 1, data id = frame identifier.

* `FrameCodec.encode` fills Counter and CRC and encodes with cantools `strict=True`: a missing,
  unknown or out-of-range signal raises `FrameEncodeError` naming message, signal, limit and value.
* `FrameCodec.decode` never raises on bus input: whatever arrives becomes a `DecodedFrame` or a
  `RejectedFrame` whose `reason` says why it was refused (to be counted, not applied).
* Typed helpers for the two processes: sensors (plant -> ECU), spool command (ECU -> plant),
  controller status (ECU) and HIL sync (plant).

Saturation policy. Sensor frames are clamped to the DBC range before encoding, because a real
sensor saturates: the plant emulator sends the rail value, never an error. The command frame
is not clamped: a command outside +-0.012 m is a controller bug and raises. Status frames are
diagnostics and clamp (phi and |s| to their logarithmic range, OverrunCount saturates).
"""

from __future__ import annotations

import enum
import importlib.resources
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cantools
import cantools.database

from firmware_py.core.errors import ConfigError, FrameEncodeError
from firmware_py.core.signals import STEP_MODULUS, Command, Measurements, SensorReading

from .e2e import COUNTER_MAX, E2E_SIGNALS, E2EStatus, e2e_p1_crc

# Message names: the contract the processes code against.
SPOOL_CMD = "SEAT_SPOOL_CMD"
SENSORS_A = "SEAT_SENSORS_A"
SENSORS_B = "SEAT_SENSORS_B"
CTRL_STATUS = "SEAT_CTRL_STATUS"
HIL_SYNC = "SEAT_HIL_SYNC"

#: What the ECU listens to, and what the plant listens to.
ECU_RX_NAMES = frozenset({SENSORS_A, SENSORS_B, HIL_SYNC})
PLANT_RX_NAMES = frozenset({SPOOL_CMD, CTRL_STATUS})

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "Counter"

#: Modulus of SEAT_SENSORS_B.PlantStepLow (pairs B with the A of the same step).
STEP_LOW_MODULUS = 1 << 4

#: Logarithmic status fields: log10 of the value, floor = 1e-6 (see the DBC comments).
LOG10_FLOOR = -6.0
_STATUS_S_LOG_LSB = 0.004
OVERRUN_COUNT_MAX = 0xFFFF




class RejectReason(enum.Enum):
    """Why a received frame was refused."""

    UNKNOWN_ID = "unknown_id"  # not in the DBC (or not a message this node decodes)
    WRONG_LENGTH = "wrong_length"  # DLC differs from the DBC length
    WRONG_CRC = "wrong_crc"  # E2E CRC mismatch
    BAD_COUNTER = "bad_counter"  # counter 15: never sent by a profile 1 sender
    UNDECODABLE = "undecodable"  # cantools could not decode the payload
    OUT_OF_RANGE = "out_of_range"  # a signal outside its DBC range (CRC was good)
    NOT_A_DATA_FRAME = "not_a_data_frame"  # remote, error, extended-id or FD frame (canlink)


@dataclass(frozen=True, slots=True)
class DecodedFrame:
    """A frame that passed length, CRC, counter and range checks.

    `signals` holds the physical values of the application signals (CRC and Counter are left
    out: `counter` has the latter). `e2e` is filled by the receiver's sequence check
    (`canlink.CanLink`); `FrameCodec.decode` itself is stateless and leaves it None.
    """

    name: str
    frame_id: int
    signals: dict[str, float]
    counter: int
    e2e: E2EStatus | None = None


@dataclass(frozen=True, slots=True)
class RejectedFrame:
    """A frame refused by `FrameCodec.decode`. `name`/`counter` are set when they are known."""

    frame_id: int
    reason: RejectReason
    detail: str
    name: str | None = None
    counter: int | None = None


@dataclass(frozen=True, slots=True)
class SignalRange:
    """A signal's DBC limits, scale and unit."""

    minimum: float
    maximum: float
    scale: float
    unit: str

    def clamp(self, value: float) -> float:
        return min(max(value, self.minimum), self.maximum)

    def contains(self, value: float) -> bool:
        """Within the range, with half an LSB of tolerance for the float round trip."""
        tol = 0.5 * abs(self.scale)
        return self.minimum - tol <= value <= self.maximum + tol


def load_database(path: str | None = None) -> cantools.database.can.Database:
    """Load the seat DBC with cantools `strict=True` (default: the packaged data/seat.dbc).

    Raises:
        ConfigError: the file is missing or is not a valid DBC (the message names the file).
    """
    try:
        if path is None:
            resource = importlib.resources.files("firmware_py").joinpath("data/seat.dbc")
            text = resource.read_text(encoding="utf-8")
            db = cantools.database.load_string(text, database_format="dbc", strict=True)
            source = str(resource)
        else:
            db = cantools.database.load_file(path, database_format="dbc", strict=True)
            source = path
    except (OSError, cantools.database.Error, ValueError) as err:
        where = path if path is not None else "firmware_py/data/seat.dbc"
        raise ConfigError(f"CAN database {where}: could not be loaded: {err}") from err
    if not isinstance(db, cantools.database.can.Database):
        raise ConfigError(f"CAN database {source}: not a CAN database")
    return db


def _require_e2e_layout(message: Any) -> None:
    sig = {s.name: s for s in message.signals}
    crc, counter = sig.get(CRC_SIGNAL), sig.get(COUNTER_SIGNAL)
    ok = (
        crc is not None and crc.start == 0 and crc.length == 8 and crc.byte_order == "little_endian"
        and counter is not None and counter.start == 8 and counter.length == 4
        and counter.byte_order == "little_endian" and message.length >= 2
    )
    if not ok:
        raise ConfigError(
            f"{message.name}: must carry the E2E header (CRC 0|8, Counter 8|4, Intel)")


class _Layout:
    """A message's signals as shifts and masks on the payload read as one little-endian int.

    cantools' own `message.encode/decode` cost 50-100 us per frame in CPython, most of a 1 kHz
    cycle's budget (docs/TIMING.md). For messages whose signals are all Intel byte order,
    integer and not multiplexed (every message of dbc/seat.dbc), the bit packing is this small
    loop, and the scaling is cantools' own `signal.conversion` (so rounding and types are
    cantools'). tests/test_frames.py checks it against cantools on random payloads and values.
    """

    __slots__ = ("fields", "length")

    def __init__(self, message: Any) -> None:
        self.length = int(message.length)
        self.fields = tuple(
            (s.name, int(s.start), int(s.length), bool(s.is_signed), s.conversion)
            for s in message.signals)

    @staticmethod
    def supports(message: Any) -> bool:
        return all(s.byte_order == "little_endian" and not s.is_float
                   and s.multiplexer_ids is None and not s.is_multiplexer
                   for s in message.signals) and not message.is_multiplexed()

    def decode(self, data: bytes) -> dict[str, Any]:
        word = int.from_bytes(data, "little")
        out: dict[str, Any] = {}
        for name, start, length, is_signed, conv in self.fields:
            raw = (word >> start) & ((1 << length) - 1)
            if is_signed and raw >> (length - 1):
                raw -= 1 << length
            out[name] = conv.raw_to_scaled(raw, False)
        return out

    def encode(self, signals: Mapping[str, Any]) -> bytes:
        """Raises ValueError for a raw value that does not fit its field (cantools' strict)."""
        word = 0
        for name, start, length, is_signed, conv in self.fields:
            raw = conv.numeric_scaled_to_raw(signals[name])
            lo, hi = (-(1 << (length - 1)), (1 << (length - 1)) - 1) if is_signed else (
                0, (1 << length) - 1)
            if not lo <= raw <= hi:
                raise ValueError(f"{name}: raw value {raw} does not fit {length} bits")
            word |= (raw & ((1 << length) - 1)) << start
        return word.to_bytes(self.length, "little")


class FrameCodec:
    """Encode and decode the messages of a cantools database, with the E2E header.

    Args:
        db: a database from `load_database()`; every message must carry the E2E header and
            the extended-id flag must be clear (classic 11-bit identifiers).

    Raises:
        ConfigError: a message lacks the E2E header, or its E2EDataId attribute differs from
            its frame identifier (the documented data id).
    """

    def __init__(self, db: cantools.database.can.Database) -> None:
        self.db = db
        self._by_name: dict[str, Any] = {}
        self._by_id: dict[int, Any] = {}
        self._ranges: dict[str, dict[str, SignalRange]] = {}
        self._app_signals: dict[str, frozenset[str]] = {}
        self._layouts: dict[str, _Layout] = {}
        for message in db.messages:
            _require_e2e_layout(message)
            if message.is_extended_frame:
                raise ConfigError(f"{message.name}: must use an 11-bit identifier")
            attrs = message.dbc.attributes if message.dbc is not None else {}
            if "E2EDataId" in attrs and attrs["E2EDataId"].value != message.frame_id:
                raise ConfigError(f"{message.name}: E2EDataId must equal the frame id "
                                  f"0x{message.frame_id:03X}, got {attrs['E2EDataId'].value}")
            self._by_name[message.name] = message
            self._by_id[message.frame_id] = message
            self._ranges[message.name] = {
                s.name: SignalRange(
                    minimum=float(s.minimum if s.minimum is not None else -math.inf),
                    maximum=float(s.maximum if s.maximum is not None else math.inf),
                    scale=float(s.scale), unit=s.unit or "")
                for s in message.signals
            }
            self._app_signals[message.name] = frozenset(
                s.name for s in message.signals if s.name not in E2E_SIGNALS)
            if _Layout.supports(message):
                self._layouts[message.name] = _Layout(message)

    # --- lookup -------------------------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        """Frame identifier of message `name`.

        Raises:
            FrameEncodeError: no such message in the database.
        """
        return int(self._message(name).frame_id)

    def name_of(self, frame_id: int) -> str | None:
        """Message name for `frame_id`, or None when the database has no such frame."""
        message = self._by_id.get(frame_id)
        return None if message is None else str(message.name)

    def signal_range(self, name: str, signal: str) -> SignalRange:
        """The DBC limits of `signal` in message `name`."""
        return self._ranges[self._message(name).name][signal]

    def signal_names(self, name: str) -> frozenset[str]:
        """The application signals of message `name` (without CRC and Counter)."""
        return self._app_signals[self._message(name).name]

    def _message(self, name: str) -> Any:
        try:
            return self._by_name[name]
        except KeyError:
            raise FrameEncodeError(f"{name}: no such message in the CAN database") from None

    # --- encode -------------------------------------------------------------------------------
    def clamp(self, name: str, signals: Mapping[str, float]) -> dict[str, float]:
        """`signals` with every value clamped to its DBC range (unknown names are kept as they
        are, for `encode` to refuse).

        Raises:
            FrameEncodeError: a value is not a finite number (a NaN is a bug, not a saturation).
        """
        ranges = self._ranges[self._message(name).name]
        out: dict[str, float] = {}
        for sig, value in signals.items():
            rng = ranges.get(sig)
            if rng is not None:
                _require_finite_signal(name, sig, value)
                value = rng.clamp(value)
            out[sig] = value
        return out

    def encode(self, message_name: str, signals: Mapping[str, float],
               counter: int) -> tuple[int, bytes]:
        """Encode one frame: `signals` (physical values) plus alive counter and E2E CRC.

        Returns:
            (frame identifier, payload of the DBC length).

        Raises:
            FrameEncodeError: unknown message; a signal missing, unknown, not finite or outside
                its DBC range (the message names signal, limit and value); `counter` not in 0..14.
        """
        message = self._message(message_name)
        if not (isinstance(counter, int) and 0 <= counter <= COUNTER_MAX):
            raise FrameEncodeError(f"{message_name}.Counter: must be in 0..14, got {counter!r}")
        expected = self._app_signals[message_name]
        given = set(signals)
        if given != expected:
            missing, unknown = sorted(expected - given), sorted(given - expected)
            raise FrameEncodeError(
                f"{message_name}: signals must be exactly {sorted(expected)}"
                + (f"; missing {missing}" if missing else "")
                + (f"; unknown {unknown}" if unknown else ""))
        ranges = self._ranges[message_name]
        for sig, value in signals.items():
            _require_finite_signal(message_name, sig, value)
            rng = ranges[sig]
            if not rng.minimum <= value <= rng.maximum:
                unit = f" {rng.unit}" if rng.unit else ""
                raise FrameEncodeError(
                    f"{message_name}.{sig}: must be within [{rng.minimum:g}, {rng.maximum:g}]"
                    f"{unit}, got {value!r}")
        payload = {**signals, CRC_SIGNAL: 0, COUNTER_SIGNAL: counter}
        layout = self._layouts.get(message_name)
        try:
            if layout is not None:
                data = layout.encode(payload)
            else:
                data = message.encode(payload, scaling=True, padding=False, strict=True)
        except (cantools.database.EncodeError, KeyError, ValueError, TypeError) as err:
            raise FrameEncodeError(f"{message_name}: {err}") from err
        body = bytes(data[1:])
        crc = e2e_p1_crc(message.frame_id, body)
        return int(message.frame_id), bytes((crc,)) + body

    def encode_clamped(self, message_name: str, signals: Mapping[str, float],
                       counter: int) -> tuple[int, bytes]:
        """`encode` after clamping each signal to its DBC range (saturating senders)."""
        return self.encode(message_name, self.clamp(message_name, signals), counter)

    # --- decode -------------------------------------------------------------------------------
    def decode(self, frame_id: int, data: bytes) -> DecodedFrame | RejectedFrame:
        """Check and decode one received frame. Never raises: bad input is a `RejectedFrame`.

        Checks, in order: known identifier, length = DBC length, E2E CRC, counter <= 14,
        cantools decode, every signal within its DBC range (half an LSB of tolerance).
        """
        try:
            return self._decode(frame_id, data)
        except Exception as err:  # noqa: BLE001 - bus input must never raise
            return RejectedFrame(frame_id=frame_id if isinstance(frame_id, int) else -1,
                                 reason=RejectReason.UNDECODABLE,
                                 detail=f"{type(err).__name__}: {err}")

    def _decode(self, frame_id: int, data: bytes) -> DecodedFrame | RejectedFrame:
        message = self._by_id.get(frame_id)
        if message is None:
            return RejectedFrame(frame_id, RejectReason.UNKNOWN_ID,
                                 f"no message 0x{frame_id:X} in the CAN database")
        name = message.name
        data = bytes(data)
        if len(data) != message.length:
            return RejectedFrame(frame_id, RejectReason.WRONG_LENGTH,
                                 f"{name}: {len(data)} bytes, expected {message.length}", name)
        counter = data[1] & 0x0F
        if data[0] != e2e_p1_crc(frame_id, data[1:]):
            return RejectedFrame(frame_id, RejectReason.WRONG_CRC,
                                 f"{name}: CRC 0x{data[0]:02X} does not match", name, counter)
        if counter > COUNTER_MAX:
            return RejectedFrame(frame_id, RejectReason.BAD_COUNTER,
                                 f"{name}: counter {counter} is reserved", name, counter)
        layout = self._layouts.get(name)
        try:
            if layout is not None:
                decoded = layout.decode(data)
            else:
                decoded = message.decode(data, decode_choices=False, scaling=True)
        except Exception as err:  # noqa: BLE001 - cantools raises several types
            return RejectedFrame(frame_id, RejectReason.UNDECODABLE, f"{name}: {err}", name,
                                 counter)
        ranges = self._ranges[name]
        signals: dict[str, float] = {}
        for sig, value in decoded.items():
            if sig in E2E_SIGNALS:
                continue
            if not ranges[sig].contains(value):
                rng = ranges[sig]
                return RejectedFrame(
                    frame_id, RejectReason.OUT_OF_RANGE,
                    f"{name}.{sig}: {value!r} outside [{rng.minimum:g}, {rng.maximum:g}]",
                    name, counter)
            signals[sig] = value
        return DecodedFrame(name=name, frame_id=frame_id, signals=signals, counter=counter)

    # --- typed helpers ------------------------------------------------------------------------
    def encode_sensors(self, meas: Measurements, step: int,
                       counter: int) -> list[tuple[int, bytes]]:
        """SEAT_SENSORS_A and SEAT_SENSORS_B for plant step `step`, values clamped to range.

        Both frames carry the same `counter` (the plant sends both every step).

        Raises:
            FrameEncodeError: a measurement is not finite, `step` < 0 or `counter` not in 0..14.
        """
        sig_a, sig_b = sensor_signals(meas, step)
        return [self.encode_clamped(SENSORS_A, sig_a, counter),
                self.encode_clamped(SENSORS_B, sig_b, counter)]

    def encode_command(self, spool_command_m: float, mode: int, echo_step: int,
                       counter: int) -> tuple[int, bytes]:
        """SEAT_SPOOL_CMD. Not clamped: out of range raises (the controller must never send it).

        Raises:
            FrameEncodeError: spool command outside +-0.012 m or not finite, bad mode, counter.
        """
        return self.encode(SPOOL_CMD, command_signals(spool_command_m, mode, echo_step), counter)

    def encode_status(self, mode: int, fault_code: int, boundary_layer: float,
                      sliding_surface: float, overrun_count: int,
                      counter: int) -> tuple[int, bytes]:
        """SEAT_CTRL_STATUS (phi and s in m/s, log-coded; see `status_signals`)."""
        return self.encode(CTRL_STATUS, status_signals(mode, fault_code, boundary_layer,
                                                       sliding_surface, overrun_count), counter)

    def encode_sync(self, run_id: int, is_lockstep: bool, is_running: bool, scenario_code: int,
                    step_period_s: float, counter: int) -> tuple[int, bytes]:
        """SEAT_HIL_SYNC."""
        return self.encode(HIL_SYNC, sync_signals(run_id, is_lockstep, is_running, scenario_code,
                                                  step_period_s), counter)


def _require_finite_signal(message: str, sig: str, value: object) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value)):
        raise FrameEncodeError(f"{message}.{sig}: must be a finite number, got {value!r}")


def _require_int(message: str, sig: str, value: object, lo: int, hi: int) -> int:
    if not (isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi):
        raise FrameEncodeError(f"{message}.{sig}: must be an integer in {lo}..{hi}, "
                               f"got {value!r}")
    return value


def _require_step(message: str, sig: str, step: object) -> int:
    if not (isinstance(step, int) and not isinstance(step, bool) and step >= 0):
        raise FrameEncodeError(f"{message}.{sig}: must be an integer >= 0, got {step!r}")
    return step


# --- signal dictionaries (physical values, ready for FrameCodec.encode / CanLink) -----------------
def sensor_signals(meas: Measurements, step: int) -> tuple[dict[str, float], dict[str, float]]:
    """Signal dicts of SEAT_SENSORS_A and SEAT_SENSORS_B (not clamped) for plant step `step`.

    PlantStep = step mod 65536, PlantStepLow = step mod 16.
    """
    step = _require_step(SENSORS_A, "PlantStep", step)
    a = {"SprungAccel": meas.sprung_accel_mps2, "RollAngle": meas.roll_rad,
         "PlantStep": step % STEP_MODULUS}
    b = {"PlantStepLow": step % STEP_LOW_MODULUS, "SpoolPosition": meas.spool_position_m,
         "PressureDrop": meas.pressure_drop_pa, "Stroke": meas.stroke_m}
    return a, b


def command_signals(spool_command_m: float, mode: int, echo_step: int) -> dict[str, float]:
    """Signal dict of SEAT_SPOOL_CMD; EchoStep = echo_step mod 65536."""
    _require_int(SPOOL_CMD, "Mode", mode, 0, 3)
    echo_step = _require_step(SPOOL_CMD, "EchoStep", echo_step)
    return {"Mode": int(mode), "SpoolCommand": spool_command_m,
            "EchoStep": echo_step % STEP_MODULUS}


def _log10_field(value: float, lsb: float, maximum: float) -> float:
    """log10(value) clamped to [LOG10_FLOOR + lsb, maximum]; value < 1e-6 -> LOG10_FLOOR (zero)."""
    if value < 10.0 ** LOG10_FLOOR:
        return LOG10_FLOOR
    return min(max(math.log10(value), LOG10_FLOOR + lsb), maximum)


def status_signals(mode: int, fault_code: int, boundary_layer: float, sliding_surface: float,
                   overrun_count: int) -> dict[str, float]:
    """Signal dict of SEAT_CTRL_STATUS.

    Args:
        mode: `Mode` (0..3).
        fault_code: `FaultCode` or any 0..255.
        boundary_layer: phi [m/s] (the paper's "m"), > 0; sent as log10, clamped to 1e-6..155.
        sliding_surface: s [m/s]; sent as sign + log10|s| (|s| < 1e-6 is sent as 0; |s| above
            154 saturates).
        overrun_count: overruns since start, >= 0; saturates at 65535.

    Raises:
        FrameEncodeError: a value is not finite, or an integer field is out of its range.
    """
    _require_int(CTRL_STATUS, "Mode", mode, 0, 3)
    _require_int(CTRL_STATUS, "FaultCode", fault_code, 0, 255)
    _require_finite_signal(CTRL_STATUS, "BoundaryLayer", boundary_layer)
    _require_finite_signal(CTRL_STATUS, "SlidingSurface", sliding_surface)
    if not (isinstance(overrun_count, int) and overrun_count >= 0):
        raise FrameEncodeError(f"{CTRL_STATUS}.OverrunCount: must be an integer >= 0, "
                               f"got {overrun_count!r}")
    return status_values(mode, fault_code, boundary_layer, sliding_surface, overrun_count)


def status_values(mode: int, fault_code: int, boundary_layer: float, sliding_surface: float,
                  overrun_count: int) -> dict[str, Any]:
    """SEAT_CTRL_STATUS's signals without the checks (the loop's status every 10 ms): phi
    [m/s] as log10 (1e-6..155), s as sign + log10|s| (|s| < 1e-6 is sent as 0, above 154
    saturates), the overrun count saturating at 65535. A non-finite phi or s is sent as 0 (the
    status is a diagnostic: it never stops the loop)."""
    phi = boundary_layer if boundary_layer == boundary_layer else 0.0
    s = sliding_surface if sliding_surface == sliding_surface else 0.0
    return {"Mode": int(mode), "FaultCode": int(fault_code),
            "OverrunCount": min(int(overrun_count), OVERRUN_COUNT_MAX),
            "BoundaryLayerLog10": _log10_field(abs(phi), 0.0, 2.19),
            "SlidingSurfaceLog10": _log10_field(abs(s), _STATUS_S_LOG_LSB, 2.188),
            "SlidingSurfaceNegative": 1 if s < 0.0 else 0}


def sync_signals(run_id: int, is_lockstep: bool, is_running: bool, scenario_code: int,
                 step_period_s: float) -> dict[str, float]:
    """Signal dict of SEAT_HIL_SYNC (run_id 0..65535, scenario_code 0..255, period <= 65.5 ms)."""
    _require_int(HIL_SYNC, "RunId", run_id, 0, 0xFFFF)
    _require_int(HIL_SYNC, "ScenarioCode", scenario_code, 0, 0xFF)
    return {"Lockstep": 1 if is_lockstep else 0, "Running": 1 if is_running else 0,
            "ScenarioCode": scenario_code, "RunId": run_id, "StepPeriod": step_period_s}


# --- typed decoding --------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class CommandFrame:
    command: Command
    mode: int  # a `Mode` value
    echo_step: int
    counter: int


@dataclass(frozen=True, slots=True)
class StatusFrame:
    mode: int
    fault_code: int
    boundary_layer: float  # phi [m/s]
    sliding_surface: float  # s [m/s]; 0.0 when |s| < 1e-6
    overrun_count: int  # 65535 = saturated
    counter: int


@dataclass(frozen=True, slots=True)
class SyncFrame:
    run_id: int
    is_lockstep: bool
    is_running: bool
    scenario_code: int
    step_period_s: float
    counter: int


def _expect(frame: DecodedFrame, name: str) -> None:
    if frame.name != name:
        raise TypeError(f"frame: must be a decoded {name}, got {frame.name}")


def decode_sensors(frame_a: DecodedFrame, frame_b: DecodedFrame) -> SensorReading | None:
    """Pair an A and a B frame into one `SensorReading`; None when they are not of the same
    step (B.PlantStepLow != A.PlantStep mod 16).

    Raises:
        TypeError: the frames are not SEAT_SENSORS_A and SEAT_SENSORS_B (a caller bug).
    """
    _expect(frame_a, SENSORS_A)
    _expect(frame_b, SENSORS_B)
    a, b = frame_a.signals, frame_b.signals
    step = int(a["PlantStep"])
    if step % STEP_LOW_MODULUS != int(b["PlantStepLow"]):
        return None
    meas = Measurements(
        sprung_accel_mps2=float(a["SprungAccel"]), roll_rad=float(a["RollAngle"]),
        spool_position_m=float(b["SpoolPosition"]), pressure_drop_pa=float(b["PressureDrop"]),
        stroke_m=float(b["Stroke"]))
    return SensorReading(measurements=meas, step=step)


def decode_command(frame: DecodedFrame) -> CommandFrame:
    """Typed view of a decoded SEAT_SPOOL_CMD.

    Raises:
        TypeError: `frame` is another message (a caller bug).
    """
    _expect(frame, SPOOL_CMD)
    s = frame.signals
    return CommandFrame(command=Command(spool_command_m=float(s["SpoolCommand"])),
                        mode=int(s["Mode"]), echo_step=int(s["EchoStep"]), counter=frame.counter)


def decode_status(frame: DecodedFrame) -> StatusFrame:
    """Typed view of a decoded SEAT_CTRL_STATUS (phi and s back in m/s).

    Raises:
        TypeError: `frame` is another message (a caller bug).
    """
    _expect(frame, CTRL_STATUS)
    s = frame.signals
    s_log = float(s["SlidingSurfaceLog10"])
    magnitude = 0.0 if s_log < LOG10_FLOOR + 0.5 * _STATUS_S_LOG_LSB else 10.0 ** s_log
    sliding = -magnitude if int(s["SlidingSurfaceNegative"]) else magnitude
    return StatusFrame(mode=int(s["Mode"]), fault_code=int(s["FaultCode"]),
                       boundary_layer=10.0 ** float(s["BoundaryLayerLog10"]),
                       sliding_surface=sliding, overrun_count=int(s["OverrunCount"]),
                       counter=frame.counter)


def decode_sync(frame: DecodedFrame) -> SyncFrame:
    """Typed view of a decoded SEAT_HIL_SYNC.

    Raises:
        TypeError: `frame` is another message (a caller bug).
    """
    _expect(frame, HIL_SYNC)
    s = frame.signals
    return SyncFrame(run_id=int(s["RunId"]), is_lockstep=bool(s["Lockstep"]),
                     is_running=bool(s["Running"]), scenario_code=int(s["ScenarioCode"]),
                     step_period_s=float(s["StepPeriod"]), counter=frame.counter)
