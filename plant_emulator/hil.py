"""seat-hil: plant and controller as separate processes on the best CAN bus available.

Bus choice (--bus auto, the default):
1. SocketCAN vcan0, where it exists (an ordinary Linux machine with `ip link add dev vcan0
   type vcan`, or inside scripts/vcan-vm);
2. otherwise python-can's udp_multicast confined to a private network namespace that seat-hil
   creates (`unshare -n`, needs root): nothing leaves the machine;
3. otherwise it stops and says what to do.

It starts seat-controller, then seat-plant, waits for the plant to finish its scenario, stops
the controller (it also stops by itself on the plant's SEAT_HIL_SYNC Running = 0), and writes
DIR/report.json (bus, mode, steps, frames_lost, overruns, command_latency_us, comfort and
tracking metrics, controller compute time) and DIR/hil_traces.png, DIR/hil_spectra.png.
Exit status: 0 on success, 1 when a process failed (its stderr tail is printed), 2 when no bus
can be had.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.core.errors import EXIT_FAILURE, HilError, SeatError, UnavailableError
from plant_emulator.scenario import add_scenario_arguments, scenario_arguments, scenario_from_args

UDP_SPEC = "udp_multicast:239.74.163.2"
NETNS_SETUP = ("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo")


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


def can_make_netns() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None and shutil.which(
        "ip") is not None


def choose_bus(requested: str) -> str:
    """'socketcan:vcan0', 'netns' (udp_multicast in a namespace) or an explicit spec."""
    if requested != "auto":
        return requested
    if has_vcan0():
        return "socketcan:vcan0"
    if can_make_netns():
        return "netns"
    raise UnavailableError(
        "no CAN bus available: this machine has no vcan0 and seat-hil cannot create a private "
        "network namespace (needs root and unshare). Either create vcan0 "
        "(sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up "
        "vcan0), run seat-hil as root, or run it under scripts/vcan-vm -- seat-hil ...")


def _controller_toml(args: argparse.Namespace, lockstep_timeout_s: float) -> str:
    """The controller's configuration for this scenario's vehicle: the one the in-process
    closed loop uses (`closed_loop.controller_config`), so lockstep runs match it."""
    from firmware_py.core.controllers import ControllerKind
    from plant_emulator.closed_loop import controller_config, controller_toml

    config = controller_config(ControllerKind(args.controller), scenario_from_args(args))
    return controller_toml(config, lockstep_timeout_s)


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no output)"


def orchestrate(bus: str, args: argparse.Namespace) -> dict[str, Any]:
    """Run both processes on `bus` (an explicit spec); returns the report."""
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    scale = timeout_scale()
    (out / "controller.toml").write_text(
        _controller_toml(args, 2.0 * scale))
    py = sys.executable
    ctrl_cmd = [py, "-m", "firmware_py.runtime.cli", "--bus", bus, "--mode", args.mode,
                "--config", str(out / "controller.toml"),
                "--stats-out", str(out / "controller.json")]
    plant_cmd = [py, "-m", "plant_emulator.plant_process", "--bus", bus, "--mode", args.mode,
                 *scenario_arguments(scenario_from_args(args)), "--out", str(out),
                 "--lockstep-timeout", str(5.0 * scale)]
    priority = args.priority
    if priority is None and args.mode == "realtime" and os.geteuid() == 0:
        priority = 80  # a 1 kHz loop without SCHED_FIFO misses ~18 % of its deadlines here
    if priority is not None and priority > 0:
        # the plant is the bench's clock: one step above the controller (docs/TIMING.md)
        ctrl_cmd += ["--priority", str(priority)]
        plant_cmd += ["--priority", str(min(priority + 1, 99))]
    if args.mode == "realtime" and (os.cpu_count() or 1) >= 2:
        ctrl_cmd += ["--cpu", "1"]
        plant_cmd += ["--cpu", "0"]
    if args.controller == "passive":
        raise HilError("--controller passive: the bench plant has no bypass command; compare "
                       "against the passive seat with seat-sim run --controller passive")
    ctrl_log = open(out / "controller.log", "w")  # noqa: SIM115
    plant_log = open(out / "plant.log", "w")  # noqa: SIM115
    started = time.monotonic()
    ctrl = subprocess.Popen(ctrl_cmd, stdout=ctrl_log, stderr=subprocess.STDOUT)
    try:
        _wait_for_line(out / "controller.log", "seat-controller: bus", ctrl, 20.0 * scale)
        plant = subprocess.Popen(plant_cmd, stdout=plant_log, stderr=subprocess.STDOUT)
        budget = (60.0 + args.duration * (40.0 if args.mode == "lockstep" else 3.0)) * scale
        try:
            plant_rc = plant.wait(timeout=budget)
        except subprocess.TimeoutExpired:
            plant.kill()
            raise HilError(f"seat-plant did not finish within {budget:.0f} s:\n"
                           + _tail(out / "plant.log")) from None
        try:
            ctrl.wait(timeout=10.0 * scale)
        except subprocess.TimeoutExpired:
            ctrl.terminate()
            ctrl.wait(timeout=5.0)
    finally:
        if ctrl.poll() is None:
            ctrl.kill()
        ctrl_log.close()
        plant_log.close()
    if plant_rc != 0:
        raise HilError(f"seat-plant failed (exit {plant_rc}):\n" + _tail(out / "plant.log"))
    if ctrl.returncode not in (0, -15):
        raise HilError(f"seat-controller failed (exit {ctrl.returncode}):\n"
                       + _tail(out / "controller.log"))
    plant_rep = json.loads((out / "plant.json").read_text())
    ctrl_rep = json.loads((out / "controller.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    report = {
        "bus": bus if not args.netns else f"{bus} (private network namespace)",
        "mode": args.mode,
        "controller": args.controller,
        "scenario": {"road": args.road, "road_class": args.road_class, "speed_kmh": args.speed,
                     "duration_s": args.duration, "driver_mass_kg": args.driver_mass,
                     "seed": args.seed, "reference": args.reference, "vehicle": args.vehicle},
        "steps": plant_rep["steps"],
        "frames_lost": plant_rep["frames_lost"],
        "overruns": {"controller": ctrl_rep["overruns"], "plant": plant_rep["overruns"]},
        "command_latency_us": plant_rep["command_latency_us"],
        "controller_compute_us": ctrl_rep["compute_us"],
        "controller_final_mode": ctrl_rep["final_mode"],
        "controller_stale_cycles": ctrl_rep["stale_cycles"],
        "metrics": metrics,
        "wall_s": time.monotonic() - started,
    }
    cols = dict(np.load(out / "truth.npz"))
    from plant_emulator.plots import spectra, time_traces

    title = f"HIL {args.controller}, {args.road} {args.road_class} {args.speed:g} km/h, {bus}"
    time_traces(cols, out / "hil_traces.png", title)
    spectra(cols, out / "hil_spectra.png", title)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def _wait_for_line(path: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise HilError(f"seat-controller exited at start (exit {proc.returncode}):\n"
                           + _tail(path))
        if text in path.read_text(errors="replace"):
            time.sleep(0.2)  # its bus is open; give the receive thread a moment
            return
        time.sleep(0.05)
    raise HilError(f"seat-controller did not start within {timeout_s:.0f} s:\n" + _tail(path))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seat-hil", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--bus", default="auto",
                   help="auto (vcan0, else udp_multicast in a private netns), or a bus spec")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime",
                   help="realtime: both paced at 1 kHz; lockstep: the plant is the time master")
    p.add_argument("--controller", default="smc_qft",
                   choices=("smc_qft", "smc", "smc_fixed", "skyhook"))
    add_scenario_arguments(p)
    p.add_argument("--priority", type=int,
                   help="SCHED_FIFO priority of the controller (plant one above); default 80 "
                   "in realtime mode as root, 0 to leave the scheduler alone")
    p.add_argument("--netns", action="store_true", help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if args.netns:  # we are inside the namespace seat-hil made
            subprocess.run(["sh", "-c", NETNS_SETUP], check=True)
            bus = UDP_SPEC
        else:
            bus = choose_bus(args.bus)
        if bus == "netns":
            cmd = ["unshare", "-n", "--", sys.executable, "-m", "plant_emulator.hil",
                   "--netns", *argv]
            return subprocess.run(cmd).returncode
        report = orchestrate(bus, args)
    except SeatError as err:
        print(f"seat-hil: {err}", file=sys.stderr)
        return err.exit_code
    except subprocess.CalledProcessError as err:
        print(f"seat-hil: {err}", file=sys.stderr)
        return EXIT_FAILURE
    lat = report["command_latency_us"]
    m = report["metrics"]
    print(f"seat-hil: {report['bus']}, {report['mode']}, {report['steps']} steps, "
          f"{report['frames_lost']} frames lost, overruns {report['overruns']}")
    if lat:
        print(f"  command latency p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us "
              f"(sensor frame sent -> command received, plant clock)")
    print(f"  seat a_w {m['seat_aw_mps2']:.3f} m/s^2, floor a_w {m['floor_aw_mps2']:.3f}, "
          f"SEAT {m['seat_percent']:.1f} %, end-stop hits {m['endstop_hits']}")
    print(f"  wrote {args.out}/report.json, hil_traces.png, hil_spectra.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
