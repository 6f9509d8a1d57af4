"""sd_notify as systemd sees it: a real AF_UNIX datagram socket as NOTIFY_SOCKET, the Notifier
alone and the real controller process (a short realtime run against nothing on a virtual bus:
stale cycles, SAFE for want of readings, which still feeds the watchdog)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from firmware_py.runtime import sdnotify
from firmware_py.runtime.sdnotify import Notifier

ROOT = Path(__file__).resolve().parents[1]


def _bound(path: Path) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    return sock


def _drain(sock: socket.socket) -> list[bytes]:
    sock.setblocking(False)
    out = []
    while True:
        try:
            out.append(sock.recv(4096))
        except BlockingIOError:
            return out


class Reader:
    """Reads the socket in a thread, as PID 1 does."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.messages: list[bytes] = []
        sock.settimeout(0.05)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append(self.sock.recv(4096))
            except TimeoutError:
                continue

    def wait_for(self, message: bytes, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while message not in self.messages:
            assert time.monotonic() < end, f"no {message!r} in {self.messages[:5]}"
            time.sleep(0.01)

    def stop(self) -> list[bytes]:
        self._stop.set()
        self._thread.join(5)
        return self.messages


def test_notifier_sends_each_message(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sock = _bound(tmp_path / "n.sock")
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "n.sock"))
    n = Notifier()
    n.ready()
    n.watchdog()
    n.stopping()
    assert _drain(sock) == [b"READY=1", b"WATCHDOG=1", b"STOPPING=1"]
    assert (n.sent, n.dropped) == (3, 0)


def test_abstract_socket_address(monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"seat-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    monkeypatch.setenv("NOTIFY_SOCKET", "@" + name)
    Notifier().stopping()
    assert _drain(sock) == [b"STOPPING=1"]


def test_a_full_queue_never_blocks_the_watchdog_ping(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """PID 1 busy (nobody reads): the pings from the 1 kHz loop are dropped, not waited for.
    The kernel queues net.unix.max_dgram_qlen datagrams (10 by default); a blocking send would
    hang here, in a thread that then never ends."""
    sock = _bound(tmp_path / "n.sock")
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "n.sock"))
    n = Notifier()
    pings = 1000

    def ping() -> None:
        for _ in range(pings):
            n.watchdog()

    worker = threading.Thread(target=ping, daemon=True)
    worker.start()
    worker.join(30)
    assert not worker.is_alive(), "watchdog() blocked on a full queue"
    queued = len(_drain(sock))
    assert n.sent == queued and n.dropped == pings - queued > 0


def test_stopping_waits_a_bounded_time_for_room(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """STOPPING=1 is worth waiting for (PID 1 reads again soon), but not forever."""
    sock = _bound(tmp_path / "n.sock")
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "n.sock"))
    monkeypatch.setattr(sdnotify, "SEND_TIMEOUT_S", 0.2)
    n = Notifier()
    while n.dropped == 0:  # fill the queue
        n.watchdog()
    worker = threading.Thread(target=n.stopping, daemon=True)
    worker.start()
    worker.join(30)
    assert not worker.is_alive(), "stopping() blocked past its send timeout"
    assert n.dropped == 2  # the ping that found the queue full, then STOPPING=1
    # with a reader, the same call goes through
    _drain(sock)
    n.stopping()
    assert _drain(sock) == [b"STOPPING=1"]


def _controller(notify: Path, *args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "NOTIFY_SOCKET": str(notify), "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "firmware_py.runtime.cli", "--bus", "virtual:notify-test",
         "--mode", "realtime", "--no-lock-memory", *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_controller_sends_stopping_when_its_run_ends(tmp_path: Path) -> None:
    reader = Reader(_bound(tmp_path / "n.sock"))
    proc = _controller(tmp_path / "n.sock", "--duration", "0.5")
    _, err = proc.communicate(timeout=60)
    messages = reader.stop()
    assert proc.returncode == 0, err
    assert messages[0] == b"READY=1" and b"WATCHDOG=1" in messages, messages[:3]
    assert messages[-1] == b"STOPPING=1" and messages.count(b"STOPPING=1") == 1


def test_controller_sends_stopping_on_sigterm(tmp_path: Path) -> None:
    """`systemctl stop`: SIGTERM mid-run, STOPPING=1, the stats written, exit 0."""
    reader = Reader(_bound(tmp_path / "n.sock"))
    stats = tmp_path / "stats.json"
    proc = _controller(tmp_path / "n.sock", "--stats-out", str(stats))
    try:
        reader.wait_for(b"WATCHDOG=1")
        assert b"STOPPING=1" not in reader.messages
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    messages = reader.stop()
    assert proc.returncode == 0, err
    assert messages[-1] == b"STOPPING=1" and stats.is_file()
