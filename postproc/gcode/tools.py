"""Tool tables in LinuxCNC's ``.tbl`` format, and the tools a program may ask for.

A line holds a tool: ``T1 P1 Z10 D6 ;comment`` with words separated by blanks: ``T``
tool number, ``P`` pocket, offsets ``X Y Z A B C`` (``U V W`` too, which a hexapod has
no use for), ``D`` diameter, ``I`` front and ``J`` back angle, ``Q`` orientation;
everything after ``;`` is the comment. Lengths are in the machine's units, here mm, as
in a metric LinuxCNC configuration. A tool's offset is LinuxCNC's tool length offset
vector: G43 makes it the one in use (see :mod:`.interpreter` and docs/gcode.md for
what it does on this machine).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import GCodeError
from .expressions import INT_RANGE

_FIELDS = {"X": 0, "Y": 1, "Z": 2, "A": 3, "B": 4, "C": 5, "U": 6, "V": 7, "W": 8}


@dataclass(frozen=True)
class Tool:
    """One tool: its number, pocket, offset (x, y, z, a, b, c in mm and deg), diameter,
    angles and orientation, as the table gives them."""

    number: int
    pocket: int = 0
    offset: tuple[float, ...] = (0.0,) * 6
    diameter: float = 0.0
    front_angle: float = 0.0
    back_angle: float = 0.0
    orientation: int = 0
    comment: str = ""

    def with_offset(self, **changes: float) -> Tool:
        """A copy with some offset components (``x`` ... ``c``) changed."""
        offset = list(self.offset)
        for name, value in changes.items():
            offset["xyzabc".index(name)] = value
        return replace(self, offset=tuple(offset))


@dataclass
class ToolTable:
    """The tools of a table by number; ``source`` names where they came from. With
    ``known`` False (no table given) every tool number exists, with zero offsets."""

    tools: dict[int, Tool] = field(default_factory=dict)
    source: str = "<no tool table>"
    known: bool = True

    def find(self, number: int) -> Tool | None:
        """Tool ``number`` (0: no tool, always there), or None if the table lacks it (a
        negative number is never a tool)."""
        if number < 0:
            return None
        if number == 0:
            return self.tools.get(0, Tool(0))
        tool = self.tools.get(number)
        if tool is None and not self.known:
            return Tool(number, number)
        return tool

    def copy(self) -> ToolTable:
        """A table of the same tools that a run may change (G10 L1) on its own."""
        return ToolTable(dict(self.tools), self.source, self.known)

    def put(self, tool: Tool) -> None:
        """Set a tool's entry (G10 L1/L10/L11): the run sees it, the file is not written."""
        self.tools[tool.number] = tool


def read_tool_table(path: str | os.PathLike[str]) -> ToolTable:
    """The tools of a ``.tbl`` file; a malformed word is an error at its line and column."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GCodeError(f"cannot read tool table: {exc}", source) from None
    return tool_table_of(text, source)


def tool_table_of(text: str, source: str = "<tool table>") -> ToolTable:
    """The tools of ``.tbl`` text; a malformed word is an error at its line and column."""
    table = ToolTable(source=source)
    for line_no, line in enumerate(text.splitlines(), 1):
        body, _, comment = line.partition(";")
        words = _words(body)
        if not words:
            continue
        values: dict[str, str] = {}
        for col, word in words:
            letter, value = word[0].upper(), word[1:]
            if letter not in "TPDIJQ" and letter not in _FIELDS:
                raise GCodeError(f"unknown word {word!r} in tool table", source, line_no, col)
            if letter in values:
                raise GCodeError(f"two {letter} words on one tool line", source, line_no, col)
            try:
                number = float(value) if letter not in "TPQ" else int(value)
            except ValueError:
                number = math.nan
            if not math.isfinite(number) or (abs(number) > INT_RANGE[1] and letter in "TPQ"):
                kind = "an integer" if letter in "TPQ" else "a finite number"
                raise GCodeError(f"{letter} needs {kind}, got {value!r}", source, line_no, col + 1)
            values[letter] = value
        if "T" not in values:
            raise GCodeError("tool line without a T word", source, line_no, words[0][0])
        number = int(values["T"])
        if number < 0:
            raise GCodeError("negative tool number", source, line_no, words[0][0])
        if number in table.tools:
            raise GCodeError(f"tool {number} is listed twice", source, line_no, words[0][0])
        offset = [0.0] * 6
        for letter, k in _FIELDS.items():
            if letter in values and k < 6:
                offset[k] = float(values[letter])
        table.tools[number] = Tool(
            number,
            int(values.get("P", number)),
            tuple(offset),
            float(values.get("D", 0.0)),
            float(values.get("I", 0.0)),
            float(values.get("J", 0.0)),
            int(values.get("Q", 0)),
            comment.strip(),
        )
    return table


def _words(body: str) -> list[tuple[int, str]]:
    """The blank-separated words of a line and their 1-based columns."""
    out = []
    i = 0
    n = len(body)
    while i < n:
        if body[i] in " \t\r":
            i += 1
            continue
        j = i
        while j < n and body[j] not in " \t\r":
            j += 1
        out.append((i + 1, body[i:j]))
        i = j
    return out
