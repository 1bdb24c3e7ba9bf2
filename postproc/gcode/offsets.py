"""Offsets: work coordinate systems (G54-G59.3, G10 L2/L20), G92 and G52, G28/G30
homes, tool length offsets (G43, G43.1, G43.2, G49), tool table entries (G10 L1, L10,
L11) and units (G20/G21): each keeps the tool where it is and moves the current point
in the program's coordinates, as LinuxCNC does.
"""

from __future__ import annotations

import math

from ..canon import Event, Position, Rapid
from . import moves
from .block import AXIS_LETTERS, Block, has_axes
from .codes import UNITS_PER_INCH
from .setup import COORDINATE_SYSTEMS, Setup
from .tools import Tool


def tool_length_offset(st: Setup, block: Block, code: int) -> None:
    """G43 (H, or the tool in the spindle), G43.1 (given), G43.2 (added), G49 (none)."""
    if st.cutter.side is not None:
        raise st.error(block, "Cannot change tool offset with cutter radius compensation on", "G")
    w = block.words
    s = st.scale
    new = list(st.tlo)
    number: int | None = None  # the tool whose offset is now in use
    if code == 490:
        new = [0.0, 0.0, 0.0]
    elif code == 430:
        tool = st.tool(block, int(w["h"]), "H") if "h" in w else st.spindle_tool
        new = _offset_of(st, block, tool)
        number = tool.number
    elif code == 431:
        for k, letter in enumerate("xyz"):
            if letter in w:
                new[k] = w[letter] * s
        _no_rotary_offset(st, block)
    else:  # 432
        axes = any(letter in w for letter in "xyzabc")
        if "h" in w and axes:
            raise st.error(block, "G43.2: Can not have both H and axis words", "H")
        if "h" not in w and not axes:
            raise st.error(block, "G43.2: No axes specified and H word missing", "G")
        if "h" in w:
            add = _offset_of(st, block, st.tool(block, int(w["h"]), "H"))
        else:
            _no_rotary_offset(st, block)
            add = [w.get(letter, 0.0) * s for letter in "xyz"]
        new = [new[k] + add[k] for k in range(3)]
    old = st.tlo
    dx, dy = (old[0] - new[0]) / s, (old[1] - new[1]) / s
    if st.rotation:
        c, sn = st.rot
        dx, dy = c * dx + sn * dy, -sn * dx + c * dy
    st.p[0] += dx
    st.p[1] += dy
    st.p[2] += (old[2] - new[2]) / s
    st.tlo = new
    value = {"tool": number, "offset": list(new)}
    st.emit(Event(st.move_line, st.machine(), "tool_offset", value))


def _offset_of(st: Setup, block: Block, tool: Tool) -> list[float]:
    if any(tool.offset[3:]):
        raise st.error(
            block,
            f"tool {tool.number} has an A/B/C offset in the table: rotary tool offsets "
            "are not supported",
            "G",
        )
    return list(tool.offset[:3])


def _no_rotary_offset(st: Setup, block: Block) -> None:
    for letter in "abc":
        if letter in block.words:
            raise st.error(block, "rotary tool offsets (A B C) are not supported", letter)


def units(st: Setup, block: Block, inches: bool) -> None:
    scale = UNITS_PER_INCH if inches else 1.0
    if scale != st.scale:
        if st.cutter.side is not None:
            raise st.error(block, "Cannot change units with cutter radius compensation", "G")
        machine = st.machine()
        factor = st.scale / scale
        st.feed *= factor
        st.scale = scale
        st.p = st.from_machine(machine)


def coordinate_system(st: Setup, block: Block, code: int) -> None:
    if st.cutter.side is not None:
        raise st.error(
            block, "Cannot change coordinate systems with cutter radius compensation on", "G"
        )
    machine = st.machine()
    st.cs = COORDINATE_SYSTEMS.index(code)
    st.params.values[5220] = float(st.cs + 1)
    st.load_system()
    st.p = st.from_machine(machine)


def program_end(st: Setup) -> None:
    """M2/M30 reset what LinuxCNC resets: G54 (its offsets and rotation), G17, G90,
    G94, G1, spindle and coolant off (the parameters persisted say so)."""
    machine = st.machine()
    st.cs = 0
    st.params.values[5220] = 1.0
    st.load_system()
    st.p = st.from_machine(machine)
    st.plane = 170
    st.absolute = True
    st.inverse_time = False
    st.motion = 10
    st.spindle = "off"
    st.mist = st.flood = False


