"""The CAN link: THE ONLY MODULE OF THE PROJECT THAT IMPORTS `can` (python-can).

`open_bus(spec)` opens a python-can bus from a short spec; `CanLink` wraps it with the frame
codec of `firmware_py.link.codec`, E2E receivers per received message, id filtering and counters.
Everything above this module sees checked, decoded frames.

Specs:
    ``socketcan:vcan0``                  SocketCAN (Linux, needs AF_CAN in the kernel)
    ``udp_multicast:239.74.163.2``       python-can's UDP multicast bus (default port 43113);
    ``udp_multicast:239.74.163.2:43114`` ... on another port (IPv6: ``udp_multicast:[ff15::1]:p``)
    ``udp_multicast``                    ... on python-can's IPv4 default group 239.74.163.2
    ``virtual:<name>``                   python-can's in-process virtual bus
    ``<interface>:<channel>``            any other python-can interface (``pcan:PCAN_USBBUS1``)
    ``auto`` or ``""``                   python-can's own configuration: can.rc, then the
                                         CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG
                                         environment variables, then ~/can.conf, /etc/can.conf,
                                         ~/.can, ~/.canrc (see `can.util.load_config`)

An explicit spec opens exactly that bus (`ignore_config=True`): a stray ~/can.conf cannot
change it. Classic CAN only (FD off).

Clock: every timestamp `CanLink` returns is in `time.monotonic()` seconds. python-can's
socketcan, udp_multicast and virtual buses stamp frames on reception with the wall clock
(epoch seconds); the link maps them onto the monotonic clock with the wall-to-monotonic offset
sampled at each `drain`/`recv` call (a wall-clock step moves at most the frames of that call).
A frame without a bus timestamp gets `time.monotonic()` when it is read.
"""

from __future__ import annotations

import dataclasses
import errno
import ipaddress
import os
import socket
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import can

from firmware_py.core.errors import CanLinkError, ConfigError
from firmware_py.core.signals import Measurements

from .codec import (
    CTRL_STATUS,
    HIL_SYNC,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    DecodedFrame,
    FrameCodec,
    RejectedFrame,
    RejectReason,
    command_signals,
    sensor_signals,
    status_signals,
    sync_signals,
)
from .e2e import E2EReceiver, E2EStatus

#: python-can's IPv4 default group for udp_multicast (its default is an IPv6 group, which the
#: loopback route of a private network namespace does not cover).
UDP_MULTICAST_DEFAULT_GROUP = "239.74.163.2"
UDP_MULTICAST_DEFAULT_PORT = 43113

_NETNS_HINT = ("inside a private network namespace run `ip link set lo up; ip link set lo "
               "multicast on; ip route add 224.0.0.0/4 dev lo` first")
_NO_SOCKETCAN_HINT = ("this kernel has no SocketCAN; run under scripts/vcan-vm or use "
                      "udp_multicast in a network namespace (unshare -n)")


def _parse_udp_channel(channel: str) -> tuple[str, int | None]:
    """'239.1.2.3' / '239.1.2.3:43114' / '[ff15::1]:43114' / 'ff15::1' -> (group, port)."""
    if channel.startswith("["):
        host, sep, rest = channel[1:].partition("]")
        if not sep or (rest and not rest.startswith(":")):
            raise CanLinkError(f"udp_multicast:{channel}: expected [ipv6-group]:port")
        return host, int(rest[1:]) if rest else None
    if channel.count(":") == 1:
        host, port = channel.split(":")
        return host, int(port)
    return channel, None


