"""Host-side tests of scripts/vcan-vm, the QEMU wrapper that gives a command real SocketCAN.

These run on the host, not inside the VM, and need no AF_CAN here, so they carry no
``socketcan`` marker. The ones that boot the VM take several seconds each (software
emulation), so they run only with SEAT_TEST_VCAN_VM=1:

    SEAT_TEST_VCAN_VM=1 python -m pytest tests/test_vcan_vm.py -v

The argument and refusal checks below need no VM and always run.
"""

from __future__ import annotations

import fcntl
import json
import os
import platform
import pty
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import termios
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "vcan-vm"
DEPS = REPO / "scripts" / "ci-system-deps.sh"

# Generous: a boot is ~5 s on an idle machine, Python inside runs ~15-20x slower than here,
# and CI machines are shared.
VM_TIMEOUT_S = 300

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
VM_ENABLED = os.environ.get("SEAT_TEST_VCAN_VM") == "1"

needs_vm = pytest.mark.skipif(
    not VM_ENABLED,
    reason="boots a QEMU VM (several seconds each): set SEAT_TEST_VCAN_VM=1 to run",
)
needs_root = pytest.mark.skipif(not IS_ROOT, reason="scripts/vcan-vm needs root")
needs_x86_64 = pytest.mark.skipif(
    platform.machine() != "x86_64", reason="scripts/vcan-vm needs an x86_64 host"
)


def run_vm(*args: str, timeout: float = VM_TIMEOUT_S, **kw) -> subprocess.CompletedProcess:
    """Run scripts/vcan-vm with ARGS; stdout (the guest command's output) and stderr apart."""
    return subprocess.run(
        [str(SCRIPT), *args],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
        **kw,
    )


def explain(proc: subprocess.CompletedProcess) -> str:
    return f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"


# ------------------------------------------------------------------ no VM needed -----------


def test_scripts_are_executable_and_parse() -> None:
    for path in (SCRIPT, DEPS):
        assert os.access(path, os.X_OK), f"{path} is not executable"
        subprocess.run(["bash", "-n", str(path)], check=True)


@pytest.mark.skipif(shutil.which("shellcheck") is None, reason="shellcheck not installed")
def test_shellcheck_clean() -> None:
    proc = subprocess.run(["shellcheck", str(SCRIPT), str(DEPS)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_help_exits_zero() -> None:
    proc = run_vm("--help", timeout=30)
    assert proc.returncode == 0
    assert "usage: scripts/vcan-vm" in proc.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "no command given"),
        (("--mem", "lots", "--", "true"), "--mem"),
        (("--timeout", "soon", "--", "true"), "--timeout"),
        (("--vcan", "not a name", "--", "true"), "--vcan"),
        (("--mtu", "64", "--", "true"), "--mtu"),
        (("--bogus", "--", "true"), "unknown option"),
    ],
)
def test_bad_arguments_fail_with_125_and_a_message(args: tuple[str, ...], message: str) -> None:
    proc = run_vm(*args, timeout=30)
    assert proc.returncode == 125, explain(proc)
    assert message in proc.stderr


@pytest.mark.skipif(not IS_ROOT or shutil.which("setpriv") is None, reason="needs root and setpriv")
def test_refuses_to_run_without_root() -> None:
    # A copy in a directory anyone may enter: a clone under root's home (mode 700) is out of
    # the unprivileged user's reach, and the shell then exits 126 before the script's check.
    with tempfile.TemporaryDirectory() as tmp:
        os.chmod(tmp, 0o755)
        script = Path(tmp) / SCRIPT.name
        shutil.copy2(SCRIPT, script)
        proc = subprocess.run(
            ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", str(script), "--",
             "true"],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=30,
            cwd="/",
        )
    assert proc.returncode == 125, explain(proc)
    assert "must run as root" in proc.stderr


def test_deps_script_check_mode_knows_the_vm_packages() -> None:
    if shutil.which("dpkg-query") is None:
        pytest.skip("not a Debian/Ubuntu machine")
    # --check installs nothing; it exits 0 (all there) or 1 (names what is missing).
    proc = subprocess.run([str(DEPS), "--check", "vm"], capture_output=True, text=True, timeout=60)
    assert proc.returncode in (0, 1), proc.stderr
    if proc.returncode == 1:
        assert "missing:" in proc.stderr


