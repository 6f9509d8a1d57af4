"""The python-can adapter: THE ONLY MODULE OF THE PROJECT THAT IMPORTS `can` (python-can).

`open_bus(spec)` opens a python-can bus from a short spec; `PythonCanTransport` hands its
frames to firmware_py.link.node's links (the generic path: every interface python-can has, and
`--link python-can` for comparison with the lean transports of firmware_py.link.transport).

Specs:
    ``socketcan:vcan0``                  SocketCAN (Linux, needs AF_CAN in the kernel)
    ``udp_multicast:239.74.163.2``       python-can's UDP multicast bus (default port 43113);
    ``udp_multicast:239.74.163.2:43114`` ... on another port (IPv6: ``udp_multicast:[ff15::1]:p``)
    ``udp_multicast``                    ... on python-can's IPv4 default group 239.74.163.2
    ``virtual:<name>``                   python-can's in-process virtual bus
    ``<interface>:<channel>``            any other python-can interface (``pcan:PCAN_USBBUS1``)
    ``auto``                             python-can's own configuration: can.rc, then the
                                         CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG
                                         environment variables, then ~/can.conf, /etc/can.conf,
                                         ~/.can, ~/.canrc (see `can.util.load_config`)

An explicit spec opens exactly that bus (`ignore_config=True`): a stray ~/can.conf cannot
change it. Classic CAN only (FD off). An empty spec is refused (ConfigError): "auto" is said.
"""

from __future__ import annotations

import dataclasses
import errno
import ipaddress
import os
import socket
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import can

from firmware_py.core.errors import CanLinkError, ConfigError
from firmware_py.link.transport import (
    FLAG_ERROR,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    NETNS_HINT,
    TX_ERROR,
    TX_OK,
    TX_QUEUE_FULL,
)

#: python-can's IPv4 default group for udp_multicast (its default is an IPv6 group, which the
#: loopback route of a private network namespace does not cover).
UDP_MULTICAST_DEFAULT_GROUP = "239.74.163.2"
UDP_MULTICAST_DEFAULT_PORT = 43113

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
    if not spec:
        raise ConfigError("bus: must be a bus spec (socketcan:can0, udp_multicast:239.74.163.2, "
                          "virtual:name, auto), got an empty string")
    if spec == "auto":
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
        return f"errno 19 (no such device): no multicast route; {NETNS_HINT}"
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
    it meets one frame its filters reject, even with more frames queued behind it; a drain
    would then stop early. On those buses the receiver filters by itself instead.
    """
    return type(bus)._apply_filters is not can.BusABC._apply_filters


class PythonCanTransport:
    """A python-can bus as a transport of firmware_py.link.node: the generic path, for every
    interface python-can has (pcan, kvaser, virtual, ...) and for comparison with the lean
    transports (`--link python-can`). Frames reach the same receiver as the lean path's.

    The transport owns `bus` and shuts it down in `close()`. Timestamps: python-can's
    reception stamps (wall clock) mapped onto CLOCK_MONOTONIC with the offset sampled per call;
    a frame without one gets the time of the read.
    """

    kind = "python-can"

    def __init__(self, bus: can.BusABC, rx_ids: frozenset[int] | set[int]) -> None:
        self.bus = bus
        self.description = f"python-can {type(bus).__name__} {bus.channel_info}"
        self.last_tx_error: str | None = None
        self.last_rx_error: str | None = None
        if rx_ids and _filters_in_kernel(bus):
            bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False}
                             for i in sorted(rx_ids)])

    def fileno(self) -> int:
        try:
            return int(self.bus.fileno())
        except (NotImplementedError, AttributeError, OSError):
            return -1

    def _frame(self, msg: can.Message | None) -> tuple[int, int, bytes, int] | None:
        if msg is None:
            return None
        flags = ((FLAG_EXTENDED if msg.is_extended_id else 0)
                 | (FLAG_REMOTE if msg.is_remote_frame else 0)
                 | (FLAG_ERROR if msg.is_error_frame else 0) | (FLAG_FD if msg.is_fd else 0))
        t_ns = (int((msg.timestamp - time.time()) * 1e9) + time.monotonic_ns()
                if msg.timestamp else time.monotonic_ns())
        return msg.arbitration_id, flags, bytes(msg.data), t_ns

    def poll(self, timeout_s: float) -> tuple[int, int, bytes, int] | None:
        """The next frame within `timeout_s` (0: only what is queued)."""
        try:
            return self._frame(self.bus.recv(timeout=max(timeout_s, 0.0)))
        except can.CanError as err:
            self.last_rx_error = f"{type(err).__name__}: {err}"
            raise OSError(str(err)) from err

    def read(self) -> tuple[int, int, bytes, int] | None:
        return self.poll(0.0)

    def send(self, can_id: int, data: bytes) -> int:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False,
                                      is_fd=False), timeout=0)
            return TX_OK
        except (can.CanError, OSError) as err:
            self.last_tx_error = f"{type(err).__name__}: {err}"
            os_err = _find_os_error(err)
            full = os_err is not None and os_err.errno in (errno.ENOBUFS, errno.EAGAIN)
            return TX_QUEUE_FULL if full else TX_ERROR

    def close(self) -> None:
        self.bus.shutdown()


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
