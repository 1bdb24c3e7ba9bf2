"""Expressions: LinuxCNC's ``real_value`` grammar read into closures, evaluated on demand.

A real value is a number, a parameter (``#1``, ``##2``, ``#[1+2]``, ``#<name>``), a
bracketed expression or a unary function, optionally signed. Inside ``[ ]`` binary
operations are evaluated left to right within six levels of precedence, highest first:

====  ==========================================
 6    ``**``
 5    ``*`` ``/`` ``MOD``
 4    ``+`` ``-``
 3    ``EQ`` ``NE`` ``GT`` ``GE`` ``LT`` ``LE``
 2    ``AND`` ``OR`` ``XOR``
====  ==========================================

Unary functions take a bracketed argument (``SIN[30]``); ``ATAN[y]/[x]`` takes two;
``EXISTS[#<name>]`` tests a named parameter. Angles are in degrees, as in LinuxCNC.
``EQ``/``NE`` compare within 0.0001; the logical operators give 1.0 or 0.0; ``MOD``
is never negative; ``ROUND`` rounds half away from zero.

The text is the line as the reader normalised it (lower case, no blanks, no comments).
Parsing builds a :class:`Node` per value, folding constants; evaluating a node reads
parameters from an environment with ``numbered(index, col)``, ``named(name, col)`` and
``exists(name)``.
Every mistake, in the text or in the arithmetic, is an :class:`ExprError` naming where
it is and LinuxCNC's words.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache
from typing import Any

DIGITS = frozenset("0123456789")
"""The digits a number is made of (ASCII only: not every character ``isdigit`` takes)."""
TOLERANCE_EQUAL = 0.0001
"""LinuxCNC's tolerance for EQ and NE (and for a value to count as an integer)."""

Evaluate = Callable[[Any], float]


class ExprError(Exception):
    """A mistake in an expression: the message and where in the normalised line it is
    (``pos``, an index; the reader turns it into the source column)."""

    def __init__(self, message: str, pos: int | None) -> None:
        super().__init__(message)
        self.message = message
        self.pos = pos


class Node:
    """A value to compute: ``fn(env)``; ``const`` holds it when no parameter is read."""

    __slots__ = ("const", "fn")

    def __init__(self, fn: Evaluate, const: float | None = None) -> None:
        self.fn = fn
        self.const = const

    @staticmethod
    def of(value: float) -> Node:
        """A constant."""
        return Node(lambda env: value, value)


def _fold(compute: Callable[[], float]) -> Node:
    """A constant computed now; one that fails fails where it is evaluated, not where it
    is read (a line that is skipped never evaluates it, as in LinuxCNC)."""
    try:
        return Node.of(compute())
    except ValueError:  # math's own NaN: the sine of infinity and such
        return Node.of(math.nan)
    except OverflowError:  # and its infinity: FIX of infinity
        return Node.of(math.inf)
    except ExprError as exc:
        error = exc

        def fail(env: Any) -> float:
            raise error

        return Node(fail)


def not_finite(v: float, col: int | None) -> ExprError:
    """LinuxCNC's refusal of a real value that is NaN or infinite."""
    kind = "not a number" if v != v else "infinity"
    return ExprError(f"Calculation resulted in '{kind}'", col)


def _finite(v: float, col: int | None) -> float:
    if v - v:  # NaN or infinite
        raise not_finite(v, col)
    return v


def _checked(node: Node, col: int | None) -> Node:
    """``node``, refused where it is evaluated if it is not a finite number: LinuxCNC's
    check at the end of every real value, so not on an O-word's own condition,
    arguments or return value (those it reads as bare expressions), whose NaN or
    infinity is refused only where a parameter holding it is read."""
    if node.const is not None:
        return _fold(lambda: _finite(node.const, col))
    fn = node.fn

    def checked(env: Any) -> float:
        try:
            v = fn(env)
        except ValueError:  # math's own NaN: the sine of infinity and such
            v = math.nan
        except OverflowError:  # and its infinity: FIX of infinity
            v = math.inf
        if v - v:  # NaN or infinite
            raise not_finite(v, col)
        return v

    return Node(checked)


# -- binary operations -------------------------------------------------------------

_PRECEDENCE = {
    "**": 6,
    "*": 5,
    "/": 5,
    "mod": 5,
    "+": 4,
    "-": 4,
    "eq": 3,
    "ne": 3,
    "gt": 3,
    "ge": 3,
    "lt": 3,
    "le": 3,
    "and": 2,
    "or": 2,
    "xor": 2,
}