def _bus_kwargs(spec: str, receive_own_messages: bool,
                kwargs: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """Split a spec into python-can `Bus` arguments; returns (description, kwargs)."""
    spec = spec.strip()
    if spec in ("", "auto"):
        out = dict(kwargs)
        if receive_own_messages:
            out["receive_own_messages"] = True
        return "auto (python-can configuration)", out
    interface, _, channel = spec.partition(":")
    interface = interface.strip().lower()
    if interface not in can.VALID_INTERFACES:
        raise CanLinkError(
            f"CAN spec {spec!r}: unknown interface {interface!r}; use socketcan:<if>, "
            f"udp_multicast:<group>, virtual:<name>, auto, or one of "
            f"{sorted(can.VALID_INTERFACES)}")
    out = {"interface": interface, "ignore_config": True, **kwargs}
    if interface == "udp_multicast":
        try:
            group, port = _parse_udp_channel(channel or UDP_MULTICAST_DEFAULT_GROUP)
            if not ipaddress.ip_address(group).is_multicast:
                raise ValueError(f"{group} is not a multicast address")
        except ValueError as err:
            raise CanLinkError(f"CAN spec {spec!r}: {err}; expected e.g. "
                               f"udp_multicast:{UDP_MULTICAST_DEFAULT_GROUP}") from err
        out["channel"] = group
        if port is not None:
            out.setdefault("port", port)
        out.setdefault("fd", False)
        # python-can refuses receive_own_messages=True here; the multicast loopback delivers
        # the bus's own frames anyway (CanLink filters them by identifier).
    else:
        if not channel:
            raise CanLinkError(f"CAN spec {spec!r}: missing channel, e.g. {interface}:vcan0"
                               if interface == "socketcan" else
                               f"CAN spec {spec!r}: missing channel ({interface}:<channel>)")
        out["channel"] = channel
        out["receive_own_messages"] = receive_own_messages
    return spec, out


def _os_error_hint(err: OSError, interface: str | None, channel: object) -> str:
    code = err.errno
    if code == errno.EAFNOSUPPORT:
        return f"errno 97 (address family not supported): {_NO_SOCKETCAN_HINT}"
    if code == errno.ENODEV and interface == "udp_multicast":
        return f"errno 19 (no such device): no multicast route; {_NETNS_HINT}"
    if code == errno.ENODEV:
        return (f"errno 19 (no such device): create it, e.g. `ip link add dev {channel} type "
                f"vcan && ip link set up {channel}`")
    if code == errno.ENETDOWN:
        return f"errno 100 (network is down): bring it up with `ip link set up {channel}`"
    if code in (errno.EPERM, errno.EACCES):
        return f"errno {code} (permission denied): needs CAP_NET_RAW / root"
    return f"errno {code}: {err.strerror}"


def _find_os_error(err: BaseException) -> OSError | None:
    seen: set[int] = set()
    cur: BaseException | None = err
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        if isinstance(cur, OSError) and cur.errno is not None:
            return cur
        cur = cur.__cause__ or cur.__context__
    return None


def open_bus(spec: str, *, receive_own_messages: bool = False, **kwargs: Any) -> can.BusABC:
    """Open a python-can bus from `spec` (see the module docstring); `kwargs` go to `can.Bus`.

    Raises:
        CanLinkError: the spec is malformed, the interface is unknown or missing, or the OS
            refused (the message says what to do; e.g. errno 97: this kernel has no SocketCAN).
    """
    description, bus_kwargs = _bus_kwargs(spec, receive_own_messages, kwargs)
    interface = bus_kwargs.get("interface")
    if interface is None:  # "auto": ask python-can's configuration sources first
        try:
            interface = can.util.load_config(config=dict(bus_kwargs)).get("interface")
        except (can.CanError, NotImplementedError, ValueError) as err:
            interface, detail = None, f" (python-can: {err})"
        else:
            detail = ""
        if interface is None:
            raise CanLinkError(
                f"CAN {description}: no usable interface configured{detail}; give a spec such "
                f"as udp_multicast:{UDP_MULTICAST_DEFAULT_GROUP}, or set CAN_INTERFACE and "
                f"CAN_CHANNEL, or write ~/can.conf ([default] interface = ..., channel = ...)")
    channel = bus_kwargs.get("channel")
    try:
        bus = can.Bus(**bus_kwargs)
        _enlarge_receive_buffer(bus)
        return bus
    except OSError as err:
        raise CanLinkError(f"CAN {description}: {_os_error_hint(err, interface, channel)}"
                           ) from err
    except (can.CanInterfaceNotImplementedError, NotImplementedError) as err:
        raise CanLinkError(f"CAN {description}: interface not available here: {err}") from err
    except can.CanError as err:
        os_err = _find_os_error(err)
        hint = _os_error_hint(os_err, interface, channel) if os_err is not None else ""
        raise CanLinkError(f"CAN {description}: {err}" + (f": {hint}" if hint else "")
                           ) from err
    except (ValueError, TypeError, RuntimeError) as err:  # channel, kwargs, msgpack missing
        raise CanLinkError(f"CAN {description}: {err}") from err


#: Receive buffer asked of the kernel for the bus socket: 1 kHz x 5 frames for 1 s at ~200 B of
#: kernel overhead each. The default (~200 kB) holds about 0.2 s, and this VM stalls a
#: normal-priority reader (the field logger) for longer than that.
RX_BUFFER_BYTES = 4 << 20


def _bus_socket(bus: can.BusABC) -> Any:
    """The OS socket under a python-can bus, where it has one: socketcan's `socket`, or
    udp_multicast's `_multicast._socket` (python-can 4.x keeps it private; looked up
    defensively, and nothing happens when it is not there)."""
    sock = getattr(bus, "socket", None)
    if sock is None:
        sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    return sock if hasattr(sock, "setsockopt") else None


def _enlarge_receive_buffer(bus: can.BusABC, size: int = RX_BUFFER_BYTES) -> None:
    """SO_RCVBUFFORCE (root, beyond rmem_max) or else SO_RCVBUF; best effort, never raises."""
    sock = _bus_socket(bus)
    if sock is None:
        return
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, size)
            return
        except OSError:
            continue


