"""systemd notification (sd_notify) without libsystemd: READY=1, WATCHDOG=1, STOPPING=1.

Does nothing when NOTIFY_SOCKET is not set (not started by systemd with Type=notify).
"""

from __future__ import annotations

import os
import socket


class Notifier:
    def __init__(self) -> None:
        self._address = os.environ.get("NOTIFY_SOCKET")
        self._sock: socket.socket | None = None
        if self._address:
            if self._address.startswith("@"):
                self._address = "\0" + self._address[1:]
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            except OSError:
                self._sock = None
        self.sent = 0

    @property
    def is_enabled(self) -> bool:
        return self._sock is not None

    def _send(self, text: bytes) -> None:
        if self._sock is None or self._address is None:
            return
        try:
            self._sock.sendto(text, self._address)
            self.sent += 1
        except OSError:
            pass  # systemd gone: nothing to tell, and never a reason to stop the loop

    def ready(self) -> None:
        self._send(b"READY=1")

    def watchdog(self) -> None:
        self._send(b"WATCHDOG=1")

    def stopping(self) -> None:
        self._send(b"STOPPING=1")