def _binary(op: str, a: float, b: float, col: int | None) -> float:
    """``a op b`` as LinuxCNC's execute_binary computes it."""
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        if b == 0.0:
            raise ExprError("Attempt to divide by zero", col)
        return a / b
    if op == "mod":  # C's fmod: NaN for a zero divisor or an infinite dividend
        r = math.fmod(a, b) if b != 0.0 and a - a == 0.0 else math.nan
        return r + abs(b) if r < 0.0 else r
    if op == "**":
        if a < 0.0 and (b != b or (b - b == 0.0 and math.floor(b) != b)):
            raise ExprError("Attempt to raise negative to non integer power", col)
        try:
            return math.pow(a, b)
        except (OverflowError, ValueError):  # C's pow: ±infinity (0 to a negative power)
            odd = b - b == 0.0 and math.fmod(b, 2.0) in (1.0, -1.0)
            return -math.inf if odd and math.copysign(1.0, a) < 0.0 else math.inf
    if op == "eq":
        return 1.0 if abs(a - b) < TOLERANCE_EQUAL else 0.0
    if op == "ne":
        return 1.0 if abs(a - b) >= TOLERANCE_EQUAL else 0.0
    if op == "gt":
        return 1.0 if a > b else 0.0
    if op == "ge":
        return 1.0 if a >= b else 0.0
    if op == "lt":
        return 1.0 if a < b else 0.0
    if op == "le":
        return 1.0 if a <= b else 0.0
    if op == "and":
        return 0.0 if a == 0.0 or b == 0.0 else 1.0
    if op == "or":
        return 1.0 if a != 0.0 or b != 0.0 else 0.0
    return 1.0 if (a == 0.0) != (b == 0.0) else 0.0  # xor


def _combine(op: str, left: Node, right: Node, col: int | None) -> Node:
    """The node of ``left op right``, folded when both sides are constant."""
    if left.const is not None and right.const is not None:
        return _fold(lambda: _binary(op, left.const, right.const, col))
    lf, rf = left.fn, right.fn
    if op == "+":
        return Node(lambda env: lf(env) + rf(env))
    if op == "-":
        return Node(lambda env: lf(env) - rf(env))
    if op == "*":
        return Node(lambda env: lf(env) * rf(env))
    return Node(lambda env: _binary(op, lf(env), rf(env), col))


# -- unary functions -----------------------------------------------------------------

_DEG = math.pi / 180.0


@cache
def _long_double() -> Any:
    """numpy, and LinuxCNC's ``M_PIl`` (pi in C's long double): loaded at the first
    SIN, COS or TAN, so that reading a program without them never imports numpy."""
    import numpy as np

    return np, np.longdouble("3.14159265358979323846264338327950288")


def _trig(v: float, fast: Callable[[float], float], wide: str) -> float:
    """numpy's ``wide`` (its long double) of ``v`` degrees, as LinuxCNC's C++ takes it:
    ``cos((v * M_PIl) / 180.0)`` is long double all the way through (``cosl``). In
    double the result is as close in absolute terms below 10^4 degrees, but not near
    the zeros of SIN and COS and the poles of TAN, where it is all there is: TAN[90]
    is 1.6e16 in double and -3.99e19 in long double, as rs274 has it, and 1/COS[90]
    likewise. (About 1.1 µs a call, against 0.1 µs in double.) An infinity stays
    with math (``fast``), whose NaN is an error where the value is read."""
    if not math.isfinite(v):
        return fast(v * _DEG)
    np, pi_l = _long_double()
    return float(getattr(np, wide)((np.longdouble(v) * pi_l) / 180))


def _unary(name: str, v: float, col: int | None) -> float:
    """``name[v]`` as LinuxCNC's execute_unary computes it (degrees in and out)."""
    if name == "abs":
        return abs(v)
    if name == "acos":
        if v < -1.0 or v > 1.0:
            raise ExprError("Argument to acos out of range", col)
        return math.acos(v) / _DEG
    if name == "asin":
        if v < -1.0 or v > 1.0:
            raise ExprError("Argument to asin out of range", col)
        return math.asin(v) / _DEG
    if name == "cos":
        return _trig(v, math.cos, "cos")
    if name == "sin":
        return _trig(v, math.sin, "sin")
    if name == "tan":
        return _trig(v, math.tan, "tan")
    if name == "exp":
        try:
            return math.exp(v)
        except OverflowError:
            return math.inf
    if name == "fix":
        return float(math.floor(v))
    if name == "fup":
        return float(math.ceil(v))
    if name == "ln":
        if v <= 0.0:
            raise ExprError("Zero or negative argument to ln", col)
        return math.log(v)
    if name == "round":  # C's (int) of v ± 0.5: past an int (or NaN), INT_MIN on x86-64
        r = v - 0.5 if v < 0.0 else v + 0.5
        return float(int(r)) if -2147483649.0 < r < 2147483648.0 else -2147483648.0
    # sqrt
    if v < 0.0:
        raise ExprError("Negative argument to sqrt", col)
    return math.sqrt(v)


