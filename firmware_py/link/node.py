"""The two nodes' links: a transport, the compiled codec and the node's receiver, with the typed
sends each node makes. This is what the 1 kHz loop and the plant process talk to.

    link = open_ecu_link("udp_multicast:239.74.163.2")           # the lean path (default)
    link = open_ecu_link("pcan:PCAN_USBBUS1")                      # python-can, any interface
    link = open_ecu_link("socketcan:vcan0", path="python-can")     # python-can, for comparison

Paths (`path`): "lean" (default) uses the raw transports of firmware_py.link.transport for
`socketcan:` and `udp_multicast:` specs and python-can for every other interface; "python-can"
uses python-can for all (firmware_py.link.canlink, the only module that imports `can`). Both
paths feed the same receiver, so they accept and refuse exactly the same frames.
"""

from __future__ import annotations

import functools
import time
from typing import Any

from firmware_py.core.errors import ConfigError
from firmware_py.core.signals import STEP_MODULUS, FaultCode, Measurements, SensorReading
from firmware_py.link.codec import STEP_LOW_MODULUS, load_database, status_values
from firmware_py.link.compiled import MessagePlan, compile_database
from firmware_py.link.e2e import COUNTER_MAX
from firmware_py.link.receiver import (
    CTRL_STATUS,
    HIL_SYNC,
    SENSORS_A,
    SENSORS_B,
    SPOOL_CMD,
    EcuReceiver,
    PlantReceiver,
)
from firmware_py.link.transport import TX_OK, TX_QUEUE_FULL

PATHS = ("lean", "python-can")
UDP_MULTICAST_DEFAULT_GROUP = "239.74.163.2"
UDP_MULTICAST_DEFAULT_PORT = 43113


@functools.cache
def shipped_plans() -> dict[str, MessagePlan]:
    """The packaged DBC compiled and checked against cantools (once per process)."""
    return compile_database(load_database())


def _parse_udp_channel(spec: str, channel: str) -> tuple[str, int]:
    if channel.startswith("["):
        host, sep, rest = channel[1:].partition("]")
        if not sep or (rest and not rest.startswith(":")):
            raise ConfigError(f"CAN spec {spec!r}: expected udp_multicast:[ipv6-group]:port")
        return host, int(rest[1:]) if rest else UDP_MULTICAST_DEFAULT_PORT
    if channel.count(":") == 1:
        host, port = channel.split(":")
        try:
            return host, int(port)
        except ValueError:
            raise ConfigError(f"CAN spec {spec!r}: port must be an integer") from None
    return channel, UDP_MULTICAST_DEFAULT_PORT


def open_transport(spec: str, rx_ids: frozenset[int], *, path: str = "lean",
                   timestamps: bool = False) -> Any:
    """The transport for a bus spec (see firmware_py.link.canlink for the spec syntax).

    Raises:
        ConfigError: an unknown `path`, or a malformed spec.
        CanLinkError: the bus could not be opened (the message says what to do).
    """
    if path not in PATHS:
        raise ConfigError(f"link: must be one of {list(PATHS)}, got {path!r}")
    interface, _, channel = spec.strip().partition(":")
    interface = interface.strip().lower()
    if path == "lean" and interface == "socketcan" and channel:
        from firmware_py.link.transport import SocketCanTransport

        return SocketCanTransport(channel, rx_ids, timestamps=timestamps)
    if path == "lean" and interface == "udp_multicast":
        from firmware_py.link.transport import UdpMulticastTransport

        group, port = _parse_udp_channel(spec, channel or UDP_MULTICAST_DEFAULT_GROUP)
        return UdpMulticastTransport(group, port, rx_ids=rx_ids, timestamps=timestamps)
    from firmware_py.link.canlink import PythonCanTransport, open_bus

    return PythonCanTransport(open_bus(spec), rx_ids)


