"""The link: the receiver's checks (table-driven, pure), the python-can path over `virtual`
in-process, the lean path and its python-can interop across processes over udp_multicast in a
private network namespace, and open_bus's specs.

Run as a script, this file is also the peers of the cross-process tests (`_peer_main`).
"""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import CanLinkError, ConfigError, FrameEncodeError
from firmware_py.core.signals import STEP_MODULUS, FaultCode, Measurements, Mode
from firmware_py.link.canlink import PythonCanTransport, open_bus
from firmware_py.link.codec import STEP_LOW_MODULUS
from firmware_py.link.e2e import e2e_p1_crc
from firmware_py.link.node import (
    EcuLink,
    PlantLink,
    _parse_udp_channel,
    open_ecu_link,
    open_plant_link,
    shipped_plans,
)
from firmware_py.link.receiver import EcuReceiver
from firmware_py.link.transport import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.harness import in_netns, netns_unavailable_reason

REPO = Path(__file__).resolve().parents[1]
PLANS = shipped_plans()
A, B, SYNC = PLANS["SEAT_SENSORS_A"], PLANS["SEAT_SENSORS_B"], PLANS["SEAT_HIL_SYNC"]


def meas_for(step: int) -> Measurements:
    """Deterministic measurements both peers can compute, on the signals' grids."""
    return Measurements(sprung_accel_mps2=0.01 * (step % 700) - 3.0,
                        roll_rad=2e-5 * (step % 50), spool_position_m=-1e-6 * (step % 9000),
                        pressure_drop_pa=1000.0 * step, stroke_m=5e-6 * (step % 1000))


def frames_for(step: int, counter: int | None = None) -> list[tuple[int, bytes]]:
    c = step % 15 if counter is None else counter
    m = meas_for(step)
    return [(A.frame_id, A.encode(SprungAccel=m.sprung_accel_mps2, RollAngle=m.roll_rad,
                                  PlantStep=step % STEP_MODULUS, counter=c)),
            (B.frame_id, B.encode(PlantStepLow=step % STEP_LOW_MODULUS,
                                  SpoolPosition=m.spool_position_m,
                                  PressureDrop=m.pressure_drop_pa, Stroke=m.stroke_m,
                                  counter=c))]


def _close_to(got: Measurements, want: Measurements) -> bool:
    return all(abs(getattr(got, f) - getattr(want, f)) <= tol for f, tol in (
        ("sprung_accel_mps2", 0.005), ("roll_rad", 1e-5), ("spool_position_m", 5e-7),
        ("pressure_drop_pa", 500.0), ("stroke_m", 2.5e-6)))


def feed(rx: EcuReceiver, frames: list[tuple[int, bytes]], flags: int = 0) -> None:
    for frame_id, data in frames:
        rx.feed(frame_id, flags, data, 0)


# --- the receiver's checks, table-driven --------------------------------------------------------
def _corrupt(data: bytes) -> bytes:
    return bytes((data[0] ^ 0x01,)) + data[1:]


def _counter15(data: bytes) -> bytes:
    body = bytes((data[1] | 0x0F,)) + data[2:]
    return bytes((e2e_p1_crc(A.frame_id, body),)) + body


def _repeated(data: bytes) -> bytes:  # the counter of step 0's frame again, CRC valid
    body = bytes((data[1] & 0xF0,)) + data[2:]
    return bytes((e2e_p1_crc(A.frame_id, body),)) + body


def _out_of_range(data: bytes) -> bytes:  # SprungAccel raw 32001 (> 320 m/s^2), CRC valid
    body = data[1:2] + (32001).to_bytes(2, "little", signed=True) + data[4:]
    return bytes((e2e_p1_crc(A.frame_id, body),)) + body


