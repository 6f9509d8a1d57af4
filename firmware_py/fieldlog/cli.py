"""seat-log: the field logger beside the controller, and the offline tools for its logs.

    seat-log record --bus socketcan:can0 --dir /var/log/seat-log [--format candump|blf|mf4]
    seat-log record --config /etc/seat-controller/seat-controller.toml   (bus and log_dir)
    seat-log summarize LOGDIR/seat-*.log --out DIR       (metrics.json, plots)
    seat-log export LOGDIR/seat-*.log --out run.mf4      (DBC-decoded signals, for asammdf)

`record` (firmware_py.fieldlog.record) writes the whole bus to rotated log files through
python-can's writers, with a bounded queue that drops and counts instead of blocking, a sync
every --flush-s and a summary row every --summary-s. `summarize` (fieldlog.summarize) reads
any format can.LogReader reads (.log, .asc, .blf, .mf4); `export` (fieldlog.export) writes MF4
and needs the `mf4` extra, as does `record --format mf4`. docs/FIELD-LOGGING.md.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from firmware_py.core.errors import UsageError
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    argument_settings,
    check_output_file,
    prepare_output_dir,
    run_command,
)

log = logging.getLogger("seat.fieldlog")

FORMATS = ("candump", "blf", "mf4")  # = canlink.LOG_WRITE_FORMATS (not imported: --help
# must not need python-can's import time); a test keeps the two equal


# --- record -------------------------------------------------------------------------------------
def _positive(args: argparse.Namespace, dest: str, option: str) -> None:
    value = getattr(args, dest)
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option}: must be a finite number > 0, got {value:g}")


def _record_plan(args: argparse.Namespace) -> dict[str, Any]:
    """The effective settings of `record` (options over the config's bus and log_dir),
    checked: what --print-config prints and what `_cmd_record` runs.

    Raises:
        UsageError: an option out of range, or no bus / directory given.
        ConfigError: the config file is wrong (names the field).
    """
    for dest, option in (("rotate_mb", "--rotate-mb"), ("rotate_s", "--rotate-s"),
                         ("flush_s", "--flush-s"), ("summary_s", "--summary-s"),
                         ("duration", "--duration")):
        _positive(args, dest, option)
    if args.queue < 1:
        raise UsageError(f"--queue: must be an integer >= 1, got {args.queue}")
    if args.priority is not None and not 1 <= args.priority <= 99:
        raise UsageError(f"--priority: must be an integer in 1..99, got {args.priority}")
    bus, log_dir = args.bus, args.dir
    if args.config is not None:
        from firmware_py.runtime.config import load_config

        cfg = load_config(args.config)
        bus = cfg.bus if bus is None else bus
        if log_dir is None and cfg.log_dir is not None:
            log_dir = Path(cfg.log_dir)
    if bus is None or log_dir is None:
        raise UsageError("record: needs --bus and --dir (or a --config with bus and log_dir)")
    from firmware_py.fieldlog.record import DEFAULT_ROTATE_S

    rotate_s = args.rotate_s if args.rotate_s is not None else DEFAULT_ROTATE_S[args.format]
    return {"bus": bus, "dir": str(log_dir), "format": args.format, "queue": args.queue,
            "rotate_mb": args.rotate_mb, "rotate_s": rotate_s, "flush_s": args.flush_s,
            "summary_s": args.summary_s, "duration": args.duration, "priority": args.priority,
            "config": None if args.config is None else str(args.config)}


def _cmd_record(args: argparse.Namespace) -> int:
    from firmware_py.fieldlog.record import RecordSettings, record
    from firmware_py.link.canlink import mf4_available, open_bus

    plan = _record_plan(args)
    if plan["format"] == "mf4" and not mf4_available():
        from firmware_py.core.errors import UnavailableError
        from firmware_py.link.canlink import MF4_EXTRA_HINT

        raise UnavailableError(f"--format mf4: {MF4_EXTRA_HINT}")
    settings = RecordSettings(format=plan["format"], queue_frames=plan["queue"],
                              rotate_bytes=int(plan["rotate_mb"] * (1 << 20)),
                              rotate_s=plan["rotate_s"], flush_s=plan["flush_s"],
                              summary_s=plan["summary_s"])
    log_dir = prepare_output_dir(Path(plan["dir"]), "--dir")
    if args.priority is not None:
        from firmware_py.runtime.timing import setup_realtime

        rt = setup_realtime(args.priority, None, lock_memory=False, freeze_gc=False)
        log.info("real-time: %s", rt.summary())
    spec = plan["bus"]
    bus = open_bus(spec)
    channel = spec.split(":", 1)[-1] if spec.startswith("socketcan:") else "can0"
    stop = threading.Event()
    # SIGTERM (systemd stop) and Ctrl-C end the recording normally: files closed and synced,
    # the last summary row and recorder.json written, exit 0
    previous = {sig: signal.signal(sig, lambda *a: stop.set())
                for sig in (signal.SIGTERM, signal.SIGINT)}
    log.info("recording %s to %s (%s)", spec, log_dir, plan["format"])
    try:
        stats = record(bus, log_dir, settings, channel=channel, stop=stop,
                       duration_s=plan["duration"])
    finally:
        bus.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    log.info("%d frames written, %d dropped, %d files", stats["written"], stats["dropped"],
             len(stats["files"]))
    if stats["write_errors"]:
        log.error("%d write errors, last: %s", stats["write_errors"], stats["last_write_error"])
        return 1
    return 0


# --- summarize, export ----------------------------------------------------------------------------
def _cmd_summarize(args: argparse.Namespace) -> int:
    from firmware_py.fieldlog.summarize import check_logs, summarize

    if not (math.isfinite(args.settle_s) and args.settle_s >= 0):
        raise UsageError(f"--settle-s: must be a finite number >= 0, got {args.settle_s:g}")
    files = check_logs(args.files)  # the inputs first: a bad one leaves no --out behind
    prepare_output_dir(args.out, "--out")
    m = summarize(files, args.out, args.settle_s)
    print(json.dumps({k: v for k, v in m.items() if not isinstance(v, (dict, list))},
                     indent=2))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from firmware_py.fieldlog.export import export, require_asammdf
    from firmware_py.fieldlog.summarize import check_logs

    if args.out.suffix.lower() != ".mf4":
        raise UsageError(f"--out {args.out}: must end in .mf4")
    require_asammdf()
    files = check_logs(args.files)
    check_output_file(args.out, "--out")
    result = export(files, args.out)
    log.info("%s: %d of %d frames, %d channels", result.out, result.exported, result.frames,
             len(result.channels))
    return 0


# --- command line -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="seat-log", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record", help="record the bus to rotated log files + summaries",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    r.add_argument("--bus", help="bus spec (socketcan:can0, udp_multicast:239.74.163.2; "
                   "'' or auto: python-can's configuration)")
    r.add_argument("--dir", type=Path, help="log directory (created)")
    r.add_argument("--config", type=Path, help="seat-controller TOML: bus and log_dir")
    r.add_argument("--format", choices=FORMATS, default="candump",
                   help="candump .log (text, every line complete), blf (Vector), mf4 (ASAM "
                   "MDF 4; needs the mf4 extra)")
    r.add_argument("--queue", type=int, default=65536, help="bounded queue, frames")
    r.add_argument("--rotate-mb", type=float, default=64.0, help="new file after this size")
    r.add_argument("--rotate-s", type=float, default=None,
                   help="new file after this age (default 3600, mf4: 600)")
    r.add_argument("--flush-s", type=float, default=1.0, help="sync period (candump, blf)")
    r.add_argument("--summary-s", type=float, default=60.0, help="summary period")
    r.add_argument("--duration", type=float, help="stop after this many seconds")
    r.add_argument("--priority", type=int,
                   help="SCHED_FIFO priority of the logger (below the loop's, e.g. 50): a "
                   "starved reader loses frames in the socket's buffer on a loaded machine")
    r.set_defaults(func=_cmd_record)
    s = sub.add_parser("summarize", help="comfort metrics and plots of a log",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    s.add_argument("files", type=Path, nargs="+", metavar="FILE",
                   help="a log (.log, .asc, .blf, .mf4), or a rotated set in order "
                   "(DIR/seat-*.log)")
    s.add_argument("--out", type=Path, required=True, help="output directory (created)")
    s.add_argument("--settle-s", type=float, default=1.0,
                   help="judge the comfort figures after this")
    s.set_defaults(func=_cmd_summarize)
    e = sub.add_parser("export", help="DBC-decoded signals to MF4 (asammdf; the mf4 extra)")
    e.add_argument("files", type=Path, nargs="+", metavar="FILE",
                   help="a log, or a rotated set in order")
    e.add_argument("--out", type=Path, required=True, help="the .mf4 file to write")
    e.set_defaults(func=_cmd_export)
    for subparser in sub.choices.values():
        add_common_options(subparser, is_subcommand=True)
    return p


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    if args.command == "record":
        return _record_plan(args)
    settings = argument_settings(args)
    settings.pop("command", None)
    settings["files"] = [str(f) for f in args.files]
    return settings


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-log", build_parser, lambda args: int(args.func(args)), argv,
                       settings=_settings)


if __name__ == "__main__":
    sys.exit(main())

