"""seat-log: the field logger beside the controller, and the offline summary of its logs.

    seat-log record --bus socketcan:can0 --dir /var/log/seat-log     (or --config FILE)
    seat-log summarize FILE.log [FILE.log ...] --out DIR

Design (docs/FIELD-LOGGING.md). `record` is a separate process (systemd/seat-log.service),
not a thread of the controller: it sees every frame on the bus (also the ones the controller
refuses, which are what a fault analysis needs), runs at normal priority on another CPU, and a
slow or full disk can never touch the 1 kHz loop. Inside it, a reader thread takes frames off
the bus into a bounded queue (`--queue` frames; when full, frames are dropped and counted,
never waited for) and a writer thread empties it:

* format: candump log (`(1700000000.123456) can0 100#0102...`), one line a frame, read by
  python-can's `can.LogReader`, `cantools decode` and `canplayer`;
* rotation: a new file when the current one passes `--rotate-mb` or `--rotate-s`;
* flush: every `--flush-s` (1 s) the file is flushed and fsync'ed, so a power cut loses at
  most that much;
* summary: every `--summary-s` (60 s) a JSON line in summary.jsonl: frames, drops, floor and
  estimated seat a_w of the minute and VDV so far, modes and fault codes seen in the status
  frames, the controller's overrun count, lost sensor steps, refused frames.

`summarize` turns a log (one file, or a rotated set given in order: `DIR/seat-*.log`, whose
names sort in time) into the comfort metrics of a run (as seat-plant's metrics.json, from
what the bus carries) and plots. The seat's own acceleration is not on the bus: it is
estimated as base acceleration + d^2(stroke)/dt^2 (`seat_accel_estimate`), which is noisy
and low-passed; the floor figure is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from firmware_py.core.errors import SeatError
from firmware_py.core.signals import FaultCode, Mode
from firmware_py.fieldlog import comfort
from firmware_py.link.codec import (
    CTRL_STATUS,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    DecodedFrame,
    FrameCodec,
    load_database,
)
from firmware_py.runtime.timing import CONTROL_RATE_HZ

FS_HZ = CONTROL_RATE_HZ  # one sensor reading per plant step
_LINE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{3,8})#([0-9A-Fa-f]*)\s*$")


# --- candump log format -----------------------------------------------------------------------
def format_line(timestamp_s: float, channel: str, frame_id: int, data: bytes) -> str:
    """One frame as a candump -l line (11-bit ids as 3 hex digits, 29-bit as 8)."""
    ident = f"{frame_id:03X}" if frame_id <= 0x7FF else f"{frame_id:08X}"
    return f"({timestamp_s:.6f}) {channel} {ident}#{data.hex().upper()}\n"


def parse_line(line: str) -> tuple[float, int, bytes] | None:
    """(timestamp, id, data) of a candump log line, None for anything else."""
    m = _LINE.match(line)
    if m is None or len(m.group(4)) % 2:
        return None
    return float(m.group(1)), int(m.group(3), 16), bytes.fromhex(m.group(4))


# --- the per-minute summary ---------------------------------------------------------------------
def seat_accel_estimate(sprung_accel: np.ndarray, stroke: np.ndarray,
                        smooth: int = 8) -> np.ndarray:
    """Seat acceleration from what the bus carries: a_base + d^2(stroke)/dt^2, m/s^2.

    The seat's acceleration is a small difference of two large ones (the base moves, the seat
    is isolated from it), so both terms must see the same filter. The stroke is smoothed by
    a centred `smooth`-sample moving average and twice differenced over +-`smooth` samples;
    a second difference over h is the second derivative seen through a triangle of half-width
    h, so the base acceleration gets the same moving average and that triangle. Together a
    low pass near FS / (2 smooth) (about 60 Hz at 8): the stroke's 5 um resolution and noise
    would swamp a one-sample second difference.
    """
    n = stroke.size
    k = smooth
    if n < 8 * k:
        return sprung_accel.astype(float).copy()
    box = np.ones(k) / k
    s = np.convolve(stroke, box, mode="same")
    h = k / FS_HZ
    dd = np.zeros(n)
    dd[k:-k] = (s[2 * k:] - 2.0 * s[k:-k] + s[:-2 * k]) / h**2
    triangle = np.convolve(np.ones(k), np.ones(k)) / k**2  # 2k-1 taps, sum 1
    base = np.convolve(np.convolve(sprung_accel, box, mode="same"), triangle, mode="same")
    out = base + dd
    edge = 2 * k  # the filters' edges are biased: hold the first and last good value
    out[:edge] = out[edge]
    out[-edge:] = out[-edge - 1]
    return out


@dataclass
class TrafficStats:
    """What the frames of a period say; `add` takes decoded or refused frames."""

    frames: int = 0
    refused: int = 0
    commands: int = 0
    modes: dict[str, int] = field(default_factory=dict)
    faults: dict[str, int] = field(default_factory=dict)
    overrun_count: int = 0
    steps_lost: int = 0
    _last_step: int | None = None
    # the newest SENSORS_A not yet paired with its SENSORS_B: (PlantStep % 16, accel)
    _a: tuple[int, float] | None = None
    accel: list[float] = field(default_factory=list)
    stroke: list[float] = field(default_factory=list)

    def add(self, frame: object) -> None:
        self.frames += 1
        if not isinstance(frame, DecodedFrame):
            self.refused += 1
            return
        s = frame.signals
        if frame.name == SENSORS_A:
            step = int(s["PlantStep"])
            if self._last_step is not None:
                gap = (step - self._last_step) % 65536
                if 1 < gap < 32768:
                    self.steps_lost += gap - 1
            self._last_step = step
            self._a = (step % 16, float(s["SprungAccel"]))
        elif frame.name == SENSORS_B:
            if self._a is not None and self._a[0] == int(s["PlantStepLow"]):
                self.accel.append(self._a[1])
                self.stroke.append(float(s["Stroke"]))
                self._a = None
        elif frame.name == SPOOL_CMD:
            self.commands += 1
        elif frame.name == CTRL_STATUS:
            mode = _name(Mode, int(s["Mode"]))
            fault = _name(FaultCode, int(s["FaultCode"]))
            self.modes[mode] = self.modes.get(mode, 0) + 1
            if fault != "NONE":
                self.faults[fault] = self.faults.get(fault, 0) + 1
            self.overrun_count = int(s["OverrunCount"])


def _name(enum_type: type, value: int) -> str:
    try:
        return enum_type(value).name  # type: ignore[call-arg, no-any-return]
    except ValueError:
        return str(value)


class Summary:
    """Per-period totals plus running comfort totals (a_w of the period, VDV so far)."""

    def __init__(self) -> None:
        self.floor = comfort.ComfortAccumulator(FS_HZ)
        self.seat_total = comfort.ComfortAccumulator(FS_HZ)
        self.period = TrafficStats()
        self.started = time.time()

    def record(self, dropped: int, files: int) -> dict[str, Any]:
        p = self.period
        accel = np.asarray(p.accel, dtype=float)
        seat = seat_accel_estimate(accel, np.asarray(p.stroke, dtype=float))
        minute = comfort.ComfortAccumulator(FS_HZ)
        if accel.size:
            self.floor.update(accel)
            self.seat_total.update(seat)
            minute.update(seat)
        row = {"time": round(time.time(), 3), "frames": p.frames, "refused": p.refused,
               "dropped_total": dropped, "files": files, "commands": p.commands,
               "sensor_steps": int(accel.size), "sensor_steps_lost": p.steps_lost,
               "seat_aw_mps2_period": round(minute.a_w, 5),
               "seat_vdv_so_far": round(self.seat_total.vdv, 5),
               "floor_aw_mps2_so_far": round(self.floor.a_w, 5),
               "modes": p.modes, "faults": p.faults, "overrun_count": p.overrun_count}
        last = p._last_step
        self.period = TrafficStats(_last_step=last)
        return row


# --- record ---------------------------------------------------------------------------------
class LogWriter:
    """Candump log files in `directory`, rotated by size and age, flushed every flush_s."""

    def __init__(self, directory: Path, channel: str, rotate_bytes: int, rotate_s: float,
                 flush_s: float) -> None:
        self.directory = directory
        self.channel = channel
        self.rotate_bytes = rotate_bytes
        self.rotate_s = rotate_s
        self.flush_s = flush_s
        self.files: list[Path] = []
        self._fh: IO[str] | None = None
        self._opened = 0.0
        self._flushed = 0.0
        self._bytes = 0
        directory.mkdir(parents=True, exist_ok=True)

    def _open(self, now: float) -> None:
        self.close()
        # the name carries the wall-clock time (UTC); `now` is the frame clock used for rotation
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(time.time()))
        path = self.directory / f"seat-{stamp}-{len(self.files):04d}.log"
        self._fh = path.open("w", encoding="ascii", buffering=1 << 16)
        self.files.append(path)
        self._opened = self._flushed = now
        self._bytes = 0

    def write(self, timestamp_s: float, frame_id: int, data: bytes) -> None:
        now = time.monotonic()
        if self._fh is None or self._bytes >= self.rotate_bytes or (
                now - self._opened >= self.rotate_s):
            self._open(now)
        line = format_line(timestamp_s, self.channel, frame_id, data)
        assert self._fh is not None
        self._fh.write(line)
        self._bytes += len(line)

    def maybe_flush(self, force: bool = False) -> None:
        now = time.monotonic()
        if self._fh is not None and (force or now - self._flushed >= self.flush_s):
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._flushed = now

    def close(self) -> None:
        if self._fh is not None:
            self.maybe_flush(force=True)
            self._fh.close()
            self._fh = None


class Recorder:
    """Reader thread (bus -> bounded queue) and writer thread (queue -> files, summaries)."""

    def __init__(self, bus: Any, directory: Path, *, channel: str = "can0",
                 queue_frames: int = 65536, rotate_bytes: int = 64 << 20,
                 rotate_s: float = 3600.0, flush_s: float = 1.0,
                 summary_s: float = 60.0) -> None:
        self.bus = bus
        self.queue: queue.Queue[tuple[float, int, bytes] | None] = queue.Queue(queue_frames)
        self.writer = LogWriter(directory, channel, rotate_bytes, rotate_s, flush_s)
        self.codec = FrameCodec(load_database())
        self.summary = Summary()
        self.summary_path = directory / "summary.jsonl"
        self.summary_s = summary_s
        self.received = 0
        self.dropped = 0
        self.written = 0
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
        self._threads[1].join(30)

    def _read(self) -> None:
        while self.running:
            try:
                msg = self.bus.recv(timeout=0.2)
            except Exception:  # noqa: BLE001 - a bus error is counted, the logger goes on
                time.sleep(0.01)
                continue
            if msg is None or msg.is_error_frame:
                continue
            self.received += 1
            try:
                self.queue.put_nowait((msg.timestamp or time.time(), msg.arbitration_id,
                                       bytes(msg.data)))
            except queue.Full:
                self.dropped += 1

    def _write(self) -> None:
        next_summary = time.monotonic() + self.summary_s
        while True:
            try:
                item = self.queue.get(timeout=0.2)
            except queue.Empty:
                item = (0.0, -1, b"")  # nothing this time: only flush and summarize
            if item is None:
                break
            if item[1] >= 0:
                t, frame_id, data = item
                self.writer.write(t, frame_id, data)
                self.written += 1
                self.summary.period.add(self.codec.decode(frame_id, data))
            self.writer.maybe_flush()
            if time.monotonic() >= next_summary:
                next_summary += self.summary_s
                self._summarize()
        self._summarize()
        self.writer.close()

    def _summarize(self) -> None:
        row = self.summary.record(self.dropped, len(self.writer.files))
        row.update(received_total=self.received, written_total=self.written)
        with self.summary_path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def record(args: argparse.Namespace) -> int:
    from firmware_py.link.canlink import open_bus
    from firmware_py.runtime.config import load_config

    bus_spec, log_dir = args.bus, args.dir
    if args.config is not None:
        cfg = load_config(args.config)
        bus_spec = bus_spec or cfg.bus
        log_dir = log_dir or (Path(cfg.log_dir) if cfg.log_dir else None)
    if not bus_spec or log_dir is None:
        print("seat-log record: needs --bus and --dir (or a --config with bus and log_dir)",
              file=sys.stderr)
        return 2
    if args.priority is not None:
        from firmware_py.runtime.timing import setup_realtime

        rt = setup_realtime(args.priority, None, lock_memory=False, freeze_gc=False)
        print(f"seat-log: real-time: {rt.summary()}", file=sys.stderr, flush=True)
    bus = open_bus(bus_spec)
    channel = bus_spec.split(":", 1)[-1] if bus_spec.startswith("socketcan:") else "can0"
    rec = Recorder(bus, Path(log_dir), channel=channel, queue_frames=args.queue,
                   rotate_bytes=int(args.rotate_mb * (1 << 20)), rotate_s=args.rotate_s,
                   flush_s=args.flush_s, summary_s=args.summary_s)
    stop = threading.Event()

    import signal

    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    rec.start()
    print(f"seat-log: recording {bus_spec} to {log_dir}", file=sys.stderr, flush=True)
    stop.wait(args.duration)
    rec.stop()
    bus.shutdown()
    stats = {"received": rec.received, "written": rec.written, "dropped": rec.dropped,
             "files": [str(f) for f in rec.writer.files]}
    (Path(log_dir) / "recorder.json").write_text(json.dumps(stats, indent=2) + "\n")
    print(f"seat-log: {rec.written} frames written, {rec.dropped} dropped, "
          f"{len(rec.writer.files)} files", file=sys.stderr)
    return 0


# --- summarize --------------------------------------------------------------------------------
def read_log(paths: Path | Sequence[Path]) -> Iterator[tuple[float, int, bytes]]:
    """Frames of candump logs, file after file (lines that are not frames are skipped).
    A generator: an hour's log (11 M frames) is never held as frames in memory."""
    for path in [paths] if isinstance(paths, Path) else paths:
        with path.open(encoding="ascii", errors="replace") as fh:
            for line in fh:
                item = parse_line(line)
                if item is not None:
                    yield item


