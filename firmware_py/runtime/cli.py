"""seat-controller: the 1 kHz firmware loop on a CAN bus (firmware_py.runtime.loop).

Link (`[loop] link`, or --link): "lean" (default) reads and writes the frames on raw sockets
(SocketCAN, or python-can's udp_multicast format on a plain UDP socket) through the DBC codec
compiled at start-up; "python-can" uses python-can, for comparison. Any other interface
(pcan:, kvaser:, ...) always goes through python-can.

Modes (`[loop] mode`, or --mode):

* realtime, wake = "frame" (default): each cycle starts when the plant's sensor reading of a
  step is complete (the sensor frames are the sampling instant, sent on the plant's absolute
  1 kHz deadlines), and the command goes out at once. An absolute deadline one period and a
  half after the last cycle is the watchdog: if it passes with no reading, a stale cycle runs
  (the safety monitor counts it; five in a row and the seat goes SAFE), and the next deadline
  is one period later on the same grid.
* realtime, wake = "deadline": sleep to each absolute deadline (clock_nanosleep, optional
  spin), drain what has arrived without blocking, run one cycle. Overrun policy: skip (see
  firmware_py.runtime.timing).
* lockstep: the plant is the time master; each complete reading is one step and is answered
  at once; no clock is involved, so a HIL run gives the same numbers on any machine.

At exit (SIGTERM, SIGINT, --duration, or the plant's sync frame saying it stopped) it writes
--stats-out (JSON): cycles, overruns, stale cycles, missed deadlines, counters, compute-time and
wake-up latency percentiles, CPU use, page faults and context switches during the loop; and
--cycles-out (.npz): per cycle the deadline, the wake-up latency, the compute time (first frame
read -> command sent), the send time and the miss flag (command sent after the period ended).
All times are CLOCK_MONOTONIC, so they line up with the plant's on the same machine.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from firmware_py import core_build
from firmware_py.app import ControllerApp
from firmware_py.core.errors import UsageError
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    atomic_path,
    check_output_file,
    run_command,
    write_atomic,
)
from firmware_py.runtime.config import FirmwareConfig, load_config
from firmware_py.runtime.loop import (
    DeadlineScheduler,
    FrameWakeScheduler,
    LockstepScheduler,
    Loop,
    Scheduler,
)
from firmware_py.runtime.sdnotify import Notifier
from firmware_py.runtime.timing import (
    CONTROL_PERIOD_NS,
    CONTROL_PERIOD_S,
    percentiles,
    setup_realtime,
)

log = logging.getLogger("seat.controller")
READY_LINE = "seat-controller: bus"  # the harness waits for this line (plant_emulator.hil)


def make_scheduler(cfg: FirmwareConfig, align_us: int | None) -> Scheduler:
    loop = cfg.loop
    if loop.mode == "lockstep":
        return LockstepScheduler(timeout_s=loop.lockstep_timeout_s)
    if loop.wake == "frame":
        return FrameWakeScheduler()
    return DeadlineScheduler(spin_ns=loop.spin_us * 1000,
                             align_ns=None if align_us is None else align_us * 1000)


def stats(cfg: FirmwareConfig, loop: Loop, scheduler: Scheduler) -> dict[str, Any]:
    """The run's figures (--stats-out)."""
    rec, app = loop.record, loop.app
    n = rec.n
    import numpy as np

    compute = np.frombuffer(rec.compute_ns, dtype=np.int64)[:n] / 1e3
    wake = np.frombuffer(rec.wakeup_ns, dtype=np.int64)[:n] / 1e3
    elapsed = (loop.stopped_ns - loop.started_ns) / 1e9 if loop.started_ns else 0.0
    c = app.counters
    return {
        "mode": cfg.loop.mode, "wake": cfg.loop.wake, "link_path": cfg.loop.link,
        "core_build": core_build(),
        "bus": getattr(loop.link, "description", cfg.bus),
        "elapsed_s": elapsed, "cycles": c.cycles, "readings": c.readings,
        "stale_cycles": c.stale_cycles, "old_readings": c.old_readings,
        "internal_faults": c.internal_faults, "restarts": c.restarts,
        "overruns": scheduler.overruns, "missed_deadlines": loop.cycle.missed_deadlines,
        "safe_entries": app.safety.safe_entries, "final_mode": app.safety.mode.name,
        "compute_us": percentiles(compute), "wakeup_latency_us": percentiles(wake),
        "link": loop.link.counters,
        "process": loop.process_usage(),
        "grid_arrival_us": getattr(scheduler, "grid_arrival_us", None) or {},
    }


