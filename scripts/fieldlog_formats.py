"""Size and cost of the field log's formats: the recorder's own writers (python-can's, through
firmware_py.link.canlink) fed the bus's traffic mix for a given number of plant steps.

    python scripts/fieldlog_formats.py [--steps 20000] [--json out.json]

Per step (1 ms) the bus carries SEAT_SENSORS_A and _B (plant), SEAT_SPOOL_CMD (controller) and
every 10th step SEAT_CTRL_STATUS: 3.1 frames/ms. For each format the script prints bytes a
frame on disk, the size of an hour of this bus, the writer's CPU time a frame (write + close)
and the reader's (`read_log`, i.e. can.LogReader). The byte figures are the format's; the
times depend on the machine and its load: quote them from a quiet machine only.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

from firmware_py.core.signals import STEP_MODULUS, Measurements
from firmware_py.link.canlink import LOG_WRITE_FORMATS, mf4_available, open_log_writer, read_log
from firmware_py.link.codec import FrameCodec, load_database
from firmware_py.runtime.timing import CONTROL_PERIOD_S, CONTROL_RATE_HZ


def traffic(steps: int) -> list[tuple[float, int, bytes]]:
    codec = FrameCodec(load_database())
    out = []
    t0 = 1.7e9
    for k in range(steps):
        t = t0 + k * CONTROL_PERIOD_S
        m = Measurements(sprung_accel_mps2=math.sin(2 * math.pi * 2.0 * k / CONTROL_RATE_HZ),
                         roll_rad=0.001,
                         spool_position_m=1e-4, pressure_drop_pa=2e6,
                         stroke_m=0.01 * math.sin(2 * math.pi * 1.5 * k / CONTROL_RATE_HZ))
        for i, (frame_id, data) in enumerate(codec.encode_sensors(m, k % STEP_MODULUS, k % 15)):
            out.append((t + i * 1e-4, frame_id, data))
        out.append((t + 5e-4, *codec.encode_command(1e-4, 2, k % STEP_MODULUS, k % 15)))
        if k % 10 == 0:
            out.append((t + 6e-4, *codec.encode_status(2, 0, 0.1, 0.01, 0, k // 10 % 15)))
    return out


def measure(fmt: str, frames: list[tuple[float, int, bytes]], directory: Path) -> dict[str, float]:
    path = directory / f"run{LOG_WRITE_FORMATS[fmt]}"
    started = time.process_time()
    w = open_log_writer(path, fmt)
    for t, frame_id, data in frames:
        w.write(t, frame_id, data)
    w.close()
    written = time.process_time()
    n = sum(1 for _ in read_log(path))
    read = time.process_time()
    assert n == len(frames), (fmt, n, len(frames))
    per_frame = path.stat().st_size / len(frames)
    frames_per_s = len(frames) / ((frames[-1][0] - frames[0][0]) or 1.0)
    return {"bytes_per_frame": round(per_frame, 2),
            "mb_per_hour": round(per_frame * frames_per_s * 3600 / 1e6, 1),
            "write_cpu_us_per_frame": round((written - started) / len(frames) * 1e6, 1),
            "read_cpu_us_per_frame": round((read - written) / len(frames) * 1e6, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="plant steps (1 ms each)")
    parser.add_argument("--json", type=Path, help="also write the table here")
    args = parser.parse_args()
    frames = traffic(args.steps)
    result: dict[str, object] = {"steps": args.steps, "frames": len(frames)}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in LOG_WRITE_FORMATS:
            if fmt == "mf4" and not mf4_available():
                print("mf4: skipped (pip install 'active-truck-seat[mf4]')")
                continue
            result[fmt] = measure(fmt, frames, Path(tmp))
            print(f"{fmt:8s} {result[fmt]}")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
