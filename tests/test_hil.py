"""HIL end to end: controller and plant as separate processes talking only CAN frames.

One suite, run on several buses (python-can's back-to-back tests do the same): udp_multicast
in a private network namespace on this host, and real SocketCAN vcan0 (inside scripts/vcan-vm,
or on a machine with vcan0), where the traffic is also read with can-utils' candump; and on
both frame paths of both processes (`--link lean`, raw sockets and the compiled codec, and
`--link python-can`), which must give the same figures.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_py.core.controllers import ControllerKind
from plant_emulator.closed_loop import run_closed_loop
from plant_emulator.harness import netns_unavailable_reason
from plant_emulator.hil import main as hil_main
from plant_emulator.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
_NO_NETNS = netns_unavailable_reason()
needs_netns = pytest.mark.skipif(_NO_NETNS is not None, reason=str(_NO_NETNS))
# cantools by this interpreter, not by name from PATH (a plain shell may have no venv on it)
CANTOOLS_DECODE = [sys.executable, "-m", "cantools", "decode", str(ROOT / "dbc" / "seat.dbc")]


def _hil_run(tmp_path: Path, bus: str, link: str, *extra: str) -> dict:
    """One seat-hil run into tmp_path/hil on `bus` and `link`; its report."""
    out = tmp_path / "hil"
    rc = hil_main(["--out", str(out), "--bus", bus, "--link", link, *extra])
    assert rc == 0, (out / "plant.log").read_text() if (out / "plant.log").exists() else rc
    report = json.loads((out / "report.json").read_text())
    assert report["link"] == link
    return report


class HilSuite:
    BUS = "auto"
    LINK = "lean"
    LOCKSTEP_ARGS = ("--mode", "lockstep", "--duration", "2", "--road-class", "D",
                     "--speed", "90", "--no-plots")

    def _hil(self, tmp_path: Path, *extra: str) -> dict:
        return _hil_run(tmp_path, self.BUS, self.LINK, *extra)

    def test_lockstep_equals_in_process_run(self, tmp_path: Path) -> None:
        """Lockstep HIL over CAN equals seat-sim run's in-process loop to 1e-9 relative: the
        sensors are quantised to the CAN signals and the command to its frame in both."""
        self._check_lockstep(self._hil(tmp_path, *self.LOCKSTEP_ARGS), tmp_path / "hil")

    @staticmethod
    def _check_lockstep(report: dict, out: Path) -> None:
        assert report["steps"] == 2000
        assert report["frames_lost"] == 0
        assert not list(out.glob("*.png"))  # --no-plots
        expected = run_closed_loop(Scenario(road_class="D", speed_kmh=90.0, duration_s=2.0),
                                   ControllerKind.SMC_QFT).metrics
        for key, value in expected.items():
            assert report["metrics"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key

    def test_realtime_run_reports_timing_and_comfort(self, tmp_path: Path) -> None:
        if os.environ.get("SEAT_VCAN_VM") == "1":
            pytest.skip("real time inside the emulated VM means nothing (CPython ~18x slower "
                        "under TCG): the SocketCAN suite runs lockstep there")
        report = self._hil(tmp_path, "--mode", "realtime", "--duration", "2")
        assert report["steps"] == 2000
        assert report["mode"] == "realtime"
        assert 0 <= report["frames_lost"] <= 2000
        # the percentiles are of the answers inside the plant's window: on a machine too slow
        # for the path at 1 kHz (seen: python-can's on a host stealing the CPUs) there may be
        # none, and then there is nothing to take percentiles of
        if report["frames_lost"] < report["steps"]:
            assert set(report["command_latency_us"]) >= {"p50", "p99"}
        else:
            assert report["command_latency_us"] == {}
        assert report["metrics"]["floor_aw_mps2"] > 0.1
        assert (tmp_path / "hil" / "hil_spectra.png").stat().st_size > 10_000


@needs_netns
class TestHilUdpMulticastNetns(HilSuite):
    BUS = "netns"


@needs_netns
class TestHilUdpMulticastNetnsPythonCan(HilSuite):
    BUS = "netns"
    LINK = "python-can"


@pytest.mark.socketcan
class TestHilSocketCanPythonCan(HilSuite):
    BUS = "socketcan:vcan0"
    LINK = "python-can"


DumpedRun = tuple[dict, Path, "Path | None"]  # report, the run's directory, the candump log


@pytest.fixture(scope="module")
def vcan0_lockstep_run(tmp_path_factory: pytest.TempPathFactory) -> DumpedRun:
    """TestHilSocketCan's lockstep run, with can-utils' candump logging vcan0 throughout (when
    installed: scripts/run-tests installs it as root, scripts/ci-system-deps.sh tools)."""
    suite = TestHilSocketCan
    tmp = tmp_path_factory.mktemp("hil_vcan0")
    if shutil.which("candump") is None:
        return _hil_run(tmp, suite.BUS, suite.LINK, *suite.LOCKSTEP_ARGS), tmp / "hil", None
    log = tmp / "candump.log"
    with open(log, "w") as sink:
        dump = subprocess.Popen(["candump", "-L", "vcan0"], stdout=sink)
        try:
            report = _hil_run(tmp, suite.BUS, suite.LINK, *suite.LOCKSTEP_ARGS)
        finally:
            dump.terminate()
            dump.wait(timeout=5)
    return report, tmp / "hil", log


@pytest.mark.socketcan
class TestHilSocketCan(HilSuite):
    """Under scripts/vcan-vm's emulation one HIL run costs minutes, so the lockstep run is also
    the one candump records: both tests read the same run."""

    BUS = "socketcan:vcan0"

    def test_lockstep_equals_in_process_run(self, vcan0_lockstep_run: DumpedRun) -> None:
        """As HilSuite's, on the run candump recorded."""
        report, out, _ = vcan0_lockstep_run
        self._check_lockstep(report, out)

    def test_candump_and_cantools_decode_a_live_run(self, vcan0_lockstep_run: DumpedRun
                                                     ) -> None:
        """can-utils' candump logs the live HIL traffic on vcan0 and cantools decodes it."""
        _, _, log = vcan0_lockstep_run
        if log is None:
            pytest.skip("can-utils' candump is not installed (scripts/ci-system-deps.sh tools)")
        decoded = subprocess.run(CANTOOLS_DECODE,
                                 input=log.read_text(), capture_output=True, text=True, check=True)
        assert decoded.stdout.count("SEAT_SENSORS_A(") >= 2000
        assert "SprungAccel:" in decoded.stdout
        assert "SEAT_SPOOL_CMD(" in decoded.stdout and "SpoolCommand:" in decoded.stdout


