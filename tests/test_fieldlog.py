"""Field logging: the recorder writes candump, BLF and MF4 through python-can's writers (a round
trip per format through can.LogReader, and asammdf for MF4), rotation and sync, a bounded queue
that drops (and counts) instead of blocking, per-minute summaries whose Wk filter keeps its
state, `seat-log summarize` on every format (and its refusals), `seat-log export` to MF4, and a
HIL run whose log holds every frame the two processes sent."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from hil_util import Sleep, Start, Wait, WaitLine, hil_skip_reason, paper_controller, run_hil

from firmware_py.core.signals import STEP_MODULUS, Measurements
from firmware_py.fieldlog import cli, comfort
from firmware_py.fieldlog.record import Recorder, RecordSettings, RotatingLog
from firmware_py.fieldlog.summarize import run_figures, summarize
from firmware_py.fieldlog.traffic import (
    PeriodSummary,
    SeatAccelEstimator,
    seat_accel_estimate,
)
from firmware_py.link import canlink
from firmware_py.link.canlink import open_bus, open_log_writer, read_log
from firmware_py.link.codec import FrameCodec, load_database

CODEC = FrameCodec(load_database())
DBC = Path(__file__).resolve().parents[1] / "dbc" / "seat.dbc"
FORMATS = ("candump", "blf", "mf4")
EXT = canlink.LOG_WRITE_FORMATS
T0 = 1.7e9


def sensor_frames(n: int, accel_amp: float = 1.0, f_hz: float = 4.0,
                  stroke_amp_m: float = 0.0) -> list[tuple[int, bytes]]:
    out = []
    for k in range(n):
        phase = 2 * math.pi * f_hz * k / 1e3
        m = Measurements(sprung_accel_mps2=accel_amp * math.sin(phase), roll_rad=0.0,
                         spool_position_m=0.0, pressure_drop_pa=0.0,
                         stroke_m=stroke_amp_m * math.sin(phase + 0.5))
        out.extend(CODEC.encode_sensors(m, k % STEP_MODULUS, k % 15))
    return out


def write_log(path: Path, frames: list[tuple[int, bytes]], t0: float = T0,
              fmt: str = "candump") -> None:
    """A log file written by the recorder's own writer (python-can's, through canlink)."""
    w = open_log_writer(path, fmt)
    for i, (frame_id, data) in enumerate(frames):
        w.write(t0 + i * 5e-4, frame_id, data)
    w.close()


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class ListBus:
    """Frames to hand out, then nothing."""

    def __init__(self, frames: list[tuple[int, bytes]], on_empty: object = None) -> None:
        self.msgs = [can.Message(arbitration_id=i, data=d, is_extended_id=False,
                                 timestamp=T0 + k * 5e-4) for k, (i, d) in enumerate(frames)]
        self.on_empty = on_empty

    def recv(self, timeout: float) -> can.Message | None:
        if self.msgs:
            return self.msgs.pop(0)
        if callable(self.on_empty):
            self.on_empty()
        time.sleep(0.001)
        return None


def run_recorder(rec: Recorder, n_frames: int) -> None:
    rec.start()
    deadline = time.monotonic() + 30
    while rec.written < n_frames and time.monotonic() < deadline:
        time.sleep(0.01)
    rec.stop()


# --- formats: a round trip each -----------------------------------------------------------------
def test_fieldlog_reaches_python_can_only_through_canlink() -> None:
    """The architecture's rule (only firmware_py/link/canlink.py imports `can`), for this room:
    its writers and readers are canlink's `open_log_writer` and `read_log`."""
    import ast

    room = Path(cli.__file__).parent
    offenders = []
    for path in sorted(room.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "can" or n.startswith("can.") for n in names):
                offenders.append(path.name)
    assert offenders == []


def test_cli_formats_are_the_link_formats() -> None:
    assert cli.FORMATS == tuple(canlink.LOG_WRITE_FORMATS) == FORMATS


