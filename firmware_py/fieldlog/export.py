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
time stamps are seconds from it.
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


@dataclass
class _MessageSeries:
    frame_id: int
    times: array[float] = field(default_factory=lambda: array("d"))
    values: dict[str, array[float]] = field(default_factory=dict)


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
        s = series.get(message.name)
        if s is None:
            s = series[message.name] = _MessageSeries(
                message.frame_id, values={sig.name: array("d") for sig in message.signals})
        t0 = frame.timestamp_s if t0 is None else t0
        s.times.append(frame.timestamp_s)
        for name, column in s.values.items():
            column.append(float(decoded[name]))
    start = t0 if t0 is not None else 0.0
    mdf: Any = MDF(version="4.10")
    mdf.header.start_time = datetime.fromtimestamp(start, UTC)
    channels: list[str] = []
    for name, s in series.items():
        message = db.get_message_by_name(name)
        times = np.frombuffer(s.times, dtype=float) - start
        signals = []
        for sig in message.signals:
            channel = f"{name}.{sig.name}"
            signals.append(Signal(samples=np.frombuffer(s.values[sig.name], dtype=float),
                                  timestamps=times, name=channel, unit=sig.unit or "",
                                  comment=sig.comment or ""))
            channels.append(channel)
        mdf.append(signals, acq_name=name,
                   comment=f"{name} (0x{s.frame_id:03X}), decoded with the seat DBC")
    tmp = atomic_path(out)
    try:
        mdf.save(tmp, overwrite=True, compression=2)
        os.replace(tmp, out)
    finally:
        mdf.close()
        if tmp.exists():
            tmp.unlink()
    return ExportResult(out, frames, frames - skipped, skipped, tuple(channels))