def save_cycles(loop: Loop, path: Path) -> None:
    """Per-cycle arrays (ns, CLOCK_MONOTONIC) to an .npz, written whole or not at all."""
    import os

    import numpy as np

    rec, n = loop.record, loop.record.n

    def col(a: Any) -> Any:
        return np.frombuffer(a, dtype=np.int64)[:n]

    tmp = atomic_path(path)
    np.savez_compressed(tmp, deadline_ns=col(rec.deadline_ns), wakeup_ns=col(rec.wakeup_ns),
                        compute_ns=col(rec.compute_ns), sent_ns=col(rec.sent_ns),
                        echo_step=col(rec.echo_step).astype(np.int32),
                        is_missed=col(rec.sent_ns) > col(rec.deadline_ns) + CONTROL_PERIOD_NS,
                        period_ns=np.int64(CONTROL_PERIOD_NS))
    os.replace(tmp, path)


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="seat-controller", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    p.add_argument("--bus", help="bus spec (socketcan:vcan0, udp_multicast:239.74.163.2, "
                   "virtual:name, auto); overrides the config file's bus")
    p.add_argument("--link", choices=("lean", "python-can"),
                   help="frame path (override [loop] link)")
    p.add_argument("--config", type=Path, help="TOML config (firmware_py/data/seat-controller"
                   ".toml documents every field); defaults when absent")
    p.add_argument("--mode", choices=("realtime", "lockstep"), help="override [loop] mode")
    p.add_argument("--wake", choices=("frame", "deadline"), help="override [loop] wake")
    p.add_argument("--priority", type=int, help="SCHED_FIFO priority (override [loop])")
    p.add_argument("--cpu", type=int, help="pin to this CPU (override [loop])")
    p.add_argument("--duration", type=float, help="stop after this many seconds (> 0)")
    p.add_argument("--stats-out", type=Path, help="write loop statistics (JSON) here at exit")
    p.add_argument("--cycles-out", type=Path, help="write per-cycle arrays (.npz) here at exit")
    p.add_argument("--spin-us", type=int, help="deadline wake: busy-wait this long before "
                   "each deadline (override [loop] spin_us)")
    p.add_argument("--align-us", type=int, help="deadline wake: put the deadline grid this "
                   "long after the plant's sampling grid (default: free phase)")
    p.add_argument("--lock-memory", action=argparse.BooleanOptionalAction, default=None,
                   help="mlockall and pre-fault (override [loop] lock_memory)")
    p.add_argument("--gc-freeze", action=argparse.BooleanOptionalAction, default=True,
                   help="freeze and disable the garbage collector before the loop")
    return p


def effective_config(args: argparse.Namespace) -> FirmwareConfig:
    """The config file with the command line's overrides (each checked by the config's own
    validation, so a bad value is named as the config field).

    Raises:
        ConfigError: a bad file or value.
    """
    cfg = load_config(args.config)
    changes = {k: getattr(args, k) for k in ("mode", "wake", "priority", "cpu", "spin_us",
                                              "lock_memory", "link")
               if getattr(args, k, None) is not None}
    loop = replace(cfg.loop, **changes) if changes else cfg.loop
    return replace(cfg, loop=loop, bus=args.bus if args.bus is not None else cfg.bus)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    cfg = effective_config(args)
    out = {"bus": cfg.bus, "log_dir": cfg.log_dir, "loop": asdict(cfg.loop),
           "safety": asdict(cfg.safety)}
    return out


def _run(args: argparse.Namespace) -> int:
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration: must be > 0 s, got {args.duration:g}")
    if args.align_us is not None and not 0 <= args.align_us < 1000:
        raise UsageError(f"--align-us: must be in 0..999, got {args.align_us}")
    for option, path in (("--stats-out", args.stats_out), ("--cycles-out", args.cycles_out)):
        if path is not None:
            check_output_file(path, option)
    cfg = effective_config(args)
    from firmware_py.link.node import open_ecu_link

    link = open_ecu_link(cfg.bus, path=cfg.loop.link)
    app = ControllerApp(cfg.controller, cfg.safety, period_s=CONTROL_PERIOD_S)
    scheduler = make_scheduler(cfg, args.align_us)
    notifier = Notifier() if cfg.loop.watchdog else None
    loop = Loop(app, link, scheduler, status_every_cycles=cfg.loop.status_every_cycles,
                watchdog=notifier.watchdog if notifier is not None else None)

    def stop(signum: int, frame: object) -> None:
        loop.stop.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    rt = setup_realtime(cfg.loop.priority, cfg.loop.cpu, cfg.loop.lock_memory,
                        freeze_gc=args.gc_freeze)
    log.info("bus %s (%s link, %s core), mode %s%s; real-time: %s", link.description,
             cfg.loop.link, core_build(), cfg.loop.mode,
             "" if cfg.loop.mode == "lockstep" else ", wake " + cfg.loop.wake, rt.summary())
    if notifier is not None:
        notifier.ready()
    try:
        loop.run(args.duration)
    finally:
        # The loop is over: a SIGTERM now (the harness stopping a loop that was ending anyway)
        # must not kill the process while it writes its outputs. Ignored, not handled: at
        # interpreter exit Python resets Python-level handlers to the default, which would
        # kill it with -15 after all. SIGKILL still ends a hung clean-up.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if notifier is not None:
            notifier.stopping()  # STOPPING=1: systemd sees a stop, not a hang, while we write
        figures = stats(cfg, loop, scheduler)
        figures["realtime"] = {"applied": rt.applied, "refused": rt.refused}
        link.close()
        if args.stats_out is not None:
            write_atomic(args.stats_out, json.dumps(figures, indent=2) + "\n")
        if args.cycles_out is not None:
            save_cycles(loop, args.cycles_out)
    log.info("stopped after %d cycles, %d overruns, %d missed deadlines, final mode %s",
             figures["cycles"], figures["overruns"], figures["missed_deadlines"],
             figures["final_mode"])
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-controller", build_parser, _run, argv, settings=_settings,
                       handle_sigterm=False)


if __name__ == "__main__":
    sys.exit(main())
