"""Reading a block: each word's value computed and checked, as LinuxCNC's ``read``.

Expressions read parameters as they stand before the line (its own assignments take
effect after the whole line has been read); the words are checked one by one in the
order they stand, and the G and M codes sorted into their modal groups.
"""

from __future__ import annotations

import math

from .block import Block
from .codes import G_GROUP, M_GROUP, g_name
from .errors import GCodeError
from .expressions import ExprError, integer
from .parser import Assign, Statement, Word
from .reader import Line
from .setup import Setup


def read_error(st: Setup, read: Line, message: str, pos: int | None) -> GCodeError:
    """A GCodeError at line ``read``, at its character ``pos`` (None: the line)."""
    return GCodeError(message, st.src.name, read.line, read.column(pos))


def value(st: Setup, node, read: Line) -> float:
    """The value of expression ``node`` of line ``read``, its error named there."""
    if node.const is not None:
        return node.const
    try:
        return node.fn(st.params)
    except ExprError as exc:
        raise read_error(st, read, exc.message, exc.pos) from None


def evaluate(st: Setup, stmt: Statement, read: Line) -> tuple[Block, list]:
    """The block of a statement: each word's value computed and checked in the order
    the words stand (LinuxCNC reads and checks them left to right), and the
    parameter assignments, to be stored once the whole line has been read."""
    block = Block(read)
    words = block.words
    pos = block.pos
    assigns: list[tuple[int | str, float]] = []
    for item in stmt.items:
        if type(item) is Assign:
            target = item.target
            if isinstance(target, str):
                try:
                    st.params.check_named(target, item.pos)
                except ExprError as exc:
                    raise read_error(st, read, exc.message, exc.pos) from None
                key: int | str = target
            else:
                index = value(st, target, read)
                try:
                    key = integer(index, item.pos + 1)
                    st.params.check_numbered(key, item.pos + 1)
                except ExprError as exc:
                    raise read_error(st, read, exc.message, exc.pos) from None
            assigns.append((key, value(st, item.node, read)))
            continue
        assert type(item) is Word
        letter = item.letter
        v = item.node.const
        if v is None:
            v = value(st, item.node, read)
        pos.setdefault(letter, []).append(item.pos)
        if letter == "g":
            _read_g(st, block, v, item.pos)
            continue
        if letter == "m":
            _read_m(st, block, v, item.pos)
            continue
        if letter in words:
            raise read_error(st, read, f"Multiple {letter} words on one line", item.pos)
        if letter in "uvw":
            raise read_error(
                st, read, f"axis {letter.upper()} is not supported (axes: X Y Z A B C)", item.pos
            )
        if letter == "f" and v < 0:
            raise read_error(st, read, "Negative f word used", item.pos)
        if letter == "s" and v < 0:
            raise read_error(st, read, "Negative spindle speed used", item.pos)
        if letter in "thl$":
            v = float(_integer(st, read, v, item.pos))
            if letter == "t" and v < 0:
                raise read_error(st, read, "Negative tool id used", item.pos)
            if letter == "h" and v < -1:
                raise read_error(st, read, "Negative h word used", item.pos)
            if letter == "l" and v < 0:
                raise read_error(st, read, "Negative l word used", item.pos)
            if letter == "$" and v not in (0.0, -1.0):
                raise read_error(
                    st, read, "Invalid spindle ($) number: this machine has one", item.pos
                )
        if letter == "x" and st.diameter_mode:
            v /= 2.0
        words[letter] = v
    return block, assigns


def _integer(st: Setup, read: Line, v: float, at: int) -> int:
    try:
        return integer(v, at)
    except ExprError as exc:
        raise read_error(st, read, exc.message, at) from None


def _read_g(st: Setup, block: Block, v: float, at: int) -> None:
    """LinuxCNC's read_g: G numbers to tenths, known codes, one per modal group."""
    tenths = v * 10.0
    code = math.floor(tenths)
    if tenths - code > 0.999:
        code = math.ceil(tenths)
    elif tenths - code > 0.001:
        raise read_error(st, block.read, "G-code out of range", at)
    code = int(code)
    if code > 999:
        raise read_error(st, block.read, "G-code out of range", at)
    if code < 0:
        raise read_error(st, block.read, "Negative g code used", at)
    group = G_GROUP.get(code)
    if group is None:
        raise read_error(st, block.read, f"Unknown g code used: {g_name(code)}", at)
    block.gcodes.append(code)
    modes = block.g_modes
    if code == 800 and group in modes:
        return
    if group in modes and modes[group] != 800:
        raise read_error(st, block.read, "Two g codes used from same modal group", at)
    modes[group] = code


def _read_m(st: Setup, block: Block, v: float, at: int) -> None:
    """LinuxCNC's read_m: integer codes, one per modal group; unknown ones pass as
    events with a warning unless ``strict``."""
    m = _integer(st, block.read, v, at)
    if m < 0:
        raise read_error(st, block.read, "Negative m code used", at)
    if m > 199 and st.strict:
        raise read_error(st, block.read, f"M-code greater than 199: M{m}", at)
    block.mcodes.append(m)
    group = M_GROUP.get(m)
    if group is None:
        if m == 98:  # a call: the control-flow machine took the line
            return
        if st.strict:
            raise read_error(st, block.read, f"Unknown m code used: M{m}", at)
        return
    modes = block.m_modes
    if group in modes and not (group == 8 and {modes[group], m} == {7, 8}):
        raise read_error(st, block.read, "Two m codes used from same modal group", at)
    modes[group] = m
