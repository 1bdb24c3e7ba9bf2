"""Executing a block in LinuxCNC's fixed order (its ``execute_block``): comment, feed
mode, feed, spindle speed, tool select, M codes (I/O, tool change, spindle, coolant,
overrides), dwell, plane, units, lathe diameter mode, cutter compensation, tool length
offset, coordinate system, path control, distance modes, retract mode,
G10/G28/G30/G52/G92, motion, then stops. The block was read (:mod:`.words`) and is
checked here as a whole (:mod:`.checks`) before any of it runs.
"""

from __future__ import annotations

from ..canon import EXACT_PATH, Dwell, Event, PathControl
from . import checks, compensation, curves, motion, offsets
from .block import Block
from .codes import M_GROUP
from .errors import GCodeError
from .expressions import DIGITS
from .parameters import DEBUG_FLAG
from .setup import COORDINATE_SYSTEMS, Setup

_STOP_EVENTS = {0: "program_stop", 1: "optional_stop", 60: "pallet_change"}


MODES = (
    "plane", "absolute", "arc_absolute", "inverse_time", "feed", "speed", "css",
    "retract_r", "path", "diameter_mode", "spindle", "mist", "flood",
)  # fmt: skip
"""What M70/M73 save and M72 restores, beside the units and the coordinate system
(LinuxCNC's modal state but the tool offset and cutter compensation)."""


def saved_modes(st: Setup) -> dict:
    """The modes M70 and M73 save (:data:`MODES`, the units and the coordinate system)."""
    state = {name: getattr(st, name) for name in MODES}
    state["scale"] = st.scale
    state["cs"] = st.cs
    return state


def restore_modes(st: Setup, block: Block, state: dict) -> None:
    """M72 (or the return from an M73 subroutine): the saved modes back, the units
    first (so that the feed is restored in them), as LinuxCNC restores them."""
    offsets.units(st, block, state["scale"] != 1.0)
    if state["cs"] != st.cs:
        offsets.coordinate_system(st, block, COORDINATE_SYSTEMS[state["cs"]])
    line, here = st.move_line, st.machine()
    if state["speed"] != st.speed:
        st.emit(Event(line, here, "spindle_speed", state["speed"]))
    if state["spindle"] != st.spindle:
        st.emit(Event(line, here, "spindle", state["spindle"]))
    if (state["mist"], state["flood"]) != (st.mist, st.flood):
        if state["mist"]:
            st.emit(Event(line, here, "coolant", "mist"))
        if state["flood"]:
            st.emit(Event(line, here, "coolant", "flood"))
        if not (state["mist"] or state["flood"]):
            st.emit(Event(line, here, "coolant", "off"))
    for name in MODES:
        setattr(st, name, state[name])


def execute(st: Setup, block: Block) -> None:
    """Check one block as a whole and execute it in LinuxCNC's order."""
    w = block.words
    modes = block.g_modes
    checks.refused_codes(st, block)
    moving = modes.get(1)
    group0 = modes.get(0)
    checks.check_block(st, block, modes, moving, group0)
    line = st.move_line
    here = st.machine
    emit = st.emit
    mmodes = block.m_modes
    _comment(st, block)
    if 5 in modes:
        _feed_mode(st, modes[5])
    if "f" in w and not st.inverse_time:
        st.feed = w["f"]
    if "s" in w:
        st.speed = w["s"]
        emit(Event(line, here(), "spindle_speed", w["s"]))
    if "t" in w:
        _select_tool(st, block)
    _m_codes(st, block, mmodes)
    if group0 == 40:
        p = w.get("p")
        if p is None or p < 0:
            raise st.error(
                block,
                "Dwell time missing with g4" if p is None else "Negative dwell time (P) with G4",
                "G",
            )
        emit(Dwell(line, here(), p))
    if 2 in modes:
        if st.cutter.side is not None and modes[2] != st.plane:
            raise st.error(block, "Cannot change planes with cutter radius compensation on", "G")
        st.plane = modes[2]
    if 6 in modes:
        offsets.units(st, block, modes[6] == 200)
    if 15 in modes:
        st.diameter_mode = modes[15] == 70
    if 14 in modes:
        _spindle_mode(st, block, modes[14])
    if 7 in modes:
        compensation.set_mode(st, block, modes[7])
    if 8 in modes:
        offsets.tool_length_offset(st, block, modes[8])
    if 12 in modes:
        offsets.coordinate_system(st, block, modes[12])
    if 13 in modes:
        st.path = _path_control(st, block, modes[13])
    if 3 in modes:
        st.absolute = modes[3] == 900
    if 4 in modes:
        st.arc_absolute = modes[4] == 901
    if 10 in modes:
        st.retract_r = modes[10] == 990
    if group0 == 53:
        curves.end(st, block)
    elif group0 is not None and group0 not in (40, 530):
        offsets.group0(st, block, group0)
    if 16 in modes:
        offsets.g92_applied(st, modes[16])
    if moving is not None or motion.moves_modally(st, block, group0):
        motion.run(st, block, moving, group0 == 530)
    if mmodes.get(6) is not None and st.physical is not None:
        motion.resync(st)
    stop = mmodes.get(4)
    if stop is not None:
        if stop in (2, 30):
            compensation.end_program(st)
            offsets.program_end(st)
            emit(Event(line, here(), "program_end", f"M{stop}"))
            st.ended = True
        elif stop == 99:
            st.main_loop = True
        else:
            emit(Event(line, here(), _STOP_EVENTS[stop], f"M{stop}"))


