"""G- and M-code tables: LinuxCNC's modal groups, what this machine refuses, the defaults.

G numbers are held as ten times their value (G1 → 10, G90.1 → 901, G59.3 → 593)
so that decimal codes compare exactly.
"""

from __future__ import annotations

PLANE_AXES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
"""(a, b, normal) axis indices of G17 XY, G18 ZX, G19 YZ."""
PLANE_NAME = {170: "XY", 180: "ZX", 190: "YZ"}


def g_name(code: int) -> str:
    """``G61.1`` for 611, ``G1`` for 10."""
    whole, tenth = divmod(code, 10)
    return f"G{whole}" + (f".{tenth}" if tenth else "")


# Every G code LinuxCNC 2.9 knows, with its modal group (0 = non-modal).
G_GROUP: dict[int, int] = {
    **dict.fromkeys((0, 10, 20, 30, 50, 51, 52, 330, 331, 382, 383, 384, 385), 1),
    **dict.fromkeys((700, 710, 711, 712, 720, 721, 722, 730, 740, 760), 1),
    **dict.fromkeys((800, 810, 820, 830, 840, 850, 860, 870, 880, 890), 1),
    **dict.fromkeys((170, 171, 180, 181, 190, 191), 2),
    **dict.fromkeys((900, 910), 3),
    **dict.fromkeys((901, 911), 4),
    **dict.fromkeys((930, 940, 950), 5),
    **dict.fromkeys((200, 210), 6),
    **dict.fromkeys((400, 410, 411, 420, 421), 7),
    **dict.fromkeys((430, 431, 432, 490), 8),
    **dict.fromkeys((980, 990), 10),
    **dict.fromkeys((540, 550, 560, 570, 580, 590, 591, 592, 593), 12),
    **dict.fromkeys((610, 611, 640), 13),
    **dict.fromkeys((960, 970), 14),
    **dict.fromkeys((70, 80), 15),
    **dict.fromkeys((921, 922, 923), 16),
    **dict.fromkeys((40, 53, 100, 280, 281, 300, 301, 520, 530, 920), 0),
}

# Codes LinuxCNC knows that this machine cannot run, with the reason.
G_REFUSED: dict[int, str] = {
    **dict.fromkeys(
        (330, 331, 760), "lathe threading (G33, G33.1, G76) needs a spindle and a lathe"
    ),
    **dict.fromkeys(
        (700, 710, 711, 712, 720, 721, 722), "lathe cycles (G70-G72) need a spindle and a lathe"
    ),
    950: "G95 (feed per revolution) is not supported: the machine has no spindle feedback",
    870: "back boring (G87) needs an oriented spindle stop the bed cannot command",
    880: "G88 ends in a manual retract, which the bed cannot make",
    **dict.fromkeys((171, 181, 191), "U/V/W planes are not supported (axes: X Y Z A B C)"),
}

MOTION_ARC = (20, 30)
CYCLES = (730, 740, 810, 820, 830, 840, 850, 860, 890)
"""The canned cycles this interpreter expands."""
PROBES = (382, 383, 384, 385)
SPLINES = (50, 51, 52)
AXIS_GROUP0 = (100, 280, 300, 520, 920)
"""Non-modal codes that take the block's axis words for themselves."""

# Every M code LinuxCNC 2.9 knows and its modal group (M98 is read as a call).
M_GROUP: dict[int, int] = {
    **dict.fromkeys((0, 1, 2, 30, 60, 99), 4),
    **dict.fromkeys((6, 61), 6),
    **dict.fromkeys((3, 4, 5, 19, 70, 71, 72, 73), 7),
    **dict.fromkeys((7, 8, 9), 8),
    **dict.fromkeys((48, 49, 50, 51, 52, 53), 9),
    **dict.fromkeys((62, 63, 64, 65, 66, 67, 68), 5),
}
USER_M = range(100, 200)
"""M100-M199: LinuxCNC runs a program of the machine's for each; here they pass through."""

UNITS_PER_INCH = 25.4
ARC_TOLERANCE = {False: 0.0283, True: 0.002828}
"""Centre-format arc radius tolerance by ``inches``: LinuxCNC's 2·√2·(0.01 mm | 0.001 in)."""
RADIUS_TOLERANCE = {False: 0.00127, True: 0.00005}
"""Smallest arc radius (and R-format reach slack) by ``inches``."""
ARC_RELATIVE_TOLERANCE = 0.001
PECK_CLEARANCE = {False: 0.254, True: 0.010}
"""G73/G83 rapid back-off above the last peck (LinuxCNC's G83_RAPID_DELTA)."""
FAST_WORDS = "XYZABCIJF"
"""The value words of a fast-lane line (in any order), in the order of its values."""
FAST_COMMENTS = ("MSG", "DEBUG", "PRINT", "LOG", "PROBE", "ABORT")
"""How the comments that do something begin: a line with one is no fast-lane line."""
