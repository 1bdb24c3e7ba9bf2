"""The interpreter's fast lane, read: plain motion lines lexed a chunk at a time, compiled.

Nine lines in ten of a CAM program are plain motion (``N120 G1 X12.3456 Y-3.21 F1200.
(finish)``): an optional line number, an optional G0-G3 and then X Y Z A B C I J F in
any order, each at most once, and comments that say nothing to the interpreter. Such
a line goes straight to the motion it names; every other line goes the full way (the
reader and the block executor), which owns every error. This module decides which
lines are plain and reads their numbers, a chunk of lines at a time: in Python for a
process's first ``PYTHON_LINES`` lines (a short program then never loads the compiler,
which costs as much as reading that many lines), compiled (:mod:`.lexer_compiled`)
after them, and from the first line of a program of ``COMPILED_BYTES`` or more. The
two read every line alike.

A line is plain exactly when it is at most ``MAX_LINE`` bytes long, all of them ASCII;
its comments (``( … )``, none nested or left open, and everything after ``;``) are
none whose text starts, past blanks and in any case, with MSG, DEBUG, PRINT, LOG,
PROBE or ABORT (the comments that do something); and what is left, upper-cased and
with spaces and tabs removed, is non-empty, made of letters, digits and ``. + -`` and
of the form: ``N`` and digits (and ``.`` and digits) optionally, then a G word
optionally (``G``, zeros, one digit 0-3), then value words, at least one word after
the line number. A number is ``[-+]`` then digits and dots. Its numbers must also be
read here to the same double as Python's ``float``: digits and at most one dot, a
significand below 2^53 and at most 22 decimals, so that one correctly rounded division
by an exact power of ten gives the correctly rounded value (Clinger's fast path). A
line with any other number (an exponent's worth of digits, ``1.2.3``, a lone dot) and
a line with a negative feed are not plain: the full way reads it, or reports it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable

from .codes import FAST_COMMENTS as SPECIAL
from .codes import FAST_WORDS as WORDS
from .reader import MAX_LINE

PYTHON_LINES = 65536
"""Lines read in Python before the compiled reader takes over (loading the compiler
costs about what reading this many lines in Python does)."""
COMPILED_BYTES = 2 << 20
"""A program this long (bytes) is read by the compiled reader from its first line."""

_NO_VALUES = [math.nan] * len(WORDS)
"""The values of a line that is not plain (never read: shared)."""
_LETTERS = b"[" + WORDS.encode() + b"]"
_CODE = re.compile(
    rb"(?:N[0-9]+(?:\.[0-9]+)?)?(?:G0*([0-3])(?![0-9.]))?((?:" + _LETTERS + rb"[-+]?[0-9.]*)*)"
)
_WORD = re.compile(b"(" + _LETTERS + rb")([-+]?[0-9.]*)")
_SPECIAL = tuple(w.encode() for w in SPECIAL)
_SLOT = {ord(w): k for k, w in enumerate(WORDS)}
_read = 0  # lines this process has read in Python
_compiled = None  # the compiled reader, once loaded


Lexed = tuple[list[int], list[int], list[list[float]]]
"""For each line: 1 if plain (else 0), its G word's digit (−1: none) and its values (X Y
Z A B C I J F, NaN where absent), as lists for the interpreter's loop."""


def reader(size: int | None) -> Callable[[list[bytes]], Lexed]:
    """The reader of a program of ``size`` bytes (None: not known, a stream), chosen at
    its start. Compiled where the compiler is loaded already, for a program of
    ``COMPILED_BYTES`` or more, and once this process has read ``PYTHON_LINES`` lines
    in Python; a smaller program is read in Python to its end (loading the compiler
    for its last lines would pay for both); a stream, in Python for the process's
    first ``PYTHON_LINES`` lines and compiled after them (:func:`lex`)."""
    if _compiled is not None or (
        size is not None and (size >= COMPILED_BYTES or _read >= PYTHON_LINES)
    ):
        return _load()
    return lex if size is None else _counted


