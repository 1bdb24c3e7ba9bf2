"""The fast lane's readers of plain motion lines (compiled, and in Python for a run's
first lines), against a third reading written here with regular expressions and
Python's float."""

from __future__ import annotations

import math
import re

from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.gcode import lexer_compiled
from postproc.gcode.lexer import SPECIAL, WORDS, lex_python
from postproc.gcode.reader import MAX_LINE

_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+))"
_LINE = re.compile(r"(?:N\d+(?:\.\d+)?)?(?:G0*([0-3])(?![0-9.]))?((?:[XYZABCIJF][-+]?[0-9.]*)*)")
_WORD = re.compile(r"([XYZABCIJF])" + _NUM)
_ALLOWED = re.compile(r"[^0-9A-Za-z.+\- \t\r\n]")


def _code(text: str) -> str | None:
    """The line without its comments, as the module docstring defines them (None: a
    comment that does something, or one nested, unclosed or closed with no opening)."""
    out, i = [], 0
    while i < len(text):
        ch = text[i]
        if ch == "(":
            close = text.find(")", i + 1)
            if close < 0 or "(" in text[i + 1 : close]:
                return None
            if text[i + 1 : close].lstrip(" \t").upper().startswith(SPECIAL):
                return None
            i = close + 1
            continue
        if ch == ";":
            break
        if ch == ")":
            return None
        out.append(ch)
        i += 1
    return "".join(out)


def reference(text: str) -> tuple[int, int, list[float]]:
    """(plain, G digit, values) as the module docstring defines them."""
    nothing = (0, -1, [math.nan] * len(WORDS))
    if len(text.encode()) > MAX_LINE or not text.isascii():
        return nothing
    code = _code(text)
    if code is None or _ALLOWED.search(code):
        return nothing
    code = code.upper().replace(" ", "").replace("\t", "").rstrip("\r\n")
    m = _LINE.fullmatch(code)
    if m is None or not code:
        return nothing
    g, rest = m.groups()
    if g is None and not rest:  # nothing after the line number
        return nothing
    words = list(_WORD.finditer(rest))
    if "".join(w[0] for w in words) != rest:  # a letter without a number
        return nothing
    letters = [w[1] for w in words]
    if len(set(letters)) < len(letters):
        return nothing
    values = [math.nan] * len(WORDS)
    for w in words:
        letter, v = w[1], w[2]
        digits = v.lstrip("+-")
        decimals = len(digits.partition(".")[2])
        bad = digits.count(".") > 1 or not digits.replace(".", "")
        if bad or int(digits.replace(".", "")) >= 2**53 or decimals > 22:
            return nothing
        if letter == "F" and v[0] == "-":
            return nothing
        values[WORDS.index(letter)] = float(v)
    return 1, -1 if g is None else int(g), values


def same(a: list[float], b: list[float]) -> bool:
    """Equal as doubles, sign of zero included, NaN equal to NaN."""
    return all(
        (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y))
        for x, y in zip(a, b, strict=True)
    )


def check(lines: list[str]) -> None:
    raw = [t.encode("utf-8") for t in lines]
    for lex in (lexer_compiled.lex, lex_python):
        plain, g, vals = lex(raw)
        for k, text in enumerate(lines):
            want = reference(text)
            assert (plain[k], g[k] if plain[k] else -1) == want[:2], (lex, text)
            if plain[k]:
                assert same(vals[k], want[2]), (lex, text, vals[k], want[2])


def test_hand_picked_lines():
    """The forms a CAM program uses, and each way a line stops being plain."""
    lines = [
        "G1 X12.3456 Y-3.21 Z.5 F1200\n",
        "g01x1y2\r\n",
        "G0\tX-0 Y+7.\n",
        "G03 X1 Y2 I-0.5 J0.25\n",
        "X5\n",
        "F300\n",
        "G000002 X1\n",
        "A1 B2 C3\n",
        "G4 P1\n",  # G4 is not motion
        "G10 L2 P1\n",
        "G1.0 X1\n",
        "Y1 X2\n",  # any order
        "X1 X2\n",  # repeated
        "N10\n",  # a line number alone
        "N10.5 G1 X1\n",
        "N10. G1 X1\n",
        "N G1 X1\n",
        "N10 N20 G1 X1\n",
        "G1 N10 X1\n",
        "G1 X1 (comment) Y2\n",
        "(comment) G1 X1\n",
        "G1 X1 (  msg, hello)\n",
        "G1 X1 (Print,x)\n",
        "G1 X1 (logopen,f)\n",
        "G1 X1 (PROBEclose)\n",
        "G1 X1 (abort,no)\n",
        "G1 X1 (messages are fine)\n",
        "G1 X1 (a (nested) one)\n",
        "G1 X1 (unclosed\n",
        "G1 X1 ) Y2\n",
        "G1 X1 (a;b) Y2\n",
        "G1 X1 ; (msg, no comment here)\n",
        "(only a comment)\n",
        "N20 G01 X1. Y2. F1200. (finish pass)\r\n",
        "G1 X1 (caf\u00e9)\n",
        "G1 X1 ; caf\u00e9\n",
        "G1 X1.2.3\n",
        "G1 X.\n",
        "G1 X-\n",
        "G1 F-100\n",  # negative feed: the full way reports it
        "G1 X1 (comment)\n",
        "G1 X1 ; comment\n",
        "N10 G1 X1\n",
        "G1 X1\rY2\n",
        "G1 X1e5\n",
        "G1 X9007199254740993\n",  # 2^53 + 1: past the exact significands
        "G1 X0.0000000000000000000001\n",  # 22 decimals: still exact
        "G1 X0.00000000000000000000001\n",  # 23
        "G1 X1 Y2 \u00e9\n",
        "G1 X1 Y2 \u20ac\n",
        "",
        "\n",
        "   \t\r\n",
        "%\n",
        "G1 X" + "1" * 300 + "\n",
    ]
    check(lines)
    for lex in (lexer_compiled.lex, lex_python):
        plain, g, vals = lex([lines[0].encode("utf-8")])
        assert plain == [1] and g == [1] and vals[0][:3] == [12.3456, -3.21, 0.5]


_TOKENS = st.sampled_from(
    ["G", "G0", "G1", "G01", "G2", "G3", "G4", "g1", "X", "Y", "Z", "A", "B", "C", "I", "J", "F",
     "x", "f", "K", "N", "N10", "M2", "-", "+", ".", "0", "7", "12", "3.5", " ", "\t", "(",
     ")", "(c)", "(msg,", "(Log", ";", "\r", "e"]
)  # fmt: skip


@settings(max_examples=400, deadline=None)
@given(st.lists(st.lists(_TOKENS, max_size=12).map("".join), min_size=1, max_size=30))
def test_random_lines_match_the_reference(lines):
    check([line + "\n" for line in lines])


@settings(max_examples=400, deadline=None)
@given(
    st.lists(
        st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6),
        min_size=9,
        max_size=9,
    ),
    st.sampled_from(["{:.4f}", "{:.17g}", "{!r}", "{:.22f}", "{:.10f}"]),
)
def test_numbers_are_read_to_the_same_double_as_float(values, fmt):
    """Whatever the spelling, a number the lexer reads is float()'s double, bit for bit."""
    words = [fmt.format(abs(v) if w == "F" else v) for w, v in zip(WORDS, values, strict=True)]
    words = [w for w in words if "e" not in w and "inf" not in w]
    line = "G1 " + " ".join(f"{w}{v}" for w, v in zip(WORDS, words, strict=False)) + "\n"
    check([line])