def _comment(st: Setup, block: Block) -> None:
    text = block.read.comment
    if text is None:
        return
    head = text.lstrip()
    lower = head.lower()
    line = st.move_line
    if lower.startswith("msg,"):
        st.emit(Event(line, st.machine(), "message", head[4:]))
    elif lower.startswith("debug,"):
        if st.params.values[DEBUG_FLAG] > 0.0:
            st.emit(Event(line, st.machine(), "debug", _expand(st, head[6:], block)))
    elif lower.startswith("print,"):
        st.warning(block, f"PRINT: {_expand(st, head[6:], block)}")
    elif lower.startswith("log,"):
        st.warning(block, f"LOG: {_expand(st, head[4:], block)}")
    elif lower.startswith(("logopen,", "logappend,", "logclose", "probeopen", "probeclose")):
        st.warning(
            block,
            f"({head.split(',')[0].upper()}) does not write files here: LOG lines become warnings",
        )
    elif lower.startswith("abort,"):
        raise GCodeError(_expand(st, head[6:], block), st.src.name, block.line)


def _expand(st: Setup, text: str, block: Block) -> str:
    """LinuxCNC's comment parameters: ``#n``, ``#<name>`` (``######`` when unknown),
    printed with ``%f`` unless ``%d``, ``%f`` or ``%.Nf`` came before."""
    out: list[str] = []
    fmt = "{:f}"
    i = 0
    n = len(text)
    while i < n:
        ch = text[i]
        if ch == "%":
            rest = text[i + 1 : i + 4]
            if rest[:1] == "d":
                fmt, i = "{:.0f}", i + 2
            elif rest[:1] == "f":
                fmt, i = "{:.4f}", i + 2
            elif rest[:1] == "." and rest[1:2] in DIGITS and rest[2:3] == "f":
                fmt, i = "{:." + rest[1] + "f}", i + 4
            else:
                out.append("%")
                i += 1
            continue
        if ch != "#":
            out.append(ch)
            i += 1
            continue
        i += 1
        value: float | None = None
        if i < n and text[i] in DIGITS:
            j = i
            while j < n and text[j] in DIGITS:
                j += 1
            number = int(text[i:j])
            i = j
            if 0 < number < st.params.size:
                value = st.params.numbered(number)
        elif i < n and text[i] == "<":
            j = text.find(">", i)
            if j < 0:
                raise st.error(block, "Named parameter not terminated")
            name = "".join(text[i + 1 : j].split()).lower()
            i = j + 1
            if st.params.exists(name):
                value = st.params.named(name)
        else:
            out.append("#")
            continue
        if value is None:
            out.append("######")
        else:
            out.append(fmt.format(0.0 if abs(value) < 1e-4 else value))
    return "".join(out)


def _spindle_mode(st: Setup, block: Block, code: int) -> None:
    """G96 (constant surface speed, S in surface units per minute) and G97 (rpm):
    the spindle's business; the speeds pass through as events."""
    css = code == 960
    if css and not st.css:
        st.warning(
            block,
            "G96 constant surface speed passes through as an event: the spindle drive "
            "must vary its speed; the motion here does not depend on it",
        )
    st.css = css
    st.emit(Event(st.move_line, st.machine(), "spindle_mode", "css" if css else "rpm"))