@pytest.mark.parametrize("fmt", FORMATS)
def test_recorder_round_trip_over_a_virtual_bus(tmp_path: Path, fmt: str) -> None:
    """The real recorder on a python-can virtual bus -> file -> can.LogReader (and asammdf for
    MF4): the same frames, ids, data, flags and time stamps within a microsecond."""
    channel = f"seat-log-{uuid.uuid4().hex}"
    rx = open_bus(f"virtual:{channel}")
    tx = open_bus(f"virtual:{channel}", preserve_timestamps=True)
    frames = sensor_frames(300) + [(0x1ABCDE, b"\x01\x02\x03")]  # and one 29-bit frame
    # sub-microsecond parts: the formats keep microseconds (candump), ns (BLF), f8 (MF4)
    stamps = [T0 + 12.5 + k * 3.3e-4 + 1.7e-7 for k in range(len(frames))]
    rec = Recorder(rx, tmp_path, RecordSettings(format=fmt, flush_s=0.05, summary_s=0.5))
    rec.start()
    for (frame_id, data), stamp in zip(frames, stamps, strict=True):
        tx.send(can.Message(arbitration_id=frame_id, data=data, timestamp=stamp,
                            is_extended_id=frame_id > 0x7FF))
    deadline = time.monotonic() + 30
    while rec.written < len(frames) and time.monotonic() < deadline:
        time.sleep(0.01)
    rec.stop()
    tx.shutdown()
    rx.shutdown()
    assert rec.dropped == 0 and rec.written == len(frames)
    files = rec.log.files
    assert len(files) == 1 and files[0].suffix == EXT[fmt]
    got = list(read_log(files[0]))  # through can.LogReader
    assert [(f.frame_id, f.data, f.is_extended_id) for f in got] == [
        (i, d, i > 0x7FF) for i, d in frames]
    assert max(abs(f.timestamp_s - s) for f, s in zip(got, stamps, strict=True)) < 1e-6
    if fmt == "mf4":  # and asammdf itself sees a bus logging file with these frames
        from asammdf import MDF

        with MDF(files[0]) as mdf:
            ids = mdf.get("CAN_DataFrame.ID").samples.astype(int) & 0x1FFFFFFF
            assert list(ids) == [i for i, _ in frames]
            lengths = mdf.get("CAN_DataFrame.DataLength").samples
            payload = mdf.get("CAN_DataFrame.DataBytes").samples
            assert bytes(payload[0][:lengths[0]]) == frames[0][1]
    rows = [json.loads(x) for x in (tmp_path / "summary.jsonl").read_text().splitlines()]
    assert sum(r["sensor_steps"] for r in rows) == 300 and sum(r["refused"] for r in rows) == 1


