"""Program sources: the lines of a program as bytes, a chunk at a time, with the marks that
O-word control flow jumps back to.

A source hands out lines without their decoding (plain motion lines are lexed as bytes,
and only the lines that go the full way are decoded, UTF-8 with bad bytes replaced) and
a :class:`Mark` for any line it has handed out: the place to read again from, and the
line's number. Lines end at ``\\n`` alone, as LinuxCNC's ``fgets`` reads them.

- :class:`FileSource`: a file on disk, read through a buffer and sought back to a mark;
  memory stays bounded however long the file is.
- :class:`TextSource`: a program given as a string.
- :class:`StreamSource`: any iterable of lines, read once; it cannot go back, so a
  program whose control flow jumps backwards is refused at the jump.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from itertools import accumulate, islice
from pathlib import Path
from typing import BinaryIO, NamedTuple

from .errors import GCodeError

BOM = b"\xef\xbb\xbf"


class Mark(NamedTuple):
    """Where a line starts in its source (a byte offset or an index) and its number."""

    where: int
    line: int


class Source:
    """The interface: ``name`` for messages, ``folder`` to find subroutine files in."""

    name: str
    folder: Path | None

    def read(self, n: int) -> list[bytes]:
        """Up to ``n`` lines from the current place (fewer only at the end)."""
        raise NotImplementedError

    def mark(self, k: int) -> Mark:
        """The mark of line ``k`` of the chunk the last :meth:`read` returned."""
        raise NotImplementedError

    def after(self, k: int) -> Mark:
        """The mark of the line after line ``k`` of that chunk."""
        raise NotImplementedError

    def seek(self, mark: Mark) -> None:
        """Read next from ``mark``."""
        raise NotImplementedError

    def state(self) -> tuple | None:
        """Where reading stands, to :meth:`resume` at; None where it cannot go back."""
        return None

    def size(self) -> int | None:
        """Bytes in the whole program, where known before reading it (else None)."""
        return None

    def resume(self, state: tuple) -> None:
        """Stand as :meth:`state` said, as if the same chunk had been read again (a loop
        reads its body once, not on every pass)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the file, if any."""


class FileSource(Source):
    """A program file, read as bytes and sought back by byte offset."""

    def __init__(self, path: str | os.PathLike[str], name: str | None = None) -> None:
        self.name = name or str(path)
        self.folder = Path(path).resolve().parent
        self._path = path
        self._f: BinaryIO | None = None  # opened at the first read
        self._where = 0  # the byte offset after the last chunk read
        self._line = 0
        self._chunk: list[bytes] = []
        self._base = 0  # the byte offset of its first line
        self._starts: list[int] | None = None  # its lines' offsets, when a mark asks
        self._first = 1
        self._moved = False  # the file must be sought to _where before reading on

    def size(self) -> int | None:
        try:
            return os.stat(self._path).st_size
        except OSError:  # (reading it says why)
            return None

    def read(self, n: int) -> list[bytes]:
        if self._f is None:
            try:
                self._f = open(self._path, "rb")  # noqa: SIM115 - closed by close()
            except OSError as exc:
                raise GCodeError(f"cannot open program: {exc.strerror}", self.name) from None
        if self._moved:
            self._f.seek(self._where)
            self._moved = False
        lines = list(islice(self._f, n))
        if self._where == 0 and lines and lines[0].startswith(BOM):
            lines[0] = lines[0][len(BOM) :]
            self._where = len(BOM)
        self._chunk, self._base, self._starts = lines, self._where, None
        self._where += sum(map(len, lines))
        self._first = self._line + 1
        self._line += len(lines)
        return lines

    def _start(self, k: int) -> int:
        if self._starts is None:  # (only lines with O-words ask: plain programs never do)
            self._starts = list(accumulate(map(len, self._chunk), initial=self._base))
        return self._starts[k]

    def mark(self, k: int) -> Mark:
        return Mark(self._start(k), self._first + k)

    def after(self, k: int) -> Mark:
        return Mark(self._start(k + 1), self._first + k + 1)

    def seek(self, mark: Mark) -> None:
        self._where = mark.where
        self._line = mark.line - 1
        self._moved = True  # (sought when read: a loop's next pass may need no reading)

    def state(self) -> tuple | None:
        return (self._where, self._line, self._chunk, self._base, self._first)

    def resume(self, state: tuple) -> None:
        self._where, self._line, self._chunk, self._base, self._first = state
        self._starts = None
        self._moved = True

    def close(self) -> None:
        if self._f is not None:
            self._f.close()


class TextSource(Source):
    """A program given as a string (a leading byte-order mark dropped)."""

    def __init__(self, text: str, name: str = "<text>", folder: Path | None = None) -> None:
        self.name = name
        self.folder = folder
        self._lines = text.removeprefix("\ufeff").encode("utf-8").splitlines(keepends=True)
        self._next = 0
        self._first = 0

    def read(self, n: int) -> list[bytes]:
        self._first = self._next
        chunk = self._lines[self._next : self._next + n]
        self._next += len(chunk)
        return chunk

    def mark(self, k: int) -> Mark:
        return Mark(self._first + k, self._first + k + 1)

    def after(self, k: int) -> Mark:
        return Mark(self._first + k + 1, self._first + k + 2)

    def seek(self, mark: Mark) -> None:
        self._next = mark.where

    def state(self) -> tuple | None:
        return (self._next, self._first)

    def size(self) -> int | None:
        return sum(map(len, self._lines))

    def resume(self, state: tuple) -> None:
        self._next, self._first = state


class StreamSource(Source):
    """Lines from any iterable (str or bytes), read once, a chunk at a time."""

    def __init__(self, lines: Iterable[str | bytes], name: str = "<stream>") -> None:
        self.name = name
        self.folder = None
        self._it: Iterator[str | bytes] = iter(lines)
        self._line = 0
        self._first = 1

    def read(self, n: int) -> list[bytes]:
        chunk = [t if isinstance(t, bytes) else t.encode("utf-8") for t in islice(self._it, n)]
        if self._line == 0 and chunk and chunk[0].startswith(BOM):
            chunk[0] = chunk[0][len(BOM) :]
        self._first = self._line + 1
        self._line += len(chunk)
        return chunk

    def mark(self, k: int) -> Mark:
        return Mark(self._first + k, self._first + k)

    def after(self, k: int) -> Mark:
        return Mark(self._first + k + 1, self._first + k + 1)

    def seek(self, mark: Mark) -> None:
        if mark.line <= self._line:
            raise GCodeError(
                "this program is read as a stream and cannot jump back to a line already "
                "read (give it as a file or as text)",
                self.name,
                mark.line,
            )