_UNARY = ("abs", "acos", "asin", "atan", "cos", "exists", "exp", "fix", "fup", "ln")
_UNARY += ("round", "sin", "sqrt", "tan")


INT_RANGE = (-(2**31), 2**31 - 1)
"""What LinuxCNC's integer words (a C ``int``) can hold; rs274 refuses values past it."""


def integer(v: float, col: int | None) -> int:
    """LinuxCNC's read_integer_value: ``v`` within 0.0001 of an integer, else an error;
    past a C ``int`` an error too (rs274 refuses it as the overflow it is)."""
    if not INT_RANGE[0] <= v <= INT_RANGE[1]:  # (NaN fails it too)
        raise ExprError(
            f"Integer value out of range: {v:g} is past a C int "
            f"({INT_RANGE[0]:,} to {INT_RANGE[1]:,})",
            col,
        )
    n = math.floor(v)
    if v - n > 1.0 - TOLERANCE_EQUAL:
        return math.ceil(v)
    if v - n > TOLERANCE_EQUAL:
        raise ExprError("Non integer value for integer", col)
    return int(n)


# -- the reader --------------------------------------------------------------------


class Text:
    """A normalised line (lower case, no blanks, no comments), read left to right."""

    __slots__ = ("s",)

    def __init__(self, s: str) -> None:
        self.s = s

    def col(self, i: int) -> int:
        """Where character ``i`` is: the index itself (its source column is the reader's)."""
        return i

    def at(self, i: int) -> str:
        return self.s[i] if i < len(self.s) else ""

    def error(self, message: str, i: int) -> ExprError:
        return ExprError(message, i)


def real_value(t: Text, i: int) -> tuple[Node, int]:
    """A real value at ``i``: (its node, the index after it)."""
    c = t.at(i)
    if c == "":
        raise t.error("No characters found in reading real value", i)
    c1 = t.at(i + 1)
    if c == "[":
        node, j = expression(t, i)
        return _checked(node, t.col(i)), j
    if c == "#":
        return parameter(t, i)
    if c in "+-" and c1 != "" and c1 not in DIGITS and c1 != ".":
        node, j = real_value(t, i + 1)
        if c == "+":
            return node, j
        if node.const is not None:
            return Node.of(-node.const), j
        fn = node.fn
        return Node(lambda env: -fn(env)), j
    if "a" <= c <= "z":
        node, j = unary(t, i)
        return _checked(node, t.col(i)), j
    node, j = number(t, i)
    return _checked(node, t.col(i)), j


def number(t: Text, i: int) -> tuple[Node, int]:
    """A literal: signs, then digits and dots, converted as C++ streams convert them."""
    s = t.s
    j = i
    while j < len(s) and s[j] in "+-":
        j += 1
    k = j
    while k < len(s) and (s[k] in DIGITS or s[k] == "."):
        k += 1
    text = s[i:k]
    head = text.lstrip("+-")
    if len(text) - len(head) > 1 or not any(ch in DIGITS for ch in head):
        raise t.error(f"bad number format (conversion failed) parsing '{text}'", i)
    dot = head.find(".")
    if dot >= 0 and head.find(".", dot + 1) >= 0:
        raise t.error(f"bad number format (trailing characters) parsing '{text}'", i)
    value = float(head) if head != "." else 0.0
    return Node.of(-value if text[0] == "-" else value), k


def expression(t: Text, i: int) -> tuple[Node, int]:
    """``[ ... ]`` at ``i``: binary operations by precedence, left to right within one."""
    values: list[Node] = []
    ops: list[tuple[str, int | None]] = []
    node, i = real_value(t, i + 1)
    values.append(node)
    while True:
        op, j = _operation(t, i)
        if op == "]":
            i = j
            break
        col = t.col(i)
        while ops and _PRECEDENCE[ops[-1][0]] >= _PRECEDENCE[op]:
            top, top_col = ops.pop()
            right = values.pop()
            values.append(_combine(top, values.pop(), right, top_col))
        ops.append((op, col))
        node, i = real_value(t, j)
        values.append(node)
    while ops:
        top, top_col = ops.pop()
        right = values.pop()
        values.append(_combine(top, values.pop(), right, top_col))
    return values[0], i