def test_candump_log_opens_in_cantools_and_can_utils(tmp_path: Path) -> None:
    path = tmp_path / "a.log"
    write_log(path, sensor_frames(5))
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DBC)],
                          stdin=path.open(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("SEAT_SENSORS_A(") == 5 and "SprungAccel:" in proc.stdout
    if shutil.which("log2asc") is None:  # can-utils (scripts/ci-system-deps.sh installs it)
        pytest.skip("can-utils' log2asc is not installed")
    # log2asc parses lines with canplayer's parser: the direction field python-can adds is read
    asc = subprocess.run(["log2asc", "-I", str(path), "can0"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert asc.count(" Rx ") == 10


# --- rotation, sync, the queue ------------------------------------------------------------------
@pytest.mark.parametrize("fmt", FORMATS)
def test_record_rotates_by_size_and_keeps_every_frame(tmp_path: Path, fmt: str) -> None:
    frames = sensor_frames(1000)
    limit = 20_000
    rec = Recorder(ListBus(frames), tmp_path,
                   RecordSettings(format=fmt, rotate_bytes=limit, flush_s=0.05, summary_s=0.2))
    run_recorder(rec, len(frames))
    files = rec.log.files
    assert len(files) >= 3 and sorted(tmp_path.glob("seat-*")) == files
    if fmt == "candump":  # text: the file is what was counted, within SIZE_CHECK_FRAMES lines
        assert all(f.stat().st_size <= limit + 64 * 60 for f in files)
    read = [(f.frame_id, f.data) for path in files for f in read_log(path)]
    assert read == frames and rec.dropped == 0
    rows = [json.loads(x) for x in (tmp_path / "summary.jsonl").read_text().splitlines()]
    assert sum(r["sensor_steps"] for r in rows) == 1000
    assert rows[-1]["floor_aw_mps2_so_far"] > 0 and rows[-1]["dropped_total"] == 0
    stats = json.loads(json.dumps(rec.stats()))
    assert stats["written"] == 2000 and stats["files"] == [str(f) for f in files]


def test_writer_rotates_by_age(tmp_path: Path) -> None:
    clock = FakeClock()
    log = RotatingLog(tmp_path, RecordSettings(rotate_s=60.0), clock=clock)
    for k in range(3):
        log.write(T0 + k, 0x100, bytes(8))
        log.write(T0 + k + 0.5, 0x101, bytes(8))
        clock.now += 61.0
    log.close()
    assert len(log.files) == 3
    assert [len(list(read_log(f))) for f in log.files] == [2, 2, 2]


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_file_without_frames_is_not_left_behind(tmp_path: Path, fmt: str) -> None:
    log = RotatingLog(tmp_path, RecordSettings(format=fmt))
    log.open()  # as `record` does before the first frame
    assert len(list(tmp_path.iterdir())) == 1
    log.close()
    assert log.files == [] and list(tmp_path.iterdir()) == []


def test_candump_sync_puts_the_lines_on_disk(tmp_path: Path) -> None:
    clock = FakeClock()
    log = RotatingLog(tmp_path, RecordSettings(flush_s=1.0), clock=clock)
    log.write(T0, 0x100, bytes(8))
    log.maybe_sync()  # not due yet
    assert log.files[0].read_text() == ""  # in python-can's buffer: a power cut loses it
    clock.now += 1.0
    log.maybe_sync()
    assert len(list(read_log(log.files[0]))) == 1  # what a power cut would leave
    log.close()


def test_blf_sync_leaves_a_complete_file_on_disk(tmp_path: Path) -> None:
    clock = FakeClock()
    log = RotatingLog(tmp_path, RecordSettings(format="blf", flush_s=1.0), clock=clock)
    frames = sensor_frames(100)
    for k, (frame_id, data) in enumerate(frames):
        log.write(T0 + k * 1e-3, frame_id, data)
    snapshot = tmp_path / "cut.blf"
    shutil.copy(log.files[0], snapshot)  # a power cut now: the open container is lost
    assert snapshot.stat().st_size == 0  # (the header too: it sits in the file's buffer)
    clock.now += 1.0
    log.maybe_sync()
    shutil.copy(log.files[0], snapshot)  # a power cut after the sync
    assert [(f.frame_id, f.data) for f in read_log(snapshot)] == frames
    assert can.BLFReader(str(snapshot)).object_count == len(frames)  # the header is current
    log.close()
    assert can.BLFReader(str(log.files[0])).object_count == len(frames)


def test_full_queue_drops_and_counts_never_blocks(tmp_path: Path) -> None:
    rec = Recorder(ListBus(sensor_frames(50)), tmp_path, RecordSettings(queue_frames=10))
    rec.bus.on_empty = lambda: setattr(rec, "running", False)
    reader = threading.Thread(target=rec._read)  # the writer is not running: a stuck disk
    reader.start()
    reader.join(5)
    assert not reader.is_alive()  # the reader finished although nobody emptied the queue
    assert rec.received == 100 and rec.dropped == 90 and rec.queue.qsize() == 10


# --- summaries ---------------------------------------------------------------------------------
@pytest.mark.parametrize("chunk", [1, 7, 1000, 4096])
def test_seat_estimate_streamed_equals_the_whole_record(chunk: int) -> None:
    rng = np.random.default_rng(3)
    n = 9000
    accel, stroke = rng.normal(size=n), np.cumsum(rng.normal(size=n)) * 1e-5
    est = SeatAccelEstimator()
    parts = [est.push(accel[i:i + chunk], stroke[i:i + chunk]) for i in range(0, n, chunk)]
    streamed = np.concatenate([*parts, est.finish()])
    np.testing.assert_allclose(streamed, seat_accel_estimate(accel, stroke), rtol=0, atol=1e-9)


def test_per_minute_summaries_keep_the_wk_filter_state() -> None:
    """A 10-minute run summarized minute by minute, as the recorder does, against the whole run:
    every minute's a_w is the a_w of that minute of the whole run's weighted signal, and the
    minutes together give the whole run's a_w, both within 1 %.

    The run drives and slows to a crawl twice (the vibration envelope goes from 1 to 0.02),
    with a 0.2 m/s^2 accelerometer bias. A Wk filter restarted each minute (the recorder's
    behaviour before) starts the 0.4 Hz high pass from rest on that bias, and its transient is
    6 % of a quiet minute's a_w."""
    fs, n = 1000, 600_000
    t = np.arange(n) / fs
    rng = np.random.default_rng(7)
    envelope = 0.5 + 0.48 * np.cos(2 * np.pi * t / 300)
    accel = 0.2 + envelope * (0.6 * np.sin(2 * np.pi * 1.5 * t)
                              + 0.3 * np.sin(2 * np.pi * 5 * t)) + 0.02 * rng.normal(size=n)
    stroke = envelope * 0.004 * np.sin(2 * np.pi * 1.5 * t + 0.5) + 2e-6 * rng.normal(size=n)
    summary = PeriodSummary()
    rows = []
    for minute in range(10):
        part = slice(minute * 60_000, (minute + 1) * 60_000)
        summary.period.accel.extend(accel[part])
        summary.period.stroke.extend(stroke[part])
        rows.append(summary.close_period(last=minute == 9))
    weighted = comfort.wk_filter(seat_accel_estimate(accel, stroke), fs)
    for minute, row in enumerate(rows):
        whole_minute = comfort.weighted_rms(weighted[minute * 60_000:(minute + 1) * 60_000])
        assert row["seat_aw_mps2_period"] == pytest.approx(whole_minute, rel=0.01), minute
    samples = np.array([r["seat_samples_period"] for r in rows])
    a_w = np.array([r["seat_aw_mps2_period"] for r in rows])
    whole = run_figures(accel, stroke, settle_s=0.0)
    assert samples.sum() == n
    assert math.sqrt(np.sum(samples * a_w**2) / n) == pytest.approx(whole["seat_aw_mps2"],
                                                                   rel=0.01)
    assert rows[-1]["seat_aw_mps2_so_far"] == pytest.approx(whole["seat_aw_mps2"], rel=0.01)
    assert rows[-1]["floor_aw_mps2_so_far"] == pytest.approx(whole["floor_aw_mps2"], rel=0.01)
    assert rows[-1]["seat_vdv_so_far"] == pytest.approx(whole["seat_vdv"], rel=0.01)


@pytest.mark.parametrize("fmt", FORMATS)
def test_summarize_gives_the_floor_comfort_figures(tmp_path: Path, fmt: str) -> None:
    n = 5000
    path = tmp_path / f"run{EXT[fmt]}"
    write_log(path, sensor_frames(n, accel_amp=1.0, f_hz=4.0), fmt=fmt)
    assert cli.main(["summarize", str(path), "--out", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    t = np.arange(n) / 1e3
    want = comfort.weighted_rms(comfort.wk_filter(np.sin(2 * np.pi * 4.0 * t), 1e3)[1000:])
    assert m["floor_aw_mps2"] == pytest.approx(want, rel=0.02)
    assert m["sensor_steps"] == n and m["sensor_steps_lost"] == 0
    assert m["seat_aw_mps2"] == pytest.approx(want, rel=0.02)  # stroke 0: seat = base
    assert (tmp_path / "out" / "timeseries.png").stat().st_size > 1000


def test_summarize_reads_what_python_can_logger_and_candump_write(tmp_path: Path) -> None:
    """`python -m can.logger -f x.log` writes through can.Logger -> CanutilsLogWriter, whose
    lines end in a direction field (` R`); candump -l writes none; Vector's ASC: all three."""
    frames = sensor_frames(300)
    with can.Logger(str(tmp_path / "python-can.log")) as w:  # what can.logger writes
        for k, (i, d) in enumerate(frames):
            w.on_message_received(can.Message(timestamp=T0 + k * 5e-4, arbitration_id=i,
                                              data=d, is_extended_id=False))
    text = (tmp_path / "python-can.log").read_text()
    assert text.splitlines()[0].endswith(" R")
    (tmp_path / "candump.log").write_text(text.replace(" R\n", "\n"))  # candump -l's lines
    with can.Logger(str(tmp_path / "vector.asc")) as w:
        for k, (i, d) in enumerate(frames):
            w.on_message_received(can.Message(timestamp=T0 + k * 5e-4, arbitration_id=i,
                                              data=d, is_extended_id=False, channel=0))
    for name in ("python-can.log", "candump.log", "vector.asc"):
        m = summarize(tmp_path / name, tmp_path / name.replace(".", "-"))
        assert m["frames"] == 600 and m["refused_frames"] == 0, name
        assert m["sensor_steps"] == 300, name


def test_summarize_reads_a_rotated_set_as_one_run(tmp_path: Path) -> None:
    frames = sensor_frames(6000, accel_amp=1.0, f_hz=4.0)
    write_log(tmp_path / "whole.log", frames)
    cut = 2 * 2500 + 1  # mid-step: a file may end between a step's two sensor frames
    write_log(tmp_path / "seat-0000.log", frames[:cut])
    write_log(tmp_path / "seat-0001.log", frames[cut:], t0=T0 + cut * 5e-4)
    whole = summarize(tmp_path / "whole.log", tmp_path / "a")
    parts = [tmp_path / "seat-0000.log", tmp_path / "seat-0001.log"]
    assert cli.main(["summarize", *map(str, parts), "--out", str(tmp_path / "b")]) == 0
    rotated = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert rotated["files"] == [str(x) for x in parts]
    assert rotated["sensor_steps"] == 6000 and rotated["sensor_steps_lost"] == 0
    for key in ("frames", "floor_aw_mps2", "seat_aw_mps2", "seat_vdv"):
        assert rotated[key] == whole[key], key
    # the second half alone is a different run: it starts mid-step
    alone = summarize(parts[1], tmp_path / "c")
    assert alone["sensor_steps"] < 6000


# --- export ------------------------------------------------------------------------------------
@pytest.mark.parametrize("chunk", [37, 65536])
def test_export_writes_named_channels_with_units_asammdf_reads(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunk: int) -> None:
    from asammdf import MDF

    from firmware_py.fieldlog import export

    monkeypatch.setattr(export, "CHUNK_FRAMES", chunk)  # 37: streamed in many pieces

    frames = sensor_frames(200, stroke_amp_m=0.01)
    frames += [CODEC.encode_command(1e-4 * k, 2, k, k % 15) for k in range(50)]
    frames.append((0x7FF, bytes(8)))  # not in the DBC: left out
    write_log(tmp_path / "run.blf", frames, fmt="blf")
    out = tmp_path / "signals.mf4"
    assert cli.main(["export", str(tmp_path / "run.blf"), "--out", str(out)]) == 0
    db = load_database()
    with MDF(out) as mdf:
        names = set(mdf.channels_db)
        for message in ("SEAT_SENSORS_A", "SEAT_SENSORS_B", "SEAT_SPOOL_CMD"):
            msg = db.get_message_by_name(message)
            want = [msg.decode(d, decode_choices=False) for i, d in frames if i == msg.frame_id]
            times = [T0 + k * 5e-4 for k, (i, _) in enumerate(frames) if i == msg.frame_id]
            for sig in msg.signals:
                channel = f"{message}.{sig.name}"
                assert channel in names
                got = mdf.get(channel)
                assert got.unit == (sig.unit or ""), channel
                np.testing.assert_allclose(got.samples, [w[sig.name] for w in want],
                                           rtol=0, atol=1e-9, err_msg=channel)
                start = mdf.header.start_time.timestamp()
                np.testing.assert_allclose(got.timestamps + start, times, atol=1e-5)
        assert not any(n.startswith("SEAT_CTRL_STATUS") for n in names)  # none in the log


# --- the command line: settings and bad input --------------------------------------------------
def test_record_command_logs_a_virtual_bus(tmp_path: Path) -> None:
    """`seat-log record` itself (in this process: python-can's virtual bus is in-process)."""
    channel = f"seat-log-{uuid.uuid4().hex}"
    done = threading.Event()

    def send() -> None:
        tx = open_bus(f"virtual:{channel}")
        frames = sensor_frames(20)
        while not done.is_set():
            for frame_id, data in frames:
                tx.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            time.sleep(0.01)
        tx.shutdown()

    sender = threading.Thread(target=send)
    sender.start()
    try:
        rc = cli.main(["record", "--bus", f"virtual:{channel}", "--dir", str(tmp_path / "d"),
                       "--format", "blf", "--duration", "1", "--summary-s", "0.3"])
    finally:
        done.set()
        sender.join(10)
    assert rc == 0
    rec = json.loads((tmp_path / "d" / "recorder.json").read_text())
    assert rec["format"] == "blf" and rec["dropped"] == 0 and rec["written"] > 0
    assert sum(1 for f in rec["files"] for _ in read_log(Path(f))) == rec["written"]
    rows = (tmp_path / "d" / "summary.jsonl").read_text().splitlines()
    assert len(rows) >= 2 and json.loads(rows[-1])["written_total"] == rec["written"]


def test_print_config_shows_the_effective_settings(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "seat.toml"
    cfg.write_text(f'bus = "udp_multicast:239.74.163.2"\nlog_dir = "{tmp_path / "logs"}"\n')
    assert cli.main(["record", "--config", str(cfg), "--format", "mf4", "--print-config"]) == 0
    out = capsys.readouterr().out
    assert 'bus = "udp_multicast:239.74.163.2"' in out and 'format = "mf4"' in out
    assert f'dir = "{tmp_path / "logs"}"' in out and "rotate_s = 600.0" in out
    assert not (tmp_path / "logs").exists()  # printing the settings writes nothing
    assert cli.main(["record", "--bus", "virtual:x", "--dir", "d", "--print-config"]) == 0
    assert "rotate_s = 3600.0" in capsys.readouterr().out


def _bad_inputs(tmp: Path) -> list[tuple[list[str], str]]:
    good_log = tmp / "good.log"
    write_log(good_log, sensor_frames(200))
    (tmp / "empty.log").write_text("")
    shutil.copy("/etc/passwd", tmp / "passwd.log")
    (tmp / "frames.txt").write_text(good_log.read_text())
    cfg = tmp / "bad.toml"
    cfg.write_text('bus = "virtual:x"\nlog_dir = 5\n')
    blocker = tmp / "a-file"
    blocker.write_text("")
    out = str(tmp / "out")
    return [
        (["record", "--config", str(cfg)], "log_dir"),
        (["record", "--bus", "virtual:x", "--dir", out, "--rotate-mb", "-5"], "--rotate-mb"),
        (["record", "--bus", "virtual:x", "--dir", out, "--rotate-s", "0"], "--rotate-s"),
        (["record", "--bus", "virtual:x", "--dir", out, "--flush-s", "nan"], "--flush-s"),
        (["record", "--bus", "virtual:x", "--dir", out, "--queue", "0"], "--queue"),
        (["record", "--bus", "virtual:x", "--dir", out, "--format", "asc"], "--format"),
        (["record", "--bus", "virtual:x", "--dir", str(blocker / "logs"),
          "--duration", "0.1"], "--dir"),
        (["record", "--dir", out], "--bus"),
        (["summarize", str(tmp / "missing.log"), "--out", out], "missing.log"),
        (["summarize", str(tmp / "empty.log"), "--out", out], "no CAN frames"),
        (["summarize", "/etc/passwd", "--out", out], "unknown log format"),
        (["summarize", str(tmp / "passwd.log"), "--out", out], "not a readable candump log"),
        (["summarize", str(tmp / "frames.txt"), "--out", out], "unknown log format"),
        (["summarize", str(good_log), str(tmp / "empty.log"), "--out", out], "empty.log"),
        (["summarize", str(good_log), "--out", str(blocker / "out")], "--out"),
        (["export", str(good_log), "--out", str(blocker / "x.mf4")], "--out"),
        (["export", str(good_log), "--out", str(tmp / "x.csv")], ".mf4"),
        (["export", str(tmp / "missing.log"), "--out", str(tmp / "x.mf4")], "missing.log"),
        (["export", "/etc/passwd", "--out", str(tmp / "x.mf4")], "unknown log format"),
    ]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    capsys.readouterr()
    try:
        rc = cli.main(argv)
    except SystemExit as exit_:  # argparse's own errors leave through SystemExit
        rc = int(exit_.code or 0)
    return rc, capsys.readouterr().err.strip().splitlines()


def test_bad_inputs_give_one_line_a_non_zero_exit_and_write_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, names in _bad_inputs(tmp_path):
        before = sorted(tmp_path.rglob("*"))
        rc, err = _run(argv, capsys)
        assert rc != 0, argv
        assert len(err) == 1 and err[0].startswith("seat-log") and names in err[0], (argv, err)
        assert sorted(tmp_path.rglob("*")) == before, argv  # nothing written


def test_the_entry_point_refuses_a_negative_rotation(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "firmware_py.fieldlog.cli", "record", "--bus",
                           "virtual:x", "--dir", str(tmp_path / "d"), "--rotate-mb", "-5"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == "seat-log: --rotate-mb: must be a finite number > 0, got -5\n"
    assert not (tmp_path / "d").exists()


def test_mf4_without_asammdf_says_which_extra(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch,
                                              caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setitem(sys.modules, "asammdf", None)  # import asammdf -> ImportError
    write_log(tmp_path / "a.log", sensor_frames(10))
    assert cli.main(["record", "--bus", "virtual:x", "--dir", str(tmp_path / "d"),
                     "--format", "mf4"]) == 3
    assert cli.main(["export", str(tmp_path / "a.log"), "--out", str(tmp_path / "a.mf4")]) == 3
    assert cli.main(["summarize", str(tmp_path / "b.mf4"), "--out", str(tmp_path / "o")]) == 3
    assert caplog.text.count("pip install 'active-truck-seat[mf4]'") == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.log"]


# --- HIL --------------------------------------------------------------------------------------
@pytest.mark.hil
@pytest.mark.skipif(hil_skip_reason() is not None, reason=str(hil_skip_reason()))
@pytest.mark.parametrize("fmt", FORMATS)
def test_hil_log_holds_every_frame_and_summarize_matches_the_truth(tmp_path: Path,
                                                                   fmt: str) -> None:
    """`seat-log record` as its own process beside a lockstep HIL run, in each format; with
    candump, `python -m can.logger` records beside it (docs/CAN.md's capture) and
    `summarize` reads that file too."""
    capture = tmp_path / "can-logger.log"
    watch = [Start("dump", "canlogger", [str(capture)])] if fmt == "candump" else []
    r = run_hil(tmp_path, [
        *watch,
        Start("log", "logger", ["--flush-s", "0.2", "--summary-s", "1", "--format", fmt]),
        Start("ctl", "controller", [*paper_controller(tmp_path), "--mode", "lockstep"]),
        WaitLine("ctl", "seat-controller: bus"),
        Start("plant", "plant", ["--vehicle", "paper", "--mode", "lockstep", "--duration", "2"]),
        Wait("plant"), Wait("ctl", 30.0), Sleep(0.5)])  # the logger is stopped by the driver
    rec = json.loads((tmp_path / "log" / "recorder.json").read_text())
    c, p = r.controller("ctl"), r.plant("plant")
    logged = [m for f in rec["files"] for m in can.LogReader(f)]
    sent = p["link"]["tx_ok"] + c["link"]["tx_ok"]
    assert rec["format"] == fmt and Path(rec["files"][0]).suffix == EXT[fmt]
    assert rec["dropped"] == 0 and len(logged) == sent == rec["written"]
    m = summarize([Path(f) for f in rec["files"]], tmp_path / "summary")
    truth = r.metrics("plant")
    assert m["sensor_steps"] == 2000 and m["sensor_steps_lost"] == 0
    assert m["floor_aw_mps2"] == pytest.approx(truth["floor_aw_mps2"], rel=0.1)
    # the estimated seat figure is within 15 % of the truth (docs/FIELD-LOGGING.md)
    assert m["seat_aw_mps2"] == pytest.approx(truth["seat_aw_mps2"], rel=0.15)
    if fmt == "candump":  # python-can's own logger: lines end in " R"; the same run
        assert capture.read_text().splitlines()[0].endswith(" R")
        theirs = summarize(capture, tmp_path / "summary-can-logger")
        assert theirs["sensor_steps"] == 2000 and theirs["frames"] == m["frames"]
        assert theirs["seat_aw_mps2"] == pytest.approx(m["seat_aw_mps2"], rel=1e-9)