def summarize(paths: Path | Sequence[Path], out_dir: Path,
              settle_s: float = 1.0) -> dict[str, Any]:
    """Comfort metrics and plots of one log, or of a rotated set read as one stream in the
    order given (see the module docstring). Returns the metrics (also written to
    out_dir/metrics.json)."""
    files = [paths] if isinstance(paths, Path) else list(paths)
    if not files:
        raise SeatError("summarize: no log file given")
    for path in files:
        if not path.is_file():
            raise SeatError(f"summarize: {path}: no such log file")
    codec = FrameCodec(load_database())
    traffic = TrafficStats()
    t_cmd: list[float] = []
    cmd: list[float] = []
    for t, frame_id, data in read_log(files):
        frame = codec.decode(frame_id, data)
        traffic.add(frame)
        if isinstance(frame, DecodedFrame) and frame.name == SPOOL_CMD:
            t_cmd.append(t)
            cmd.append(float(frame.signals["SpoolCommand"]))
    accel = np.asarray(traffic.accel, dtype=float)
    stroke = np.asarray(traffic.stroke, dtype=float)
    seat = seat_accel_estimate(accel, stroke)
    late = slice(int(settle_s * FS_HZ), None) if accel.size > 2 * settle_s * FS_HZ else slice(
        None)
    metrics: dict[str, Any] = {"files": [str(f) for f in files], "frames": traffic.frames,
                               "refused_frames": traffic.refused,
                               "sensor_steps": int(accel.size),
                               "sensor_steps_lost": traffic.steps_lost,
                               "commands": traffic.commands, "modes": traffic.modes,
                               "faults": traffic.faults,
                               "overrun_count": traffic.overrun_count}
    if accel.size >= 100:
        figures = comfort.ride_figures(seat, accel, FS_HZ, late)
        metrics.update(
            duration_s=accel.size / FS_HZ, **figures,
            comfort_band=comfort.comfort_band(figures["seat_aw_mps2"]),
            stroke_peak_m=float(np.max(np.abs(stroke))),
            seat_accel_method="base accel + d2(stroke)/dt2, matched 8-sample filters "
                              "(estimate)")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    if accel.size >= 100:
        _plots(out_dir, accel, seat, stroke, np.asarray(t_cmd), np.asarray(cmd))
    return metrics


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
    fig.savefig(out_dir / "timeseries.png", dpi=110)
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
    fig.savefig(out_dir / "spectrum.png", dpi=110)
    plt.close(fig)


