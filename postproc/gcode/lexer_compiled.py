"""The fast lane's reader compiled: the rule of :mod:`.lexer`, a chunk of lines in one
compiled pass (in Python, the test and the conversions were 4 us a line, half of the
interpreter's time; here a fraction of that)."""

from __future__ import annotations

import numpy as np

from ..runtime.compiled import compiled
from .codes import FAST_COMMENTS as SPECIAL
from .codes import FAST_WORDS as WORDS
from .reader import MAX_LINE

_WORD_SLOT = np.full(128, -1, np.int64)
for _k, _w in enumerate(WORDS):
    _WORD_SLOT[ord(_w)] = _k
_POW10 = np.array([10.0**k for k in range(23)])
"""10^0..10^22: each exactly a double."""
_EXACT = 1 << 53


_SPECIAL = np.zeros((len(SPECIAL), 8), np.uint8)
for _k, _w in enumerate(SPECIAL):
    _SPECIAL[_k, : len(_w)] = np.frombuffer(_w.encode(), np.uint8)


@compiled(inline="always")
def _special(buf, p, end, special):  # pragma: no cover - compiled
    """Whether the comment opening at buf[p] ('(') starts, past blanks, with a word that
    does something (upper or lower case)."""
    q = p + 1
    while q < end and (buf[q] == 32 or buf[q] == 9):
        q += 1
    for w in range(special.shape[0]):
        hit = True
        for i in range(special.shape[1]):
            want = special[w, i]
            if want == 0:
                break
            ch = buf[q + i] if q + i < end else 0
            if 97 <= ch <= 122:
                ch -= 32
            if ch != want:
                hit = False
                break
        if hit:
            return True
    return False


@compiled(inline="always")
def _plain(code, m, slot_of, pow10, g_out, vals, k):  # pragma: no cover - compiled
    """Line code[:m] (upper case, no blanks): 1 with its G word and values, else 0."""
    pos = 0
    if code[0] == 78:  # N: digits, and a dot and digits (the full way reads the rest)
        q = 1
        while q < m and 48 <= code[q] <= 57:
            q += 1
        if q == 1:
            return 0
        if q < m and code[q] == 46:
            r = q + 1
            while r < m and 48 <= code[r] <= 57:
                r += 1
            if r == q + 1:
                return 0
            q = r
        if q == m:  # a line number alone: the full way
            return 0
        pos = q
    if code[pos] == 71:  # G: zeros, then the motion digit, then no more digits or dots
        q = pos + 1
        while q < m and (48 <= code[q] <= 57 or code[q] == 46):
            q += 1
        if q == pos + 1 or code[q - 1] < 48 or code[q - 1] > 51:
            return 0
        for r in range(pos + 1, q - 1):
            if code[r] != 48:
                return 0
        g_out[k] = code[q - 1] - 48
        pos = q
    seen = 0
    while pos < m:
        ch = code[pos]
        slot = slot_of[ch] if ch < 128 else -1
        if slot < 0 or seen & (1 << slot):  # not a value word, or repeated
            return 0
        seen |= 1 << slot
        pos += 1
        neg = False
        if pos < m and (code[pos] == 45 or code[pos] == 43):
            neg = code[pos] == 45
            pos += 1
        mant = 0
        decimals = 0
        digits = 0
        dots = 0
        while pos < m and (48 <= code[pos] <= 57 or code[pos] == 46):
            if code[pos] == 46:
                dots += 1
            else:
                digits += 1
                if mant < _EXACT:
                    mant = mant * 10 + (code[pos] - 48)
                if dots:
                    decimals += 1
            pos += 1
        if digits == 0 or dots > 1 or mant >= _EXACT or decimals > 22:
            return 0
        if neg and slot == 8:  # a negative feed: the full way reports it
            return 0
        v = mant / pow10[decimals]
        vals[k, slot] = -v if neg else v
    return 1


@compiled()
def _lex(buf, ends, max_line, slot_of, pow10, special, plain, g_out, vals):  # pragma: no cover
    """Lines buf[ends[k-1]:ends[k]]: plain[k], and for plain lines g_out[k] (−1: no G
    word) and vals[k] (X Y Z A B C I J F, NaN where absent)."""
    code = np.empty(max_line, np.uint8)
    start = 0
    for k in range(len(ends)):
        end = ends[k]
        plain[k] = 0
        g_out[k] = -1
        vals[k, :] = np.nan
        if end - start <= max_line:
            m = 0
            ok = True
            inside = False  # in a ( ) comment
            after = False  # past a ';': a comment to the end (its bytes must be ASCII too)
            for p in range(start, end):
                ch = buf[p]
                if ch >= 128:
                    ok = False
                    break
                if after:
                    continue
                if inside:
                    if ch == 41:
                        inside = False
                    elif ch == 40:  # nested: the full way says so
                        ok = False
                        break
                    continue
                if ch == 40:
                    if _special(buf, p, end, special):
                        ok = False
                        break
                    inside = True
                    continue
                if ch == 59:  # ';': the rest of the line is a comment
                    after = True
                    continue
                if ch == 32 or ch == 9:
                    continue
                if 97 <= ch <= 122:
                    ch -= 32
                elif not (
                    48 <= ch <= 57
                    or 65 <= ch <= 90
                    or ch == 46
                    or ch == 43
                    or ch == 45
                    or ch == 13
                    or ch == 10
                ):
                    ok = False
                    break
                code[m] = ch
                m += 1
            while m > 0 and (code[m - 1] == 13 or code[m - 1] == 10):
                m -= 1
            if ok and m > 0 and not inside:
                plain[k] = _plain(code, m, slot_of, pow10, g_out, vals, k)
        start = end


def lex(lines: list[bytes]) -> tuple[list[int], list[int], list[list[float]]]:
    """:func:`postproc.gcode.lexer.lex`, compiled."""
    n = len(lines)
    ends = np.cumsum(np.fromiter(map(len, lines), np.int64, n))
    buf = np.frombuffer(b"".join(lines), np.uint8)
    plain = np.empty(n, np.int8)
    g = np.empty(n, np.int8)
    vals = np.empty((n, len(WORDS)))
    _lex(buf, ends, MAX_LINE, _WORD_SLOT, _POW10, _SPECIAL, plain, g, vals)
    return plain.tolist(), g.tolist(), vals.tolist()