def _filters_in_kernel(bus: can.BusABC) -> bool:
    """True when the bus applies filters below python-can (it overrides the filter hook).

    On a bus that filters in software, python-can's `recv(timeout=0)` returns None as soon as
    it meets one frame its filters reject, even with more frames queued behind it; `drain`
    would then stop early. On those buses CanLink filters by itself instead.
    """
    return type(bus)._apply_filters is not can.BusABC._apply_filters


class CanLink:
    """A bus plus the codec: counters, E2E checks, id filtering, typed send helpers.

    The link owns `bus` and shuts it down in `close()`.

    Args:
        bus: an open python-can bus (`open_bus`).
        codec: the frame codec of the seat DBC.
        rx_names: the messages this node receives (e.g. `frames.ECU_RX_NAMES`); frames of
            every other identifier, including this node's own (a multicast bus receives its
            own), are dropped and counted as `rx_filtered`.
        max_delta_counter, valid_after, invalid_after: of each message's `E2EReceiver`.

    Raises:
        ConfigError: a name in `rx_names` is not in the database.
    """

    def __init__(self, bus: can.BusABC, codec: FrameCodec, rx_names: Iterable[str], *,
                 max_delta_counter: int = 2, valid_after: int = 2, invalid_after: int = 5):
        self._bus = bus
        self.codec = codec
        names = frozenset(rx_names)
        unknown = sorted(n for n in names if codec.name_of(_safe_id(codec, n)) != n)
        if unknown:
            raise ConfigError(f"rx_names: must be messages of the CAN database, got {unknown}")
        self.rx_names = names
        self._rx_ids = {codec.frame_id(n): n for n in names}
        self._receivers = {n: E2EReceiver(max_delta_counter, valid_after, invalid_after)
                           for n in names}
        self._seen: dict[str, bool] = dict.fromkeys(names, False)
        self._tx_counter: dict[str, int] = {}
        self._closed = False
        self.last_tx_error: str | None = None
        self.last_rx_error: str | None = None
        self._counts: dict[str, int] = {"rx_ok": 0, "rx_filtered": 0, "rx_error": 0,
                                        "tx_ok": 0, "tx_error": 0}
        for reason in RejectReason:
            self._counts[f"rx_rejected_{reason.value}"] = 0
        for status in E2EStatus:
            self._counts[f"rx_e2e_{status.value}"] = 0
        self.kernel_filters = _filters_in_kernel(bus)
        if self.kernel_filters:
            bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False}
                             for i in sorted(self._rx_ids)])

    @classmethod
    def open(cls, spec: str, codec: FrameCodec, rx_names: Iterable[str],
             **kwargs: Any) -> CanLink:
        """`open_bus(spec)` and wrap it. `kwargs` go to the receivers (see the class)."""
        return cls(open_bus(spec), codec, rx_names, **kwargs)

    # --- state ---------------------------------------------------------------------------------
    @property
    def bus(self) -> can.BusABC:
        return self._bus

    @property
    def counters(self) -> dict[str, int]:
        """A copy of the counters: rx_ok, rx_filtered, rx_error, rx_rejected_<reason>,
        rx_e2e_<status>, tx_ok, tx_error (every key always present)."""
        return dict(self._counts)

    def receiver(self, name: str) -> E2EReceiver:
        """The E2E receiver of received message `name`."""
        return self._receivers[name]

    def is_valid(self, name: str) -> bool:
        """The VALID/INVALID window of received message `name` (see `E2EReceiver`)."""
        return self._receivers[name].is_valid

    def check_missing(self, names: Iterable[str] | None = None) -> frozenset[str]:
        """Call once per expected period: every message of `names` (default: all received
        messages) that brought no frame since the previous call is reported to its E2E
        receiver as NO_NEW_DATA. Returns the names reported."""
        missing = []
        for name in self.rx_names if names is None else names:
            if self._seen[name]:
                self._seen[name] = False
            else:
                missing.append(name)
                self._count_e2e(self._receivers[name].no_new_data())
        return frozenset(missing)

    # --- send ----------------------------------------------------------------------------------
    def send(self, frame_id: int, data: bytes) -> bool:
        """Send one classic data frame with an 11-bit identifier. A bus error is counted
        (`tx_error`, `last_tx_error`) and returns False; it does not raise."""
        msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                          is_fd=False)
        try:
            self._bus.send(msg, timeout=0)
        except (can.CanError, OSError) as err:
            self._counts["tx_error"] += 1
            self.last_tx_error = f"{type(err).__name__}: {err}"
            return False
        self._counts["tx_ok"] += 1
        return True

    def send_message(self, name: str, signals: Mapping[str, float], *,
                     clamp: bool = False) -> bool:
        """Encode `name` with this link's alive counter for it (0..14, advanced on every
        attempt, so a frame lost to a bus error shows as a gap) and send it.

        Raises:
            FrameEncodeError: the signals do not encode (a caller bug, not a bus condition).
        """
        counter = self._tx_counter.get(name, 0)
        if clamp:
            frame_id, data = self.codec.encode_clamped(name, signals, counter)
        else:
            frame_id, data = self.codec.encode(name, signals, counter)
        self._tx_counter[name] = 0 if counter >= 14 else counter + 1
        return self.send(frame_id, data)

    def send_sensors(self, meas: Measurements, step: int) -> bool:
        """SEAT_SENSORS_A then SEAT_SENSORS_B for plant step `step` (clamped to range)."""
        sig_a, sig_b = sensor_signals(meas, step)
        ok_a = self.send_message(SENSORS_A, sig_a, clamp=True)
        ok_b = self.send_message(SENSORS_B, sig_b, clamp=True)
        return ok_a and ok_b

    def send_command(self, spool_command_m: float, mode: int, echo_step: int) -> bool:
        """SEAT_SPOOL_CMD; out of range raises `FrameEncodeError` (never clamped)."""
        return self.send_message(SPOOL_CMD, command_signals(spool_command_m, mode, echo_step))

    def send_status(self, mode: int, fault_code: int, boundary_layer: float,
                    sliding_surface: float, overrun_count: int) -> bool:
        """SEAT_CTRL_STATUS (see `frames.status_signals`)."""
        return self.send_message(CTRL_STATUS, status_signals(
            mode, fault_code, boundary_layer, sliding_surface, overrun_count))

    def send_sync(self, run_id: int, is_lockstep: bool, is_running: bool, scenario_code: int,
                  step_period_s: float) -> bool:
        """SEAT_HIL_SYNC (see `frames.sync_signals`)."""
        return self.send_message(HIL_SYNC, sync_signals(
            run_id, is_lockstep, is_running, scenario_code, step_period_s))

    # --- receive -------------------------------------------------------------------------------
    def drain(self, max_frames: int = 256) -> list[tuple[float, DecodedFrame]]:
        """Everything that has arrived, without blocking (`recv(timeout=0)`), at most
        `max_frames` bus reads. Returns (monotonic timestamp, frame) of the frames that passed
        every check (their `e2e` is OK or OK_SOME_LOST), in arrival order."""
        out: list[tuple[float, DecodedFrame]] = []
        offset = time.time() - time.monotonic()
        for _ in range(max_frames):
            try:
                msg = self._bus.recv(timeout=0)
            except (can.CanError, OSError) as err:
                self._rx_error(err)
                continue
            if msg is None:
                break
            item = self._accept(msg, offset)
            if item is not None:
                out.append(item)
        return out

    def recv(self, timeout_s: float) -> tuple[float, DecodedFrame] | None:
        """Wait up to `timeout_s` for the next frame that passes every check (lockstep
        waiting); frames filtered or refused on the way are counted and skipped. None on
        timeout."""
        deadline = time.monotonic() + max(timeout_s, 0.0)
        offset = time.time() - time.monotonic()
        while True:
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                msg = self._bus.recv(timeout=remaining)
            except (can.CanError, OSError) as err:
                self._rx_error(err)
                msg = None
            if msg is not None:
                item = self._accept(msg, offset)
                if item is not None:
                    return item
            if time.monotonic() >= deadline:
                return None

    def _rx_error(self, err: BaseException) -> None:
        self._counts["rx_error"] += 1
        self.last_rx_error = f"{type(err).__name__}: {err}"

    def _accept(self, msg: can.Message, offset: float) -> tuple[float, DecodedFrame] | None:
        if msg.is_error_frame:
            self._reject(RejectReason.NOT_A_DATA_FRAME)
            return None
        name = None if msg.is_extended_id else self._rx_ids.get(msg.arbitration_id)
        if name is None:
            self._counts["rx_filtered"] += 1
            return None
        self._seen[name] = True
        receiver = self._receivers[name]
        if msg.is_remote_frame or msg.is_fd:
            self._reject(RejectReason.NOT_A_DATA_FRAME)
            self._count_e2e(receiver.check(0, crc_ok=False))
            return None
        result = self.codec.decode(msg.arbitration_id, bytes(msg.data))
        if isinstance(result, RejectedFrame):
            self._reject(result.reason)
            # out of range: authentic frame (CRC good), keep the sequence; else: not trusted
            crc_ok = result.reason is RejectReason.OUT_OF_RANGE
            self._count_e2e(receiver.check(result.counter or 0, crc_ok=crc_ok))
            return None
        status = receiver.check(result.counter, crc_ok=True)
        self._count_e2e(status)
        if not status.is_data_usable:
            return None
        self._counts["rx_ok"] += 1
        stamp = msg.timestamp - offset if msg.timestamp else time.monotonic()
        return stamp, dataclasses.replace(result, e2e=status)

    def _reject(self, reason: RejectReason) -> None:
        self._counts[f"rx_rejected_{reason.value}"] += 1

    def _count_e2e(self, status: E2EStatus) -> None:
        self._counts[f"rx_e2e_{status.value}"] += 1

    # --- lifetime -------------------------------------------------------------------------------
    def fileno(self) -> int:
        """The bus's file descriptor (for select/poll), or -1 when the bus has none
        (python-can's convention; the virtual bus has none)."""
        try:
            return int(self._bus.fileno())
        except (NotImplementedError, AttributeError, OSError):
            return -1

    def close(self) -> None:
        """Shut the bus down; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._bus.shutdown()

    def __enter__(self) -> CanLink:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _safe_id(codec: FrameCodec, name: str) -> int:
    try:
        return codec.frame_id(name)
    except Exception:  # noqa: BLE001 - unknown name: reported by the caller
        return -1


# --- log files: python-can's writers and readers (used by firmware_py.fieldlog) ----------------
# The field logger writes and reads CAN log files through python-can's own writers and
# `can.LogReader`, so that everything the ecosystem's tools open is what it writes; this is the
# one place those classes are touched. docs/FIELD-LOGGING.md says what each format keeps on a
# power cut.

#: The formats `seat-log record` writes, by name, and the file suffix of each (python-can picks
#: its writer by the suffix: CanutilsLogWriter, BLFWriter, MF4Writer).
LOG_WRITE_FORMATS: dict[str, str] = {"candump": ".log", "blf": ".blf", "mf4": ".mf4"}

#: The suffixes `read_log` reads through `can.LogReader`: candump log (also the one
#: `python -m can.logger` writes, with its trailing R/T direction), Vector ASC and BLF, ASAM MF4.
LOG_READ_SUFFIXES: dict[str, str] = {".log": "candump", ".asc": "asc", ".blf": "blf",
                                     ".mf4": "mf4"}

MF4_EXTRA_HINT = "MF4 needs asammdf: pip install 'active-truck-seat[mf4]'"

#: Uncompressed bytes of one frame in python-can's MF4 writer: its CAN_DataFrame record
#: (76 bytes) and the float64 time stamp. Used to estimate an open MF4 file's size for rotation.
_MF4_FRAME_BYTES = 76 + 8


@dataclasses.dataclass(frozen=True, slots=True)
class LoggedFrame:
    """One frame of a log file, as `read_log` yields it.

    `timestamp_s` is what the file holds: epoch seconds for what `seat-log record` and candump
    write; ASC files may hold seconds from the start of the measurement.
    """

    timestamp_s: float
    frame_id: int
    data: bytes
    is_extended_id: bool = False
    is_remote_frame: bool = False
    is_error_frame: bool = False


def mf4_available() -> bool:
    """True when asammdf (the `mf4` extra) is importable, which python-can's MF4 classes need."""
    try:
        import asammdf  # noqa: F401
    except ImportError:
        return False
    return True