def lex(lines: list[bytes]) -> Lexed:
    """A chunk of lines (bytes, as the source read them) lexed: in Python for the
    process's first ``PYTHON_LINES`` lines, compiled after them. A byte outside ASCII
    makes a line not plain."""
    if _compiled is None and _read + len(lines) <= PYTHON_LINES:
        return _counted(lines)
    return _load()(lines)


def _counted(lines: list[bytes]) -> Lexed:
    """:func:`lex_python`, counting the lines this process has read in Python."""
    global _read
    _read += len(lines)
    return lex_python(lines)


def _load() -> Callable[[list[bytes]], Lexed]:
    """The compiled reader (loading the compiler the first time)."""
    global _compiled
    if _compiled is None:
        from . import lexer_compiled

        _compiled = lexer_compiled.lex
    return _compiled


def lex_python(lines: list[bytes]) -> Lexed:
    """:func:`lex` in Python (what it does for a run's first lines)."""
    plain, g, vals = [], [], []
    for line in lines:
        got = _line(line)
        if got is None:
            plain.append(0)
            g.append(-1)
            vals.append(_NO_VALUES)
        else:
            plain.append(1)
            g.append(got[0])
            vals.append(got[1])
    return plain, g, vals


def _line(raw: bytes) -> tuple[int, list[float]] | None:
    """A plain line's G digit (−1: none) and values, read as the module's rule says, in
    Python; None for a line that is not plain."""
    if len(raw) > MAX_LINE or not raw.isascii():
        return None
    if b"(" in raw or b")" in raw or b";" in raw:
        code = _uncommented(raw)
        if code is None:
            return None
    else:
        code = raw
    code = code.upper().translate(None, b" \t").rstrip(b"\r\n")
    m = _CODE.fullmatch(code)  # (only the rule's letters, digits and signs can match)
    if m is None:
        return None
    g, rest = m.groups()
    if g is None and not rest:  # a line number alone (or nothing)
        return None
    values = [math.nan] * 9
    seen = 0
    for letter, number in _WORD.findall(rest):
        slot = _SLOT[letter[0]]
        digits = number.lstrip(b"+-")  # (at most one sign)
        if seen & (1 << slot) or not _exact(digits) or (slot == 8 and number[:1] == b"-"):
            return None
        seen |= 1 << slot
        values[slot] = float(number)
    return -1 if g is None else int(g), values


def _uncommented(raw: bytes) -> bytes | None:
    """The line without its comments; None for a comment that does something, or one
    nested, unclosed or closed with no opening."""
    if b"(" not in raw and b")" not in raw and b";" not in raw:
        return raw
    out = bytearray()
    i, n = 0, len(raw)
    while i < n:
        ch = raw[i]
        if ch == 0x28:  # (
            close = raw.find(b")", i + 1)
            if close < 0 or raw.find(b"(", i + 1, close) >= 0:
                return None
            if raw[i + 1 : close].lstrip(b" \t").upper().startswith(_SPECIAL):
                return None
            i = close + 1
            continue
        if ch == 0x3B:  # ; the rest is a comment
            break
        if ch == 0x29:  # ) with no (
            return None
        out.append(ch)
        i += 1
    return bytes(out)


def _exact(digits: bytes) -> bool:
    """Whether a number's digits (and dot) read to float()'s double by the compiled
    reader's rule: some digit, at most one dot, a significand below 2^53, at most 22
    decimals (Clinger's fast path)."""
    dots = digits.count(b".")
    if dots > 1 or len(digits) == dots:
        return False
    if len(digits) - dots <= 15:  # 15 digits at most: below 2^53, and 22 decimals
        return True
    whole, _, decimals = digits.partition(b".")
    return int(whole + decimals) < 1 << 53 and len(decimals) <= 22
