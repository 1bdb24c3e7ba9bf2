"""Checking a block as a whole, as LinuxCNC's ``check_items``: before any of it runs.

A word is refused where no code of the block (or the modal motion) can use it, and
the codes this interpreter refuses are named; each error points at its word.
"""

from __future__ import annotations

from .block import Block, first_axis, has_axes
from .codes import AXIS_GROUP0, CYCLES, G_REFUSED, MOTION_ARC, SPLINES, USER_M, g_name
from .setup import Setup


def refused_codes(st: Setup, block: Block) -> None:
    """The G codes of the block this interpreter does not run, refused with the reason."""
    for nth, code in enumerate(block.gcodes, 1):
        reason = G_REFUSED.get(code)
        if reason is not None:
            raise st.error(block, f"{g_name(code)}: {reason}", "G", nth)


def check_block(
    st: Setup, block: Block, modes: dict[int, int], motion: int | None, group0: int | None
) -> None:
    """LinuxCNC's whole-block checks: words that no code in the block can use."""
    w = block.words
    m = block.m_modes
    uses_axes_g0 = group0 in AXIS_GROUP0
    polar = "@" in w or "^" in w
    if uses_axes_g0 and motion is not None and motion != 800 and has_axes(w):
        raise st.error(block, "Cannot use two g codes that both use axis values", "G")
    if group0 == 530:
        if (motion if motion is not None else st.motion) not in (0, 10):
            raise st.error(block, "Must use g0 or g1 with g53", "G")
        if not st.absolute and modes.get(3) != 900:
            raise st.error(block, "Cannot use g53 incremental", "G")
        if polar:
            raise st.error(block, "Cannot use polar coordinates with G53", "@" if "@" in w else "^")
    if motion == 800 and has_axes(w) and not uses_axes_g0:
        raise st.error(block, "Cannot use axis values with g80", first_axis(w))
    if polar:
        if st.plane != 170:
            raise st.error(
                block,
                "Cannot use polar coordinate except in G17 plane",
                "@" if "@" in w else "^",
            )
        if "x" in w:
            raise st.error(block, "Cannot specify both polar coordinate and X word", "x")
        if "y" in w:
            raise st.error(block, "Cannot specify both polar coordinate and Y word", "y")
    active = motion if motion is not None else st.motion
    if uses_axes_g0:
        active = None
    arc = active in MOTION_ARC
    cycle = active in CYCLES
    spline = active in SPLINES or modes.get(0) == 53 or active == 52
    tlo = modes.get(8)
    g10 = group0 == 100
    for letter in "ijk":
        if letter in w and not (arc or spline or g10 or (letter == "k" and active == 330)):
            raise st.error(block, f"{letter.upper()} word with no G2 or G3 to use it", letter)
    if "r" in w and not (arc or cycle or g10 or 19 in block.mcodes):
        raise st.error(block, "R word with no g code that uses it", "R")
    if "p" in w and not (
        arc
        or spline
        or group0 in (40, 100)
        or modes.get(13) == 640
        or active in (820, 860, 890, 740, 840)
        or 4 in m
        or 5 in m
        or 19 in block.mcodes
        or 9 in m
        or any(c in USER_M for c in block.mcodes)
        or 98 in block.mcodes
    ):
        raise st.error(block, "P word with no G2, G3, G4, G10, G64, G82 or G89 to use it", "P")
    if "q" in w and not (
        active in (730, 830)
        or spline
        or modes.get(13) == 640
        or 61 in block.mcodes
        or 66 in block.mcodes
        or g10
        or any(c in (19, 66, 67, 68) or c in USER_M for c in block.mcodes)
    ):
        raise st.error(block, "Q word with no G64, G73, G83 or M61 to use it", "Q")
    if "l" in w and not (
        cycle
        or g10
        or spline
        or 98 in block.mcodes
        or modes.get(7) in (411, 421)
        or 66 in block.mcodes
    ):
        raise st.error(block, "L word with no canned cycle or g10 to use it", "L")
    if "h" in w and tlo not in (430, 432):
        raise st.error(block, "H word with no G43 to use it", "H")
    if "d" in w and modes.get(7) not in (410, 420, 411, 421) and modes.get(14) != 960:
        raise st.error(block, "D word with no G41, G41.1, G42, G42.1 to use it", "D")
    if "e" in w and not any(c in (66, 67, 68) for c in block.mcodes):
        raise st.error(block, "E word with no G70, G76, M66, M67 or M68 to use it", "E")
    if (
        motion is not None
        and motion not in (0, 10, 20, 30, 52, 800)
        and not has_axes(w)
        and not uses_axes_g0
    ):
        raise st.error(block, "All axes missing with motion code", "G")
    if polar and motion is None and st.motion is None:
        raise st.error(
            block, "Polar coordinates can only be used for motion", "@" if "@" in w else "^"
        )