# ------------------------------------------------------------------ in the VM --------------


def vm_test(fn):
    """Mark a test that boots the VM: opt-in, root, x86_64, slow."""
    for mark in (needs_vm, needs_root, needs_x86_64, pytest.mark.slow):
        fn = mark(fn)
    return fn


@vm_test
def test_exit_status_zero() -> None:
    proc = run_vm("--", "true")
    assert proc.returncode == 0, explain(proc)


@vm_test
def test_exit_status_three_cwd_and_environment() -> None:
    # The command runs in the caller's working directory with the caller's SEAT_* variables
    # (quoting intact), and its output reaches our stdout.
    work = REPO / "tests"
    proc = run_vm(
        "--",
        "sh",
        "-c",
        'pwd; echo "probe=$SEAT_PROBE vm=$SEAT_VCAN_VM ifaces=$SEAT_VCAN_VM_IFACES";'
        " command -v python3; exit 3",
        cwd=work,
        env={**os.environ, "SEAT_PROBE": 'it\'s "quoted" $HOME'},
    )
    assert proc.returncode == 3, explain(proc)
    lines = proc.stdout.splitlines()
    assert lines[0] == str(work.resolve())
    assert lines[1] == 'probe=it\'s "quoted" $HOME vm=1 ifaces=vcan0'
    host_python3 = shutil.which("python3")
    if host_python3 and "/shims/" in host_python3 and shutil.which("pyenv"):
        # pyenv shims are resolved on the host: inside, python3 is the real interpreter.
        assert "/shims/" not in lines[2], lines[2]
        assert (
            Path(lines[2]).resolve()
            == Path(
                subprocess.run(
                    ["pyenv", "which", "python3"], capture_output=True, text=True, cwd=work
                ).stdout.strip()
            ).resolve()
        )