def group0(st: Setup, block: Block, code: int) -> None:
    w = block.words
    values = st.params.values
    if code in (280, 300):
        if st.cutter.side is not None:
            raise st.error(block, "Cannot use G28 or G30 with cutter radius compensation", "G")
        base = 5161 if code == 280 else 5181
        _home(st, block, values[base : base + 6])
        return
    if code in (281, 301):
        if st.cutter.side is not None:
            raise st.error(block, "Cannot use G28.1 or G30.1 with cutter radius compensation", "G")
        base = 5161 if code == 281 else 5181
        m = st.machine()
        given = [letter in w for letter in AXIS_LETTERS]
        for i in range(6):
            if given[i] or not any(given):
                values[base + i] = m[i] + (st.tlo[i] if i < 3 else 0.0)
        return
    if code == 100:
        _g10(st, block)
        return
    if st.cutter.side is not None:
        raise st.error(block, "Cannot change axis offsets with cutter radius comp", "G")
    machine = st.machine()
    if code == 920:
        if not has_axes(w):
            raise st.error(block, "All axes missing with g92", "G")
        cur = _system_point(st, machine)
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                st.g92[i] = cur[i] - w[letter] * (st.scale if i < 3 else 1.0)
        _store_g92(st, True)
    elif code == 520:
        if not has_axes(w):
            raise st.error(block, "All axes missing with g52", "G")
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                st.g92[i] = w[letter] * (st.scale if i < 3 else 1.0)
        _store_g92(st, True)
    st.update_offset()
    st.p = st.from_machine(machine)


def _system_point(st: Setup, machine: Position) -> list[float]:
    """A machine position in the active system with no G92 offset, in mm (rotation
    undone): what G92 measures its new offset from."""
    x, y = machine[0] - st.g5x[0], machine[1] - st.g5x[1]
    if st.rotation:
        c, sn = st.rot
        x, y = c * x + sn * y, -sn * x + c * y
    return [x, y, *(machine[i] - st.g5x[i] for i in range(2, 6))]


def _store_g92(st: Setup, applied: bool) -> None:
    values = st.params.values
    values[5210] = 1.0 if applied else 0.0
    values[5211:5217] = list(st.g92)


def g92_applied(st: Setup, code: int) -> None:
    """G92.1 (clear and zero the parameters), G92.2 (clear), G92.3 (restore)."""
    machine = st.machine()
    values = st.params.values
    if code == 921:
        st.g92 = [0.0] * 6
        _store_g92(st, False)
    elif code == 922:
        st.g92 = [0.0] * 6
        values[5210] = 0.0
    else:
        st.g92 = list(values[5211:5217])
        values[5210] = 1.0
    st.update_offset()
    st.p = st.from_machine(machine)


def _home(st: Setup, block: Block, stored: list[float]) -> None:
    """G28/G30: rapid to the intermediate point, then to the stored position."""
    w = block.words
    via = moves.target_of(st, block)
    st.emit(Rapid(st.move_line, st.machine(via), st.path))
    # LinuxCNC replaces the named axes in program coordinates (rotation and all)
    home = st.from_machine([stored[i] - (st.tlo[i] if i < 3 else 0.0) for i in range(6)])
    end = list(via)
    given = [letter in w for letter in AXIS_LETTERS]
    for i in range(6):
        if given[i] or not any(given):
            end[i] = home[i]
    st.emit(Rapid(st.move_line, st.machine(end), st.path))
    st.p = end


def _g10(st: Setup, block: Block) -> None:
    w = block.words
    if "l" not in w:
        raise st.error(block, "Line with g10 does not have l1, l10, l11, l2 or l20", "G")
    l_word = int(w["l"])
    if l_word in (1, 10, 11):
        _g10_tool(st, block, l_word)
        return
    if l_word not in (2, 20):
        raise st.error(block, "Line with g10 does not have l1, l10, l11, l2 or l20", "L")
    if "p" not in w:
        raise st.error(block, f"P word missing with G10 L{l_word}", "G")
    p = w["p"]
    if p != int(p):
        raise st.error(block, f"P value not an integer with G10 L{l_word}", "P")
    if not 0 <= p <= 9:
        raise st.error(block, f"P value out of range (0-9) with G10 L{l_word}", "P")
    if "i" in w or "j" in w:
        raise st.error(block, "I J words not allowed with G10 L2", "I" if "i" in w else "J")
    index = st.cs if p == 0 else int(p) - 1
    if st.cutter.side is not None and index == st.cs:
        raise st.error(
            block,
            "Cannot change the active coordinate system with cutter radius compensation on",
            "G",
        )
    if "r" in w and l_word == 20:
        raise st.error(block, "R not allowed in G10 L20", "R")
    machine = st.machine()
    values = st.params.values
    base = 5221 + 20 * index
    if "r" in w:
        values[base + 9] = w["r"]
    if l_word == 2:
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                values[base + i] = w[letter] * (st.scale if i < 3 else 1.0)
    else:
        r = values[base + 9]
        c, sn = math.cos(math.radians(r)), math.sin(math.radians(r))
        # the current point of system `index` (its G92 offset kept) must become the words
        here = list(machine)
        want = [
            (w[letter] * (st.scale if i < 3 else 1.0) if letter in w else None)
            for i, letter in enumerate(AXIS_LETTERS)
        ]
        cur = _point_in(st, index, machine)
        for i in range(6):
            if want[i] is None:
                want[i] = cur[i]
        # machine = R·(want + g92) + g5x  →  g5x = machine − R·(want + g92)
        gx, gy = want[0] + st.g92[0], want[1] + st.g92[1]
        new_x = here[0] - (c * gx - sn * gy)
        new_y = here[1] - (sn * gx + c * gy)
        if "x" in w or "y" in w:
            values[base] = new_x
            values[base + 1] = new_y
        for i in range(2, 6):
            if AXIS_LETTERS[i] in w:
                values[base + i] = here[i] - want[i] - st.g92[i]
    if index == st.cs:
        st.load_system()
        st.p = st.from_machine(machine)


