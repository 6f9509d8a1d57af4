"""No process outlives the command that started it (issue 13, item 2).

Each parent that starts processes (seat-hil, seat-bench jitter, seat-sim sweep and tune with
their Dask workers) is signalled mid-run, with SIGTERM (systemctl stop, kill) and with SIGKILL
(which it cannot handle: only PR_SET_PDEATHSIG in its children can clean up then), and every
process it had started must be gone a few seconds later. SIGTERM and a terminal's Ctrl-C (SIGINT
to the whole group) must also end in one line `prog: interrupted`, exit 130, and a report
marked `"interrupted": true` where the command writes one. tests/test_study.py covers sweep's
Ctrl-C and SIGTERM with its resume.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

from plant_emulator.harness import netns_unavailable_reason  # noqa: E402

_NO_NETNS = netns_unavailable_reason()
needs_netns = pytest.mark.skipif(_NO_NETNS is not None, reason=str(_NO_NETNS))
pytestmark = pytest.mark.slow

GONE_WITHIN_S = 20.0


def _alive(procs: set) -> list:
    left = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                left.append(p)
        except psutil.NoSuchProcess:
            pass
    return left


def _describe(p) -> str:
    try:
        return f"{p.pid} {' '.join(p.cmdline()[:4])}"
    except psutil.Error:
        return str(p.pid)


def interrupt_mid_run(cmd: list[str], started: Callable[[set], bool], how: str,
                      timeout_s: float = 120.0) -> tuple[subprocess.Popen, str, set]:
    """Start `cmd` in its own session, wait until `started(descendants)`, signal it `how`
    (sigint-group, sigterm, sigkill), and return it, its stderr and every descendant seen.
    stderr goes to a file, not a pipe: a child that outlives the parent would hold a pipe open."""
    with tempfile.TemporaryFile("w+") as errf:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errf, text=True,
                                start_new_session=True)
        seen: set = set()
        deadline = time.monotonic() + timeout_s
        try:
            while time.monotonic() < deadline and proc.poll() is None:
                try:
                    seen |= set(psutil.Process(proc.pid).children(recursive=True))
                except psutil.NoSuchProcess:
                    break
                if started(seen):
                    break
                time.sleep(0.1)
            assert proc.poll() is None, "ended before it was signalled"
            assert started(seen), "not started in time"
            time.sleep(1.0)  # mid-run, not mid-start
            seen |= set(psutil.Process(proc.pid).children(recursive=True))
            if how == "sigint-group":
                os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
            else:
                proc.send_signal(signal.SIGTERM if how == "sigterm" else signal.SIGKILL)
            proc.wait(timeout_s)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            errf.seek(0)
            err = errf.read()
    end = time.monotonic() + GONE_WITHIN_S
    while _alive(seen) and time.monotonic() < end:
        time.sleep(0.2)
    left = _alive(seen)
    for p in left:  # do not leave them to the next test
        with contextlib.suppress(psutil.Error):
            p.kill()
    assert seen, "it started no process"
    assert not left, "outlived the parent: " + "; ".join(_describe(p) for p in left)
    return proc, err, seen


def check_interrupted(proc: subprocess.Popen, err: str, prog: str, how: str) -> None:
    if how == "sigkill":
        assert proc.returncode == -signal.SIGKILL
        return
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == f"{prog}: interrupted", err


def no_half_files(out: Path) -> None:
    """Outputs are written under a temporary name and renamed: none is left half-written."""
    assert not [p for p in out.rglob("*.tmp*")], sorted(out.rglob("*.tmp*"))


def _running(fragment: str) -> Callable[[set], bool]:
    def check(procs: set) -> bool:
        for p in procs:
            try:
                if any(fragment in part for part in p.cmdline()):
                    return True
            except psutil.Error:
                pass
        return False
    return check


HOWS = ["sigint-group", "sigterm", "sigkill"]


@needs_netns
@pytest.mark.parametrize("how", HOWS)
def test_seat_hil_leaves_no_process_and_an_interrupted_report(tmp_path, how) -> None:
    out = tmp_path / "hil"
    cmd = [sys.executable, "-m", "plant_emulator.hil", "--out", str(out), "--mode", "lockstep",
           "--duration", "120", "--bus", "netns"]
    proc, err, seen = interrupt_mid_run(cmd, _running("plant_emulator.plant_process"), how)
    assert len(seen) >= 3, seen  # the namespace's driver, the controller and the plant
    check_interrupted(proc, err, "seat-hil", how)
    no_half_files(out)
    if how != "sigkill":
        report = json.loads((out / "report.json").read_text())
        assert report["interrupted"] is True
        assert report["steps_planned"] == 120_000


@needs_netns
@pytest.mark.parametrize("how", ["sigterm", "sigkill"])
def test_seat_bench_leaves_no_process(tmp_path, how) -> None:
    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "plant_emulator.jitter", "jitter", "--out", str(out),
           "--duration", "120", "--no-cyclictest", "--priority", "none", "--plant-priority",
           "none", "--cpu", "none", "--plant-cpu", "none", "--no-lock-memory",
           # straight to the HIL (the references run before it; same harness, same guards)
           "--no-transport-floor", "--no-lean-cycle", "--no-compare-python-can"]
    proc, err, _ = interrupt_mid_run(cmd, _running("plant_emulator.plant_process"), how)
    check_interrupted(proc, err, "seat-bench", how)
    no_half_files(out)
    if how != "sigkill":
        assert json.loads((out / "jitter.json").read_text())["interrupted"] is True


def _dask_workers(procs: set) -> bool:
    """Both workers of the LocalCluster are up (they are spawned Pythons)."""
    n = 0
    for p in procs:
        try:
            if "multiprocessing" in " ".join(p.cmdline()):
                n += 1
        except psutil.Error:
            pass
    return n >= 2


def test_seat_sim_sweep_killed_leaves_no_worker(tmp_path) -> None:
    """SIGKILL: the Dask workers die with the sweep (the SIGTERM and Ctrl-C cases and the resume
    are tests/test_study.py's)."""
    pytest.importorskip("distributed")
    set_file = tmp_path / "long.toml"
    set_file.write_text('name = "long"\nseed = 1\nruns = 40\nduration_s = 2.0\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "plant_emulator.sim_cli", "sweep", "--set", str(set_file),
           "--controllers", "smc_qft", "--workers", "2", "--out", str(out), "-q"]
    proc, err, _ = interrupt_mid_run(cmd, _dask_workers, "sigkill")
    check_interrupted(proc, err, "seat-sim", "sigkill")


@pytest.mark.parametrize("how", ["sigterm", "sigkill"])
def test_seat_sim_tune_leaves_no_worker(tmp_path, how) -> None:
    pytest.importorskip("optuna")
    pytest.importorskip("distributed")
    set_file = tmp_path / "t.toml"
    set_file.write_text('name = "t"\nseed = 1\nruns = 4\nduration_s = 2.0\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "plant_emulator.sim_cli", "tune", "--set", str(set_file),
           "--controllers", "smc_qft", "--trials", "200", "--workers", "2", "--out", str(out),
           "-q"]
    proc, err, _ = interrupt_mid_run(cmd, _dask_workers, how)
    check_interrupted(proc, err, "seat-sim", how)
    no_half_files(out)
