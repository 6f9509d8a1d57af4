"""CanLink and open_bus: in-process over `virtual`, across processes over `udp_multicast` in a
private network namespace, and the SocketCAN error path on a kernel without AF_CAN.

Run as a script, this file is also the two peers of the cross-process test (see `_peer_main`).
"""

from __future__ import annotations

import ast
import errno
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import can
import pytest

from firmware_py.core.errors import CanLinkError, ConfigError
from firmware_py.core.signals import Measurements, Mode
from firmware_py.link import canlink
from firmware_py.link import codec as frames
from firmware_py.link.canlink import CanLink, open_bus
from firmware_py.link.codec import (
    CTRL_STATUS,
    ECU_RX_NAMES,
    HIL_SYNC,
    PLANT_RX_NAMES,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    FrameCodec,
    FrameEncodeError,
    SensorAssembler,
    load_database,
)
from firmware_py.link.e2e import E2EStatus

REPO = Path(__file__).resolve().parents[1]
CODEC = FrameCodec(load_database())


def meas_for(step: int) -> Measurements:
    """Deterministic measurements both peers can compute."""
    return Measurements(sprung_accel_mps2=0.01 * (step % 700) - 3.0, roll_rad=1e-4 * (step % 50),
                        spool_position_m=-1e-6 * (step % 9000), pressure_drop_pa=1000.0 * step,
                        stroke_m=5e-6 * (step % 1000))


def _close_to(got: Measurements, want: Measurements) -> bool:
    pairs = [(got.sprung_accel_mps2, want.sprung_accel_mps2, 0.001),
             (got.roll_rad, want.roll_rad, 1e-5),
             (got.spool_position_m, want.spool_position_m, 5e-7),
             (got.pressure_drop_pa, want.pressure_drop_pa, 500.0),
             (got.stroke_m, want.stroke_m, 2.5e-6)]
    return all(abs(g - w) <= tol * 1.0001 for g, w, tol in pairs)


# --- in-process over `virtual` ------------------------------------------------------------------
@pytest.fixture
def channel() -> str:
    return f"seat-test-{uuid.uuid4().hex}"


@pytest.fixture
def pair(channel: str):  # type: ignore[no-untyped-def]
    """(ecu link, plant link, raw injector bus) on one private virtual channel."""
    ecu = CanLink(open_bus(f"virtual:{channel}", receive_own_messages=True), CODEC, ECU_RX_NAMES)
    plant = CanLink(open_bus(f"virtual:{channel}"), CODEC, PLANT_RX_NAMES)
    raw = open_bus(f"virtual:{channel}")
    yield ecu, plant, raw
    ecu.close()
    plant.close()
    raw.shutdown()


