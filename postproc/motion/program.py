"""A program to run and how to read it: the interpreter's options and the fixture.

:class:`Program` holds plain data only (a path or the text itself, strings and
numbers), so a worker process can be handed one and read the program itself
instead of receiving a million canonical moves through a pipe.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from ..canon import Move
from ..gcode import GCodeWarning, parse_file, parse_text
from .fixture import Fixture


@dataclass(frozen=True)
class Program:
    """``program`` is a file path, or the program text itself when ``text`` is True;
    ``source`` names it in messages. The rest are the interpreter's options and where
    the program's zero sits on the plate."""

    program: str
    text: bool
    source: str
    strict: bool = False
    block_delete: bool = False
    parameters: dict[int, float] | None = None
    fixture: Fixture = field(default_factory=Fixture)

    def moves(
        self, position: tuple[float, ...], warn: Callable[[GCodeWarning], None] | None = None
    ) -> Iterator[Move]:
        """The canonical moves from ``position`` (the program's machine coordinates), unplaced."""
        kw = dict(
            strict=self.strict,
            block_delete=self.block_delete,
            parameters=self.parameters,
            warn=warn or (lambda w: None),
            position=position,
        )
        if self.text:
            return parse_text(self.program, source=self.source, **kw)
        return parse_file(self.program, **kw)

    def position_of(self, start: tuple[float, ...]) -> tuple[float, ...]:
        """Where the program sees the plate position ``start``, through the fixture."""
        return tuple(float(v) for v in self.fixture.to_machine(start))

    def placed_moves(
        self, start: tuple[float, ...], warn: Callable[[GCodeWarning], None] | None = None
    ) -> Iterator[Move]:
        """The moves on the plate, the program starting where the plate position ``start``
        puts it through the fixture."""
        return self.fixture.apply(self.moves(self.position_of(start), warn), self.source)