@needs_netns
def test_candump_option_records_a_live_run_that_cantools_decodes(tmp_path: Path) -> None:
    """seat-hil --candump: python -m can.logger records the live run inside the namespace
    (candump log format), and `cantools decode` with the DBC reads it."""
    log = tmp_path / "live.log"
    rc = hil_main(["--out", str(tmp_path / "hil"), "--mode", "lockstep", "--duration", "0.3",
                   "--candump", str(log)])
    assert rc == 0
    decoded = subprocess.run(CANTOOLS_DECODE,
                             input=log.read_text(), capture_output=True, text=True, check=True)
    assert decoded.stdout.count("SEAT_SENSORS_A(") >= 250
    assert "SEAT_SPOOL_CMD(" in decoded.stdout and "EchoStep:" in decoded.stdout


def test_no_bus_message_says_what_to_do(monkeypatch: pytest.MonkeyPatch, capsys,
                                        tmp_path: Path) -> None:
    import plant_emulator.hil as hil

    monkeypatch.setattr(hil, "has_vcan0", lambda: False)
    monkeypatch.setattr(hil, "netns_unavailable_reason", lambda: "not root")
    out = tmp_path / "hil"
    assert hil.main(["--out", str(out), "--duration", "1"]) == 3
    err = capsys.readouterr().err
    assert "ip link add dev vcan0 type vcan" in err and "vcan-vm" in err


@needs_netns
def test_the_printed_watch_command_enters_the_runs_namespace(tmp_path: Path) -> None:
    """seat-hil says how to watch its private namespace (nsenter into a member's pid); that
    command, with python-can's logger in place of its (interactive) viewer, records the run."""
    import shlex
    import signal
    import time

    err_path, log = tmp_path / "hil.err", tmp_path / "watched.log"
    started: list[subprocess.Popen] = []
    with err_path.open("w") as err:
        hil = subprocess.Popen([sys.executable, "-m", "plant_emulator.hil", "--out",
                                str(tmp_path / "hil"), "--mode", "lockstep", "--duration", "120",
                                "--bus", "netns"], stdout=subprocess.DEVNULL, stderr=err)
    try:
        deadline = time.monotonic() + 60
        while "watch the bus with " not in err_path.read_text() and time.monotonic() < deadline:
            assert hil.poll() is None, err_path.read_text()
            time.sleep(0.1)
        line = next(x for x in err_path.read_text().splitlines() if "watch the bus with " in x)
        argv = shlex.split(line.partition("watch the bus with ")[2])
        assert argv[argv.index("-m") + 1] == "can.viewer"
        argv[argv.index("-m") + 1] = "can.logger"
        watcher = subprocess.Popen([*argv, "-f", str(log)], stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        started.append(watcher)
        # its start-up (python-can's import), the plant's, and then the traffic
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and (not log.exists() or log.stat().st_size < 20_000):
            assert watcher.poll() is None and hil.poll() is None, err_path.read_text()
            time.sleep(0.2)
        # can.logger closes its file on KeyboardInterrupt; on a lockstep bus this busy it has
        # been seen to miss the SIGINT: what it wrote by then is enough
        watcher.send_signal(signal.SIGINT)
        try:
            watcher.wait(10)
        except subprocess.TimeoutExpired:
            watcher.kill()
            watcher.wait()
    finally:
        for proc in started:  # a failed assertion above must not leave the watcher running
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        hil.terminate()
        hil.wait(60)
    decoded = subprocess.run(CANTOOLS_DECODE, input=log.read_text(), capture_output=True,
                             text=True, check=True)
    assert "SEAT_SENSORS_A(" in decoded.stdout and "SEAT_SPOOL_CMD(" in decoded.stdout
