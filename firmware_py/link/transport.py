"""The lean frame transports: CAN frames in and out of the kernel with Python's `socket` module,
without python-can and without building a `can.Message` per frame.

* `SocketCanTransport`: a raw AF_CAN socket (linux/can/raw.h). Kernel filters
  (CAN_RAW_FILTER) for exactly the identifiers the process reads, as classic 11-bit data
  frames (extended and remote frames never reach the process), error frames delivered and
  counted (CAN_RAW_ERR_FILTER), own messages off (CAN_RAW_RECV_OWN_MSGS = 0; the interface's
  loopback stays on so other processes on the host see our frames), `recv_into` one
  preallocated buffer, one `struct` for `struct can_frame`, and with `timestamps=True` the
  kernel's receive time (SO_TIMESTAMPNS) for the frames whose arrival time the loop uses.
  A full transmit queue (ENOBUFS) is a defined, counted event: the frame is dropped, the call
  returns `TX_QUEUE_FULL`, nothing raises.
* `UdpMulticastTransport`: a plain UDP socket that speaks python-can's udp_multicast wire
  format (one msgpack map per frame, the keys and order of `can.interfaces.udp_multicast.utils.
  pack_message`), so python-can tools on the same group (`python -m can.logger -i
  udp_multicast`, `cantools monitor`, `python -m can.viewer`) see every frame we send and we
  see theirs. Frames we send are built from a per-identifier template; frames we receive are
  parsed by one compiled regular expression of python-can's layout, with `msgpack.unpackb` as
  the fallback for any other valid encoding.

Both give the receiver `(can_id, flags, data, t_ns)` per frame: `flags` is a bit set of
FLAG_EXTENDED, FLAG_REMOTE, FLAG_ERROR, FLAG_FD; `t_ns` is the arrival time on
CLOCK_MONOTONIC (the kernel's stamp mapped across with the wall-to-monotonic offset of the
call, or the time of the read when the kernel gave none). `poll(timeout_s)` waits for the next
frame; `read()` never blocks (None when nothing is queued).
"""

from __future__ import annotations

import errno
import ipaddress
import re
import select
import socket
import struct
import time
from typing import Any

from firmware_py.core.errors import CanLinkError

FLAG_EXTENDED = 1
FLAG_REMOTE = 2
FLAG_ERROR = 4
FLAG_FD = 8

TX_OK = 0
TX_QUEUE_FULL = 1  # ENOBUFS: the transmit queue is full, the frame was dropped
TX_ERROR = 2  # any other refusal (interface down, ...): see `last_tx_error`

# linux/can.h, linux/can/raw.h
CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_SFF_MASK = 0x000007FF
CAN_EFF_MASK = 0x1FFFFFFF
CAN_ERR_MASK = 0x1FFFFFFF
SOL_CAN_RAW = 101  # SOL_CAN_BASE + CAN_RAW
CAN_RAW_FILTER = 1
CAN_RAW_ERR_FILTER = 2
CAN_RAW_LOOPBACK = 3
CAN_RAW_RECV_OWN_MSGS = 4
CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame: can_id, len, pad, res0, len8_dlc, data
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@ll")
RX_BUFFER_BYTES = 4 << 20  # 1 s of 1 kHz x 5 frames at ~200 B of kernel overhead each

#: A private network namespace's set-up for udp_multicast: loopback up, multicast on, the
#: multicast range routed to it (without a multicast route joining the group fails, ENODEV).
#: The one copy: the HIL harness runs it, the tests' namespaces run it, the errors quote it.
NETNS_SETUP = (("ip", "link", "set", "lo", "up"), ("ip", "link", "set", "lo", "multicast", "on"),
               ("ip", "route", "add", "224.0.0.0/4", "dev", "lo"))
NETNS_SETUP_SHELL = "; ".join(" ".join(cmd) for cmd in NETNS_SETUP)
NETNS_HINT = f"inside a private network namespace run `{NETNS_SETUP_SHELL}` first"


def _monotonic_offset_ns() -> int:
    """CLOCK_REALTIME - CLOCK_MONOTONIC now: maps the kernel's receive stamps."""
    return time.time_ns() - time.monotonic_ns()


