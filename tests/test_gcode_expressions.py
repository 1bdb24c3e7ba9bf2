"""Expressions and control flow, generated at random: against Python's own arithmetic
evaluated on the expression tree (with LinuxCNC's precedence deciding only where the
brackets go in the text), and whole programs of parameters and loops against rs274."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from postproc.canon import Feed, Rapid
from postproc.gcode import GCodeError, parse_text
from postproc.gcode.moves import MAX_POSITION

from . import gcode_compare as compare
from . import rs274_oracle as oracle

LEVEL = {"**": 6, "*": 5, "/": 5, "MOD": 5, "+": 4, "-": 4}
LEVEL |= dict.fromkeys(("EQ", "NE", "GT", "GE", "LT", "LE"), 3)
LEVEL |= dict.fromkeys(("AND", "OR", "XOR"), 2)
"""LinuxCNC's binary operators and their precedence (higher binds tighter); every level
associates to the left."""
UNARY = ("ABS", "COS", "SIN", "TAN", "FIX", "FUP", "ROUND", "SQRT", "EXP", "LN", "ACOS", "ASIN")


class Undefined(Exception):
    """Where LinuxCNC reports an error (division by zero, a root of a negative ...)."""


def binary(op: str, a: float, b: float) -> float:
    """LinuxCNC's execute_binary, in Python: C's NaN and infinities pass through it."""
    if op == "**":
        if a < 0 and b != int(b):
            raise Undefined
        try:
            return a**b
        except ZeroDivisionError:  # C's pow(0, negative)
            return math.inf
        except OverflowError:
            return math.inf if a > 0 or b % 2 == 0 else -math.inf
    if op == "/":
        if b == 0:
            raise Undefined
        return a / b
    if op == "MOD":
        if b == 0 or math.isinf(a) or math.isnan(a):
            return math.nan  # C's fmod
        r = math.fmod(a, b)
        return r + abs(b) if r < 0 else r
    return {
        "*": lambda: a * b,
        "+": lambda: a + b,
        "-": lambda: a - b,
        "EQ": lambda: float(abs(a - b) < 1e-4),
        "NE": lambda: float(abs(a - b) >= 1e-4),
        "GT": lambda: float(a > b),
        "GE": lambda: float(a >= b),
        "LT": lambda: float(a < b),
        "LE": lambda: float(a <= b),
        "AND": lambda: float(a != 0 and b != 0),
        "OR": lambda: float(a != 0 or b != 0),
        "XOR": lambda: float((a != 0) != (b != 0)),
    }[op]()


PI_L = 4 * np.arctan(np.longdouble(1))
"""pi in long double, as C's M_PIl."""


def wide(fn, v: float) -> float:
    """A trigonometric function of ``v`` degrees as LinuxCNC's C++ computes it: the
    angle and the function in long double, ``cos((v * M_PIl) / 180.0)``."""
    if not math.isfinite(v):
        raise Undefined
    return float(fn((np.longdouble(v) * PI_L) / 180))


def c_int(x: float) -> float:
    """C's ``(int)`` of a double on x86-64 (cvttsd2si): toward zero, and INT_MIN for a
    NaN, an infinity or a value whose integer part an int cannot hold."""
    if not math.isfinite(x):
        return -(2.0**31)
    t = math.trunc(x)
    return float(t) if -(2**31) <= t < 2**31 else -(2.0**31)


def unary(name: str, v: float) -> float:
    """LinuxCNC's execute_unary, in Python (degrees in and out); its result is checked
    as a real value, so a NaN or an infinity out of it is an error."""
    d = math.pi / 180
    if name in ("ACOS", "ASIN") and not -1 <= v <= 1:
        raise Undefined
    if (name == "SQRT" and v < 0) or (name == "LN" and v <= 0):
        raise Undefined
    try:
        return {
            "ABS": lambda: abs(v),
            "COS": lambda: wide(np.cos, v),
            "SIN": lambda: wide(np.sin, v),
            "TAN": lambda: wide(np.tan, v),
            "FIX": lambda: float(math.floor(v)),
            "FUP": lambda: float(math.ceil(v)),
            "ROUND": lambda: c_int(v + (-0.5 if v < 0 else 0.5)),
            "SQRT": lambda: math.sqrt(v),
            "EXP": lambda: math.exp(v),
            "LN": lambda: math.log(v),
            "ACOS": lambda: math.acos(v) / d,
            "ASIN": lambda: math.asin(v) / d,
        }[name]()
    except (ValueError, OverflowError):
        raise Undefined from None


def numbers():
    return st.one_of(
        st.integers(-9, 9).map(float),
        st.sampled_from([0.5, -0.25, 1.5, 2.75, -3.125, 0.1, 12.0]),
    )


