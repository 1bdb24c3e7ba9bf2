"""G- and M-code tables: modal groups, what is supported, and LinuxCNC's defaults.

G numbers are held as ten times their value (G1 → 10, G90.1 → 901, G59.3 → 593)
so that decimal codes compare exactly.
"""

from __future__ import annotations


def g_name(code: int) -> str:
    """``G61.1`` for 611, ``G1`` for 10."""
    whole, tenth = divmod(code, 10)
    return f"G{whole}" + (f".{tenth}" if tenth else "")


# Supported G codes and their modal group (LinuxCNC's numbering; 0 = non-modal).
G_GROUP: dict[int, int] = {
    **dict.fromkeys((0, 10, 20, 30, 730, 800, 810, 820, 830, 850, 890), 1),
    **dict.fromkeys((170, 180, 190), 2),
    **dict.fromkeys((900, 910), 3),
    **dict.fromkeys((901, 911), 4),
    **dict.fromkeys((930, 940), 5),
    **dict.fromkeys((200, 210), 6),
    400: 7,
    **dict.fromkeys((430, 490), 8),
    **dict.fromkeys((980, 990), 10),
    **dict.fromkeys((540, 550, 560, 570, 580, 590, 591, 592, 593), 12),
    **dict.fromkeys((610, 611, 640), 13),
    970: 14,
    **dict.fromkeys((40, 100, 280, 281, 300, 301, 520, 530, 920, 921, 922, 923), 0),
}

# Codes LinuxCNC knows that this machine cannot run, with the reason.
G_UNSUPPORTED: dict[int, str] = {
    **dict.fromkeys((410, 420, 411, 421), "cutter radius compensation (G41/G42) is not supported"),
    950: "G95 (feed per revolution) is not supported: the machine has no spindle feedback",
    960: "G96 (constant surface speed) is not supported: the machine has no spindle feedback",
    **dict.fromkeys((330, 331, 760), "threading (G33, G76) needs spindle synchronisation"),
    **dict.fromkeys((382, 383, 384, 385), "probing (G38.x) is not supported: no probe input"),
    **dict.fromkeys((840, 860, 870, 880), "this canned cycle needs spindle control"),
    **dict.fromkeys((50, 51, 52, 53), "splines and NURBS (G5.x) are not supported"),
    **dict.fromkeys((171, 181, 191), "U/V/W planes are not supported (axes: X Y Z A B C)"),
    **dict.fromkeys((431, 432), "dynamic tool length offsets (G43.1/G43.2) are not supported"),
    **dict.fromkeys((70, 80), "lathe diameter/radius modes (G7/G8) are not supported"),
    **dict.fromkeys((150, 160), "polar coordinates (G15/G16) are not supported"),
    **dict.fromkeys((700, 710, 711, 720, 721), "lathe cycles (G70-G72) are not supported"),
}

MOTION_ARC = (20, 30)
CYCLES = (730, 810, 820, 830, 850, 890)
AXIS_GROUP0 = (100, 280, 300, 520, 920)
"""Non-modal codes that take the block's axis words for themselves."""

# Supported M codes and their modal group.
M_GROUP: dict[int, int] = {
    **dict.fromkeys((0, 1, 2, 30, 60), 4),
    **dict.fromkeys((6, 61), 6),
    **dict.fromkeys((3, 4, 5), 7),
    **dict.fromkeys((7, 8, 9), 8),
    **dict.fromkeys((48, 49, 50, 51, 52, 53), 9),
    **dict.fromkeys((62, 63, 64, 65, 66, 67, 68), 5),
}

UNITS_PER_INCH = 25.4
ARC_TOLERANCE = {False: 0.0283, True: 0.002828}
"""Centre-format arc radius tolerance by ``inches``: LinuxCNC's 2·√2·(0.01 mm | 0.001 in)."""
RADIUS_TOLERANCE = {False: 0.00127, True: 0.00005}
"""Smallest arc radius (and R-format reach slack) by ``inches``."""
ARC_RELATIVE_TOLERANCE = 0.001
PECK_CLEARANCE = {False: 0.254, True: 0.010}
"""G73/G83 rapid back-off above the last peck (LinuxCNC's G83_RAPID_DELTA)."""
