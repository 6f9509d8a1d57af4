"""The one HIL harness: start, watch and stop the project's processes, on a bus that cannot leave
the machine. `seat-hil`, `seat-bench jitter` and the HIL tests all run their processes here.

A run is a plan, a list of steps carried out in order:

    run_plan(out_dir, [
        Start("ctl", "controller", ["--mode", "lockstep"]),
        WaitLine("ctl", "seat-controller: bus"),
        Start("plant", "plant", ["--mode", "lockstep", "--duration", "2"]),
        Wait("plant", 120.0), Wait("ctl", 30.0),
    ], bus="udp_multicast:239.74.163.2", netns=True)

* Processes are started as `sys.executable -m <module>` (never by name from PATH, so a run
  works without an activated venv): controller = seat-controller, plant = seat-plant,
  logger = seat-log record. Controllers get `--bus BUS --stats-out OUT/<name>.json`, plants
  `--bus BUS --out OUT/<name>`, loggers `--bus BUS --dir OUT/<name>`; stderr and stdout go to
  OUT/<name>.log.
* `netns=True` runs the plan inside a private network namespace (`unshare -n` as root,
  `unshare -r -n` otherwise) with loopback multicast routed (`NETNS_SETUP`), so python-can's
  udp_multicast traffic stays inside; the driver re-executes this module there
  (`python -m plant_emulator.harness PLAN`).
* No process outlives the harness: every child is started with PR_SET_PDEATHSIG (the kernel
  sends it SIGTERM if the harness dies, even by SIGKILL), SIGINT and SIGTERM to the harness
  stop the plan and every child (SIGTERM, then SIGKILL after `STOP_GRACE_S`), and the steps
  that end a run (`Wait`, `Stop`) never leave one behind. Children stay in the harness's
  process group, so a terminal's Ctrl-C reaches them too and they end their loops cleanly.
* `run_plan` returns a `PlanResult`: exit status of each process (None: was still running and
  was stopped), the tail of each log, resident memory samples (`Monitor`), and whether the plan
  was interrupted (a signal) or failed (a `Wait` that timed out, a `WaitLine` whose process
  died): then `error` says which step and why, and the outputs written so far are kept.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from firmware_py.core.errors import HilError, UnavailableError
from firmware_py.link.transport import NETNS_SETUP, NETNS_SETUP_SHELL
from firmware_py.runtime.command import Terminated

NETNS_BUS = "udp_multicast:239.74.163.2"
log = logging.getLogger("seat.harness")
STOP_GRACE_S = 10.0

MODULES = {"controller": "firmware_py.runtime.cli", "plant": "plant_emulator.plant_process",
           "logger": "firmware_py.fieldlog.cli", "canlogger": "can.logger",
           "pingpong": "plant_emulator.pingpong"}
#: python-can's logger flushes and closes its file only on KeyboardInterrupt
STOP_SIGNALS = {"canlogger": signal.SIGINT}


# --- the plan -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Start:
    name: str
    kind: str  # "controller", "plant", "logger" (seat-log record), "canlogger" or "pingpong"
    args: list[str] = field(default_factory=list)  # canlogger: [FILE], python -m can.logger


@dataclass(frozen=True)
class Sleep:
    seconds: float


@dataclass(frozen=True)
class WaitLine:
    """Until `text` appears in the process's log (it has opened its bus, say)."""

    name: str
    text: str
    timeout_s: float = 60.0


@dataclass(frozen=True)
class Wait:
    """Until the process exits by itself; past the timeout the plan fails (and stops it)."""

    name: str
    timeout_s: float = 120.0


@dataclass(frozen=True)
class Stop:
    """SIGTERM, then wait: the process ends its loop and writes its outputs."""

    name: str
    timeout_s: float = STOP_GRACE_S


@dataclass(frozen=True)
class Kill:
    """SIGKILL: the process dies without a word (no sync frame, no stats)."""

    name: str


