"""Field logging: candump log files that python-can and cantools read, rotation, a bounded
queue that drops (and counts) instead of blocking, summaries, `seat-log summarize`, and a
HIL run whose log holds every frame the two processes sent."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest
from hil_util import Sleep, Start, Wait, WaitLine, hil_skip_reason, run_hil

from firmware_py.core.signals import Measurements
from firmware_py.fieldlog import cli as fieldlog
from firmware_py.fieldlog import comfort
from firmware_py.link.codec import FrameCodec, load_database

CODEC = FrameCodec(load_database())
DBC = Path(__file__).resolve().parents[1] / "dbc" / "seat.dbc"


def sensor_frames(n: int, accel_amp: float = 1.0, f_hz: float = 4.0) -> list[tuple[int, bytes]]:
    out = []
    for k in range(n):
        m = Measurements(sprung_accel_mps2=accel_amp * math.sin(2 * math.pi * f_hz * k / 1e3),
                         roll_rad=0.0, spool_position_m=0.0, pressure_drop_pa=0.0,
                         stroke_m=0.0)
        out.extend(CODEC.encode_sensors(m, k % 65536, k % 15))
    return out


def write_log(path: Path, frames: list[tuple[int, bytes]], t0: float = 1.7e9) -> None:
    with path.open("w") as fh:
        for i, (frame_id, data) in enumerate(frames):
            fh.write(fieldlog.format_line(t0 + i * 5e-4, "can0", frame_id, data))


def test_line_round_trip_and_python_can_reads_it(tmp_path: Path) -> None:
    frames = sensor_frames(20)
    path = tmp_path / "a.log"
    write_log(path, frames)
    assert [fieldlog.parse_line(x)[1:] for x in path.read_text().splitlines()] == frames
    got = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]
    assert got == frames


def test_cantools_decodes_the_log(tmp_path: Path) -> None:
    path = tmp_path / "a.log"
    write_log(path, sensor_frames(5))
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DBC)],
                          stdin=path.open(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("SEAT_SENSORS_A(") == 5 and "SprungAccel:" in proc.stdout


class ListBus:
    """Frames to hand out, then nothing."""

    def __init__(self, frames: list[tuple[int, bytes]], on_empty: object = None) -> None:
        self.msgs = [can.Message(arbitration_id=i, data=d, is_extended_id=False,
                                 timestamp=1.7e9 + k * 5e-4) for k, (i, d) in enumerate(frames)]
        self.on_empty = on_empty

    def recv(self, timeout: float) -> can.Message | None:
        if self.msgs:
            return self.msgs.pop(0)
        if callable(self.on_empty):
            self.on_empty()
        time.sleep(0.001)
        return None


def test_full_queue_drops_and_counts_never_blocks(tmp_path: Path) -> None:
    rec = fieldlog.Recorder(ListBus(sensor_frames(50)), tmp_path, queue_frames=10)
    rec.bus.on_empty = lambda: setattr(rec, "running", False)
    reader = threading.Thread(target=rec._read)  # the writer is not running: a stuck disk
    reader.start()
    reader.join(5)
    assert not reader.is_alive()  # the reader finished although nobody emptied the queue
    assert rec.received == 100 and rec.dropped == 90 and rec.queue.qsize() == 10


def test_record_rotates_by_size_and_keeps_every_frame(tmp_path: Path) -> None:
    frames = sensor_frames(1000)
    rec = fieldlog.Recorder(ListBus(frames), tmp_path, rotate_bytes=20_000, flush_s=0.05,
                            summary_s=0.2)
    rec.start()
    deadline = time.monotonic() + 20
    while rec.written < len(frames) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    rec.stop()
    files = sorted(tmp_path.glob("seat-*.log"))
    assert len(files) >= 3 and all(f.stat().st_size <= 20_000 + 64 for f in files)
    read = [(m.arbitration_id, bytes(m.data)) for f in files for m in can.LogReader(str(f))]
    assert read == frames and rec.dropped == 0
    rows = [json.loads(x) for x in (tmp_path / "summary.jsonl").read_text().splitlines()]
    assert sum(r["sensor_steps"] for r in rows) == 1000
    assert rows[-1]["floor_aw_mps2_so_far"] > 0 and rows[-1]["dropped_total"] == 0


def test_writer_rotates_by_age(tmp_path: Path) -> None:
    w = fieldlog.LogWriter(tmp_path, "can0", rotate_bytes=1 << 30, rotate_s=0.05, flush_s=1.0)
    for k in range(3):
        w.write(1.7e9 + k, 0x100, bytes(8))
        time.sleep(0.06)
    w.close()
    assert len(w.files) == 3


def test_writer_flushes_within_flush_s(tmp_path: Path) -> None:
    w = fieldlog.LogWriter(tmp_path, "can0", rotate_bytes=1 << 30, rotate_s=3600, flush_s=0.05)
    w.write(1.7e9, 0x100, bytes(8))
    time.sleep(0.06)
    w.maybe_flush()
    # what a power cut would leave: the file on disk already holds the line
    assert w.files[0].read_text().count("#") == 1
    w.close()


def test_summarize_gives_the_floor_comfort_figures(tmp_path: Path) -> None:
    n = 5000
    path = tmp_path / "run.log"
    write_log(path, sensor_frames(n, accel_amp=1.0, f_hz=4.0))
    assert fieldlog.main(["summarize", str(path), "--out", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    t = np.arange(n) / 1e3
    want = comfort.weighted_rms(comfort.wk_filter(np.sin(2 * np.pi * 4.0 * t), 1e3)[1000:])
    assert m["floor_aw_mps2"] == pytest.approx(want, rel=0.02)
    assert m["sensor_steps"] == n and m["sensor_steps_lost"] == 0
    assert m["seat_aw_mps2"] == pytest.approx(want, rel=0.02)  # stroke 0: seat = base
    assert (tmp_path / "out" / "timeseries.png").stat().st_size > 1000



def test_summarize_reads_a_rotated_set_as_one_run(tmp_path: Path) -> None:
    frames = sensor_frames(6000, accel_amp=1.0, f_hz=4.0)
    write_log(tmp_path / "whole.log", frames)
    cut = 2 * 2500 + 1  # mid-step: a file may end between a step's two sensor frames
    write_log(tmp_path / "seat-0000.log", frames[:cut])
    write_log(tmp_path / "seat-0001.log", frames[cut:], t0=1.7e9 + cut * 5e-4)
    whole = fieldlog.summarize(tmp_path / "whole.log", tmp_path / "a")
    parts = [tmp_path / "seat-0000.log", tmp_path / "seat-0001.log"]
    assert fieldlog.main(["summarize", *map(str, parts), "--out", str(tmp_path / "b")]) == 0
    rotated = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert rotated["files"] == [str(x) for x in parts]
    assert rotated["sensor_steps"] == 6000 and rotated["sensor_steps_lost"] == 0
    for key in ("frames", "floor_aw_mps2", "seat_aw_mps2", "seat_vdv"):
        assert rotated[key] == whole[key], key
    # the second half alone is a different run: it starts mid-step
    alone = fieldlog.summarize(parts[1], tmp_path / "c")
    assert alone["sensor_steps"] < 6000


def test_summarize_names_a_missing_file(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    write_log(tmp_path / "a.log", sensor_frames(200))
    missing = tmp_path / "seat-0001.log"
    assert fieldlog.main(["summarize", str(tmp_path / "a.log"), str(missing),
                          "--out", str(tmp_path / "out")]) == 1
    assert str(missing) in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.hil
@pytest.mark.skipif(hil_skip_reason() is not None, reason=str(hil_skip_reason()))
def test_hil_log_holds_every_frame_and_summarize_matches_the_truth(tmp_path: Path) -> None:
    r = run_hil(tmp_path, [
        Start("log", "logger", ["--flush-s", "0.2", "--summary-s", "1"]),
        Start("ctl", "controller", ["--mode", "lockstep"]), WaitLine("ctl", "seat-controller: bus"),
        Start("plant", "plant", ["--vehicle", "paper", "--mode", "lockstep", "--duration", "2"]),
        Wait("plant"), Wait("ctl", 30.0), Sleep(0.5)])  # the logger is stopped by the driver
    rec = json.loads((tmp_path / "log" / "recorder.json").read_text())
    c, p = r.controller("ctl"), r.plant("plant")
    logged = [m for f in rec["files"] for m in can.LogReader(f)]
    sent = p["link"]["tx_ok"] + c["link"]["tx_ok"]
    assert rec["dropped"] == 0 and len(logged) == sent == rec["written"]
    m = fieldlog.summarize(Path(rec["files"][0]), tmp_path / "summary")
    truth = r.metrics("plant")
    assert m["sensor_steps"] == 2000 and m["sensor_steps_lost"] == 0
    assert m["floor_aw_mps2"] == pytest.approx(truth["floor_aw_mps2"], rel=0.1)
    # the estimated seat figure is within 15 % of the truth (docs/FIELD-LOGGING.md)
    assert m["seat_aw_mps2"] == pytest.approx(truth["seat_aw_mps2"], rel=0.15)
