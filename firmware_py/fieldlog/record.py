"""The recorder process, `seat-log record`: the whole bus into rotated log files, with a
summary row every period.

Design (docs/FIELD-LOGGING.md). A separate process beside the controller, not a thread of it:
it sees every frame on the bus (also the ones the controller refuses, which are what a fault
analysis needs), runs at normal priority on another CPU, and a slow or full disk can never
touch the 1 kHz loop. A reader thread takes frames off the bus into a bounded queue (when it
is full, frames are dropped and counted, never waited for); a writer thread empties it into
the log files (python-can's writers, through `firmware_py.link.canlink.open_log_writer`),
syncs them every `flush_s`, rotates them by size and age, and appends a summary row to
summary.jsonl every `summary_s`.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.core.errors import ConfigError, require, require_finite_positive, require_int
from firmware_py.fieldlog.traffic import PeriodSummary
from firmware_py.link.canlink import LOG_WRITE_FORMATS, LogFileWriter, open_log_writer
from firmware_py.link.codec import FrameCodec, load_database
from firmware_py.runtime.command import write_atomic

#: Frames between two size checks of the open file: python-can's text writer answers a size
#: question by flushing its buffer, so asking at every frame would cost a write() per frame.
#: A file may pass --rotate-mb by up to this many frames.
SIZE_CHECK_FRAMES = 64

#: Default file age at rotation, by format, s. MF4 keeps the open file in asammdf until it is
#: closed (nothing of it is on disk before), so its files are closed every 10 minutes: the
#: most a power cut can take. candump and BLF are synced every --flush-s and can run an hour.
DEFAULT_ROTATE_S = {"candump": 3600.0, "blf": 3600.0, "mf4": 600.0}


@dataclass(frozen=True, slots=True)
class RecordSettings:
    """How the recorder writes; validated when built (the field names are the options')."""

    format: str = "candump"
    queue_frames: int = 65536  # about 20 s of this bus (3300 frames/s)
    rotate_bytes: int = 64 << 20
    rotate_s: float = 3600.0
    flush_s: float = 1.0
    summary_s: float = 60.0

    def __post_init__(self) -> None:
        require(self.format in LOG_WRITE_FORMATS, "format", f"one of {sorted(LOG_WRITE_FORMATS)}",
                self.format)
        require_int("queue_frames", self.queue_frames, minimum=1)
        require_int("rotate_bytes", self.rotate_bytes, minimum=1)
        for name in ("rotate_s", "flush_s", "summary_s"):
            require_finite_positive(name, getattr(self, name))


class RotatingLog:
    """Log files `seat-<UTC start>-<n>.<ext>` in `directory`, one format, rotated when the open
    file passes `rotate_bytes` or `rotate_s` and synced every `flush_s` (what a sync keeps on
    disk depends on the format: `canlink.LogFileWriter`). `clock` (monotonic seconds) decides
    age and sync; the file names carry the wall-clock time."""

    def __init__(self, directory: Path, settings: RecordSettings, channel: str = "can0", *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.directory = directory
        self.settings = settings
        self.channel = channel
        self.clock = clock
        self.files: list[Path] = []
        self._file: LogFileWriter | None = None
        self._opened = 0.0
        self._synced = 0.0
        self._since_size_check = 0

    def open(self) -> None:
        """Open the first file now (`record` does, so that a directory or temporary folder it
        cannot write is an error before the recording starts, not a count of write errors)."""
        self._open(self.clock())

    def _open(self, now: float) -> None:
        self.close()
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(time.time()))
        ext = LOG_WRITE_FORMATS[self.settings.format]
        path = self.directory / f"seat-{stamp}-{len(self.files):04d}{ext}"
        self._file = open_log_writer(path, self.settings.format, channel=self.channel)
        self.files.append(path)
        self._opened = self._synced = now
        self._since_size_check = 0

    def _due_for_rotation(self, now: float) -> bool:
        assert self._file is not None
        if now - self._opened >= self.settings.rotate_s:
            return True
        self._since_size_check += 1
        if self._since_size_check < SIZE_CHECK_FRAMES:
            return False
        self._since_size_check = 0
        return self._file.size_bytes() >= self.settings.rotate_bytes

    def write(self, timestamp_s: float, frame_id: int, data: bytes,
              is_extended_id: bool = False) -> None:
        now = self.clock()
        if self._file is None or self._due_for_rotation(now):
            self._open(now)
        assert self._file is not None
        self._file.write(timestamp_s, frame_id, data, is_extended_id=is_extended_id)

    def maybe_sync(self, force: bool = False) -> None:
        """Sync the open file if `flush_s` has passed since the last sync (or `force`)."""
        now = self.clock()
        if self._file is not None and (force or now - self._synced >= self.settings.flush_s):
            self._file.sync()
            self._synced = now

    def close(self) -> None:
        """Close the open file; one that got no frame (the logger stopped before any traffic)
        is removed, so a log directory holds no file that `summarize` would refuse."""
        if self._file is not None:
            self._file.close()
            if self._file.frames == 0:
                self._file.path.unlink()
                self.files.remove(self._file.path)
            self._file = None


Frame = tuple[float, int, bytes, bool]  # timestamp s, identifier, data, is_extended_id


class Recorder:
    """Reader thread (bus -> bounded queue) and writer thread (queue -> files, summaries).

    `bus` is an open python-can bus (`canlink.open_bus`) or anything with its `recv(timeout)`.
    Error and remote frames are not logged (counted as `skipped`).
    """

    def __init__(self, bus: Any, directory: Path, settings: RecordSettings | None = None, *,
                 channel: str = "can0", clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = bus
        self.settings = settings or RecordSettings()
        self.clock = clock
        self.queue: queue.Queue[Frame | None] = queue.Queue(self.settings.queue_frames)
        self.log = RotatingLog(directory, self.settings, channel, clock=clock)
        self.codec = FrameCodec(load_database())
        self.summary = PeriodSummary()
        self.summary_path = directory / "summary.jsonl"
        self.received = 0
        self.skipped = 0
        self.dropped = 0
        self.written = 0
        self.write_errors = 0
        self.last_write_error: str | None = None
        self.running = True
        self._threads = [threading.Thread(target=self._read, name="seat-log-rx", daemon=True),
                         threading.Thread(target=self._write, name="seat-log-wr", daemon=True)]

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self.running = False
        self._threads[0].join(5)
        self.queue.put(None)  # the writer's end marker (blocking: the reader has stopped)
        self._threads[1].join(60)  # an MF4 file is written whole at close

    def _read(self) -> None:
        while self.running:
            try:
                msg = self.bus.recv(timeout=0.2)
            except Exception:  # noqa: BLE001 - a bus error is counted, the logger goes on
                time.sleep(0.01)
                continue
            if msg is None:
                continue
            self.received += 1
            if msg.is_error_frame or msg.is_remote_frame:
                self.skipped += 1
                continue
            try:
                self.queue.put_nowait((msg.timestamp or time.time(), msg.arbitration_id,
                                       bytes(msg.data), bool(msg.is_extended_id)))
            except queue.Full:
                self.dropped += 1

    def _write(self) -> None:
        next_summary = self.clock() + self.settings.summary_s
        while True:
            try:
                item = self.queue.get(timeout=0.2)
            except queue.Empty:
                item = (0.0, -1, b"", False)  # nothing this time: only sync and summarize
            if item is None:
                break
            t, frame_id, data, extended = item
            try:
                if frame_id >= 0:
                    self.log.write(t, frame_id, data, extended)
                    self.written += 1
                self.log.maybe_sync()
            except OSError as err:  # a full or failing disk: counted, the bus is still read
                self.write_errors += 1
                self.last_write_error = f"{type(err).__name__}: {err}"
            if frame_id >= 0:
                self.summary.period.add(None if extended else self.codec.decode(frame_id, data))
            if self.clock() >= next_summary:
                next_summary += self.settings.summary_s
                self._summarize()
        self.log.close()
        self._summarize(last=True)

    def _summarize(self, last: bool = False) -> None:
        row = {"time": round(time.time(), 3), **self.summary.close_period(last=last),
               "dropped_total": self.dropped, "files": len(self.log.files),
               "received_total": self.received, "written_total": self.written}
        with self.summary_path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def stats(self) -> dict[str, Any]:
        """What recorder.json holds."""
        return {"format": self.settings.format, "received": self.received,
                "written": self.written, "dropped": self.dropped, "skipped": self.skipped,
                "write_errors": self.write_errors, "last_write_error": self.last_write_error,
                "files": [str(f) for f in self.log.files]}


def record(bus: Any, directory: Path, settings: RecordSettings, *, channel: str,
           stop: threading.Event, duration_s: float | None = None) -> dict[str, Any]:
    """Record `bus` into `directory` until `stop` is set (or `duration_s` has passed); writes
    recorder.json and returns its content.

    Raises:
        ConfigError: `directory` is not a directory.
        CanLinkError: the first log file cannot be created.
    """
    if not directory.is_dir():
        raise ConfigError(f"log directory {directory}: not a directory")
    rec = Recorder(bus, directory, settings, channel=channel)
    rec.log.open()
    rec.start()
    try:
        stop.wait(duration_s)
    finally:
        rec.stop()
    stats = rec.stats()
    write_atomic(directory / "recorder.json", json.dumps(stats, indent=2) + "\n")
    return stats