def _point_in(st: Setup, index: int, machine: Position) -> list[float]:
    """The current point in coordinate system ``index`` (mm, deg; G92 offset kept)."""
    values = st.params.values
    base = 5221 + 20 * index
    r = values[base + 9]
    c, sn = math.cos(math.radians(r)), math.sin(math.radians(r))
    x, y = machine[0] - values[base], machine[1] - values[base + 1]
    out = [c * x + sn * y - st.g92[0], -sn * x + c * y - st.g92[1]]
    out += [machine[i] - values[base + i] - st.g92[i] for i in range(2, 6)]
    return out


def _g10_tool(st: Setup, block: Block, l_word: int) -> None:
    """G10 L1 (set a tool's entry), L10 (so the current point reads the words with that
    tool's offset), L11 (the same, measured in G59.3)."""
    w = block.words
    if "p" not in w:
        raise st.error(block, f"P word missing with G10 L{l_word}", "G")
    number = round(w["p"])
    tool = st.tool(block, number, "P")
    if not any(letter in w for letter in "xyzabcrqij"):
        raise st.error(block, "G10 L1 without offsets has no effect", "G")
    s = st.scale
    offset = list(tool.offset)
    if l_word == 1:
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                offset[i] = w[letter] * (s if i < 3 else 1.0)
    else:
        index = 8 if l_word == 11 else st.cs
        machine = st.machine()
        here = [machine[i] + (st.tlo[i] if i < 3 else 0.0) for i in range(6)]
        cur = _point_in(st, index, here)  # the point without tool offset, in mm
        if l_word == 11 and st.params.values[5210]:
            cur = [cur[i] + st.params.values[5211 + i] for i in range(6)]
        r = math.radians(st.params.values[5221 + 20 * index + 9])
        c, sn = math.cos(r), math.sin(r)

        def rotate(x: float, y: float, sign: float = 1.0) -> tuple[float, float]:
            return c * x - sign * sn * y, sign * sn * x + c * y

        if "x" in w or "y" in w:  # in the system's frame, then back to the machine's
            dx = cur[0] - w["x"] * s if "x" in w else 0.0
            dy = cur[1] - w["y"] * s if "y" in w else 0.0
            keep = rotate(offset[0], offset[1], -1.0)
            kept = rotate(0.0 if "x" in w else keep[0], 0.0 if "y" in w else keep[1])
            moved = rotate(dx, dy)
            offset[0], offset[1] = moved[0] + kept[0], moved[1] + kept[1]
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w and i >= 2:
                offset[i] = cur[i] - w[letter] * (s if i < 3 else 1.0)
    diameter = 2.0 * w["r"] * s if "r" in w else tool.diameter
    front = w.get("i", tool.front_angle)
    back = w.get("j", tool.back_angle)
    orientation = tool.orientation
    if "q" in w:
        q = w["q"]
        if q != int(q):
            raise st.error(block, "Q number in G10 is not an integer", "Q")
        if q > 9:
            raise st.error(block, "Invalid tool orientation", "Q")
        orientation = int(q)
    new = Tool(number, tool.pocket, tuple(offset), diameter, front, back, orientation, tool.comment)
    st.tools.put(new)
    if number == st.current_tool:
        st.spindle_tool = new
    st.emit(Event(st.move_line, st.machine(), "tool_table", number))