def _require_mf4(path: Path) -> None:
    from firmware_py.core.errors import UnavailableError

    if not mf4_available():
        raise UnavailableError(f"{path}: {MF4_EXTRA_HINT}")


class LogFileWriter:
    """One log file written by python-can's writer for its format (`open_log_writer`).

    `sync()` puts on disk what the format allows before the file is closed:

    * candump: every line written so far (flush + fsync): a power cut loses at most what came
      after the last sync, and every line on disk is complete.
    * blf: the open container is closed and written (python-can's BLFWriter keeps up to
      128 KiB of frames in memory until a container fills), the file header is rewritten with
      the current object count and size, then fsync: the file on disk is a complete BLF up to
      the last sync. This uses BLFWriter's `_flush` and `_write_header`, the same two steps
      its `stop()` takes (python-can 4.x has no public flush).
    * mf4: nothing. python-can's MF4Writer hands every frame to asammdf, which keeps them in
      a temporary file (in $TMPDIR) and writes the .mf4 only at `close()`: until then a power
      cut loses the whole open file, so rotation (`--rotate-s`) bounds the loss.

    `size_bytes()` is the file's size as far as python-can can tell (candump: bytes written;
    blf: bytes written + the open container, uncompressed), for mf4 an estimate of the
    uncompressed records (`_MF4_FRAME_BYTES` a frame): python-can's MF4Writer.file_size reads
    an attribute asammdf 8 no longer has. The .mf4 on disk is smaller (compressed).
    """

    def __init__(self, path: Path, fmt: str, channel: str) -> None:
        self.path = Path(path)
        self.fmt = fmt
        self.frames = 0
        try:
            if fmt == "candump":
                self._writer: Any = can.CanutilsLogWriter(self.path, channel=channel)
            elif fmt == "blf":
                self._writer = can.BLFWriter(self.path)
            elif fmt == "mf4":
                _require_mf4(self.path)
                self._writer = can.MF4Writer(self.path)
            else:
                raise ConfigError(f"format: must be one of {sorted(LOG_WRITE_FORMATS)}, "
                                  f"got {fmt!r}")
        except OSError as err:
            where = " (asammdf keeps the open file in $TMPDIR)" if fmt == "mf4" else ""
            raise CanLinkError(f"{self.path}: cannot write the log{where}: "
                               f"{err.strerror or err}") from err

    def write(self, timestamp_s: float, frame_id: int, data: bytes, *,
              is_extended_id: bool = False) -> None:
        """Write one received classic data frame."""
        self._writer.on_message_received(can.Message(
            timestamp=timestamp_s, arbitration_id=frame_id, data=data,
            is_extended_id=is_extended_id, is_rx=True))
        self.frames += 1

    def size_bytes(self) -> int:
        """The file's size so far (see the class), bytes."""
        if self.fmt == "mf4":
            return self.frames * _MF4_FRAME_BYTES
        return int(self._writer.file_size())

    def sync(self) -> None:
        """Put on disk what the format allows before close (see the class)."""
        if self.fmt == "mf4":
            return
        fh = self._writer.file
        if self.fmt == "blf":
            self._writer._flush()
            end = fh.tell()
            fh.seek(0)
            self._writer._write_header(end)
            fh.seek(end)
        fh.flush()
        os.fsync(fh.fileno())

    def close(self) -> None:
        """Finish the file (BLF: final header; MF4: asammdf writes the whole file) and fsync."""
        self._writer.stop()
        fd = os.open(self.path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def open_log_writer(path: Path, fmt: str, *, channel: str = "can0") -> LogFileWriter:
    """A new log file at `path` in format `fmt` (a key of `LOG_WRITE_FORMATS`); `channel` is
    the interface name candump lines carry.

    Raises:
        ConfigError: unknown format.
        UnavailableError: mf4 without asammdf (the `mf4` extra).
        CanLinkError: the file cannot be created.
    """
    return LogFileWriter(path, fmt, channel)


def log_format_of(path: Path) -> str:
    """The format `read_log` reads `path` as, from its suffix.

    Raises:
        ConfigError: an unknown suffix (the message lists the ones read).
    """
    fmt = LOG_READ_SUFFIXES.get(Path(path).suffix.lower())
    if fmt is None:
        raise ConfigError(f"{path}: unknown log format {Path(path).suffix or '(no suffix)'!r}; "
                          f"reads {', '.join(f'{s} ({f})' for s, f in LOG_READ_SUFFIXES.items())}")
    return fmt


def read_log(path: Path) -> Iterable[LoggedFrame]:
    """The frames of one log file, in file order, through `can.LogReader` (a generator: the
    file is streamed, never held whole).

    Raises:
        ConfigError: unknown suffix, a missing file, or a file the reader cannot parse (the
            message names the file and how many frames were read before the fault).
        UnavailableError: an .mf4 file without asammdf.
    """
    path = Path(path)
    fmt = log_format_of(path)
    if fmt == "mf4":
        _require_mf4(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such log file")
    count = 0
    try:
        reader = can.LogReader(str(path))
        try:
            for msg in reader:
                yield LoggedFrame(float(msg.timestamp), int(msg.arbitration_id),
                                  bytes(msg.data), bool(msg.is_extended_id),
                                  bool(msg.is_remote_frame), bool(msg.is_error_frame))
                count += 1
        finally:
            reader.stop()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror or err})") from err
    except Exception as err:  # noqa: BLE001 - the readers raise many types for a bad file
        # (ValueError, struct.error, BLFParseError, zlib.error, asammdf's MdfException): the
        # file is user input, so each means the same thing here
        raise ConfigError(f"{path}: not a readable {fmt} log (after {count} frames: "
                          f"{type(err).__name__}: {err})") from err