@dataclass(frozen=True)
class Monitor:
    """Sample every running process's resident memory (VmRSS, kB) every `every_s` for
    `seconds` (the series are in `PlanResult.rss_kb`)."""

    seconds: float
    every_s: float = 5.0


Step = Start | Sleep | WaitLine | Wait | Stop | Kill | Monitor
_STEPS: dict[str, type] = {c.__name__: c for c in (Start, Sleep, WaitLine, Wait, Stop, Kill,
                                                   Monitor)}


@dataclass
class PlanResult:
    out_dir: Path
    returncodes: dict[str, int | None]
    log_tails: dict[str, str]
    rss_kb: dict[str, list[int]] = field(default_factory=dict)
    interrupted: bool = False
    error: str | None = None

    def log_path(self, name: str) -> Path:
        return self.out_dir / f"{name}.log"

    def controller(self, name: str) -> dict[str, Any]:
        """The controller's --stats-out JSON."""
        return json.loads((self.out_dir / f"{name}.json").read_text())

    def plant(self, name: str) -> dict[str, Any]:
        """The plant's plant.json (steps, lost commands, timeouts, safe steps, faults)."""
        return json.loads((self.out_dir / name / "plant.json").read_text())

    def metrics(self, name: str) -> dict[str, Any]:
        """The plant's metrics.json (comfort and effort from the truth)."""
        return json.loads((self.out_dir / name / "metrics.json").read_text())

    def truth(self, name: str) -> dict[str, Any]:
        import numpy as np

        with np.load(self.out_dir / name / "truth.npz") as z:
            return {k: z[k] for k in z.files}

    def check(self) -> PlanResult:
        """Raise HilError when the plan was interrupted or failed (with the logs' tails)."""
        if self.error is not None or self.interrupted:
            tails = "\n".join(f"--- {n}.log:\n{t}" for n, t in self.log_tails.items() if t)
            raise HilError(f"{self.error or 'interrupted'}\n{tails}".rstrip())
        return self


# --- where a plan can run -----------------------------------------------------------------------
def netns_prefix() -> list[str]:
    """`unshare -n` as root, `unshare -r -n` (a user namespace) otherwise."""
    return ["unshare", "-n"] if os.geteuid() == 0 else ["unshare", "-r", "-n"]


def in_netns(command: str) -> list[str]:
    """The argv that runs the shell `command` in a fresh private network namespace set up for
    udp_multicast (`NETNS_SETUP`), for a caller that runs its own processes there."""
    return [*netns_prefix(), "sh", "-c", f"{NETNS_SETUP_SHELL}; exec {command}"]


def watch_command(pid: int, bus: str = NETNS_BUS) -> str:
    """The shell command that shows a running namespace's traffic live (python-can's viewer,
    entered into the namespace of member `pid`; docs/CAN.md, "Watching a HIL run")."""
    interface, _, channel = bus.partition(":")
    enter = f"nsenter -t {pid} -n" if os.geteuid() == 0 else \
        f"nsenter -t {pid} -U -n --preserve-credentials"  # the namespace of `unshare -r -n`
    return f"{enter} {sys.executable} -m can.viewer -i {interface} -c {channel} " \
           "--bus-kwargs fd=False"


def netns_unavailable_reason() -> str | None:
    """None when a private network namespace can be made here, else why not."""
    if sys.platform != "linux":
        return "a private network namespace needs Linux"
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} not found (util-linux / iproute2)"
    probe = subprocess.run([*netns_prefix(), "true"], capture_output=True, text=True,
                           check=False)
    if probe.returncode != 0:
        return f"cannot create a network namespace ({' '.join(netns_prefix())}: " \
               f"{(probe.stderr or probe.stdout).strip() or probe.returncode}); run as root"
    return None


def setup_netns() -> None:
    """Inside a fresh namespace: bring loopback up with the multicast route.

    Raises:
        UnavailableError: a set-up command failed.
    """
    for cmd in NETNS_SETUP:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise UnavailableError(f"network namespace set-up `{' '.join(cmd)}` failed: "
                                   f"{done.stderr.strip()}")