@vm_test
def test_cwd_under_tmp_keeps_host_tmp_and_temp_files_work(tmp_path: Path) -> None:
    # From a directory under /tmp the guest keeps the host's /tmp (over 9p), where an
    # unlinked open file fails with ENOENT (pytest's capture died of it): TMPDIR is a tmpfs.
    work = Path(tempfile.mkdtemp(dir="/tmp", prefix="vcan-vm-test."))
    try:
        (work / "host-file").write_text("seen\n")
        proc = run_vm(
            "--", "python3", "-c",
            "import os, tempfile; print(open('host-file').read().strip());"
            " f = tempfile.TemporaryFile(); f.write(b'x'); f.truncate(0);"
            " print(os.environ['TMPDIR'], 'ok')",
            cwd=work,
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    assert proc.returncode == 0, explain(proc)
    assert proc.stdout.split() == ["seen", "/dev/shm", "ok"], explain(proc)


@vm_test
def test_timeout_kills_the_vm() -> None:
    # One second is less than the boot: the VM is killed before the command starts.
    proc = run_vm("--timeout", "1", "--", "sleep", "600", timeout=60)
    assert proc.returncode == 124, explain(proc)
    assert "timed out after 1 s" in proc.stderr


GUEST_CHECK = textwrap.dedent(
    """
    import json, multiprocessing as mp, os, socket, sys, time
    import can

    out = {}
    with open("/sys/class/net/vcan0/type") as f:
        out["vcan0_type"] = int(f.read())          # 280 = ARPHRD_CAN
    with open("/sys/class/net/vcan0/operstate") as f:
        out["vcan0_state"] = f.read().strip()
    with open("/sys/class/net/vcan0/mtu") as f:
        out["vcan0_mtu"] = int(f.read())           # 72: the kernel's default, CAN FD capable
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.bind(("vcan0",))
    s.close()

    def echo(ready):
        # Another process: answer every frame on 0x100 with id + 1 and the same data.
        with can.Bus(interface="socketcan", channel="vcan0",
                     can_filters=[{"can_id": 0x100, "can_mask": 0x7FF}]) as bus:
            ready.set()
            while True:
                msg = bus.recv(30)
                if msg is None or msg.data == b"quit":
                    return
                bus.send(can.Message(arbitration_id=0x101, data=msg.data, is_extended_id=False))

    ready = mp.Event()
    child = mp.Process(target=echo, args=(ready,))
    child.start()
    assert ready.wait(60)
    rtts = []
    with can.Bus(interface="socketcan", channel="vcan0", receive_own_messages=True,
                 can_filters=[{"can_id": 0x101, "can_mask": 0x7FF},
                              {"can_id": 0x123, "can_mask": 0x7FF}]) as bus:
        bus.send(can.Message(arbitration_id=0x123, data=b"hi", is_extended_id=False))
        own = bus.recv(10)
        out["own"] = [own.arbitration_id, own.data.hex()] if own else None
        for i in range(20):
            t0 = time.perf_counter()
            bus.send(can.Message(arbitration_id=0x100, data=bytes([i, 0xA5]),
                                 is_extended_id=False))
            reply = bus.recv(10)
            rtts.append(time.perf_counter() - t0)
            assert reply is not None and reply.arbitration_id == 0x101, reply
            assert reply.data == bytes([i, 0xA5]), reply
        bus.send(can.Message(arbitration_id=0x100, data=b"quit", is_extended_id=False))
    child.join(30)
    out["child_exit"] = child.exitcode
    out["round_trips"] = len(rtts)
    out["rtt_median_ms"] = sorted(rtts)[len(rtts) // 2] * 1e3
    out["python"] = sys.executable
    print("RESULT " + json.dumps(out))
    """
)


@vm_test
def test_vcan0_and_python_can_round_trip_inside() -> None:
    # The same interpreter that runs this test runs inside the VM (the guest chroots into /).
    proc = run_vm("--", sys.executable, "-c", GUEST_CHECK)
    assert proc.returncode == 0, explain(proc)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, explain(proc)
    out = json.loads(line[len("RESULT ") :])
    assert out["vcan0_type"] == 280
    assert out["vcan0_state"] in ("unknown", "up")  # vcan reports "unknown" when up
    assert out["vcan0_mtu"] == 72
    assert out["own"] == [0x123, b"hi".hex()]
    assert out["round_trips"] == 20
    assert out["child_exit"] == 0
    assert out["python"] == sys.executable


@vm_test
def test_candump_sees_frames_inside() -> None:
    if shutil.which("candump") is None or shutil.which("cansend") is None:
        pytest.skip("can-utils not installed (scripts/ci-system-deps.sh installs it)")
    script = (
        "candump -L -n 1 -T 20000 vcan0 > /tmp/dump & sleep 1; "
        "cansend vcan0 123#DEADBEEF; wait; cat /tmp/dump"
    )
    proc = run_vm("--", "sh", "-c", script)
    assert proc.returncode == 0, explain(proc)
    assert "vcan0 123#DEADBEEF" in proc.stdout


@vm_test
def test_terminal_mode_passes_ctrl_c_and_window_size() -> None:
    # From a terminal the command gets the serial port as its controlling tty, the caller's
    # window size, and Ctrl-C (as SIGINT inside, not as a kill of the VM).
    pid, fd = pty.fork()
    if pid == 0:  # pragma: no cover - the child
        fcntl.ioctl(0, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
        script = (
            "trap 'echo got-SIGINT; exit 9' INT; stty size; echo READY; while :; do sleep 0.2; done"
        )
        os.execv(str(SCRIPT), [str(SCRIPT), "--", "sh", "-c", script])
    buf, sent, deadline = b"", False, time.monotonic() + VM_TIMEOUT_S
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 1)
            if ready:
                try:
                    chunk = os.read(fd, 4096)
                except OSError:  # EIO: the child closed the terminal
                    break
                if not chunk:
                    break
                buf += chunk
            if b"READY" in buf and not sent:
                time.sleep(0.5)
                os.write(fd, b"\x03")
                sent = True
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    out = buf.decode(errors="replace")
    assert os.waitstatus_to_exitcode(status) == 9, out
    assert "30 100\r\n" in out
    assert "got-SIGINT\r\n" in out
    assert "\r\r\n" not in out
