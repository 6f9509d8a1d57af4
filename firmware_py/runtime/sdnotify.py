"""systemd notification (sd_notify) without libsystemd: READY=1, WATCHDOG=1, STOPPING=1.

Does nothing when NOTIFY_SOCKET is not set (not started by systemd with Type=notify).

The notify socket is a datagram socket whose receiver (PID 1) holds at most
net.unix.max_dgram_qlen datagrams (10 by default); a sender finding the queue full blocks
until PID 1 reads, which it does not while it is busy (a daemon-reload takes seconds). The
watchdog ping is sent from the 1 kHz loop, so it never waits: a ping that finds the queue
full is dropped (counted in `dropped`) and the next one follows 10 ms later, well inside
WatchdogSec. READY=1 and STOPPING=1 are sent once, outside the loop, and wait up to
`SEND_TIMEOUT_S` for room.
"""

from __future__ import annotations

import os
import socket
import struct

SEND_TIMEOUT_S = 1.0  # READY=1 / STOPPING=1: wait this long for room in PID 1's queue


class Notifier:
    def __init__(self) -> None:
        self._address = os.environ.get("NOTIFY_SOCKET")
        self._sock: socket.socket | None = None
        if self._address:
            if self._address.startswith("@"):
                self._address = "\0" + self._address[1:]
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                # a kernel send timeout (struct timeval, native longs), not a Python timeout:
                # the socket stays blocking, so MSG_DONTWAIT below means what it says
                seconds, fraction = divmod(SEND_TIMEOUT_S, 1.0)
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO,
                                      struct.pack("@ll", int(seconds), int(fraction * 1e6)))
            except OSError:
                self._sock = None
        self.sent = 0
        self.dropped = 0

    def _send(self, text: bytes, *, wait: bool) -> None:
        if self._sock is None or self._address is None:
            return
        try:
            self._sock.sendto(text, 0 if wait else socket.MSG_DONTWAIT, self._address)
            self.sent += 1
        except OSError:
            # queue full (EAGAIN) or systemd gone: never a reason to stop the loop
            self.dropped += 1

    def ready(self) -> None:
        self._send(b"READY=1", wait=True)

    def watchdog(self) -> None:
        self._send(b"WATCHDOG=1", wait=False)

    def stopping(self) -> None:
        self._send(b"STOPPING=1", wait=True)