# (name, how the sensor A frame of step 1 is altered, its flags, counter expected, fault)
CHECKS = [
    ("bad CRC", _corrupt, 0, "rx_rejected_wrong_crc", FaultCode.BAD_CRC),
    ("wrong length", lambda d: d[:7], 0, "rx_rejected_wrong_length", FaultCode.BAD_CRC),
    ("counter 15", _counter15, 0, "rx_rejected_bad_counter", FaultCode.BAD_CRC),
    ("out of range", _out_of_range, 0, "rx_rejected_out_of_range", FaultCode.OUT_OF_RANGE),
    ("repeated counter", _repeated, 0, "rx_e2e_repeated", FaultCode.BAD_COUNTER),
    ("remote frame", lambda d: b"", FLAG_REMOTE, "rx_rejected_not_a_data_frame",
     FaultCode.NONE),
    ("FD frame", lambda d: d + bytes(4), FLAG_FD, "rx_rejected_not_a_data_frame",
     FaultCode.NONE),
    ("extended id", lambda d: d, FLAG_EXTENDED, "rx_rejected_not_a_data_frame",
     FaultCode.NONE),
    ("error frame", lambda d: b"", FLAG_ERROR, "rx_error_frames", FaultCode.NONE),
]


@pytest.mark.parametrize(("alter", "flags", "counter", "fault"), [c[1:] for c in CHECKS],
                         ids=[c[0] for c in CHECKS])
def test_each_check_counts_and_reports_its_fault(alter, flags: int, counter: str,  # type: ignore[no-untyped-def]
                                                 fault: FaultCode) -> None:
    rx = EcuReceiver(PLANS)
    feed(rx, frames_for(0))
    assert rx.take()[0] is not None
    (fid_a, a1), (fid_b, b1) = frames_for(1)
    rx.feed(fid_a, flags, alter(a1), 0)
    rx.feed(fid_b, 0, b1, 0)
    reading, got_fault = rx.take()
    assert reading is None  # the A frame was refused: no reading of step 1
    assert rx.counts[counter] == 1
    assert got_fault is fault  # what the status frame will say (NONE: SENSOR_STALE)


@pytest.mark.parametrize("junk", ["remote", "fd", "length", "extended", "crc"])
def test_foreign_frames_on_a_sensor_id_do_not_move_its_e2e_state(junk: str) -> None:
    """Junk cannot open the counter window: 30 junk frames, then a jump of 3 is still a wrong
    sequence, as without them."""
    rx = EcuReceiver(PLANS)
    feed(rx, frames_for(0))
    rx.take()
    before = rx.e2e("SEAT_SENSORS_A").allowed_delta
    fid, data = frames_for(1)[0]
    for _ in range(30):
        if junk == "remote":
            rx.feed(fid, FLAG_REMOTE, b"", 0)
        elif junk == "fd":
            rx.feed(fid, FLAG_FD, data + bytes(8), 0)
        elif junk == "length":
            rx.feed(fid, 0, data[:5], 0)
        elif junk == "extended":
            rx.feed(fid, FLAG_EXTENDED, data, 0)
        else:
            rx.feed(fid, 0, _corrupt(data), 0)
    assert rx.e2e("SEAT_SENSORS_A").allowed_delta == before
    feed(rx, frames_for(3))  # a jump of 3 within one period: beyond max_delta_counter 2
    assert rx.counts["rx_e2e_wrong_sequence"] == 2


@pytest.mark.parametrize("empty_cycles", [1, 2, 5, 12])
def test_lost_frames_widen_the_window_per_empty_cycle(empty_cycles: int) -> None:
    """The fuzzer's case: the plant keeps counting through `empty_cycles` cycles the
    controller sees nothing in; its next frame is accepted, not refused as forged."""
    rx = EcuReceiver(PLANS)
    for step in range(60):
        feed(rx, frames_for(step))
        rx.take()
    for _ in range(empty_cycles):
        assert rx.take() == (None, FaultCode.NONE)
    feed(rx, frames_for(60 + empty_cycles))
    reading, fault = rx.take()
    assert reading is not None and reading.step == 60 + empty_cycles
    assert rx.counts["rx_e2e_wrong_sequence"] == 0
    assert rx.counts["rx_e2e_ok_some_lost"] == 2