def _enlarge_receive_buffer(sock: socket.socket, size: int = RX_BUFFER_BYTES) -> None:
    for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, size)
            return
        except OSError:
            continue


class SocketCanTransport:
    """A raw SocketCAN socket on `channel` (module docstring).

    Args:
        channel: the interface, e.g. "vcan0" or "can0".
        rx_ids: the 11-bit identifiers to receive (kernel filter); empty: receive nothing
            (a send-only socket).
        timestamps: deliver the kernel's receive time (costs one recvmsg per frame).

    Raises:
        CanLinkError: the kernel has no SocketCAN, the interface is missing or down, or the
            process may not open it (the message says what to do).
    """

    kind = "socketcan"

    def __init__(self, channel: str, rx_ids: frozenset[int] | set[int], *,
                 timestamps: bool = False, error_frames: bool = True) -> None:
        self.channel = channel
        self.description = f"socketcan:{channel}"
        self.timestamps = timestamps
        self.last_tx_error: str | None = None
        self.last_rx_error: str | None = None
        try:
            sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        except (OSError, AttributeError) as err:
            raise CanLinkError(f"CAN socketcan:{channel}: {_hint(err, channel)}") from err
        try:
            ids = sorted(rx_ids)
            mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG  # exactly this 11-bit data frame
            filters = b"".join(struct.pack("=II", i, mask) for i in ids)
            sock.setsockopt(SOL_CAN_RAW, CAN_RAW_FILTER, filters)
            sock.setsockopt(SOL_CAN_RAW, CAN_RAW_ERR_FILTER,
                            struct.pack("=I", CAN_ERR_MASK if error_frames and ids else 0))
            sock.setsockopt(SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, struct.pack("=i", 0))
            if timestamps:
                sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            _enlarge_receive_buffer(sock)
            sock.bind((channel,))
            sock.setblocking(False)
        except OSError as err:
            sock.close()
            raise CanLinkError(f"CAN socketcan:{channel}: {_hint(err, channel)}") from err
        self._sock = sock
        self._buf = bytearray(CAN_FRAME.size)
        self._view = memoryview(self._buf)
        self._anc = socket.CMSG_SPACE(_TIMESPEC.size)
        self._poll = select.poll()
        self._poll.register(sock.fileno(), select.POLLIN)
        self._offset_ns = _monotonic_offset_ns()

    def fileno(self) -> int:
        return self._sock.fileno()

    def poll(self, timeout_s: float) -> tuple[int, int, bytes, int] | None:
        """Wait up to `timeout_s` for a frame and read it; None on timeout."""
        frame = self.read()
        if frame is not None or timeout_s <= 0.0:
            return frame
        if self._poll.poll(timeout_s * 1e3):
            self._offset_ns = _monotonic_offset_ns()
            return self.read()
        return None

    def read(self) -> tuple[int, int, bytes, int] | None:
        """The next queued frame, or None; never blocks. A socket error is counted by the
        caller through `last_rx_error` and reads as no frame."""
        try:
            if self.timestamps:
                n, anc, _, _ = self._sock.recvmsg_into((self._buf,), self._anc)
                t_ns = time.monotonic_ns()
                for level, kind, payload in anc:
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                        sec, nsec = _TIMESPEC.unpack_from(payload)
                        t_ns = sec * 1_000_000_000 + nsec - self._offset_ns
            else:
                n = self._sock.recv_into(self._buf)
                t_ns = time.monotonic_ns()
        except BlockingIOError:
            return None
        except OSError as err:
            self.last_rx_error = f"{type(err).__name__}: {err}"
            raise
        if n < CAN_FRAME.size:
            return None
        can_id, length, data = CAN_FRAME.unpack_from(self._buf)
        flags = 0
        if can_id & CAN_ERR_FLAG:
            flags |= FLAG_ERROR
        if can_id & CAN_RTR_FLAG:
            flags |= FLAG_REMOTE
        if can_id & CAN_EFF_FLAG:
            flags |= FLAG_EXTENDED
            ident = can_id & CAN_EFF_MASK
        else:
            ident = can_id & CAN_SFF_MASK
        return ident, flags, data[:length], t_ns

    def send(self, can_id: int, data: bytes) -> int:
        """Send one classic 11-bit data frame; TX_OK, TX_QUEUE_FULL (ENOBUFS) or TX_ERROR."""
        try:
            self._sock.send(CAN_FRAME.pack(can_id, len(data), data))
            return TX_OK
        except OSError as err:
            self.last_tx_error = f"{type(err).__name__}: {err}"
            return TX_QUEUE_FULL if err.errno in (errno.ENOBUFS, errno.EAGAIN) else TX_ERROR

    def close(self) -> None:
        self._sock.close()