def _feed_mode(st: Setup, code: int) -> None:
    inverse = code == 930
    if st.inverse_time and not inverse:
        st.feed = 0.0  # LinuxCNC: leaving G93 needs a new F
    st.inverse_time = inverse


def _select_tool(st: Setup, block: Block) -> None:
    number = int(block.words["t"])
    st.tool(block, number, "T")
    st.selected = number
    st.emit(Event(st.move_line, st.machine(), "tool_select", number))


def _m_codes(st: Setup, block: Block, mmodes: dict[int, int]) -> None:
    here = st.machine
    line = st.move_line
    emit = st.emit
    io = mmodes.get(5)
    if io is not None:
        if io == 66:
            st.params.values[5399] = -1.0 if block.words.get("q", 0) > 0 else 0.0
            st.warning(
                block,
                "M66 reads no input here: #5399 is set as if it timed out"
                if block.words.get("q", 0) > 0
                else "M66 reads no input here: #5399 is 0",
            )
        emit(Event(line, here(), "io", f"M{io}"))
    change = mmodes.get(6)
    if change == 6:
        if st.selected is None:  # LinuxCNC changes to tool 0 (the empty spindle)
            st.selected = 0
            st.warning(
                block,
                "M6 with no tool prepared (no T word before it): changing to tool 0",
            )
        if st.cutter.side is not None:
            raise st.error(block, "Cannot change tools with cutter radius compensation on", "M")
        st.current_tool = st.selected
        st.spindle_tool = st.tool(block, st.selected, "M")
        if st.spindle != "off":
            st.spindle = "off"
            emit(Event(line, here(), "spindle", "off"))
        emit(Event(line, here(), "tool_change", st.current_tool))
    elif change == 61:
        if "q" not in block.words:
            raise st.error(block, "Q word missing with M61", "M")
        q = block.words["q"]
        if q != int(q) or q < 0:
            raise st.error(block, "Invalid tool number (Q) with M61", "Q")
        number = int(q)
        st.spindle_tool = st.tool(block, number, "Q")
        st.current_tool = number
        emit(Event(line, here(), "set_tool", number))
    spindle = mmodes.get(7)
    if spindle in (3, 4, 5):
        st.spindle = {3: "cw", 4: "ccw", 5: "off"}[spindle]
        emit(Event(line, here(), "spindle", st.spindle))
    elif spindle == 19:
        emit(Event(line, here(), "spindle_orient", block.words.get("r", 0.0)))
    elif spindle in (70, 73):
        st.flow.frames[-1].context = (saved_modes(st), spindle == 73 and st.flow.call_level > 0)
        if spindle == 73 and st.flow.call_level == 0:
            st.warning(
                block,
                "M73 at top level: nothing to return to; storing context anyway",
            )
    elif spindle == 71:
        st.flow.frames[-1].context = None
    elif spindle == 72:
        context = st.flow.frames[-1].context
        if context is None:
            raise st.error(
                block, "Cannot restore context from invalid stack frame - missing M70/M73?", "M"
            )
        restore_modes(st, block, context[0])
    for m in (7, 8, 9):  # M7 and M8 may share a line: mist, then flood
        if m in block.mcodes:
            st.mist = m == 7 or (st.mist and m == 8)
            st.flood = m == 8 or (st.flood and m == 7)
            if m == 9:
                st.mist = st.flood = False
            emit(Event(line, here(), "coolant", {7: "mist", 8: "flood", 9: "off"}[m]))
    override = mmodes.get(9)
    if override is not None:
        emit(Event(line, here(), "override", f"M{override}"))
    for nth, m in enumerate(block.mcodes, 1):
        if m in M_GROUP or m == 98:
            continue
        st.warning(
            block,
            f"unknown M-code M{m} passed through as an event",
            block.column("M", nth),
        )
        emit(Event(line, here(), "mcode", m))


def _path_control(st: Setup, block: Block, code: int) -> PathControl:
    if code == 610:
        return EXACT_PATH
    if code == 611:
        return PathControl("G61.1")
    w = block.words
    p = w.get("p")
    q = w.get("q")
    if (p is not None and p < 0) or (q is not None and q < 0):
        raise st.error(block, "G64 P and Q must not be negative", "G")
    return PathControl(
        "G64", None if p is None else p * st.scale, None if q is None else q * st.scale
    )
