"""RS-274/NGC reader: one source line in, one :class:`Block` of words out.

What it accepts is what LinuxCNC's reader accepts: any letter case, white space
anywhere outside comments (``X  16.339``, ``F 318``), run-together words
(``G1X1Y2``), ``+`` signs and leading ``.``, ``N`` line numbers at the start,
``/`` block delete, ``( )`` and ``;`` comments and ``(MSG,...)`` messages. It
rejects, with the column, what LinuxCNC rejects; parameters, expressions and
O-words are reported as not supported. Values stay in program units here.
"""

from __future__ import annotations

import re

from .errors import GCodeError

MAX_LINE = 255
"""LinuxCNC's LINELEN: a longer line is an error (``Command too long``)."""

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)"
_WORD = re.compile(rf"([A-Z])({_NUMBER})")
_VALID = re.compile(rf"(?:[A-Z]{_NUMBER})*")
_PLAIN = re.compile(r"[^0-9A-Za-z.+\- \t\r\n]")
"""A character outside this set sends the line to the full (slow) reader."""

_AXES_UNSUPPORTED = "UVW"
_KNOWN_LETTERS = set("ABCDFGHIJKLMNPQRSTXYZ")


class Block:
    """The words of one line: G codes (×10 integers), M codes, other words, comments.

    ``words`` maps a letter to its value (program units). ``gcodes`` holds each
    G number times ten as an int (G1 → 10, G90.1 → 901). ``message`` is the
    text of a ``(MSG,...)`` comment.
    """

    __slots__ = ("gcodes", "line", "mcodes", "message", "raw", "words")

    def __init__(self, line: int, raw: str) -> None:
        self.line = line
        self.raw = raw
        self.gcodes: list[int] = []
        self.mcodes: list[int] = []
        self.words: dict[str, float] = {}
        self.message: str | None = None


def _code_columns(raw: str) -> list[int]:
    """For each character outside comments and white space, its 1-based column in ``raw``."""
    cols = []
    in_paren = False
    for i, ch in enumerate(raw):
        if in_paren:
            in_paren = ch != ")"
        elif ch == "(":
            in_paren = True
        elif ch == ";":
            break
        elif not ch.isspace():
            cols.append(i + 1)
    return cols


def word_column(raw: str, letter: str, occurrence: int = 1) -> int | None:
    """1-based column of the ``occurrence``-th word ``letter`` outside comments."""
    hits = [c for c in _code_columns(raw) if raw[c - 1].upper() == letter]
    return hits[occurrence - 1] if len(hits) >= occurrence else None