class _Link:
    """What both nodes share: the transport, the plans, the counters, alive counters."""

    def __init__(self, transport: Any, plans: dict[str, MessagePlan]) -> None:
        self.transport = transport
        self.plans = plans
        self.description = getattr(transport, "description", type(transport).__name__)
        self._tx_counter: dict[str, int] = {}
        self.last_tx_error: str | None = None
        self.last_rx_error: str | None = None
        self.counts: dict[str, int]

    @property
    def counters(self) -> dict[str, int]:
        """A copy of the counters (every key always present; docs/SAFETY.md names them)."""
        out = dict(self.counts)
        out["rx_filtered"] += getattr(self.transport, "filtered", 0)
        return out

    def next_counter(self, name: str) -> int:
        """The alive counter for the next frame of `name` (advanced on every attempt, so a
        frame lost to a transmit error shows as a gap at the receiver)."""
        counter = self._tx_counter.get(name, 0)
        self._tx_counter[name] = 0 if counter >= COUNTER_MAX else counter + 1
        return counter

    def send(self, frame_id: int, data: bytes) -> bool:
        """One frame; a full transmit queue (counted `tx_queue_full`) or another refusal
        (`tx_error`, `last_tx_error`) returns False and never raises."""
        result = self.transport.send(frame_id, data)
        if result == TX_OK:
            self.counts["tx_ok"] += 1
            return True
        self.counts["tx_queue_full" if result == TX_QUEUE_FULL else "tx_error"] += 1
        self.last_tx_error = self.transport.last_tx_error
        return False

    def _read(self, timeout_s: float) -> tuple[int, int, bytes, int] | None:
        try:
            return self.transport.poll(timeout_s)
        except OSError as err:  # the interface went down, the socket failed: counted
            self.counts["rx_error"] += 1
            self.last_rx_error = f"{type(err).__name__}: {err}"
            if timeout_s > 0.0:
                time.sleep(min(timeout_s, 0.001))  # an erroring socket must not spin the CPU
            return None

    def fileno(self) -> int:
        try:
            return int(self.transport.fileno())
        except (AttributeError, NotImplementedError, OSError):
            return -1

    def close(self) -> None:
        self.transport.close()


class EcuLink(_Link):
    """The controller's link: sensor readings in, spool commands and status out."""

    def __init__(self, transport: Any, plans: dict[str, MessagePlan] | None = None, *,
                 max_delta_counter: int = 2) -> None:
        super().__init__(transport, plans or shipped_plans())
        self.receiver = EcuReceiver(self.plans, max_delta_counter=max_delta_counter)
        self.counts = self.receiver.counts
        self._cmd = self.plans[SPOOL_CMD]
        self._status = self.plans[CTRL_STATUS]

    def wait(self, timeout_s: float) -> bool:
        """Read frames until a reading is complete (True) or `timeout_s` has passed."""
        rx = self.receiver
        if rx.reading is not None:
            return True
        end = time.monotonic_ns() + int(timeout_s * 1e9)
        remaining = timeout_s
        while True:
            frame = self._read(remaining)
            if frame is not None and rx.feed(*frame):
                return True
            remaining = (end - time.monotonic_ns()) / 1e9
            if remaining <= 0.0:
                return rx.reading is not None

    def drain(self, max_frames: int = 256) -> None:
        """Everything queued, without blocking (at most `max_frames` frames)."""
        feed = self.receiver.feed
        for _ in range(max_frames):
            frame = self._read(0.0)
            if frame is None:
                return
            feed(*frame)

    def take(self) -> tuple[SensorReading | None, FaultCode]:
        """The cycle's input (see EcuReceiver.take)."""
        return self.receiver.take()

    def send_command(self, spool_command_m: float, mode: int, echo_step: int) -> bool:
        """SEAT_SPOOL_CMD; a value outside the DBC raises FrameEncodeError (never sent)."""
        return self.send(self._cmd.frame_id, self._cmd.encode(
            Mode=mode, SpoolCommand=spool_command_m, EchoStep=echo_step % STEP_MODULUS,
            counter=self.next_counter(SPOOL_CMD)))

    def send_status(self, mode: int, fault_code: int, boundary_layer: float,
                    sliding_surface: float, overrun_count: int) -> bool:
        """SEAT_CTRL_STATUS (phi and s in m/s, log-coded: see `status_values`)."""
        return self.send(self._status.frame_id, self._status.encode(
            **status_values(mode, fault_code, boundary_layer, sliding_surface, overrun_count),
            counter=self.next_counter(CTRL_STATUS)))