# --- python-can's udp_multicast wire format ----------------------------------------------------
def _msgpack_uint(value: int) -> bytes:
    if value < 0x80:
        return bytes((value,))
    if value < 0x100:
        return b"\xcc" + bytes((value,))
    if value < 0x10000:
        return b"\xcd" + value.to_bytes(2, "big")
    return b"\xce" + value.to_bytes(4, "big")


def _fixstr(text: str) -> bytes:
    raw = text.encode()
    return bytes((0xA0 | len(raw),)) + raw


_FALSE, _TRUE, _NIL = b"\xc2", b"\xc3", b"\xc0"
_UDP_HEAD = b"\x8b\xa9timestamp"
_DOUBLE = struct.Struct(">d")

# python-can's pack_message: {"timestamp", "arbitration_id", "is_extended_id",
# "is_remote_frame", "is_error_frame", "channel", "dlc", "data", "is_fd", "bitrate_switch",
# "error_state_indicator"}, msgpack with use_bin_type=True (tests/test_link.py checks the
# template against it byte for byte).
_UDP_FRAME = re.compile(
    rb"\x8b\xa9timestamp\xcb(?P<ts>.{8})"
    rb"\xaearbitration_id(?P<id>[\x00-\x7f]|\xcc.|\xcd..|\xce....)"
    rb"\xaeis_extended_id(?P<ext>[\xc2\xc3])"
    rb"\xafis_remote_frame(?P<rtr>[\xc2\xc3])"
    rb"\xaeis_error_frame(?P<err>[\xc2\xc3])"
    rb"\xa7channel(?:\xc0|[\xa0-\xbf]|\xd9.)"
    rb"\xa3dlc(?:[\x00-\x7f]|\xcc.)"
    rb"\xa4data\xc4(?P<len>.)",
    re.DOTALL)
_UDP_TAIL = re.compile(rb"\xa5is_fd(?P<fd>[\xc2\xc3])\xaebitrate_switch[\xc2\xc3]"
                       rb"\xb5error_state_indicator[\xc2\xc3]\Z", re.DOTALL)


def pack_udp_frame(can_id: int, data: bytes, timestamp_s: float) -> bytes:
    """One classic data frame in python-can's udp_multicast format (channel None)."""
    return (b"\x8b\xa9timestamp\xcb" + _DOUBLE.pack(timestamp_s)
            + b"\xaearbitration_id" + _msgpack_uint(can_id)
            + b"\xaeis_extended_id\xc2\xafis_remote_frame\xc2\xaeis_error_frame\xc2"
            + b"\xa7channel\xc0\xa3dlc" + _msgpack_uint(len(data))
            + b"\xa4data\xc4" + bytes((len(data),)) + data
            + b"\xa5is_fd\xc2\xaebitrate_switch\xc2\xb5error_state_indicator\xc2")


def _parse_id(raw: bytes) -> int:
    return raw[0] if len(raw) == 1 else int.from_bytes(raw[1:], "big")


_MIDDLE = (b"\xaeis_extended_id\xc2\xafis_remote_frame\xc2\xaeis_error_frame\xc2"
           b"\xa7channel\xc0\xa3dlc\x08\xa4data\xc4\x08")
_TAIL = b"\xa5is_fd\xc2\xaebitrate_switch\xc2\xb5error_state_indicator\xc2"
_ID_WIDTH = {code: 1 for code in range(0x80)} | {0xCC: 2, 0xCD: 3, 0xCE: 5}


