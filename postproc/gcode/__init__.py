"""G-code front end: RS-274/NGC as LinuxCNC reads it, to canonical moves.

``parse_file(path, **options)`` and ``parse_text(text, **options)`` return
iterators of :mod:`postproc.canon` moves, reading the program lazily (memory
stays flat however long it is). Options are those of :class:`Interpreter`:
``strict``, ``warn``, ``parameters``, ``block_delete``, ``position``, ``tools``,
``subroutine_path``, ``max_blocks``, ``curve_tolerance``. Every rejection is a
:class:`GCodeError` with file, line and column.
"""

from __future__ import annotations

from collections.abc import Iterator
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..runtime.lazy import lazy_names
from .errors import GCodeError, GCodeWarning

if TYPE_CHECKING:
    from ..canon import Move
    from .interpreter import Interpreter
    from .parameters import read_var_file, write_var_file
    from .tools import Tool, ToolTable, read_tool_table, tool_table_of

__all__ = [
    "GCodeError",
    "GCodeWarning",
    "Interpreter",
    "Tool",
    "ToolTable",
    "parse_file",
    "parse_text",
    "read_tool_table",
    "read_var_file",
    "tool_table_of",
    "write_var_file",
]

_LAZY = {
    "Interpreter": "interpreter",
    "read_var_file": "parameters",
    "write_var_file": "parameters",
    "Tool": "tools",
    "ToolTable": "tools",
    "read_tool_table": "tools",
    "tool_table_of": "tools",
}
"""Public names loaded at their first use, so that a command that only builds its
options (``hexapod --help``) does not load the interpreter."""


__getattr__ = lazy_names(__name__, _LAZY)


def parse_text(
    text: str, source: str = "<text>", folder: str | PathLike[str] | None = None, **options: Any
) -> Iterator[Move]:
    """Canonical moves of a program given as a string (a leading byte-order mark dropped);
    ``folder`` is where its subroutine files are looked for first."""
    from .interpreter import Interpreter
    from .source import TextSource

    src = TextSource(text, source, Path(folder) if folder is not None else None)
    return Interpreter(source, **options).run(src)


def parse_file(
    path: str | PathLike[str], own_folder: bool = True, source: str | None = None, **options: Any
) -> Iterator[Move]:
    """Canonical moves of a program file, read a chunk at a time as they are consumed;
    its subroutine files are looked for in its own folder first unless ``own_folder``
    is False (a server's folder of uploads is nobody's library). ``source`` names it in
    messages (default: its path; a server names an upload by the name it came with)."""
    from .interpreter import Interpreter
    from .source import FileSource

    name = source if source is not None else str(path)
    src = FileSource(path, name)  # (opened at its first read: errors come as moves are read)
    if not own_folder:
        src.folder = None
    return Interpreter(name, **options).run(src, owned=True)
