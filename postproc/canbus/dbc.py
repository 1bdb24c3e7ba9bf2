"""The DBC of the drive, derived from its EDS (PDO mappings, EMCY, heartbeat, SYNC).

``hexapod_drive.dbc`` in this folder is this module's output for nodes 1-6;
a test keeps the two in step.
"""

from __future__ import annotations

import canopen
from cantools.database import Database
from cantools.database.can import Message, Signal

from . import protocol as p

_TYPES = {
    0x0002: (8, True),
    0x0003: (16, True),
    0x0004: (32, True),
    0x0005: (8, False),
    0x0006: (16, False),
    0x0007: (32, False),
}
_UNITS = {0x607A: "um", 0x6064: "um"}


def _signals(od, mapping_index: int) -> list[Signal]:
    """Signals of one PDO from its mapping record (0x1600 / 0x1A00)."""
    rec = od[mapping_index]
    out, start = [], 0
    for sub in range(1, rec[0].default + 1):
        entry = rec[sub].default
        index, size = entry >> 16, entry & 0xFF
        obj = od[index]
        bits, signed = _TYPES[obj.data_type]
        if bits != size:
            raise ValueError(f"mapping 0x{entry:08X} does not match 0x{index:04X}'s type")
        name = obj.name.replace(" ", "_").lower()
        out.append(
            Signal(
                name,
                start,
                bits,
                "little_endian",
                signed,
                unit=_UNITS.get(index),
                comment=f"0x{index:04X} {obj.name}",
            )
        )
        start += bits
    return out


def build(node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6)) -> Database:
    """A cantools database of every frame the master and the drives exchange."""
    od = canopen.import_od(str(p.eds_path()), 1)
    messages = [Message(p.SYNC_ID, "SYNC", 0, [], comment="CANopen SYNC")]
    for nid in node_ids:
        rpdo = _signals(od, 0x1600)
        tpdo = _signals(od, 0x1A00)
        messages += [
            Message(
                p.RPDO1_BASE + nid,
                f"RPDO1_node{nid}",
                sum(s.length for s in rpdo) // 8,
                rpdo,
                comment="controlword + target position (1 count = 1 um of extension)",
            ),
            Message(
                p.TPDO1_BASE + nid,
                f"TPDO1_node{nid}",
                sum(s.length for s in tpdo) // 8,
                tpdo,
                comment="statusword + position actual value",
            ),
            Message(
                p.EMCY_BASE + nid,
                f"EMCY_node{nid}",
                8,
                [
                    Signal("error_code", 0, 16, "little_endian", False),
                    Signal("error_register", 16, 8, "little_endian", False),
                    Signal("manufacturer", 24, 40, "little_endian", False),
                ],
            ),
            Message(
                p.HEARTBEAT_BASE + nid,
                f"HEARTBEAT_node{nid}",
                1,
                [Signal("nmt_state", 0, 8, "little_endian", False)],
            ),
        ]
    return Database(messages)


def dbc_text(node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6)) -> str:
    """The DBC file's text (what ``hexapod_drive.dbc`` ships, for these node ids)."""
    return build(node_ids).as_dbc_string()
