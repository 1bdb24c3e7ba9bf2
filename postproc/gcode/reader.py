"""RS-274/NGC reader: one source line in, the line as LinuxCNC's interpreter reads it out.

What it does is what LinuxCNC's ``read_text`` and ``close_and_downcase`` do: refuse a
NUL byte or a line over 255 characters; drop a block-deleted line (``/`` first, when
block delete is on); remove blanks, tabs and carriage returns outside comments; fold
letters to lower case; take out ``( )`` comments (refusing nested and unclosed ones,
keeping the last one's text, which may be a message) and everything after ``;``. What
is left, the *code*, is read into words and expressions by :mod:`.parser`.

Errors carry the source column. The code keeps no columns itself (most lines never
need one): :func:`columns` recomputes them from the raw line when an error asks.
"""

from __future__ import annotations

from .errors import GCodeError

MAX_LINE = 255
"""LinuxCNC's LINELEN: a longer line is an error (``Command too long``)."""

_BLANKS = str.maketrans("", "", " \t\r\n")


class Line:
    """A read line: its ``code`` (see the module), the last comment's text (without its
    parentheses, or None) and the raw text, for columns."""

    __slots__ = ("code", "comment", "line", "raw")

    def __init__(self, code: str, comment: str | None, raw: str, line: int) -> None:
        self.code = code
        self.comment = comment
        self.raw = raw
        self.line = line

    def column(self, pos: int | None) -> int | None:
        """The source column of code character ``pos`` (one past the last for the end)."""
        if pos is None:
            return None
        cols = columns(self.raw)
        if not cols:
            return None
        return cols[pos] if pos < len(cols) else cols[-1] + 1


def columns(raw: str) -> list[int]:
    """For each character of the code of ``raw``, its 1-based column in ``raw``."""
    cols = []
    in_paren = False
    for i, ch in enumerate(raw):
        if in_paren:
            in_paren = ch != ")"
        elif ch == "(":
            in_paren = True
        elif ch == ";":
            break
        elif ch not in " \t\r\n":
            cols.append(i + 1)
    return cols


class Reader:
    """Reads the lines of one program (``source`` names it in errors)."""

    def __init__(self, source: str, block_delete: bool = False) -> None:
        self.source = source
        self.block_delete = block_delete

    def error(self, message: str, line: int, column: int | None = None) -> GCodeError:
        """A GCodeError at this program's ``line`` and ``column``."""
        return GCodeError(message, self.source, line, column)

    def read(self, raw: str, line: int) -> Line | None:
        """One line (without its newline); None for a line with nothing in it."""
        if "\0" in raw:
            raise self.error("NUL character in program (a binary file?)", line, raw.index("\0") + 1)
        if len(raw) > MAX_LINE:
            raise self.error(f"Command too long (over {MAX_LINE} characters)", line, MAX_LINE + 1)
        if "(" in raw or ";" in raw or ")" in raw:
            code, comment = self._strip(raw, line)
        else:
            code, comment = raw.translate(_BLANKS).lower(), None
        if code.startswith("/") and self.block_delete:
            return None
        if not code and comment is None:
            return None
        return Line(code, comment, raw, line)

    def _strip(self, raw: str, line: int) -> tuple[str, str | None]:
        """The code and last comment of a line with comments in it."""
        out: list[str] = []
        comment = None
        i = 0
        n = len(raw)
        while i < n:
            ch = raw[i]
            if ch == "(":
                close = raw.find(")", i + 1)
                nested = raw.find("(", i + 1)
                if nested >= 0 and (close < 0 or nested < close):
                    raise self.error("Nested comment found", line, nested + 1)
                if close < 0:
                    raise self.error("Unclosed comment found", line, i + 1)
                comment = raw[i + 1 : close]
                i = close + 1
                continue
            if ch == ";":
                break
            if ch not in " \t\r\n":
                out.append(ch.lower() if "A" <= ch <= "Z" else ch)
            i += 1
        return "".join(out), comment