class PlantLink(_Link):
    """The plant's link: sensor frames and sync out, spool commands in (with arrival times)."""

    def __init__(self, transport: Any, plans: dict[str, MessagePlan] | None = None, *,
                 max_delta_counter: int = 2) -> None:
        super().__init__(transport, plans or shipped_plans())
        self.receiver = PlantReceiver(self.plans, max_delta_counter=max_delta_counter)
        self.counts = self.receiver.counts
        self._a, self._b = self.plans[SENSORS_A], self.plans[SENSORS_B]
        self._sync = self.plans[HIL_SYNC]

    def sensor_frames(self, meas: Measurements, step: int,
                      counter: int) -> list[tuple[int, bytes]]:
        """SEAT_SENSORS_A then SEAT_SENSORS_B of plant step `step`, each value saturated at its
        DBC range as the sensor would (a non-finite value raises FrameEncodeError)."""
        a = self._a.encode_clamped(SprungAccel=meas.sprung_accel_mps2, RollAngle=meas.roll_rad,
                                   PlantStep=step % STEP_MODULUS, counter=counter)
        b = self._b.encode_clamped(PlantStepLow=step % STEP_LOW_MODULUS,
                                   SpoolPosition=meas.spool_position_m,
                                   PressureDrop=meas.pressure_drop_pa, Stroke=meas.stroke_m,
                                   counter=counter)
        return [(self._a.frame_id, a), (self._b.frame_id, b)]

    def send_sync(self, run_id: int, is_lockstep: bool, is_running: bool, scenario_code: int,
                  step_period_s: float) -> bool:
        return self.send(self._sync.frame_id, self._sync.encode(
            Lockstep=int(is_lockstep), Running=int(is_running), ScenarioCode=scenario_code,
            RunId=run_id, StepPeriod=step_period_s, counter=self.next_counter(HIL_SYNC)))

    def wait_command(self, echo_step: int, until_ns: int) -> bool:
        """Read frames until a valid command echoing `echo_step` (mod 2^16) arrives (True) or
        CLOCK_MONOTONIC passes `until_ns`. Older commands on the way update `receiver`."""
        rx = self.receiver
        want = echo_step % STEP_MODULUS
        while True:
            remaining = (until_ns - time.monotonic_ns()) / 1e9
            if remaining <= 0.0:
                return False
            frame = self._read(remaining)
            if frame is not None and rx.feed(*frame) and rx.echo_step == want:
                return True


def open_ecu_link(spec: str, *, path: str = "lean", max_delta_counter: int = 2) -> EcuLink:
    """The controller's link on bus `spec` (module docstring)."""
    plans = shipped_plans()
    ids = frozenset(plans[n].frame_id for n in EcuReceiver.RX)
    return EcuLink(open_transport(spec, ids, path=path), plans,
                   max_delta_counter=max_delta_counter)


def open_plant_link(spec: str, *, path: str = "lean", max_delta_counter: int = 2) -> PlantLink:
    """The plant's link on bus `spec`; commands carry their kernel arrival time."""
    plans = shipped_plans()
    ids = frozenset(plans[n].frame_id for n in PlantReceiver.RX)
    return PlantLink(open_transport(spec, ids, path=path, timestamps=True), plans,
                     max_delta_counter=max_delta_counter)
