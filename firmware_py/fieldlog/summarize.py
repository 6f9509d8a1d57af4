"""The offline summarizer, `seat-log summarize`: the comfort metrics and plots of a field log.

A log is one file or a rotated set given in time order (`LOGDIR/seat-*.log`, whose names
sort in time), in any format `can.LogReader` reads (candump .log, .asc, .blf, .mf4), read
as one stream through `firmware_py.link.canlink.read_log`. The figures are those of
seat-plant's metrics.json, taken from what the bus carries instead of the plant's truth. The
seat's own acceleration is not on the bus: it is estimated (`traffic.SeatAccelEstimator`);
the floor figure is measured.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.core.errors import ConfigError
from firmware_py.fieldlog import comfort
from firmware_py.fieldlog.traffic import FS_HZ, TrafficStats, seat_accel_estimate
from firmware_py.link.canlink import LoggedFrame, read_log
from firmware_py.link.codec import SPOOL_CMD, DecodedFrame, FrameCodec, load_database
from firmware_py.runtime.command import atomic_path, write_atomic


def check_logs(paths: Sequence[Path]) -> list[Path]:
    """The files of a log, checked before any work: each exists, has a known format and
    opens with at least one frame (its first frame is read).

    Raises:
        ConfigError: no file, or a file that is missing, of unknown format, not readable as
            its format, or without a frame (the message names the file).
        UnavailableError: an .mf4 file without asammdf.
    """
    files = [Path(p) for p in paths]
    if not files:
        raise ConfigError("no log file given")
    for path in files:
        if first_frame(path) is None:
            raise ConfigError(f"{path}: no CAN frames in this file")
    return files


def first_frame(path: Path) -> LoggedFrame | None:
    """The first frame of a log file, None if it has none (the reader is closed on return:
    the generator goes with its last reference)."""
    for frame in read_log(path):
        return frame
    return None


def log_frames(files: Sequence[Path]) -> Iterator[LoggedFrame]:
    """The frames of a set of log files, file after file (streamed).

    Raises:
        ConfigError: a file without frames, or one the reader cannot parse (named).
    """
    for path in files:
        count = 0
        for frame in read_log(path):
            count += 1
            yield frame
        if count == 0:
            raise ConfigError(f"{path}: no CAN frames in this file")


def decode(codec: FrameCodec, frame: LoggedFrame) -> object:
    """The codec's verdict on a logged frame; None for what is not a classic 11-bit data
    frame (the codec knows only those)."""
    if frame.is_extended_id or frame.is_remote_frame or frame.is_error_frame:
        return None
    return codec.decode(frame.frame_id, frame.data)


def run_figures(accel: np.ndarray, stroke: np.ndarray, settle_s: float) -> dict[str, Any]:
    """The comfort figures of a run from its base acceleration (m/s^2) and stroke (m) at
    FS_HZ: estimated seat and measured floor a_w, VDV, SEAT %, A(8), judged after
    `settle_s` (the whole run if it is shorter than twice that)."""
    seat = seat_accel_estimate(accel, stroke)
    settle = int(settle_s * FS_HZ)
    late = slice(settle, None) if accel.size > 2 * settle else slice(None)
    figures = comfort.ride_figures(seat, accel, FS_HZ, late)
    return {"duration_s": accel.size / FS_HZ, **figures,
            "comfort_band": comfort.comfort_band(figures["seat_aw_mps2"]),
            "stroke_peak_m": float(np.max(np.abs(stroke))),
            "seat_accel_method": "base accel + d2(stroke)/dt2, matched 8-sample filters "
                                 "(estimate)"}


def summarize(paths: Path | Sequence[Path], out_dir: Path,
              settle_s: float = 1.0) -> dict[str, Any]:
    """Comfort metrics and plots of one log, or of a rotated set read as one stream in the
    order given. Returns the metrics (also written to out_dir/metrics.json, whole); plots
    timeseries.png and spectrum.png when matplotlib (the bench extra) is there.

    Raises:
        ConfigError: see `check_logs`; checked before anything is written.
    """
    files = check_logs([paths] if isinstance(paths, Path) else list(paths))
    codec = FrameCodec(load_database())
    traffic = TrafficStats()
    t_cmd: list[float] = []
    cmd: list[float] = []
    for frame in log_frames(files):
        decoded = decode(codec, frame)
        traffic.add(decoded)
        if isinstance(decoded, DecodedFrame) and decoded.name == SPOOL_CMD:
            t_cmd.append(frame.timestamp_s)
            cmd.append(float(decoded.signals["SpoolCommand"]))
    accel = np.frombuffer(traffic.accel, dtype=float) if len(traffic.accel) else np.empty(0)
    stroke = np.frombuffer(traffic.stroke, dtype=float) if len(traffic.stroke) else np.empty(0)
    metrics: dict[str, Any] = {"files": [str(f) for f in files], "frames": traffic.frames,
                               "refused_frames": traffic.refused,
                               "sensor_steps": int(accel.size),
                               "sensor_steps_lost": traffic.steps_lost,
                               "commands": traffic.commands, "modes": traffic.modes,
                               "faults": traffic.faults,
                               "overrun_count": traffic.overrun_count}
    enough = accel.size >= 100
    if enough:
        metrics.update(run_figures(accel, stroke, settle_s))
    out_dir.mkdir(parents=True, exist_ok=True)
    if enough:
        _plots(out_dir, accel, seat_accel_estimate(accel, stroke), stroke, np.asarray(t_cmd),
               np.asarray(cmd))
    write_atomic(out_dir / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return metrics


def _savefig(fig: Any, path: Path) -> None:
    tmp = atomic_path(path)
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def _plots(out_dir: Path, accel: np.ndarray, seat: np.ndarray, stroke: np.ndarray,
           t_cmd: np.ndarray, cmd: np.ndarray) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # the bench extra is not installed: metrics only
        return
    t = np.arange(accel.size) / FS_HZ
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=False)
    ax[0].plot(t, accel, lw=0.5, label="base (measured)")
    ax[0].plot(t, seat, lw=0.5, label="seat (estimated)")
    ax[0].set_ylabel("accel [m/s^2]")
    ax[0].legend(loc="upper right")
    ax[1].plot(t, stroke * 1e3, lw=0.6)
    ax[1].set_ylabel("stroke [mm]")
    if t_cmd.size:
        ax[2].plot(t_cmd - t_cmd[0], cmd * 1e3, lw=0.6)
    ax[2].set_ylabel("spool command [mm]")
    ax[2].set_xlabel("time [s]")
    fig.tight_layout()
    _savefig(fig, out_dir / "timeseries.png")
    plt.close(fig)
    f = np.logspace(-0.5, 2, 200)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, x in (("base", accel), ("seat (est.)", seat)):
        spec = np.abs(np.fft.rfft(x - x.mean())) ** 2
        freqs = np.fft.rfftfreq(x.size, 1 / FS_HZ)
        ax.loglog(freqs[1:], spec[1:] / x.size, lw=0.5, label=name)
    ax.set_xlim(f[0], f[-1])
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("power [(m/s^2)^2/bin]")
    ax.legend()
    fig.tight_layout()
    _savefig(fig, out_dir / "spectrum.png")
    plt.close(fig)