def trees(leaves=None):
    """Expression trees: a number (or leaf), (unary, tree) or (op, left, right)."""
    base = numbers() if leaves is None else st.one_of(numbers(), leaves)
    return st.recursive(
        base,
        lambda sub: st.one_of(
            st.tuples(st.sampled_from(sorted(LEVEL)), sub, sub),
            st.tuples(st.sampled_from(UNARY), sub),
        ),
        max_leaves=7,
    )


def text(tree) -> str:
    """The tree as LinuxCNC expression text, with brackets only where precedence needs
    them (the left operand if it binds looser, the right one also if as loose)."""
    if isinstance(tree, float):
        return f"{tree:g}"
    if isinstance(tree, str):
        return tree
    if len(tree) == 2:
        return f"{tree[0]}[{text(tree[1])}]"
    op, a, b = tree
    left, right = text(a), text(b)
    if isinstance(a, tuple) and len(a) == 3 and LEVEL[a[0]] < LEVEL[op]:
        left = f"[{left}]"
    if isinstance(b, tuple) and len(b) == 3 and LEVEL[b[0]] <= LEVEL[op]:
        right = f"[{right}]"
    return f"{left} {op} {right}"


def checked(v: float) -> float:
    """LinuxCNC's check at the end of a real value: a NaN or an infinity is an error."""
    if not math.isfinite(v):
        raise Undefined
    return v


def value(tree, env=None) -> float:
    """The tree's value as LinuxCNC computes it: NaN and infinities pass through the
    operations and are errors only where a real value ends (a bracket that ``text``
    writes, a unary function's result, the whole expression)."""
    return checked(raw(tree, env))


def raw(tree, env) -> float:
    if isinstance(tree, float):
        return tree
    if isinstance(tree, str):
        return env[tree]
    if len(tree) == 2:
        return checked(unary(tree[0], raw(tree[1], env)))
    op, a, b = tree
    left, right = raw(a, env), raw(b, env)
    if isinstance(a, tuple) and len(a) == 3 and LEVEL[a[0]] < LEVEL[op]:
        left = checked(left)  # written in brackets: a real value of its own
    if isinstance(b, tuple) and len(b) == 3 and LEVEL[b[0]] <= LEVEL[op]:
        right = checked(right)
    return binary(op, left, right)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees())
def test_expressions_follow_python_arithmetic_with_linuxcncs_precedence(tree):
    expr = f"[{text(tree)}]"
    try:
        expected = value(tree)
        ok = True
    except Undefined:
        ok = False
    program = f"G21\n#1 = {expr}\nG0 X#1\nM2\n"
    if not ok:
        with pytest.raises(GCodeError) as err:
            list(parse_text(program))
        assert err.value.line == 2 and err.value.column is not None
        return
    if not abs(expected) <= MAX_POSITION:  # (NaN too) refused where it becomes a position
        with pytest.raises(GCodeError) as err:
            list(parse_text(program))
        assert err.value.line == 3 and "past 1e+100 mm" in err.value.message
        return
    (move,) = [m for m in parse_text(program) if isinstance(m, Rapid)]
    assert math.isclose(move.end[0], expected, rel_tol=1e-12, abs_tol=1e-12), expr


def test_precedence_examples_by_hand():
    cases = {
        "[2 ** 3 ** 2]": 64.0,  # left to right, as LinuxCNC
        "[1 + 2 * 3 ** 2]": 19.0,
        "[7 - 3 - 2]": 2.0,
        "[8 / 4 / 2]": 1.0,
        "[1 + 1 EQ 2 AND 3 GT 2]": 1.0,
        "[-7 MOD 3]": 2.0,
        "[1 OR 0 AND 0]": 0.0,  # one level, left to right: [1 OR 0] AND 0
        "[ATAN[1]/[1] + ACOS[0]]": 135.0,
        "[ROUND[-2.5] + FIX[-2.5] + FUP[-2.5]]": -3.0 - 3.0 - 2.0,
    }
    for expr, want in cases.items():
        (move,) = [m for m in parse_text(f"G21\nG0 X{expr}\nM2\n") if isinstance(m, Rapid)]
        assert math.isclose(move.end[0], want, abs_tol=1e-12), expr


def test_round_past_an_int_or_of_nan_is_int_min_as_rs274_computes_it():
    """LinuxCNC's ROUND is C's ``(int)(v ± 0.5)``: a value past an int, or NaN (0 MOD 0
    inside an expression), converts to INT_MIN on x86-64 (rs274 prints -2147483648 for
    each of these); FIX and FUP are floor and ceil, with no such limit."""
    cases = {
        "ROUND[3000000000]": -2147483648.0,
        "ROUND[-3000000000.5]": -2147483648.0,
        "ROUND[0 MOD 0]": -2147483648.0,
        "ROUND[2147483647.4]": 2147483647.0,
        "ROUND[-2147483648.4]": -2147483648.0,
        "ROUND[-2.5]": -3.0,
        "FIX[3000000000.5]": 3000000000.0,
    }
    for expr, want in cases.items():
        (move,) = [m for m in parse_text(f"G21\nG0 X[{expr}]\nM2\n") if isinstance(m, Rapid)]
        assert move.end[0] == want, expr


@pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON)
def test_round_matches_rs274_past_an_int():
    program = "G21\n#1 = ROUND[0 MOD 0]\n#2 = ROUND[3000000000]\nG0 X#1 Y#2\nM2\n"
    theirs = oracle.run_program(program)
    ours = compare.ours(parse_text(program))
    assert compare.first_difference(ours, theirs.motions, 1e-4) is None


# -- whole programs against rs274 ------------------------------------------------------

LOOP_LEAVES = st.sampled_from(["#1", "#2", "#<n>"])


@st.composite
def loop_programs(draw):
    """A counted loop whose body updates parameters and moves on a branch."""
    count = draw(st.integers(1, 12))
    a, b = draw(numbers()), draw(numbers())
    update = text(draw(trees(LOOP_LEAVES)))
    cond = text(draw(trees(LOOP_LEAVES)))
    x = text(draw(trees(LOOP_LEAVES)))
    y = text(draw(trees(LOOP_LEAVES)))
    kind = draw(st.sampled_from(["while", "do", "repeat"]))
    head = {
        "while": "o100 while [#<n> LT {count}]",
        "do": "o100 do",
        "repeat": "o100 repeat [{count}]",
    }[kind].format(count=count)
    tail = {
        "while": "o100 endwhile",
        "do": "o100 while [#<n> LT {count}]",
        "repeat": "o100 endrepeat",
    }[kind].format(count=count)
    body = [
        "  #<n> = [#<n> + 1]",
        f"  #1 = [{update}]",
        f"  o101 if [{cond}]",
        f"    G1 X[{x}] Y[#<n>]",
        "  o101 elseif [#<n> EQ 2]",
        "    o100 continue",
        "  o101 else",
        f"    G0 X[#2] Y[{y}]",
        "  o101 endif",
        "  #2 = [#2 + #1 * 0.5]",
    ]
    return "\n".join(
        ["G21 G90 G17 F500", f"#1 = {a:g}", f"#2 = {b:g}", "#<n> = 0", head, *body, tail, "M2", ""]
    )


@pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(loop_programs())
def test_random_programs_of_parameters_and_loops_match_rs274(program):
    theirs = oracle.run_program(program)
    try:
        ours = compare.ours(parse_text(program, tools=oracle.sample_tool_table()))
        error = None
    except GCodeError as exc:
        ours, error = [], exc
    if theirs.error is not None:
        assert error is not None, f"rs274 refused ({theirs.error}), we read it"
        lines = program.splitlines()
        assert lines[error.line - 1].strip().lower() == (theirs.error_line or "").strip().lower()
        return
    assert error is None, f"we refused what rs274 reads: {error}"
    moves = [m for m in ours if m[0] in ("feed", "rapid")]
    assert moves == [m for m in ours if m[0] != "tool_offset"]  # nothing but motion here
    assert compare.first_difference(ours, theirs.motions, 1e-4) is None


@pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON)
def test_large_angles_are_taken_as_linuxcnc_takes_them():
    """SIN, COS and TAN of angles where a double's rounding shows: rs274 takes them in
    long double (hypothesis found COS[EXP[34.171875]] 7e-4 away when we did not, and
    TAN[ACOS[0]] at 1.6e16 against rs274's -3.99e19: at the poles and zeros the
    double result is all rounding)."""
    program = (
        "G21\n"
        "G0 X[TAN[90] / 10 ** 16] Y[1 / COS[90] / 10 ** 16] Z[TAN[ACOS[0]] / 10 ** 16]\n"
        "G0 X[TAN[-270] / 10 ** 16] Y[1 / SIN[180] / 10 ** 16] Z[1 / COS[-450] / 10 ** 16]\n"
        "G0 X[COS[EXP[34.171875]]] Y[SIN[EXP[30.5]]] Z[TAN[10 ** 14 + 0.25]]\n"
        "G0 X[COS[123456789.125]] Y[SIN[10000.5]] Z[COS[9999.75]]\n"
        "G0 X[SIN[-[10 ** 13]]] Y[COS[-EXP[33]]] Z[SIN[0.5]]\n"
        "M2\n"
    )
    theirs = oracle.run_program(program)
    assert theirs.error is None, theirs.error
    ours = compare.ours(parse_text(program))
    assert compare.first_difference(ours, theirs.motions, 1e-4) is None


def test_loops_move_where_the_counter_says():
    program = (
        "G21 F100\n#<i> = 0\no1 while [#<i> LT 4]\n#<i> = [#<i> + 1]\nG1 X[#<i> * 10]\n"
        "o1 endwhile\nM2\n"
    )
    moves = [m for m in parse_text(program) if isinstance(m, Feed)]
    assert [m.end[0] for m in moves] == [10.0, 20.0, 30.0, 40.0]
