"""G-code front end: RS-274/NGC as LinuxCNC reads it, to canonical moves.

``parse_file(path, **options)`` and ``parse_text(text, **options)`` return
iterators of :mod:`postproc.canon` moves, reading the program lazily (memory
stays flat however long it is). Options are those of :class:`Interpreter`:
``strict``, ``warn``, ``parameters``, ``block_delete``, ``position``. Every
rejection is a :class:`GCodeError` with file, line and column.
"""

from __future__ import annotations

from collections.abc import Iterator
from os import PathLike
from pathlib import Path
from typing import Any, TextIO

from ..canon import Move
from .errors import GCodeError, GCodeWarning
from .interpreter import Interpreter

__all__ = ["GCodeError", "GCodeWarning", "Interpreter", "parse_file", "parse_text", "read_var_file"]


def parse_text(text: str, source: str = "<text>", **options: Any) -> Iterator[Move]:
    """Canonical moves of a program given as a string (a leading byte-order mark dropped)."""
    return Interpreter(source, **options).run(text.removeprefix("\ufeff").splitlines())


def parse_file(path: str | PathLike[str], **options: Any) -> Iterator[Move]:
    """Canonical moves of a program file, read line by line as they are consumed."""
    source = str(path)
    try:
        handle = open(path, encoding="utf-8", errors="replace", newline="")  # noqa: SIM115
    except OSError as exc:
        raise GCodeError(f"cannot open program: {exc.strerror}", source) from None
    return Interpreter(source, **options).run(_lines(handle))


def _lines(handle: TextIO) -> Iterator[str]:
    """Lines of an open program, closed when done; bad UTF-8 becomes U+FFFD (comments only);
    a UTF-8 byte-order mark (as some Windows editors write) is not part of the program.
    (A NUL byte, the sign of a binary file, is the reader's to report, at its line.)"""
    with handle:
        first = handle.readline()
        if first:
            yield first.removeprefix("\ufeff")
            yield from handle


def read_var_file(path: str | PathLike[str]) -> dict[int, float]:
    """LinuxCNC numbered parameters from a ``.var`` file (``NUMBER VALUE`` per line)."""
    params: dict[int, float] = {}
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GCodeError(f"cannot read parameter file: {exc}", source) from None
    for line_no, line in enumerate(text.splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        try:
            number, value = int(fields[0]), float(fields[1])
        except (ValueError, IndexError):
            raise GCodeError("expected 'NUMBER VALUE'", source, line_no, 1) from None
        params[number] = value
    return params