# --- command line -----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seat-log", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record", help="record the bus to rotated candump logs + summaries")
    r.add_argument("--bus", help="bus spec (socketcan:can0, udp_multicast:239.74.163.2)")
    r.add_argument("--dir", type=Path, help="log directory")
    r.add_argument("--config", type=Path, help="seat-controller TOML: bus and log_dir")
    r.add_argument("--queue", type=int, default=65536, help="bounded queue, frames")
    r.add_argument("--rotate-mb", type=float, default=64.0, help="new file after this size")
    r.add_argument("--rotate-s", type=float, default=3600.0, help="new file after this age")
    r.add_argument("--flush-s", type=float, default=1.0, help="flush + fsync period")
    r.add_argument("--summary-s", type=float, default=60.0, help="summary period")
    r.add_argument("--duration", type=float, help="stop after this many seconds")
    r.add_argument("--priority", type=int,
                   help="SCHED_FIFO priority of the logger (below the loop's, e.g. 50): a "
                   "starved reader loses frames in the socket's buffer on a loaded machine")
    s = sub.add_parser("summarize", help="comfort metrics and plots of a log")
    s.add_argument("files", type=Path, nargs="+", metavar="FILE",
                   help="a candump log, or a rotated set in order (DIR/seat-*.log)")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--settle-s", type=float, default=1.0)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "record":
            return record(args)
        m = summarize(args.files, args.out, args.settle_s)
    except (SeatError, OSError) as err:
        print(f"seat-log: {err}", file=sys.stderr)
        return 1
    print(json.dumps({k: v for k, v in m.items() if not isinstance(v, dict)}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
