"""A program to run and how to read it: the interpreter's options and the fixture.

:class:`Program` holds plain data only (a path or the text itself, strings, numbers
and the tool table), so a worker process can be handed one and read the program
itself instead of receiving a million canonical moves through a pipe.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from ..canon import Event, Move
from ..gcode import (
    GCodeWarning,
    ToolTable,
    parse_file,
    parse_text,
    read_tool_table,
    write_var_file,
)
from ..gcode.budget import MAX_WORK
from ..gcode.inifile import IniSettings

if TYPE_CHECKING:
    from ..machine import Machine
    from .fixture import Fixture


@dataclass(frozen=True)
class ToolUse:
    """A tool length offset taken into use: at ``line``, the offset of ``tool`` (None:
    given in the program, or G49's none), x, y, z in mm on LinuxCNC's axes."""

    line: int
    tool: int | None
    offset: tuple[float, float, float]


@dataclass(frozen=True)
class Program:
    """``program`` is a file path, or the program text itself when ``text`` is True;
    ``source`` names it in messages. The rest are the interpreter's options (see
    :class:`~postproc.gcode.Interpreter`) and where the program's zero sits on the
    plate (None: at its zero). ``var_out`` is the parameter file written when the
    program has run to its end (as LinuxCNC writes it on exit: the parameters
    ``var_in`` lists, and the required ones). ``own_folder`` False keeps ``o<name>
    call`` out of the program file's folder (the subroutine path only). ``ini`` is
    what a LinuxCNC INI file sets."""

    program: str
    text: bool
    source: str
    strict: bool = False
    block_delete: bool = False
    parameters: dict[int, float] | None = None
    fixture: Fixture | None = None
    tools: ToolTable | None = None
    subroutine_path: tuple[str, ...] = ()
    max_blocks: int = MAX_WORK
    curve_tolerance: float | None = None
    var_in: str | None = None
    var_out: str | None = None
    own_folder: bool = True
    ini: IniSettings | None = None

    def placing(self) -> Fixture:
        """Where the program's zero sits on the plate (no fixture: at the plate's zero;
        loaded only for a program placed, so that reading one never loads numpy)."""
        if self.fixture is not None:
            return self.fixture
        from .fixture import Fixture

        return Fixture()

    def on(self, machine: Machine) -> Program:
        """The program read as ``machine``'s file says: its tool table unless one was
        given, its subroutine folders after the given ones, its blend tolerance for
        splines (what ``hexapod post`` and ``hexapod parse -m`` both read with)."""
        tools = self.tools
        if tools is None and machine.tool_table is not None:
            tools = read_tool_table(machine.tool_table)
        return replace(
            self,
            tools=tools,
            subroutine_path=(*self.subroutine_path, *map(str, machine.subroutine_path)),
            curve_tolerance=machine.spec.motion.blend_tolerance_mm,
        )

    def moves(
        self,
        position: tuple[float, ...],
        warn: Callable[[GCodeWarning], None] | None = None,
        check: Callable[[], None] | None = None,
    ) -> Iterator[Move]:
        """The canonical moves from ``position`` (the program's machine coordinates),
        unplaced; ``check`` is the interpreter's (it raises to stop the reading)."""
        var_out, var_in = self.var_out, self.var_in
        kw = dict(
            strict=self.strict,
            block_delete=self.block_delete,
            parameters=self.parameters,
            warn=warn or (lambda w: None),
            position=position,
            tools=self.tools,
            subroutine_path=self.subroutine_path,
            max_blocks=self.max_blocks,
            curve_tolerance=self.curve_tolerance,
            save=None if var_out is None else (lambda v: write_var_file(var_out, v, var_in)),
            ini=self.ini,
            check=check,
        )
        if self.text:
            return parse_text(self.program, source=self.source, **kw)
        return parse_file(self.program, self.own_folder, self.source, **kw)

    def position_of(self, start: tuple[float, ...]) -> tuple[float, ...]:
        """Where the program sees the plate position ``start``, through the fixture."""
        return tuple(float(v) for v in self.placing().to_machine(start))

    def placed_moves(
        self,
        start: tuple[float, ...],
        warn: Callable[[GCodeWarning], None] | None = None,
        tool: Callable[[ToolUse], None] | None = None,
        check: Callable[[], None] | None = None,
    ) -> Iterator[Move]:
        """The moves on the plate, the program starting where the plate position ``start``
        puts it through the fixture; ``tool`` hears of each tool offset taken into use."""
        moves = self.placing().apply(self.moves(self.position_of(start), warn, check), self.source)
        return moves if tool is None else _watch_tools(moves, tool)


def _watch_tools(moves: Iterator[Move], tool: Callable[[ToolUse], None]) -> Iterator[Move]:
    for m in moves:
        if type(m) is Event and m.name == "tool_offset":
            v = m.value
            tool(ToolUse(m.line, v["tool"], tuple(float(x) for x in v["offset"])))
        yield m