def test_sensors_round_trip_over_virtual(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    before = time.monotonic()
    assert plant.send_sensors(meas_for(123), step=123)
    got = ecu.drain()
    after = time.monotonic()
    assert [f.name for _, f in got] == [SENSORS_A, SENSORS_B]
    assert all(f.e2e is E2EStatus.OK for _, f in got)
    # timestamps are on the monotonic clock (the virtual bus stamps with the wall clock)
    assert all(before - 0.05 <= t <= after + 0.05 for t, _ in got)
    reading = SensorAssembler().push_all(f for _, f in got)
    assert reading is not None and reading.step == 123
    assert _close_to(reading.measurements, meas_for(123))
    assert ecu.drain() == []  # nothing left, and drain did not block


def test_many_steps_counter_wraps_and_stream_is_valid(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    assert not ecu.is_valid(SENSORS_A)
    for step in range(40):  # counters run 0..14 and wrap twice
        plant.send_sensors(meas_for(step), step)
    got = ecu.drain(max_frames=1000)
    assert len(got) == 80
    c = ecu.counters
    assert c["rx_ok"] == 80 and c["rx_e2e_ok"] == 80 and c["rx_e2e_wrong_sequence"] == 0
    assert ecu.is_valid(SENSORS_A) and ecu.is_valid(SENSORS_B)
    assert plant.counters["tx_ok"] == 80


def test_drain_respects_max_frames(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    for step in range(5):
        plant.send_sensors(meas_for(step), step)
    assert len(ecu.drain(max_frames=3)) == 3
    assert len(ecu.drain()) == 7


def test_own_and_foreign_frames_are_filtered(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = pair
    assert ecu.send_command(0.001, Mode.ACTIVE, echo_step=5)  # comes back: own message
    raw.send(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False))
    raw.send(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=True))  # 29-bit
    plant.send_sensors(meas_for(1), 1)  # behind three frames the filter drops
    got = ecu.drain()
    assert [f.name for _, f in got] == [SENSORS_A, SENSORS_B]
    assert ecu.counters["rx_filtered"] == 3
    assert ecu.counters["rx_rejected_unknown_id"] == 0  # filtered, not rejected
    # the plant receives the command, and its own sensor frames are not looped back to it
    cmds = plant.drain()
    assert [f.name for _, f in cmds] == [SPOOL_CMD]
    cmd = frames.decode_command(cmds[0][1])
    assert cmd.echo_step == 5 and cmd.command.spool_command_m == pytest.approx(0.001)


def test_bad_frames_are_counted_by_reason(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = pair
    frame_id, data = CODEC.encode_sensors(meas_for(0), 0, counter=0)[0]
    bad = bytes((data[0] ^ 0x01,)) + data[1:]
    assert plant.send(frame_id, bad)
    plant.send(frame_id, data[:7])
    raw.send(can.Message(arbitration_id=frame_id, is_remote_frame=True, dlc=8,
                         is_extended_id=False))
    raw.send(can.Message(is_error_frame=True))
    assert ecu.drain() == []
    c = ecu.counters
    assert c["rx_rejected_wrong_crc"] == 1
    assert c["rx_rejected_wrong_length"] == 1
    assert c["rx_rejected_not_a_data_frame"] == 2
    assert c["rx_e2e_wrong_crc"] == 3  # the error frame has no message to charge
    assert c["rx_ok"] == 0
    # the good frame then passes
    plant.send(frame_id, data)
    assert [f.e2e for _, f in ecu.drain()] == [E2EStatus.OK]


def test_repeated_frame_is_dropped(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    frame_id, data = CODEC.encode_sensors(meas_for(0), 0, counter=3)[0]
    plant.send(frame_id, data)
    plant.send(frame_id, data)
    assert len(ecu.drain()) == 1
    assert ecu.counters["rx_e2e_repeated"] == 1


def test_lost_frame_is_ok_some_lost(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    for counter in (0, 2):
        plant.send(*CODEC.encode_sensors(meas_for(counter), counter, counter=counter)[0])
    assert [f.e2e for _, f in ecu.drain()] == [E2EStatus.OK, E2EStatus.OK_SOME_LOST]


def test_check_missing_reports_no_new_data(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    plant.send_message(SENSORS_A, frames.sensor_signals(meas_for(0), 0)[0], clamp=True)
    ecu.drain()
    assert ecu.check_missing([SENSORS_A, SENSORS_B]) == {SENSORS_B}
    assert ecu.check_missing([SENSORS_A]) == {SENSORS_A}  # nothing new since the last call
    assert ecu.counters["rx_e2e_no_new_data"] == 2
    assert ecu.receiver(SENSORS_B).last_status is E2EStatus.NO_NEW_DATA


def test_stream_goes_invalid_after_five_missing_periods(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    for step in range(3):
        plant.send_sensors(meas_for(step), step)
        ecu.drain()
        ecu.check_missing([SENSORS_A, SENSORS_B])
    assert ecu.is_valid(SENSORS_A)
    for _ in range(4):
        ecu.check_missing([SENSORS_A])
    assert ecu.is_valid(SENSORS_A)
    ecu.check_missing([SENSORS_A])
    assert not ecu.is_valid(SENSORS_A)


def test_recv_waits_skips_filtered_and_times_out(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = pair
    raw.send(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False))
    plant.send_sync(run_id=9, is_lockstep=True, is_running=True, scenario_code=3,
                    step_period_s=0.001)
    item = ecu.recv(timeout_s=1.0)
    assert item is not None and item[1].name == HIL_SYNC
    sync = frames.decode_sync(item[1])
    assert (sync.run_id, sync.is_lockstep, sync.scenario_code) == (9, True, 3)
    assert ecu.recv(timeout_s=0.02) is None
    assert ecu.recv(timeout_s=0.0) is None


def test_tx_counter_per_message_and_wrap(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    for i in range(17):
        ecu.send_command(0.0, Mode.INIT, echo_step=i)
    ecu.send_status(Mode.INIT, 0, 0.1, 0.0, 0)
    got = plant.drain(max_frames=100)
    counters = [f.counter for _, f in got if f.name == SPOOL_CMD]
    assert counters == [*range(15), 0, 1]
    assert [f.counter for _, f in got if f.name == CTRL_STATUS] == [0]


def test_command_out_of_range_raises_and_sends_nothing(pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, _ = pair
    with pytest.raises(FrameEncodeError, match="SpoolCommand"):
        ecu.send_command(0.02, Mode.ACTIVE, echo_step=0)
    assert ecu.counters["tx_ok"] == 0 and plant.drain() == []


def test_tx_error_is_counted_not_raised(channel: str) -> None:
    link = CanLink(open_bus(f"virtual:{channel}"), CODEC, ECU_RX_NAMES)
    link.bus.shutdown()  # the bus goes away under the link
    assert link.send_command(0.0, Mode.SAFE, echo_step=0) is False
    assert link.counters["tx_error"] == 1 and link.last_tx_error
    link.close()


def test_fileno_close_and_context_manager(channel: str) -> None:
    with CanLink(open_bus(f"virtual:{channel}"), CODEC, ECU_RX_NAMES) as link:
        assert link.fileno() == -1  # the virtual bus has no file descriptor
        bus = link.bus
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))
    link.close()  # twice is fine


def test_rx_names_must_exist(channel: str) -> None:
    bus = open_bus(f"virtual:{channel}")
    try:
        with pytest.raises(ConfigError, match="SEAT_NOPE"):
            CanLink(bus, CODEC, {"SEAT_NOPE"})
    finally:
        bus.shutdown()


class _KernelFilteredBus(can.BusABC):
    """A bus that, like socketcan, applies filters below python-can."""

    def __init__(self) -> None:
        self.applied: Any = "never"
        super().__init__(channel="fake")

    def _apply_filters(self, filters: Any) -> None:
        self.applied = filters

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[None, bool]:
        return None, True


def test_filters_go_to_the_kernel_only_where_the_bus_filters_there(channel: str) -> None:
    kernel = _KernelFilteredBus()
    CanLink(kernel, CODEC, ECU_RX_NAMES).close()
    assert sorted(f["can_id"] for f in kernel.applied) == [0x100, 0x101, 0x310]
    assert all(f["can_mask"] == 0x7FF and f["extended"] is False for f in kernel.applied)
    # software-filtered bus: python-can's filters would make recv(timeout=0) stop early
    link = CanLink(open_bus(f"virtual:{channel}"), CODEC, ECU_RX_NAMES)
    assert link.bus.filters is None and not link.kernel_filters
    link.close()


# --- open_bus ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("nope:x", "unknown interface"),
        ("socketcan", "missing channel"),
        ("virtual", "missing channel"),
        ("udp_multicast:10.1.2.3", "not a multicast"),
        ("udp_multicast:239.1.2.3:notaport", "udp_multicast"),
    ],
)
def test_open_bus_bad_specs(spec: str, match: str) -> None:
    with pytest.raises(CanLinkError, match=match):
        open_bus(spec)


@pytest.mark.parametrize(
    ("channel", "group", "port"),
    [("239.74.163.2", "239.74.163.2", None), ("239.74.163.2:43114", "239.74.163.2", 43114),
     ("[ff15::1]:5000", "ff15::1", 5000), ("ff15::1", "ff15::1", None)],
)
def test_udp_channel_parsing(channel: str, group: str, port: int | None) -> None:
    assert canlink._parse_udp_channel(channel) == (group, port)


def _clean_python_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    if any(Path(p).exists() for p in ("/etc/can.conf",)):
        pytest.skip("/etc/can.conf exists on this machine")
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setenv("HOME", str(tmp_path))
    for key in list(os.environ):
        if key.startswith("CAN_"):
            monkeypatch.delenv(key)


def test_open_bus_auto_uses_python_can_environment(monkeypatch: pytest.MonkeyPatch,
                                                   tmp_path: Path, channel: str) -> None:
    _clean_python_can_config(monkeypatch, tmp_path)
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", channel)
    bus = open_bus("auto")
    try:
        assert bus.channel_info == f"Virtual bus channel {channel}"
    finally:
        bus.shutdown()


def test_open_bus_auto_uses_the_config_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                            channel: str) -> None:
    _clean_python_can_config(monkeypatch, tmp_path)
    (tmp_path / "can.conf").write_text(f"[default]\ninterface = virtual\nchannel = {channel}\n")
    bus = open_bus("")
    try:
        assert bus.channel_info == f"Virtual bus channel {channel}"
    finally:
        bus.shutdown()


def test_open_bus_auto_without_configuration_says_what_to_do(monkeypatch: pytest.MonkeyPatch,
                                                             tmp_path: Path) -> None:
    _clean_python_can_config(monkeypatch, tmp_path)
    with pytest.raises(CanLinkError, match="CAN_INTERFACE"):
        open_bus("auto")


def _af_can_available() -> bool:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError):
        return False
    return True


@pytest.mark.skipif(_af_can_available(), reason="this kernel has SocketCAN (AF_CAN works)")
def test_socketcan_without_af_can_gives_the_errno_97_hint() -> None:
    with pytest.raises(CanLinkError) as info:
        open_bus("socketcan:vcan0")
    text = str(info.value)
    assert "errno 97" in text and "vcan-vm" in text and "udp_multicast" in text
    assert isinstance(info.value.__cause__, OSError)
    assert info.value.__cause__.errno == errno.EAFNOSUPPORT


def test_only_canlink_imports_can() -> None:
    """The architecture's rule: one thin adapter owns the bus."""
    offenders = []
    for pkg in ("firmware_py", "plant_emulator"):
        for path in sorted((REPO / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ""] if isinstance(node, ast.ImportFrom)
                         and node.level == 0 else [])
                if any(n == "can" or n.startswith("can.") for n in names):
                    offenders.append(str(path.relative_to(REPO)))
    assert offenders == ["firmware_py/link/canlink.py"]


# --- across two processes over udp_multicast in a private network namespace ------------------
NETNS_SETUP = "ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; "
HIL_STEPS = 300


def _netns_available() -> str | None:
    """None if `unshare -n` works here, else the reason to skip."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip not installed"
    if os.geteuid() != 0:
        return "unshare -n needs root here"
    probe = subprocess.run(["unshare", "-n", "sh", "-c", NETNS_SETUP + "true"],
                           capture_output=True, text=True, timeout=10)
    if probe.returncode != 0:
        return f"unshare -n failed: {probe.stderr.strip()}"
    return None


@pytest.mark.hil
def test_lockstep_across_two_processes_over_udp_multicast() -> None:
    reason = _netns_available()
    if reason:
        pytest.skip(reason)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = NETNS_SETUP + f"exec {sys.executable} {Path(__file__).resolve()} pair {HIL_STEPS}"
    done = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True, text=True,
                          timeout=60, env=env, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    plant, ecu = result["plant"], result["ecu"]
    assert plant["answered"] == HIL_STEPS and plant["echo_mismatch"] == 0
    assert ecu["readings"] == HIL_STEPS and ecu["value_mismatch"] == 0
    assert ecu["counters"]["rx_e2e_wrong_crc"] == 0
    assert ecu["counters"]["rx_e2e_wrong_sequence"] == 0
    assert ecu["counters"]["rx_filtered"] >= HIL_STEPS  # its own commands, looped back
    assert plant["counters"]["rx_filtered"] >= 2 * HIL_STEPS  # its own sensor frames
    assert plant["counters"]["rx_e2e_wrong_crc"] == 0


def _peer_main(argv: list[str]) -> int:
    """Peers of the cross-process test. `pair N` runs a plant and an ECU process and prints
    {"plant": ..., "ecu": ...}; `plant N` / `ecu N` are the two sides, each printing JSON."""
    role, steps = argv[0], int(argv[1])
    spec = "udp_multicast:239.74.163.2:43119"
    if role == "pair":
        me = [sys.executable, str(Path(__file__).resolve())]
        ecu = subprocess.Popen([*me, "ecu", str(steps)], stdout=subprocess.PIPE, text=True)
        plant = subprocess.Popen([*me, "plant", str(steps)], stdout=subprocess.PIPE, text=True)
        out_plant, _ = plant.communicate(timeout=45)
        out_ecu, _ = ecu.communicate(timeout=10)
        if plant.returncode or ecu.returncode:
            print(f"plant rc={plant.returncode} ecu rc={ecu.returncode}", file=sys.stderr)
            return 1
        print(json.dumps({"plant": json.loads(out_plant), "ecu": json.loads(out_ecu)}))
        return 0
    if role == "plant":
        with CanLink.open(spec, CODEC, PLANT_RX_NAMES) as link:
            deadline = time.monotonic() + 10.0
            while True:  # hello: until the ECU answers with a status frame
                link.send_sync(run_id=1, is_lockstep=True, is_running=False, scenario_code=0,
                               step_period_s=0.001)
                item = link.recv(0.02)
                if item is not None and item[1].name == CTRL_STATUS:
                    break
                if time.monotonic() > deadline:
                    print("plant: no ECU", file=sys.stderr)
                    return 1
            link.send_sync(run_id=1, is_lockstep=True, is_running=True, scenario_code=0,
                           step_period_s=0.001)
            answered = mismatch = 0
            for step in range(steps):
                link.send_sensors(meas_for(step), step)
                while True:
                    item = link.recv(2.0)
                    if item is None:
                        print(f"plant: no command for step {step}", file=sys.stderr)
                        return 1
                    if item[1].name == SPOOL_CMD:
                        break
                cmd = frames.decode_command(item[1])
                answered += 1
                mismatch += cmd.echo_step != step
            link.send_sync(run_id=1, is_lockstep=True, is_running=False, scenario_code=0,
                           step_period_s=0.001)
            print(json.dumps({"answered": answered, "echo_mismatch": mismatch,
                              "counters": link.counters}))
        return 0
    if role == "ecu":
        with CanLink.open(spec, CODEC, ECU_RX_NAMES) as link:
            asm = SensorAssembler()
            readings = mismatch = 0
            running = False
            while True:
                item = link.recv(5.0)
                if item is None:
                    print("ecu: timeout", file=sys.stderr)
                    return 1
                frame = item[1]
                if frame.name == HIL_SYNC:
                    sync = frames.decode_sync(frame)
                    if sync.is_running:
                        running = True
                    elif running:
                        break  # end of the run
                    else:
                        link.send_status(Mode.INIT, 0, 0.1, 0.0, 0)
                    continue
                reading = asm.push(frame)
                if reading is None:
                    continue
                readings += 1
                mismatch += not _close_to(reading.measurements, meas_for(reading.step))
                spool = max(-0.012, min(0.012, reading.measurements.stroke_m * 0.01))
                link.send_command(spool, Mode.ACTIVE, echo_step=reading.step)
            print(json.dumps({"readings": readings, "value_mismatch": mismatch,
                              "counters": link.counters}))
        return 0
    print(f"unknown role {role}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_peer_main(sys.argv[1:]))
