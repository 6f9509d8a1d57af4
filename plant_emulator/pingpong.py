"""The transport floor: a bare ping-pong between two processes over the bus, no work.

seat-bench jitter runs it beside the HIL (same bus, CPUs and priorities) so the HIL's
sensor-to-command latency can be judged against what the bus and the scheduler cost alone:

    python -m plant_emulator.pingpong echo --bus SPEC [--priority P] [--cpu C] [--out FILE]
    python -m plant_emulator.pingpong ping --bus SPEC --duration S --out FILE [--priority P]
                                           [--cpu C] [--window-us 800]

`ping` plays the plant: every 1 ms, on absolute deadlines, it sends the two sensor frames
(SEAT_SENSORS_A and SEAT_SENSORS_B, real frames of their DBC length) and waits up to the
plant's window for the answer. `echo` plays the controller with nothing in between: it blocks
on its socket and, on each SEAT_SENSORS_B, sends one SEAT_SPOOL_CMD frame at once (a constant
payload: no decode, no law, no encode). Both use the lean transports of firmware_py.link
(raw SocketCAN or udp_multicast), as the HIL's lean path does. The latency is measured the way
seat-plant measures its command latency: from just before the first sensor frame is sent to the
kernel's receive timestamp of the answer. FILE gets the percentiles, the count of answers
later than the window, and the settings. `echo --out FILE` writes the echo's own CPU use over
its answers (the floor beside the controller's CPU use: what a process that only receives and
answers on this bus costs at 1 kHz).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from array import array
from pathlib import Path

from firmware_py.core.errors import UsageError
from firmware_py.core.signals import Measurements
from firmware_py.link.codec import SENSORS_A, SENSORS_B, SPOOL_CMD
from firmware_py.link.node import PlantLink, open_transport, shipped_plans
from firmware_py.runtime.command import CommandParser, add_common_options, run_command, write_atomic
from firmware_py.runtime.timing import CONTROL_PERIOD_NS, RateKeeper, percentiles, setup_realtime

READY_LINE = "pingpong echo ready"
CPU_SAMPLE_EVERY = 1000
_running = True


def _stop(signum: int, frame: object) -> None:
    global _running
    _running = False


def _echo(args: argparse.Namespace) -> int:
    plans = shipped_plans()
    b_id, cmd_id = plans[SENSORS_B].frame_id, plans[SPOOL_CMD].frame_id
    transport = open_transport(args.bus, frozenset((b_id,)), path="lean")
    reply = plans[SPOOL_CMD].encode(Mode=1, SpoolCommand=0.0, EchoStep=0, counter=0)
    rt = setup_realtime(args.priority, args.cpu)
    print(READY_LINE, "; ".join(rt.refused) or "", flush=True)
    send = transport.send
    answered = 0
    # CPU over the answering, from the first answer to the last sample (every CPU_SAMPLE_EVERY
    # answers: CLOCK_PROCESS_CPUTIME_ID is a system call, not one per answer)
    cpu0 = wall0 = cpu1 = wall1 = 0.0
    try:
        while _running:
            frame = transport.poll(0.1)
            if frame is not None and frame[0] == b_id:
                send(cmd_id, reply)
                answered += 1
                if answered % CPU_SAMPLE_EVERY == 1:
                    cpu1, wall1 = time.process_time(), time.monotonic()
                    if answered == 1:
                        cpu0, wall0 = cpu1, wall1
    finally:
        transport.close()
    cpu_use = (cpu1 - cpu0) / (wall1 - wall0) if wall1 > wall0 else None
    if args.out is not None:
        write_atomic(args.out, json.dumps({"answered": answered, "cpu_s": cpu1 - cpu0,
                                           "elapsed_s": wall1 - wall0,
                                           "cpu_use_at_1khz": cpu_use}, indent=2) + "\n")
    print(f"pingpong echo: answered {answered} frames"
          + (f", CPU {100 * cpu_use:.1f} % of a core" if cpu_use is not None else ""), flush=True)
    return 0


def _ping(args: argparse.Namespace) -> int:
    if args.duration <= 0:
        raise UsageError(f"--duration: must be > 0 s, got {args.duration:g}")
    plans = shipped_plans()
    cmd_id = plans[SPOOL_CMD].frame_id
    transport = open_transport(args.bus, frozenset((cmd_id,)), path="lean", timestamps=True)
    # the sensor frames of one plant step, encoded once by the plant's own codec
    frames = PlantLink(transport, plans).sensor_frames(
        Measurements(0.1, 0.001, 1e-5, 1e5, 0.001), 0, 0)
    assert [f for f, _ in frames] == [plans[SENSORS_A].frame_id, plans[SENSORS_B].frame_id]
    (a_id, a), (b_id, b) = frames
    rt = setup_realtime(args.priority, args.cpu)
    steps = int(round(args.duration * 1e9 / CONTROL_PERIOD_NS))
    window_ns = int(args.window_us * 1000)
    latency = array("q", bytes(8 * steps))
    n_ok = late = 0
    send, poll = transport.send, transport.poll
    time.sleep(0.2)  # let the echo's socket join before the first ping
    rk = RateKeeper(period_ns=CONTROL_PERIOD_NS)
    rk.start()
    try:
        for _ in range(steps):
            if not _running:
                break
            rk.wait()
            tick = time.monotonic_ns()
            sent = time.monotonic_ns()
            send(a_id, a)
            send(b_id, b)
            until = tick + window_ns
            got = None
            while got is None:
                remaining = (until - time.monotonic_ns()) / 1e9
                if remaining <= 0.0:
                    break
                frame = poll(remaining)
                if frame is not None and frame[0] == cmd_id:
                    got = frame
            if got is None:
                late += 1
            else:
                latency[n_ok] = got[3] - sent
                n_ok += 1
            rk.finish_cycle()
            # an answer that came after the window is read and dropped before the next ping
            while poll(0.0) is not None:
                pass
    finally:
        transport.close()
    lat_us = [x / 1e3 for x in latency[:n_ok]]
    result = {"steps": n_ok + late, "answered_in_window": n_ok, "late_or_lost": late,
              "window_us": args.window_us, "latency_us": percentiles(lat_us) if lat_us else {},
              "overruns": rk.overruns, "bus": args.bus, "priority": args.priority,
              "cpu": args.cpu, "not_applied": rt.refused}
    write_atomic(args.out, json.dumps(result, indent=2) + "\n")
    print(f"pingpong: {n_ok} answers in the window, {late} late or lost; wrote {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="pingpong", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    p.add_argument("role", choices=("echo", "ping"))
    p.add_argument("--bus", required=True, help="bus spec (socketcan:... or udp_multicast:...)")
    p.add_argument("--priority", type=int, help="SCHED_FIFO priority")
    p.add_argument("--cpu", type=int, help="CPU to pin to")
    p.add_argument("--duration", type=float, default=10.0, help="ping: seconds of pings")
    p.add_argument("--out", type=Path, help="ping: JSON result file (required); echo: its "
                   "CPU use over the answers, as JSON")
    p.add_argument("--window-us", type=float, default=800.0,
                   help="ping: how long to wait for each answer (seat-plant's window)")
    return p


def _run(args: argparse.Namespace) -> int:
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    if args.role == "echo":
        return _echo(args)
    if args.out is None:
        raise UsageError("--out: required for ping")
    return _ping(args)


def main(argv: list[str] | None = None) -> int:
    return run_command("pingpong", build_parser, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