def _operation(t: Text, i: int) -> tuple[str, int]:
    """The binary operation (or ``]``) at ``i`` and the index after it."""
    s = t.s
    c = t.at(i)
    if c == "":
        raise t.error("Unclosed expression", i)
    if c == "*":
        return ("**", i + 2) if t.at(i + 1) == "*" else ("*", i + 1)
    if c in "+-/]":
        return c, i + 1
    for name in ("and", "mod", "or", "xor", "eq", "ne", "gt", "ge", "lt", "le"):
        if s.startswith(name, i):
            return name, i + len(name)
    if c in "amoxengl":
        raise t.error(f"Unknown operation name starting with {c}", i)
    raise t.error("Unknown operation", i)


def unary(t: Text, i: int) -> tuple[Node, int]:
    """A unary function at ``i`` (``sin[...]``, ``atan[...]/[...]``, ``exists[#<n>]``)."""
    s = t.s
    name = next((u for u in _UNARY if s.startswith(u, i)), None)
    if name is None:
        c = s[i]
        if c in "aceflrst":
            raise t.error(f"Unknown word starting with {c}", i)
        raise t.error("Unknown word where unary operation could be", i)
    col = t.col(i)
    j = i + len(name)
    if t.at(j) != "[":
        raise t.error("Left bracket missing after unary operation name", j)
    if name == "exists":
        return _exists(t, j)
    arg, j = expression(t, j)
    if name == "atan":
        if t.at(j) != "/":
            raise t.error("Slash missing after first atan argument", j)
        if t.at(j + 1) != "[":
            raise t.error("Left bracket missing after slash with atan", j + 1)
        x, j = expression(t, j + 1)
        if arg.const is not None and x.const is not None:
            return Node.of(math.atan2(arg.const, x.const) / _DEG), j
        yf, xf = arg.fn, x.fn
        return Node(lambda env: math.atan2(yf(env), xf(env)) / _DEG), j
    if arg.const is not None:
        return _fold(lambda: _unary(name, arg.const, col)), j
    af = arg.fn
    if name == "sin":
        return Node(lambda env: math.sin(af(env) * _DEG)), j
    if name == "cos":
        return Node(lambda env: math.cos(af(env) * _DEG)), j
    return Node(lambda env: _unary(name, af(env), col)), j


def _exists(t: Text, i: int) -> tuple[Node, int]:
    """``[#<name>]`` (or ``[#n]``) after EXISTS: 1 where the parameter is defined."""
    if t.at(i + 1) != "#":
        raise t.error("Expected # reading parameter", i + 1)
    if t.at(i + 2) == "<":
        name, j = read_name(t, i + 2)
        if t.at(j) != "]":
            raise t.error("Expected ] reading bracketed parameter", j)
        return Node(lambda env: 1.0 if env.exists(name) else 0.0), j + 1
    index, j = real_value(t, i + 2)
    if t.at(j) != "]":
        raise t.error("Expected ] reading bracketed parameter", j)
    fn = index.fn
    return Node(lambda env: 1.0 if 1 <= fn(env) < env.size else 0.0), j + 1


def read_name(t: Text, i: int) -> tuple[str, int]:
    """``<name>`` at ``i``: the name and the index after ``>``."""
    end = t.s.find(">", i + 1)
    if end < 0:
        raise t.error("Named parameter not terminated", i)
    return t.s[i + 1 : end], end + 1


def parameter(t: Text, i: int) -> tuple[Node, int]:
    """``#...`` at ``i``: a named parameter or the value of a numbered one."""
    col = t.col(i)
    if t.at(i + 1) == "<":
        name, j = read_name(t, i + 1)
        return Node(lambda env: env.named(name, col)), j
    index, j = real_value(t, i + 1)
    if index.const is not None:
        n = _index(index.const, t.col(i + 1))
        return Node(lambda env: env.numbered(n, col)), j
    fn = index.fn
    icol = t.col(i + 1)
    return Node(lambda env: env.numbered(_index(fn(env), icol), col)), j


def _index(v: float, col: int | None) -> int:
    return integer(v, col)