def unpack_udp_frame(datagram: bytes) -> tuple[int, int, bytes] | None:
    """(can_id, flags, data) of a python-can udp_multicast datagram; None when it is not one.

    Fast path: the layout python-can (and `pack_udp_frame`) gives a classic 8-byte data frame
    with no channel, compared by slices; anything else goes through the regular expression of
    python-can's layout, then through msgpack."""
    if len(datagram) > 36 and datagram[:11] == _UDP_HEAD:
        width = _ID_WIDTH.get(datagram[35])
        if width is not None:
            mid = 35 + width
            end = mid + len(_MIDDLE)
            if datagram[mid:end] == _MIDDLE and datagram[end + 8:] == _TAIL:
                return _parse_id(datagram[35:mid]), 0, datagram[end:end + 8]
    m = _UDP_FRAME.match(datagram)
    if m is not None:
        start = m.end()
        n = m.group("len")[0]
        tail = _UDP_TAIL.match(datagram, start + n)
        if tail is not None:
            flags = ((FLAG_EXTENDED if m.group("ext") == _TRUE else 0)
                     | (FLAG_REMOTE if m.group("rtr") == _TRUE else 0)
                     | (FLAG_ERROR if m.group("err") == _TRUE else 0)
                     | (FLAG_FD if tail.group("fd") == _TRUE else 0))
            return _parse_id(m.group("id")), flags, datagram[start:start + n]
    return _unpack_generic(datagram)


def _unpack_generic(datagram: bytes) -> tuple[int, int, bytes] | None:
    """Any other valid msgpack encoding of python-can's map (another version, a channel)."""
    try:
        import msgpack

        d = msgpack.unpackb(datagram, raw=False)
        if not isinstance(d, dict):
            return None
        flags = ((FLAG_EXTENDED if d.get("is_extended_id") else 0)
                 | (FLAG_REMOTE if d.get("is_remote_frame") else 0)
                 | (FLAG_ERROR if d.get("is_error_frame") else 0)
                 | (FLAG_FD if d.get("is_fd") else 0))
        data = d.get("data") or b""
        can_id = d.get("arbitration_id")
        if not isinstance(can_id, int) or not isinstance(data, (bytes, bytearray)):
            return None
        return can_id, flags, bytes(data)
    except Exception:  # noqa: BLE001 - any datagram that is not a frame is refused, not raised
        return None