def test_sensor_frames_pair_in_either_order_count_drops_and_sync_is_read() -> None:
    rx = EcuReceiver(PLANS)
    a, b = frames_for(7)
    rx.feed(b[0], 0, b[1], 0)  # B first
    assert rx.feed(a[0], 0, a[1], 123)
    assert rx.reading_t_ns == 123  # the arrival of the frame that completed it
    reading, _ = rx.take()
    assert reading is not None and reading.step == 7
    assert _close_to(reading.measurements, meas_for(7))
    a2, b2 = frames_for(8)
    rx.feed(a2[0], 0, a2[1], 0)
    a9, b9 = frames_for(9)
    rx.feed(b9[0], 0, b9[1], 0)  # B of another step: waits
    assert rx.reading is None and rx.unpaired == 0
    assert rx.feed(a9[0], 0, a9[1], 0)  # A of 9 replaces A of 8 (whose B was lost): a pair
    assert rx.unpaired == 1
    reading, _ = rx.take()
    assert reading is not None and reading.step == 9
    sync = SYNC.encode(Lockstep=1, Running=0, ScenarioCode=3, RunId=4242,
                       StepPeriod=CONTROL_PERIOD_S, counter=0)
    rx.feed(SYNC.frame_id, 0, sync, 0)
    assert rx.run_id == 4242 and rx.plant_running is False


def test_values_decode_bit_exact_to_cantools() -> None:
    from firmware_py.link.codec import FrameCodec, load_database

    codec = FrameCodec(load_database())
    rx = EcuReceiver(PLANS)
    for i, step in enumerate(range(0, 4000, 37)):
        frames = frames_for(step, counter=i % 15)
        feed(rx, frames)
        reading, _ = rx.take()
        ref_a, ref_b = (codec.decode(*f) for f in frames)
        assert reading is not None
        m = reading.measurements
        assert (m.sprung_accel_mps2, m.roll_rad) == (ref_a.signals["SprungAccel"],
                                                     ref_a.signals["RollAngle"])
        assert (m.spool_position_m, m.pressure_drop_pa, m.stroke_m) == (
            ref_b.signals["SpoolPosition"], ref_b.signals["PressureDrop"],
            ref_b.signals["Stroke"])


# --- the python-can path, in-process over `virtual` --------------------------------------------
@pytest.fixture
def virtual_pair():  # type: ignore[no-untyped-def]
    channel = f"seat-test-{uuid.uuid4().hex}"
    ecu = EcuLink(PythonCanTransport(open_bus(f"virtual:{channel}", receive_own_messages=True),
                                     frozenset({0x100, 0x101, 0x310})), PLANS)
    plant = PlantLink(PythonCanTransport(open_bus(f"virtual:{channel}"),
                                         frozenset({0x080, 0x300})), PLANS)
    raw = open_bus(f"virtual:{channel}")
    yield ecu, plant, raw
    ecu.close()
    plant.close()
    raw.shutdown()


def test_python_can_path_round_trip_and_filters(virtual_pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = virtual_pair
    assert ecu.send_command(0.001, Mode.ACTIVE, echo_step=5)  # comes back: own message
    raw.send(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False))
    for frame_id, data in plant.sensor_frames(meas_for(123), 123, counter=0):
        plant.send(frame_id, data)
    assert ecu.wait(1.0)
    reading, fault = ecu.take()
    assert reading is not None and reading.step == 123 and fault is FaultCode.NONE
    assert _close_to(reading.measurements, meas_for(123))
    assert ecu.counters["rx_filtered"] == 2
    # the plant receives the command with its arrival time
    assert plant.wait_command(5, time.monotonic_ns() + int(1e9))
    assert plant.receiver.spool_m == pytest.approx(0.001) and plant.receiver.mode == 1
    assert abs(plant.receiver.received_ns - time.monotonic_ns()) < 1e9