class Reader:
    """Turns source lines into blocks for one program (``source`` names it in errors)."""

    def __init__(self, source: str, block_delete: bool = False) -> None:
        self.source = source
        self.block_delete = block_delete

    def error(self, message: str, line: int, column: int | None = None) -> GCodeError:
        """A GCodeError at this program's ``line`` and ``column``."""
        return GCodeError(message, self.source, line, column)

    def read(self, raw: str, line: int) -> Block | None:
        """Parse one line (without its newline); None for a line with nothing to do."""
        if "\0" in raw:
            raise self.error("NUL character in program (a binary file?)", line, raw.index("\0") + 1)
        if len(raw) > MAX_LINE:
            raise self.error(f"Command too long (over {MAX_LINE} characters)", line, MAX_LINE + 1)
        if _PLAIN.search(raw) is None:
            code = raw.replace(" ", "").replace("\t", "").replace("\r", "").upper()
            message = None
        else:
            stripped = self._strip(raw, line)
            if stripped is None:
                return None
            code, message = stripped
        if not code and message is None:
            return None
        block = Block(line, raw)
        block.message = message
        if code:
            self._words(block, code)
        return block

    def _strip(self, raw: str, line: int) -> tuple[str, str | None] | None:
        """Remove comments and white space; check every character; find the message."""
        text = raw.lstrip(" \t")
        offset = len(raw) - len(text)
        if text.startswith("/"):
            if self.block_delete:
                return None
            text = " " + text[1:]
        out: list[str] = []
        message = None
        i = 0
        n = len(text)
        while i < n:
            ch = text[i]
            col = offset + i + 1
            if ch == "(":
                close = text.find(")", i + 1)
                if close < 0:
                    raise self.error("Unclosed comment found", line, col)
                body = text[i + 1 : close]
                nested = body.find("(")
                if nested >= 0:
                    raise self.error("Nested comment found", line, col + 1 + nested)
                head = body.lstrip(" \t")
                if head[:4].upper() == "MSG,":
                    message = head[4:]
                i = close + 1
                continue
            if ch == ";":
                break
            if ch in " \t\r\n":
                i += 1
                continue
            if ch == "#":
                raise self.error("parameters (#) are not supported", line, col)
            if ch == "[":
                raise self.error("expressions ([ ]) are not supported", line, col)
            if ch == "%":
                raise self.error("'%' is only allowed alone on a line", line, col)
            if not (ch.isascii() and (ch.isalnum() or ch in ".+-")):
                raise self.error(f"Bad character {ch!r} used", line, col)
            out.append(ch.upper())
            i += 1
        return "".join(out), message

    def _words(self, block: Block, code: str) -> None:
        """Split the code string into words; any malformed word is located and named."""
        if _VALID.fullmatch(code) is None:
            self._explain(block, code)
        words = block.words
        first = True
        for letter, text in _WORD.findall(code):
            if letter == "G":
                g = float(text)
                tenths = round(g * 10)
                if abs(g * 10 - tenths) > 1e-6 or g < 0:
                    raise self._at(block, "G", "Unknown g code used", len(block.gcodes) + 1)
                block.gcodes.append(tenths)
            elif letter == "M":
                value = float(text)
                if value != int(value) or value < 0:
                    raise self._at(block, "M", f"M code must be a non-negative integer: M{text}")
                block.mcodes.append(int(value))
            elif letter == "N":
                if not first:
                    raise self._at(block, "N", "Bad character 'n' used: N must begin the line")
            else:
                if letter in words:
                    raise self._at(block, letter, f"Multiple {letter.lower()} words on one line", 2)
                if letter in _AXES_UNSUPPORTED:
                    raise self._at(
                        block, letter, f"axis {letter} is not supported (axes: X Y Z A B C)"
                    )
                if letter == "O":
                    raise self._at(block, "O", "O-words (subroutines, loops) are not supported")
                if letter not in _KNOWN_LETTERS:
                    raise self._at(block, letter, f"{letter} word is not used by this interpreter")
                words[letter] = float(text)
            first = False

    def _at(self, block: Block, letter: str, message: str, occurrence: int = 1) -> GCodeError:
        return self.error(message, block.line, word_column(block.raw, letter, occurrence))

    def _explain(self, block: Block, code: str) -> None:
        """Raise the error for the first malformed or unsupported word in ``code``."""
        cols = _code_columns(block.raw)
        i = 0
        while i < len(code):
            col = cols[i] if i < len(cols) else None
            ch = code[i]
            if ch == "O":
                raise self.error("O-words (subroutines, loops) are not supported", block.line, col)
            if ch in _AXES_UNSUPPORTED:
                raise self.error(f"axis {ch} is not supported (axes: X Y Z A B C)", block.line, col)
            m = _WORD.match(code, i)
            if m is None:
                if ch.isalpha():
                    nxt = code[i + 1 : i + 2]
                    what = f"after {ch}" if nxt == "" or nxt.isalpha() else f"in {ch}{nxt}"
                    raise self.error(
                        f"No digits found where real number should be ({what})", block.line, col
                    )
                raise self.error(f"Bad number format at {code[i : i + 8]!r}", block.line, col)
            i = m.end()
            # a number running straight into another '.' or sign is malformed (X1.2.3, X1-2)
            if i < len(code) and code[i] in ".+-":
                raise self.error(
                    f"Bad number format (trailing characters) parsing {code[m.start(2) : i + 1]!r}",
                    block.line,
                    cols[i] if i < len(cols) else None,
                )
        raise self.error("Bad number format", block.line)
