"""The wire format: CANopen CiA 402, cyclic synchronous position (mode 8).

Per cycle the master sends SYNC (COB-ID 0x080), then for each node RPDO1
(0x200 + node) = controlword 0x6040 (UNSIGNED16) + target position 0x607A
(INTEGER32); at the next SYNC each drive takes that target and answers TPDO1
(0x180 + node) = statusword 0x6041 + position actual value 0x6064. Both little
endian, 6 bytes. Positions count leg **extension** in micrometres: 1 count =
1 µm = 0.001 mm of (length − retracted length), so 0 is the fully retracted leg.
"""

from __future__ import annotations

import struct
from enum import Enum
from importlib import resources
from pathlib import Path

SYNC_ID = 0x080
EMCY_BASE = 0x080
TPDO1_BASE = 0x180
RPDO1_BASE = 0x200
SDO_TX_BASE = 0x580
SDO_RX_BASE = 0x600
HEARTBEAT_BASE = 0x700
NMT_ID = 0x000
MODE_CSP = 8

COUNTS_PER_MM = 1000
_PDO = struct.Struct("<Hi")

# Controlword commands (CiA 402 table 33)
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080

# Statusword bits
SW_FAULT = 1 << 3
SW_WARNING = 1 << 7
SW_FOLLOWING_ERROR = 1 << 13
SW_LIMIT_ACTIVE = 1 << 11

# Emergency error codes
EMCY_FOLLOWING_ERROR = 0x8611
EMCY_REFERENCE_LIMIT = 0x8612
EMCY_HEARTBEAT = 0x8130


class State(Enum):
    """CiA 402 power drive states and their statusword patterns (mask, value)."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)

    @property
    def bits(self) -> int:
        return self.value[1]

    @classmethod
    def of(cls, statusword: int) -> State:
        """The state a statusword reports."""
        for state in cls:
            mask, value = state.value
            if statusword & mask == value:
                return state
        return cls.NOT_READY_TO_SWITCH_ON


def mm_to_counts(extension_mm: float) -> int:
    """Leg extension in mm to position counts (µm), rounded to the nearest count."""
    return round(extension_mm * COUNTS_PER_MM)


def counts_to_mm(counts: int) -> float:
    return counts / COUNTS_PER_MM


def interpolation_period(cycle_s: float) -> tuple[int, int]:
    """0x60C2 (value, index) for a cycle: value·10^index s, the closest with value ≤ 255."""
    best = (round(cycle_s), 0)
    for index in range(0, -7, -1):
        value = round(cycle_s * 10.0 ** (-index))
        if 1 <= value <= 255:
            best = (value, index)
    return best


def period_of(value: int, index: int) -> float:
    """Seconds of a 0x60C2 (value, index) pair."""
    return value * 10.0**index


def pack_rpdo(controlword: int, target_counts: int) -> bytes:
    """RPDO1 payload: controlword, target position."""
    return _PDO.pack(controlword & 0xFFFF, target_counts)


def pack_tpdo(statusword: int, actual_counts: int) -> bytes:
    """TPDO1 payload: statusword, position actual value."""
    return _PDO.pack(statusword & 0xFFFF, actual_counts)


def unpack_pdo(data: bytes) -> tuple[int, int]:
    """(word, position) from a 6-byte PDO payload; ValueError on any other size."""
    if len(data) != _PDO.size:
        raise ValueError(f"PDO payload of {len(data)} bytes, expected {_PDO.size}")
    return _PDO.unpack(bytes(data))


def eds_path() -> Path:
    """The EDS file of the drive (the simulated one, and what real drives must offer)."""
    return Path(str(resources.files("postproc") / "canbus" / "hexapod_drive.eds"))


def dbc_path() -> Path:
    """The DBC derived from the EDS's PDO mapping, for cantools and candump users."""
    return Path(str(resources.files("postproc") / "canbus" / "hexapod_drive.dbc"))
