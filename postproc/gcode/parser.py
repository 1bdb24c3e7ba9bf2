"""Statements: a read line's code parsed into its words, parameter assignments and O-word.

The grammar is LinuxCNC's ``read_items``: an optional ``N`` line number, then either an
O-word control statement (``o100 while [#1 lt 3]``, ``o<name> call [1] [2]``; also
``M98 P.. L..`` and ``M99`` in a subroutine) or any number of items: a letter with a
real value (``x[#1*2]``, ``g[#2]``), a parameter assignment (``#3=15``,
``#<depth>=-2``) or a polar word (``@`` radius, ``^`` angle).

Parsing only builds :class:`~.expressions.Node` trees: nothing is evaluated here, so a
statement can be cached by its text and evaluated each time the line runs (a loop body
is parsed once). A line whose code is plain words and numbers takes a regular
expression instead of the character-by-character reader.
"""

from __future__ import annotations

import re
from typing import NamedTuple

from .expressions import DIGITS, Node, Text, expression, read_name, real_value

O_KEYWORDS = (
    "sub",
    "endsub",
    "call",
    "do",
    "while",
    "repeat",
    "if",
    "elseif",
    "else",
    "endif",
    "break",
    "continue",
    "endwhile",
    "endrepeat",
    "return",
)
"""In the order LinuxCNC tries them (``elseif`` before ``else``)."""
GLOBAL_O = frozenset(("sub", "endsub", "call", "return", "fanuc", "m98", "m99"))
"""O-words whose label is global; the others are local to the subroutine they are in."""
CONDITION_O = frozenset(("while", "repeat", "if", "elseif"))
MAX_ARGUMENTS = 30

WORD_LETTERS = frozenset("abcdefghijklmpqrstuvwxyz@^$")
"""Letters (and LinuxCNC's ``@ ^ $``) that start a word; N and O only begin a line."""

_PLAIN = re.compile(r"(?:[a-mp-z][-+]?(?:\d+\.?\d*|\.\d+))*")
_WORD = re.compile(r"([a-mp-z])([-+]?(?:\d+\.?\d*|\.\d+))")


class Word(NamedTuple):
    """``letter`` with its value; ``pos`` is the letter's place in the code."""

    letter: str
    node: Node
    pos: int


class Assign(NamedTuple):
    """``#target = value``: ``target`` a name, or a node giving the parameter number."""

    target: str | Node
    node: Node
    pos: int


class OWord(NamedTuple):
    """An O-word statement: ``kind`` (a keyword of O_KEYWORDS, ``fanuc`` for a bare
    ``O1000`` program, ``m98``, ``m99``), the label (a name, or a node for a number),
    call arguments, the condition or return value, and where it starts."""

    kind: str
    label: str | Node
    args: tuple[Node, ...]
    value: Node | None
    pos: int


class Statement:
    """A parsed line: its items in order and its O-word (or None)."""

    __slots__ = ("items", "oword")

    def __init__(self, items: list[Word | Assign], oword: OWord | None) -> None:
        self.items = items
        self.oword = oword


def parse(code: str) -> Statement:
    """The statement of one line's code (raises :class:`ExprError` with its place)."""
    if _PLAIN.fullmatch(code) is not None and not code.startswith(("m98", "m99")):
        words = [Word(m[1], Node.of(float(m[2])), m.start()) for m in _WORD.finditer(code)]
        return Statement(words, None)
    t = Text(code)
    i = 0
    if t.at(0) == "/":
        i = 1
    if t.at(i) == "n":
        i = _line_number(t, i)
    if t.at(i) == "o":
        return Statement([], _oword(t, i))
    m_first = _leading_m(t, i)
    items = _items(t, i)
    if m_first in (98, 99):
        return Statement(items, OWord(f"m{m_first}", "", (), None, i))
    return Statement(items, None)


def _line_number(t: Text, i: int) -> int:
    """Past ``n123`` (or ``n12.5``): digits only, no expression."""
    j = i + 1
    while t.at(j) in DIGITS:
        j += 1
    if j == i + 1:
        raise t.error("Bad format unsigned integer", j)
    if t.at(j) == ".":
        k = j + 1
        while t.at(k) in DIGITS:
            k += 1
        if k == j + 1:
            raise t.error("Bad format unsigned integer", k)
        j = k
    return j


def _leading_m(t: Text, i: int) -> int | None:
    """The number of an M word that begins the line, when it is a literal integer."""
    if t.at(i) != "m":
        return None
    j = i + 1
    while t.at(j) in DIGITS:
        j += 1
    if j == i + 1 or t.at(j) == ".":
        return None
    return int(t.s[i + 1 : j])


def _items(t: Text, i: int) -> list[Word | Assign]:
    """The words and assignments from ``i`` to the end of the code."""
    items: list[Word | Assign] = []
    n = len(t.s)
    while i < n:
        c = t.s[i]
        if c == "#":
            item, i = _assignment(t, i)
            items.append(item)
        elif c in WORD_LETTERS:
            node, j = real_value(t, i + 1)
            items.append(Word(c, node, i))
            i = j
        else:
            shown = repr(c) if c.isprintable() and c != " " else f"'\\{ord(c):03o}'"
            raise t.error(f"Bad character {shown} used", i)
    return items


def _assignment(t: Text, i: int) -> tuple[Assign, int]:
    """``#n=value`` or ``#<name>=value`` at ``i``."""
    if t.at(i + 1) == "<":
        name, j = read_name(t, i + 1)
        target: str | Node = name
    else:
        target, j = real_value(t, i + 1)
    if t.at(j) != "=":
        raise t.error("Equal sign missing in parameter setting", j)
    node, k = real_value(t, j + 1)
    return Assign(target, node, i), k


def _oword(t: Text, i: int) -> OWord:
    """An O-word statement at ``i`` (the ``o``)."""
    start = i
    i += 1
    if t.at(i) == "<":
        label: str | Node
        label, i = read_name(t, i)
    else:
        label, i = real_value(t, i)
        c = label.const
        if c is not None and c == int(c) and abs(c) < 2**31:
            label = str(int(c))  # (a label that is no integer fails where it runs)
    s = t.s
    kind = next((k for k in O_KEYWORDS if s.startswith(k, i)), None)
    if kind is None:
        if i >= len(s):
            return OWord("fanuc", label, (), None, start)
        raise t.error("Unknown control command in o word", i)
    i += len(kind)
    args: list[Node] = []
    value = None
    if kind == "call":
        while t.at(i) == "[":
            if len(args) >= MAX_ARGUMENTS:
                raise t.error("Too many subroutine parameters", i)
            node, i = expression(t, i)
            args.append(node)
    elif kind in CONDITION_O:
        if t.at(i) != "[":
            raise t.error(f"Left bracket missing after '{kind}'", i)
        value, i = expression(t, i)
    elif kind in ("return", "endsub") and t.at(i) == "[":
        value, i = expression(t, i)
    if i < len(s):
        raise t.error("Unexpected character after O-word", i)
    return OWord(kind, label, tuple(args), value, start)