def test_tx_counter_per_message_wraps(virtual_pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = virtual_pair
    for i in range(17):
        ecu.send_command(0.0, Mode.INIT, echo_step=i)
    seen = []
    while (msg := raw.recv(0.1)) is not None:
        seen.append(msg.data[1] & 0x0F)
    assert seen == [*range(15), 0, 1]


def test_command_out_of_range_raises_and_sends_nothing(virtual_pair) -> None:  # type: ignore[no-untyped-def]
    ecu, plant, raw = virtual_pair
    with pytest.raises(FrameEncodeError, match="SpoolCommand"):
        ecu.send_command(0.02, Mode.ACTIVE, echo_step=0)
    with pytest.raises(FrameEncodeError, match="SpoolCommand"):
        ecu.send_command(float("nan"), Mode.ACTIVE, echo_step=0)
    assert ecu.counters["tx_ok"] == 0 and raw.recv(0.05) is None


def test_tx_error_is_counted_not_raised() -> None:
    link = EcuLink(PythonCanTransport(open_bus(f"virtual:{uuid.uuid4().hex}"), frozenset()))
    link.transport.bus.shutdown()  # the bus goes away under the link
    assert link.send_command(0.0, Mode.SAFE, echo_step=0) is False
    assert link.counters["tx_error"] == 1 and link.last_tx_error
    link.close()


class _FullTxQueueSocket:
    """The kernel side of a full transmit queue: every send fails with `err` (ENOBUFS is what
    a CAN interface whose txqueuelen is used up returns). vcan has no queue, so a real one
    cannot be filled here (tests/test_socketcan_faults.py); only the socket is replaced, the
    transports' own send code runs."""

    def __init__(self, err: int) -> None:
        self.err = err

    def send(self, data: bytes) -> int:
        raise OSError(self.err, os.strerror(self.err))

    def sendto(self, data: bytes, dest: object) -> int:
        raise OSError(self.err, os.strerror(self.err))

    def close(self) -> None:
        pass


def _lean_transport(kind: str, err: int):  # type: ignore[no-untyped-def]
    from firmware_py.link.transport import SocketCanTransport, UdpMulticastTransport

    cls = SocketCanTransport if kind == "socketcan" else UdpMulticastTransport
    transport: Any = object.__new__(cls)  # no AF_CAN here: only the socket is stood in for
    transport._sock = _FullTxQueueSocket(err)
    transport._dest = ("239.74.163.2", 43113)
    transport.description = f"{kind}:test"
    transport.last_tx_error = None
    return transport


def _python_can_transport(err: int) -> PythonCanTransport:
    bus = open_bus(f"virtual:{uuid.uuid4().hex}")

    def send(msg: can.Message, timeout: float | None = None) -> None:
        # as python-can's socketcan backend raises it: CanOperationError from the OSError
        try:
            raise OSError(err, os.strerror(err))
        except OSError as error:
            raise can.CanOperationError(f"Failed to transmit: {error.strerror}",
                                        error.errno) from error

    bus.send = send  # type: ignore[method-assign]
    return PythonCanTransport(bus, frozenset())


@pytest.mark.parametrize("path", ["socketcan", "udp_multicast", "python-can"])
@pytest.mark.parametrize(("err", "counter"), [(errno.ENOBUFS, "tx_queue_full"),
                                              (errno.EIO, "tx_error")])
def test_a_full_transmit_queue_is_counted_not_raised(path: str, err: int, counter: str) -> None:
    """ENOBUFS on send (issue 14 item 1) is a defined event on every path: the frame is
    dropped, `tx_queue_full` counts it, the send returns False and nothing raises; any other
    refusal counts as `tx_error`. The loop carries on (the next cycle sends again)."""
    transport = (_python_can_transport(err) if path == "python-can"
                 else _lean_transport(path, err))
    link = EcuLink(transport)
    for _ in range(3):
        assert link.send_command(0.0, Mode.SAFE, echo_step=0) is False
    other = {"tx_queue_full": "tx_error", "tx_error": "tx_queue_full"}[counter]
    assert link.counters[counter] == 3 and link.counters[other] == 0
    assert link.counters["tx_ok"] == 0
    assert link.last_tx_error and os.strerror(err) in link.last_tx_error
    link.close()


@settings(max_examples=300, deadline=None)
@given(can_id=st.integers(0, 0x7FF), data=st.binary(min_size=0, max_size=8),
       timestamp=st.floats(0.0, 4e9, allow_nan=False))
def test_the_lean_udp_format_is_python_cans_byte_for_byte(can_id: int, data: bytes,
                                                          timestamp: float) -> None:
    """The lean udp_multicast transport writes exactly what python-can's udp_multicast
    `pack_message` writes for the same classic frame, and reads back what python-can writes,
    so python-can tools on the group (can.logger, cantools monitor) and the lean path see the
    same frames."""
    from can.interfaces.udp_multicast.utils import pack_message, unpack_message

    from firmware_py.link.transport import pack_udp_frame, unpack_udp_frame

    msg = can.Message(timestamp=timestamp, arbitration_id=can_id, is_extended_id=False,
                      data=data, channel=None)
    ours = pack_udp_frame(can_id, data, timestamp)
    assert ours == pack_message(msg)
    assert unpack_udp_frame(pack_message(msg)) == (can_id, 0, data)
    back = unpack_message(ours)
    assert (back.arbitration_id, bytes(back.data), back.timestamp) == (can_id, data, timestamp)


def test_wait_times_out_and_drain_does_not_block(virtual_pair) -> None:  # type: ignore[no-untyped-def]
    ecu, _, _ = virtual_pair
    t0 = time.monotonic()
    assert not ecu.wait(0.05)
    assert 0.04 <= time.monotonic() - t0 < 1.0
    ecu.drain()
    assert ecu.take() == (None, FaultCode.NONE)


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


def test_an_empty_spec_is_refused_not_guessed() -> None:
    with pytest.raises(ConfigError, match="auto"):
        open_bus("  ")


@pytest.mark.parametrize(
    ("channel", "group", "port"),
    [("239.74.163.2", "239.74.163.2", 43113), ("239.74.163.2:43114", "239.74.163.2", 43114),
     ("[ff15::1]:5000", "ff15::1", 5000), ("ff15::1", "ff15::1", 43113)],
)
def test_udp_channel_parsing(channel: str, group: str, port: int) -> None:
    assert _parse_udp_channel("udp_multicast:" + channel, channel) == (group, port)


def _clean_python_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    if Path("/etc/can.conf").exists():
        pytest.skip("/etc/can.conf exists on this machine")
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setenv("HOME", str(tmp_path))
    for key in list(os.environ):
        if key.startswith("CAN_"):
            monkeypatch.delenv(key)


def test_open_bus_auto_uses_python_can_environment(monkeypatch: pytest.MonkeyPatch,
                                                   tmp_path: Path) -> None:
    _clean_python_can_config(monkeypatch, tmp_path)
    channel = uuid.uuid4().hex
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", channel)
    bus = open_bus("auto")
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
@pytest.mark.parametrize("path", ["lean", "python-can"])
def test_socketcan_without_af_can_gives_the_errno_97_hint(path: str) -> None:
    with pytest.raises(CanLinkError) as info:
        open_ecu_link("socketcan:vcan0", path=path)
    text = str(info.value)
    assert "errno 97" in text and "vcan-vm" in text and "udp_multicast" in text
    assert isinstance(info.value.__cause__, OSError)
    assert info.value.__cause__.errno == errno.EAFNOSUPPORT


def test_udp_lean_transport_refuses_a_unicast_group() -> None:
    with pytest.raises(CanLinkError, match="not a multicast"):
        open_ecu_link("udp_multicast:10.0.0.1")


# --- across two processes over udp_multicast, in a private network namespace ---------------------
PEER_STEPS = 300
_NO_NETNS = netns_unavailable_reason()


@pytest.mark.hil
@pytest.mark.skipif(_NO_NETNS is not None, reason=str(_NO_NETNS))
@pytest.mark.parametrize(("plant_path", "ecu_path"),
                         [("lean", "lean"), ("lean", "python-can"), ("python-can", "lean")])
def test_lockstep_across_two_processes(plant_path: str, ecu_path: str) -> None:
    """Both paths speak the same wire format: a lean plant answered by a python-can ECU and
    the other way round, each value bit-identical, nothing refused."""
    me = Path(__file__).resolve()
    cmd = f"{sys.executable} {me} pair {PEER_STEPS} {plant_path} {ecu_path}"
    done = subprocess.run(in_netns(cmd), capture_output=True, text=True,
                          timeout=90, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    plant, ecu = result["plant"], result["ecu"]
    assert plant["answered"] == PEER_STEPS and plant["echo_mismatch"] == 0
    assert ecu["readings"] == PEER_STEPS and ecu["value_mismatch"] == 0
    for side in (plant, ecu):
        c = side["counters"]
        assert c["rx_e2e_wrong_crc"] == 0 and c["rx_e2e_wrong_sequence"] == 0
        assert c["rx_rejected_undecodable"] == 0


def _peer_main(argv: list[str]) -> int:
    """`pair N PLANT_PATH ECU_PATH` runs a plant and an ECU process and prints their JSON;
    `plant N PATH` / `ecu N PATH` are the two sides."""
    role, steps = argv[0], int(argv[1])
    spec = "udp_multicast:239.74.163.2:43119"
    if role == "pair":
        me = [sys.executable, str(Path(__file__).resolve())]
        ecu = subprocess.Popen([*me, "ecu", str(steps), argv[3]], stdout=subprocess.PIPE,
                               text=True)
        plant = subprocess.Popen([*me, "plant", str(steps), argv[2]], stdout=subprocess.PIPE,
                                 text=True)
        out_plant, _ = plant.communicate(timeout=60)
        out_ecu, _ = ecu.communicate(timeout=20)
        if plant.returncode or ecu.returncode:
            print(f"plant rc={plant.returncode} ecu rc={ecu.returncode}", file=sys.stderr)
            return 1
        print(json.dumps({"plant": json.loads(out_plant), "ecu": json.loads(out_ecu)}))
        return 0
    path = argv[2]
    if role == "plant":
        link = open_plant_link(spec, path=path)
        deadline = time.monotonic() + 20.0
        while True:  # hello: until the ECU answers with a command
            link.send_sync(run_id=1, is_lockstep=True, is_running=True, scenario_code=0,
                           step_period_s=CONTROL_PERIOD_S)
            if link.wait_command(0xFFFF, time.monotonic_ns() + 20_000_000):
                break
            if time.monotonic() > deadline:
                print("plant: no ECU", file=sys.stderr)
                return 1
        answered = mismatch = 0
        for step in range(steps):
            for frame_id, data in link.sensor_frames(meas_for(step), step, step % 15):
                link.send(frame_id, data)
            if not link.wait_command(step, time.monotonic_ns() + 2_000_000_000):
                print(f"plant: no command for step {step}", file=sys.stderr)
                return 1
            answered += 1
            mismatch += link.receiver.echo_step != step
        for _ in range(3):
            link.send_sync(run_id=1, is_lockstep=True, is_running=False, scenario_code=0,
                           step_period_s=CONTROL_PERIOD_S)
        print(json.dumps({"answered": answered, "echo_mismatch": mismatch,
                          "counters": link.counters}))
        link.close()
        return 0
    link = open_ecu_link(spec, path=path)
    readings = mismatch = 0
    while True:
        if link.receiver.run_id is not None and not link.receiver.plant_running:
            break
        if not link.wait(0.02):
            if link.receiver.run_id is not None and readings == 0:
                link.send_command(0.0, Mode.INIT, echo_step=0xFFFF)  # hello back
            continue
        reading, _ = link.take()
        assert reading is not None
        readings += 1
        mismatch += not _close_to(reading.measurements, meas_for(reading.step))
        link.send_command(max(-0.012, min(0.012, reading.measurements.stroke_m * 0.01)),
                          Mode.ACTIVE, echo_step=reading.step)
    print(json.dumps({"readings": readings, "value_mismatch": mismatch,
                      "counters": link.counters}))
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(_peer_main(sys.argv[1:]))