class UdpMulticastTransport:
    """python-can's udp_multicast bus without python-can (module docstring).

    Args:
        group: an IPv4 or IPv6 multicast group (python-can's IPv4 default: 239.74.163.2).
        port: the UDP port (python-can's default 43113).
        rx_ids: the identifiers to receive; the others (our own frames, which multicast
            loopback delivers back to every socket on the host, and the other node's frames we
            do not read) are dropped before they are parsed and counted in `filtered`, as a
            SocketCAN kernel filter would. None: everything.
        timestamps: the kernel's receive time per datagram (SO_TIMESTAMPNS).

    Raises:
        CanLinkError: not a multicast group, or the socket could not be set up (e.g. no
            multicast route: inside a private network namespace run NETNS_SETUP first).
    """

    kind = "udp_multicast"

    def __init__(self, group: str, port: int = 43113, *,
                 rx_ids: frozenset[int] | set[int] | None = None, timestamps: bool = False,
                 hop_limit: int = 1) -> None:
        self.description = f"udp_multicast:{group}:{port}"
        self.filtered = 0
        # python-can's layout puts the identifier at byte 35 (see _UDP_FRAME); each accepted id
        # is looked up by its msgpack encoding there
        self._rx_keys = None if rx_ids is None else frozenset(
            _msgpack_uint(i) for i in rx_ids)
        self.timestamps = timestamps
        self.last_tx_error: str | None = None
        self.last_rx_error: str | None = None
        try:
            address = ipaddress.ip_address(group)
        except ValueError as err:
            raise CanLinkError(f"CAN udp_multicast:{group}: {err}") from err
        if not address.is_multicast:
            raise CanLinkError(f"CAN udp_multicast:{group}: not a multicast address")
        family = socket.AF_INET if address.version == 4 else socket.AF_INET6
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            ttl = struct.pack("@I", hop_limit)
            if family == socket.AF_INET:
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, ttl)
            else:
                sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS, ttl)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if hasattr(socket, "SO_REUSEPORT"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            if timestamps:
                sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            _enlarge_receive_buffer(sock)
            sock.bind(("", port))
            packed = socket.inet_pton(family, group)
            if family == socket.AF_INET:
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                                packed + struct.pack("@I", socket.INADDR_ANY))
            else:
                sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_JOIN_GROUP,
                                packed + struct.pack("@I", 0))
            sock.setblocking(False)
        except OSError as err:
            sock.close()
            hint = (f"no multicast route; {NETNS_HINT}" if err.errno == errno.ENODEV
                    else f"errno {err.errno}: {err.strerror}")
            raise CanLinkError(f"CAN udp_multicast:{group}: {hint}") from err
        self._sock = sock
        self._dest = (group, port)
        self._anc = socket.CMSG_SPACE(_TIMESPEC.size)
        self._poll = select.poll()
        self._poll.register(sock.fileno(), select.POLLIN)
        self._offset_ns = _monotonic_offset_ns()

    def fileno(self) -> int:
        return self._sock.fileno()

    def poll(self, timeout_s: float) -> tuple[int, int, bytes, int] | None:
        frame = self.read()
        if frame is not None or timeout_s <= 0.0:
            return frame
        if self._poll.poll(timeout_s * 1e3):
            self._offset_ns = _monotonic_offset_ns()
            return self.read()
        return None

    def read(self) -> tuple[int, int, bytes, int] | None:
        while True:
            try:
                if self.timestamps:
                    datagram, anc, _, _ = self._sock.recvmsg(4096, self._anc)
                    t_ns = time.monotonic_ns()
                    for level, kind, payload in anc:
                        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                            sec, nsec = _TIMESPEC.unpack_from(payload)
                            t_ns = sec * 1_000_000_000 + nsec - self._offset_ns
                else:
                    datagram = self._sock.recv(4096)
                    t_ns = time.monotonic_ns()
            except BlockingIOError:
                return None
            except OSError as err:
                self.last_rx_error = f"{type(err).__name__}: {err}"
                raise
            keys = self._rx_keys
            if keys is not None and datagram[:11] == _UDP_HEAD:
                code = datagram[35]
                width = 1 if code < 0x80 else 2 if code == 0xCC else 3 if code == 0xCD else 5
                if datagram[35:35 + width] not in keys:
                    self.filtered += 1
                    continue
            frame = unpack_udp_frame(datagram)
            if frame is not None:
                if keys is not None and _msgpack_uint(frame[0]) not in keys:
                    self.filtered += 1
                    continue
                return frame[0], frame[1], frame[2], t_ns
            # not a CAN frame of python-can's format: skip it (the caller counts nothing:
            # it never was a frame)

    def send(self, can_id: int, data: bytes) -> int:
        try:
            self._sock.sendto(pack_udp_frame(can_id, data, time.time()), self._dest)
            return TX_OK
        except OSError as err:
            self.last_tx_error = f"{type(err).__name__}: {err}"
            return TX_QUEUE_FULL if err.errno in (errno.ENOBUFS, errno.EAGAIN) else TX_ERROR

    def close(self) -> None:
        self._sock.close()


def _hint(err: BaseException, channel: str) -> str:
    code = getattr(err, "errno", None)
    if isinstance(err, AttributeError) or code == errno.EAFNOSUPPORT:
        return ("errno 97 (address family not supported): this kernel has no SocketCAN; run "
                "under scripts/vcan-vm or use udp_multicast in a network namespace (unshare -n)")
    if code == errno.ENODEV:
        return (f"errno 19 (no such device): create it, e.g. `ip link add dev {channel} type "
                f"vcan && ip link set up {channel}`")
    if code == errno.ENETDOWN:
        return f"errno 100 (network is down): bring it up with `ip link set up {channel}`"
    if code in (errno.EPERM, errno.EACCES):
        return f"errno {code} (permission denied): needs CAP_NET_RAW / root"
    return f"{type(err).__name__}: {err}"


def describe(transport: Any) -> str:
    return str(getattr(transport, "description", type(transport).__name__))
