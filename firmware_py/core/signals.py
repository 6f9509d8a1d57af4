"""The signals shared by the plant's sensors, the CAN link and the control loop.

The per-cycle values (a reading, its measurements) are NamedTuples: immutable like the frozen
parameter dataclasses, but built every cycle, and a NamedTuple costs about a quarter of a
frozen dataclass to make (`_replace` is their `dataclasses.replace`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple


class Measurements(NamedTuple):
    """What the ECU measures each cycle (SI units; see docs/ARCHITECTURE.md for signs)."""

    sprung_accel_mps2: float
    roll_rad: float
    spool_position_m: float
    pressure_drop_pa: float
    stroke_m: float


@dataclass(frozen=True, slots=True)
class Command:
    """What the ECU sends each cycle."""

    spool_command_m: float

#: The plant's step counter wraps here: PlantStep and EchoStep are 16 bits (dbc/seat.dbc). The
#: one copy: the codec, the nodes, the app's freshness check and the simulation all wrap by it.
STEP_MODULUS = 1 << 16


class SensorReading(NamedTuple):
    """One plant step's measurements, from a paired SEAT_SENSORS_A + SEAT_SENSORS_B."""

    measurements: Measurements
    step: int  # PlantStep of the A frame, 0..STEP_MODULUS - 1

class Mode(enum.IntEnum):
    """Controller mode (SEAT_SPOOL_CMD.Mode, SEAT_CTRL_STATUS.Mode; the DBC value table)."""

    INIT = 0
    ACTIVE = 1
    DEGRADED = 2
    SAFE = 3


class FaultCode(enum.IntEnum):
    """SEAT_CTRL_STATUS.FaultCode (the DBC value table)."""

    NONE = 0
    SENSOR_STALE = 1
    BAD_CRC = 2
    BAD_COUNTER = 3
    OUT_OF_RANGE = 4
    IMPLAUSIBLE = 5
    COMMAND_TIMEOUT = 6
    OVERRUN = 7
    INTERNAL = 8
