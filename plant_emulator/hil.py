"""seat-hil: plant and controller as separate processes on the best CAN bus available.

Bus choice (--bus auto, the default):
1. SocketCAN vcan0, where it exists (an ordinary Linux machine with `ip link add dev vcan0
   type vcan`, or inside scripts/vcan-vm);
2. otherwise python-can's udp_multicast confined to a private network namespace that seat-hil
   creates (`unshare -n` as root, a user namespace otherwise): nothing leaves the machine;
3. otherwise it stops and says what to do.

It starts seat-controller, then seat-plant (plant_emulator.harness: no process outlives
seat-hil, even when it is killed), waits for the plant to finish its scenario, stops the
controller (it also stops by itself on the plant's SEAT_HIL_SYNC Running = 0), and writes
DIR/report.json (bus, mode, steps, frames_lost, overruns, command_latency_us, comfort and
tracking metrics, controller compute time) and DIR/hil_traces.png, DIR/hil_spectra.png
(not with --no-plots).
Interrupted (Ctrl-C, SIGTERM), it stops both processes and still writes report.json, marked
`"interrupted": true`, with what the plant had logged, and exits 130.
Exit status (firmware_py.core.errors): 0 success, 1 a process failed (its log's tail is
printed), 2 a bad argument, 3 no bus can be had here, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from firmware_py.core.errors import HilError, UnavailableError, UsageError
from firmware_py.runtime.cli import READY_LINE
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    check_output_file,
    prepare_output_dir,
    run_command,
    write_atomic,
)
from plant_emulator.harness import (
    NETNS_BUS,
    PlanResult,
    Start,
    Stop,
    Wait,
    WaitLine,
    netns_unavailable_reason,
    run_plan,
)
from plant_emulator.scenario import add_scenario_arguments, scenario_arguments, scenario_from_args


def timeout_scale() -> float:
    """How much longer than on bare metal to wait for the processes: SEAT_HIL_TIMEOUT_SCALE,
    or 25 inside scripts/vcan-vm (SEAT_VCAN_VM=1: CPython runs ~18x slower under TCG, and the
    plant's numba kernels compile afresh for the emulated CPU), else 1."""
    value = os.environ.get("SEAT_HIL_TIMEOUT_SCALE")
    if value:
        return max(float(value), 1.0)
    return 25.0 if os.environ.get("SEAT_VCAN_VM") == "1" else 1.0


def has_vcan0() -> bool:
    return Path("/sys/class/net/vcan0").exists()


def choose_bus(requested: str) -> tuple[str, bool]:
    """(bus spec, whether to run in a private network namespace) for --bus `requested`.

    Raises:
        UsageError: an empty `requested`.
        UnavailableError: auto, and neither vcan0 nor a namespace can be had (says what to do).
    """
    if not requested.strip():  # as seat-controller's: an empty spec is a mistake, not auto
        raise UsageError("--bus: empty; give auto, netns or a bus spec (socketcan:vcan0, ...)")
    if requested.strip() == "netns":
        why = netns_unavailable_reason()
        if why is not None:
            raise UnavailableError(f"--bus netns: {why}")
        return NETNS_BUS, True
    if requested.strip() != "auto":
        return requested, False
    if has_vcan0():
        return "socketcan:vcan0", False
    why = netns_unavailable_reason()
    if why is None:
        return NETNS_BUS, True
    raise UnavailableError(
        f"no CAN bus available: this machine has no vcan0 and seat-hil cannot create a private "
        f"network namespace ({why}). Either create vcan0 (sudo modprobe vcan && sudo ip link "
        f"add dev vcan0 type vcan && sudo ip link set up vcan0), run seat-hil as root, or run "
        f"it under scripts/vcan-vm -- seat-hil ...")


def _controller_toml(args: argparse.Namespace, lockstep_timeout_s: float) -> str:
    """The controller's configuration for this scenario's vehicle: the one the in-process
    closed loop uses (`closed_loop.controller_config`), so lockstep runs match it."""
    from firmware_py.core.controllers import ControllerKind
    from plant_emulator.closed_loop import controller_config, controller_toml

    config = controller_config(ControllerKind(args.controller), scenario_from_args(args))
    return controller_toml(config, lockstep_timeout_s)


def hil_plan(args: argparse.Namespace, out: Path) -> list:
    """The processes of one seat-hil run, as a harness plan."""
    scale = timeout_scale()
    scenario = scenario_from_args(args)
    ctrl = ["--mode", args.mode, "--config", str(out / "controller.toml"), "--link", args.link]
    plant = ["--mode", args.mode, "--link", args.link, *scenario_arguments(scenario),
             "--lockstep-timeout", str(5.0 * scale)]
    priority = args.priority
    if priority is None and args.mode == "realtime" and os.geteuid() == 0:
        priority = 80  # a 1 kHz loop without SCHED_FIFO misses ~18 % of its deadlines here
    if priority is not None and priority > 0:
        # the plant is the bench's clock: one step above the controller (docs/TIMING.md)
        ctrl += ["--priority", str(priority)]
        plant += ["--priority", str(min(priority + 1, 99))]
    if args.mode == "realtime" and (os.cpu_count() or 1) >= 2:
        ctrl += ["--cpu", "1"]
        plant += ["--cpu", "0"]
    budget = (60.0 + args.duration * (40.0 if args.mode == "lockstep" else 3.0)) * scale
    watch = []
    if args.candump is not None:  # python-can's logger on the same bus, candump log format
        watch = [Start("candump", "canlogger", [str(args.candump)]),
                 WaitLine("candump", "Connected to", 20.0 * scale)]
    return [*watch,
            Start("controller", "controller", ctrl),
            WaitLine("controller", READY_LINE, 20.0 * scale),
            Start("plant", "plant", plant),
            Wait("plant", budget),
            Stop("controller", 10.0 * scale),
            *([Stop("candump")] if watch else [])]


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def make_report(bus: str, netns: bool, args: argparse.Namespace, out: Path,
                result: PlanResult) -> dict[str, Any]:
    """report.json from what the processes wrote (any of it may be missing when interrupted)."""
    plant_rep = _read_json(out / "plant" / "plant.json") or {}
    ctrl_rep = _read_json(out / "controller.json") or {}
    scenario = scenario_from_args(args)
    return {
        "bus": bus if not netns else f"{bus} (private network namespace)",
        "mode": args.mode,
        "link": args.link,
        "controller": args.controller,
        "interrupted": result.interrupted,
        "scenario": {"road": scenario.road, "road_class": scenario.road_class,
                     "speed_kmh": scenario.speed_kmh, "duration_s": scenario.duration_s,
                     "driver_mass_kg": scenario.driver_mass_kg, "seed": scenario.seed,
                     "reference": scenario.reference, "vehicle": scenario.vehicle},
        "steps": plant_rep.get("steps"),
        "steps_planned": scenario.steps,
        "frames_lost": plant_rep.get("frames_lost"),
        "overruns": {"controller": ctrl_rep.get("overruns"), "plant": plant_rep.get("overruns")},
        "command_latency_us": plant_rep.get("command_latency_us", {}),
        "controller_compute_us": ctrl_rep.get("compute_us", {}),
        "controller_final_mode": ctrl_rep.get("final_mode"),
        "controller_core_build": ctrl_rep.get("core_build"),
        "controller_stale_cycles": ctrl_rep.get("stale_cycles"),
        "metrics": _read_json(out / "plant" / "metrics.json") or {},
        "returncodes": result.returncodes,
    }


def _check(result: PlanResult) -> None:
    if result.error is not None:
        raise HilError(result.error + "".join(
            f"\n--- {name}.log:\n{tail}" for name, tail in result.log_tails.items() if tail))
    for name, rc in result.returncodes.items():
        if rc != 0:
            raise HilError(f"seat-{name} failed (exit {rc}):\n{result.log_tails.get(name, '')}")


def _plots(report: dict[str, Any], out: Path, bus: str) -> None:
    import numpy as np

    from plant_emulator.plots import spectra, time_traces

    with np.load(out / "plant" / "truth.npz") as z:
        cols = {k: z[k] for k in z.files}
    sc = report["scenario"]
    title = (f"HIL {report['controller']}, {sc['road']} {sc['road_class']} "
             f"{sc['speed_kmh']:g} km/h, {bus}")
    time_traces(cols, out / "hil_traces.png", title)
    spectra(cols, out / "hil_spectra.png", title)


def _run(args: argparse.Namespace) -> int:
    if args.controller == "passive":
        raise UsageError("--controller passive: the bench plant has no bypass command; compare "
                         "against the passive seat with seat-sim run --controller passive")
    scenario_from_args(args)  # a bad scenario is named before anything starts
    # the bus and every output place are judged before the first directory is made, so a
    # refusal leaves nothing behind
    bus, netns = choose_bus(args.bus)
    if args.candump is not None:
        args.candump = check_output_file(args.candump.resolve(), "--candump")
    out = prepare_output_dir(args.out, "--out")
    write_atomic(out / "controller.toml", _controller_toml(args, 2.0 * timeout_scale()))
    (out / "report.json").unlink(missing_ok=True)
    result = run_plan(out, hil_plan(args, out), bus=bus, netns=netns)
    report = make_report(bus, netns, args, out, result)
    write_atomic(out / "report.json", json.dumps(report, indent=2) + "\n")
    if result.interrupted:
        raise KeyboardInterrupt  # report.json says "interrupted": the one line and 130 follow
    _check(result)
    if args.plots:
        _plots(report, out, bus)
    lat = report["command_latency_us"]
    m = report["metrics"]
    print(f"seat-hil: {report['bus']}, {report['mode']}, {args.link} link, "
          f"{report.get('controller_core_build') or 'unknown'} core, {report['steps']} steps, "
          f"{report['frames_lost']} frames lost, overruns {report['overruns']}")
    if lat:
        print(f"  command latency p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us "
              f"(sensor frame sent -> command received, plant clock)")
    print(f"  seat a_w {m['seat_aw_mps2']:.3f} m/s^2, floor a_w {m['floor_aw_mps2']:.3f}, "
          f"SEAT {m['seat_percent']:.1f} %, end-stop hits {m['endstop_hits']}")
    print(f"  wrote {out}/report.json" + (", hil_traces.png, hil_spectra.png" if args.plots
                                          else " (no plots: --no-plots)"))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="seat-hil", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(p)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--bus", default="auto",
                   help="auto (vcan0, else udp_multicast in a private netns), netns "
                   "(udp_multicast in a private netns), or a bus spec")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime",
                   help="realtime: both paced at 1 kHz; lockstep: the plant is the time master")
    p.add_argument("--controller", default="smc_qft",
                   choices=("smc_qft", "smc", "smc_fixed", "skyhook"))
    p.add_argument("--link", choices=("lean", "python-can"), default="lean",
                   help="frame path of both processes: lean (raw sockets and the compiled "
                   "codec) or python-can (its Bus and can.Message, for comparison)")
    add_scenario_arguments(p)
    p.add_argument("--candump", type=Path, metavar="FILE",
                   help="also record every frame of the run to FILE (python-can's logger on the "
                   "same bus, inside the namespace; .log = candump format, .asc, .blf, ...)")
    p.add_argument("--priority", type=int,
                   help="SCHED_FIFO priority of the controller (plant one above); default 80 "
                   "in realtime mode as root, 0 to leave the scheduler alone")
    p.add_argument("--no-plots", dest="plots", action="store_false",
                   help="write report.json only, not hil_traces.png and hil_spectra.png "
                   "(matplotlib's import and two figures cost seconds; minutes under "
                   "scripts/vcan-vm's emulation)")
    return p


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-hil", build_parser, _run, argv)


if __name__ == "__main__":
    import sys

    sys.exit(main())
