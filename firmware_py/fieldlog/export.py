"""`seat-log export`: the DBC-decoded physical signals of a field log as an MF4 file.

Every frame whose identifier is in the seat DBC and whose length matches is decoded with
cantools (scaled, no choice names), exactly as `cantools decode` shows it, and each signal
becomes one channel named `MESSAGE.Signal` with the DBC's unit and comment, in one channel
group per message with that message's own time stamps. So the file opens in asammdf's viewer
(`asammdf` GUI) and any MDF 4 tool with named, scaled channels, no DBC needed. The E2E checks
are not applied: the log is the bus, and a frame with a bad CRC is exported with its CRC
channel showing it. Frames of other identifiers, lengths, or that are not classic data
frames are counted and left out.

Time: the file's start time (MDF header) is the first frame's time stamp, UTC; the channel
time stamps are seconds from it. Streamed: each message's frames go to asammdf
`CHUNK_FRAMES` at a time.
"""

from __future__ import annotations

import os
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.core.errors import UnavailableError
from firmware_py.fieldlog.summarize import check_logs, log_frames
from firmware_py.link.canlink import MF4_EXTRA_HINT
from firmware_py.link.codec import load_database
from firmware_py.runtime.command import atomic_path


def require_asammdf() -> None:
    """Raises UnavailableError (one line, with the extra to install) without asammdf."""
    try:
        import asammdf  # noqa: F401
    except ImportError as err:
        raise UnavailableError(f"export: {MF4_EXTRA_HINT}") from err


#: Frames of one message gathered before they are handed to asammdf: the export is streamed,
#: its memory bounded by this (times the messages and signals), not by the log's length.
CHUNK_FRAMES = 65536


@dataclass
class _MessageSeries:
    """One message's channel group: its frames not yet handed to asammdf."""

    message: Any  # the cantools message
    group: int | None = None  # asammdf's group index once the first chunk is in
    times: array[float] = field(default_factory=lambda: array("d"))
    values: dict[str, array[float]] = field(default_factory=dict)

    def add(self, time_s: float, decoded: Any) -> None:
        self.times.append(time_s)
        for name, column in self.values.items():
            column.append(float(decoded[name]))

    def flush(self, mdf: Any, signal_type: Any) -> None:
        """Hand the gathered frames to `mdf` (the first time as a new channel group)."""
        if not self.times:
            return
        times = np.array(self.times, dtype=float)
        columns = [np.array(self.values[sig.name], dtype=float) for sig in self.message.signals]
        if self.group is None:
            name = self.message.name
            self.group = mdf.append(
                [signal_type(samples=column, timestamps=times, name=f"{name}.{sig.name}",
                             unit=sig.unit or "", comment=sig.comment or "")
                 for sig, column in zip(self.message.signals, columns, strict=True)],
                acq_name=name,
                comment=f"{name} (0x{self.message.frame_id:03X}), decoded with the seat DBC")
        else:
            mdf.extend(self.group, [(times, None), *((column, None) for column in columns)])
        self.times = array("d")
        self.values = {name: array("d") for name in self.values}


@dataclass(frozen=True, slots=True)
class ExportResult:
    out: Path
    frames: int
    exported: int
    skipped: int
    channels: tuple[str, ...]


def export(paths: Sequence[Path], out: Path) -> ExportResult:
    """Decode the log (one file or a rotated set in time order) and write `out` (.mf4) whole.

    Raises:
        ConfigError: a log file is missing, unreadable or without frames (checked first).
        UnavailableError: asammdf (the `mf4` extra) is not installed.
    """
    require_asammdf()
    from asammdf import MDF, Signal

    files = check_logs(paths)
    db = load_database()
    by_id = {m.frame_id: m for m in db.messages}
    series: dict[str, _MessageSeries] = {}
    frames = skipped = 0
    t0: float | None = None
    mdf: Any = MDF(version="4.10")
    try:
        for frame in log_frames(files):
            frames += 1
            message = None if (frame.is_extended_id or frame.is_remote_frame
                               or frame.is_error_frame) else by_id.get(frame.frame_id)
            if message is None or len(frame.data) != message.length:
                skipped += 1
                continue
            try:
                decoded: Any = message.decode(frame.data, decode_choices=False, scaling=True)
            except Exception:  # noqa: BLE001 - cantools raises several types for a bad payload
                skipped += 1
                continue
            if t0 is None:
                t0 = frame.timestamp_s
                mdf.header.start_time = datetime.fromtimestamp(t0, UTC)
            s = series.get(message.name)
            if s is None:
                s = series[message.name] = _MessageSeries(
                    message, values={sig.name: array("d") for sig in message.signals})
            s.add(frame.timestamp_s - t0, decoded)
            if len(s.times) >= CHUNK_FRAMES:
                s.flush(mdf, Signal)
        for s in series.values():
            s.flush(mdf, Signal)
        channels = [f"{name}.{sig.name}" for name, s in series.items()
                    for sig in s.message.signals]
        tmp = atomic_path(out)
        try:
            mdf.save(tmp, overwrite=True, compression=2)
            os.replace(tmp, out)
        finally:
            if tmp.exists():
                tmp.unlink()
    finally:
        mdf.close()
    return ExportResult(out, frames, frames - skipped, skipped, tuple(channels))