# --- children that never outlive us ------------------------------------------------------------
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def spawn(cmd: list[str], log_path: Path | None = None, **kwargs: Any) -> subprocess.Popen:
    """Start `cmd` so that it dies with us (PR_SET_PDEATHSIG = SIGTERM); output to `log_path`."""
    if log_path is not None:
        with log_path.open("wb") as log:
            return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent,
                                    **kwargs)
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent, **kwargs)


def stop_process(proc: subprocess.Popen, grace_s: float = STOP_GRACE_S,
                 stop_signal: int = signal.SIGTERM) -> int | None:
    """`stop_signal` (SIGTERM), wait up to `grace_s`, then SIGKILL; returns the exit status."""
    if proc.poll() is None:
        proc.send_signal(stop_signal)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def child_command(kind: str, name: str, args: list[str], out: Path, bus: str) -> list[str]:
    """`python -P -m <module> ...` for a process of `kind` (see the module docstring). -P: the
    working directory is not put first on sys.path, so a child imports the build this
    interpreter has installed (a compiled one: docs/TIMING.md) even when run from a checkout,
    whose interpreted firmware_py would otherwise shadow it."""
    module = MODULES.get(kind)
    if module is None:
        raise ValueError(f"kind: must be one of {sorted(MODULES)}, got {kind!r}")
    py = [sys.executable, "-P", "-m", module]
    if kind == "controller":
        return [*py, "--bus", bus, "--stats-out", str(out / f"{name}.json"), *args]
    if kind == "plant":
        return [*py, "--bus", bus, "--out", str(out / name), *args]
    if kind == "pingpong":  # args: the role first (plant_emulator.pingpong)
        return [*py, args[0], "--bus", bus, *args[1:]]
    if kind == "canlogger":
        interface, _, channel = bus.partition(":")
        return [*py, "-i", interface, "-c", channel, "-f", *args]
    return [*py, "record", "--bus", bus, "--dir", str(out / name), *args]


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def _install(handlers: dict[int, Any]) -> dict[int, Any]:
    """Install signal handlers (main thread only: a plan run from a worker thread, as tests do,
    keeps the process's handlers); returns the previous ones."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, h) for s, h in handlers.items()}


@contextlib.contextmanager
def _signals_ignored() -> Iterator[None]:
    previous = _install({signal.SIGINT: signal.SIG_IGN, signal.SIGTERM: signal.SIG_IGN})
    try:
        yield
    finally:
        _install(previous)


def _execute(out: Path, plan: list[Step], bus: str) -> PlanResult:
    """Carry the plan out here (no namespace of our own)."""
    procs: dict[str, subprocess.Popen] = {}
    stop_signal: dict[str, int] = {}
    rss: dict[str, list[int]] = {}
    error: str | None = None
    interrupted = False

    def on_signal(signum: int, frame: object) -> None:
        raise Terminated

    previous = _install({signal.SIGTERM: on_signal, signal.SIGINT: on_signal})
    try:
        for step in plan:
            if isinstance(step, Start):
                stop_signal[step.name] = STOP_SIGNALS.get(step.kind, signal.SIGTERM)
                procs[step.name] = spawn(
                    child_command(step.kind, step.name, step.args, out, bus),
                    out / f"{step.name}.log")
            elif isinstance(step, Sleep):
                time.sleep(step.seconds)
            elif isinstance(step, WaitLine):
                proc, log = procs[step.name], out / f"{step.name}.log"
                end = time.monotonic() + step.timeout_s
                while step.text not in log.read_text(errors="replace"):
                    if proc.poll() is not None:
                        error = f"{step.name} exited at start (status {proc.returncode})"
                        break
                    if time.monotonic() > end:
                        error = f"{step.name} did not say {step.text!r} within " \
                                f"{step.timeout_s:g} s"
                        break
                    time.sleep(0.05)
                if error:
                    break
            elif isinstance(step, Wait):
                try:
                    procs[step.name].wait(step.timeout_s)
                except subprocess.TimeoutExpired:
                    error = f"{step.name} did not finish within {step.timeout_s:g} s"
                    break
            elif isinstance(step, Stop):
                stop_process(procs[step.name], step.timeout_s, stop_signal[step.name])
            elif isinstance(step, Kill):
                procs[step.name].kill()
                procs[step.name].wait(10)
            elif isinstance(step, Monitor):
                end = time.monotonic() + step.seconds
                while time.monotonic() < end:
                    for n, p in procs.items():
                        if p.poll() is None:
                            rss.setdefault(n, []).append(_rss_kb(p.pid))
                    time.sleep(min(step.every_s, max(end - time.monotonic(), 0.0)))
    except (KeyboardInterrupt, Terminated):
        interrupted = True
    finally:
        with _signals_ignored():  # no second interrupt mid-cleanup
            for n, p in procs.items():
                if p.poll() is None:
                    p.send_signal(stop_signal[n])
            for n, p in procs.items():
                stop_process(p, stop_signal=stop_signal[n])
        _install(previous)
    return PlanResult(out, {n: p.returncode for n, p in procs.items()},
                      {n: _tail(out / f"{n}.log") for n in procs}, rss, interrupted, error)


def run_plan(out_dir: Path, plan: list[Step], *, bus: str = NETNS_BUS, netns: bool = True,
             timeout_s: float | None = None) -> PlanResult:
    """Carry `plan` out, in a private network namespace when `netns` (module docstring).

    A signal (Ctrl-C, SIGTERM) does not raise here: every process is stopped and the result
    comes back with `interrupted` set, so the caller can write what it has, marked so, before
    it exits. `timeout_s` bounds the whole run in a namespace.

    Raises:
        UnavailableError: no namespace can be made here.
        HilError: the driver in the namespace failed outright (its output's tail).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    if not netns:
        return _execute(out_dir, plan, bus)
    why = netns_unavailable_reason()
    if why is not None:
        raise UnavailableError(f"HIL over udp_multicast: {why}")
    result_path = out_dir / "harness.json"
    result_path.unlink(missing_ok=True)
    spec = json.dumps({"out": str(out_dir), "bus": bus,
                       "plan": [{"op": type(s).__name__, **asdict(s)} for s in plan]})
    driver = spawn([*netns_prefix(), sys.executable, "-P", "-m", "plant_emulator.harness", spec],
                   out_dir / "harness.log")
    # unshare execs the driver: its pid is a member of the namespace from now on
    log.info("private network namespace: pid %d; watch the bus with %s", driver.pid,
             watch_command(driver.pid, bus))
    interrupted = False
    timed_out = False
    try:
        driver.wait(timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
    except (KeyboardInterrupt, Terminated):
        interrupted = True
    finally:
        # the driver stops its processes on SIGTERM and reports what it had; meanwhile no
        # second signal may cut that short (the children die with the driver regardless)
        with _signals_ignored():
            stop_process(driver)
    if result_path.exists():
        r = json.loads(result_path.read_text())
        error = r["error"] or (f"the run did not finish within {timeout_s:g} s"
                               if timed_out else None)
        return PlanResult(out_dir, r["returncodes"], r["log_tails"], r["rss_kb"],
                          r["interrupted"] or interrupted, error)
    if interrupted:
        return PlanResult(out_dir, {}, {"harness": _tail(out_dir / "harness.log")}, {}, True)
    raise HilError(f"the namespace driver failed (status {driver.returncode}):\n"
                   + _tail(out_dir / "harness.log"))


def _main(spec_text: str) -> int:
    """Inside the namespace: set it up, carry the plan out, leave harness.json."""
    spec = json.loads(spec_text)
    out = Path(spec["out"])
    plan = [_STEPS[s.pop("op")](**s) for s in spec["plan"]]
    setup_netns()
    result = _execute(out, plan, spec["bus"])
    doc = {k: v for k, v in asdict(result).items() if k != "out_dir"}
    (out / "harness.json").write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1]))
