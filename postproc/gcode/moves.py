"""Moves as the program states them: end points, feed rates, and the canonical line
and arc from the current point, uncompensated (:mod:`.compensation` computes the
compensated ones; :mod:`.motion` chooses between them).

Plain motion lines (``G1 X.. Y.. F..``) take a fast lane here: lexed a chunk at a time
(:mod:`.lexer`) and turned into moves without a block object; any line the fast lane
is unsure of goes the full way, which owns every error.
"""

from __future__ import annotations

import math

from ..canon import Arc, Feed, Move, Rapid
from . import arcs
from .block import AXIS_LETTERS, Block, first_axis
from .codes import PLANE_AXES, PLANE_NAME
from .setup import Setup

AXES = "XYZABC"
_OFFSET_LETTERS = "ijk"
MAX_POSITION = 1e100
"""mm and deg: a programmed end point further out is refused (G20 X[10**307] would be
infinite in mm, and the squares of values past 1e154 overflow where lengths are
computed); nearer ones are finite, and the planner refuses what it cannot plan."""
NOTHING = Move(0, (0.0,) * 6)
"""Fast-lane answer for a line that is fine but makes no move (e.g. ``F300`` alone)."""


def target_of(st: Setup, block: Block) -> list[float]:
    """Program-coordinate end point of the block's axis words (G90/G91 and polar
    words applied); with cutter compensation on, from the programmed point."""
    w = block.words
    start = st.cutter.programmed() or st.p
    p = list(start)
    if st.absolute:
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                p[i] = w[letter]
        if "@" in w or "^" in w:
            _polar_absolute(st, block, p)
    else:
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in w:
                p[i] += w[letter]
        if "@" in w or "^" in w:
            _polar_incremental(st, block, p)
    if not all(abs(v) <= MAX_POSITION for v in st.machine(p)):  # (NaN fails it too)
        raise st.error(
            block,
            f"the end point is past {MAX_POSITION:g} mm (or deg) from the origin",
            first_axis(w),
        )
    return p


def _polar_absolute(st: Setup, block: Block, p: list[float]) -> None:
    w = block.words
    if "@" in w and "^" in w:
        r, th = w["@"], math.radians(w["^"])
    elif "@" in w:
        _off_origin(st, block, p, "@", "Must specify angle in polar coordinate if at the origin")
        r, th = w["@"], math.atan2(p[1], p[0])
    else:
        r, th = math.hypot(p[0], p[1]), math.radians(w["^"])
    p[0], p[1] = r * math.cos(th), r * math.sin(th)


def _off_origin(st: Setup, block: Block, p: list[float], word: str, message: str) -> None:
    """LinuxCNC's refusal of a polar word whose angle the XY origin leaves undefined."""
    if p[0] == 0 and p[1] == 0:
        raise st.error(block, message, word)


def _polar_incremental(st: Setup, block: Block, p: list[float]) -> None:
    w = block.words
    if "@" in w:
        _off_origin(
            st,
            block,
            p,
            "@",
            "Incremental motion with polar coordinates is indeterminate when at the origin",
        )
        th = math.atan2(p[1], p[0])
        r = math.hypot(p[0], p[1]) + w["@"]
        p[0], p[1] = r * math.cos(th), r * math.sin(th)
    if "^" in w:
        _off_origin(
            st,
            block,
            p,
            "^",
            "G91 motion with polar coordinates is indeterminate when at the origin",
        )
        th = math.atan2(p[1], p[0]) + math.radians(w["^"])
        r = math.hypot(p[0], p[1])
        p[0], p[1] = r * math.cos(th), r * math.sin(th)


def rate(st: Setup, block: Block, what: str) -> tuple[float | None, float | None]:
    """(feed mm/min, None) under G94, or (None, move time s) under G93."""
    if st.inverse_time:
        f = block.words.get("f")
        if f is None:
            raise st.error(
                block,
                f"F word missing with inverse time {what} move",
                first_axis(block.words) or "G",
            )
        if f <= 0:
            raise st.error(block, "Inverse time F must be positive", "F")
        return None, 60.0 / f
    if st.feed <= 0:
        raise st.error(
            block, f"Cannot do {what} with zero feed rate", "G" if block.gcodes else None
        )
    return st.feed * st.scale, None


def straight(st: Setup, block: Block, motion: int, target: list[float]) -> None:
    """A G0 or G1 to program point ``target``, uncompensated."""
    st.cutter.arc_not_allowed = False
    end = st.machine(target)
    if motion == 0:
        move: Move = Rapid(st.move_line, end, st.path)
    else:
        move = Feed(st.move_line, end, *rate(st, block, "g1"), st.path)
    st.moved_to(target)
    st.emit(move)


def arc(st: Setup, block: Block, motion: int, turns: int) -> None:
    """A G2 or G3 of ``turns`` turns in the active plane, uncompensated: its centre
    from R or from the offsets, checked as LinuxCNC checks it."""
    w = block.words
    a, b, _ = PLANE_AXES[st.plane]
    letters = (_OFFSET_LETTERS[a], _OFFSET_LETTERS[b])
    has_r = "r" in w
    feed, time = rate(st, block, "arc")
    target = target_of(st, block)
    start_ab = (st.p[a], st.p[b])
    end_ab = (target[a], target[b])
    clockwise = motion == 20
    inches = st.scale != 1.0
    try:
        if has_r:
            center = arcs.center_from_radius(start_ab, end_ab, w["r"], clockwise, inches)
        else:
            i_off, j_off = w.get(letters[0], 0.0), w.get(letters[1], 0.0)
            if st.arc_absolute:
                center = (i_off, j_off)
            else:
                center = (start_ab[0] + i_off, start_ab[1] + j_off)
            center = arcs.center_from_offsets(start_ab, end_ab, center, inches, AXES[a] + AXES[b])
    except arcs.ArcError as exc:
        raise st.error(block, str(exc), "R" if has_r else "G") from None
    emit_arc(st, target, center, clockwise, turns, feed, time)


def arc_move(
    st: Setup,
    line: int,
    target: list[float],
    center: tuple[float, float],
    plane: int,
    clockwise: bool,
    turns: int,
    feed: float | None,
    time: float | None,
) -> Arc:
    """The canonical arc of ``line`` from the current point to program point
    ``target`` about ``center`` (in ``plane``, program coordinates)."""
    a, b, _ = PLANE_AXES[plane]
    c = list(st.p)
    c[a], c[b] = center
    cm = st.machine(c)
    return Arc(
        line,
        st.machine(target),
        feed,
        time,
        st.path,
        (cm[0], cm[1], cm[2]),
        PLANE_NAME[plane],
        "cw" if clockwise else "ccw",
        turns,
    )


def emit_arc(
    st: Setup,
    target: list[float],
    center: tuple[float, float],
    clockwise: bool,
    turns: int,
    feed: float | None,
    time: float | None,
) -> None:
    """The arc from the current point to ``target`` about ``center`` in the active
    plane, out; the current point is its end."""
    move = arc_move(st, st.move_line, target, center, st.plane, clockwise, turns, feed, time)
    st.moved_to(target)
    st.emit(move)


def fast_lane(st: Setup, g: int, v: list[float], line: int) -> Move | None:
    """The move of a plain motion line, or None to send the line the full way.

    ``g`` is its G word's digit (−1: none), ``v`` its X Y Z A B C I J F (NaN where
    absent). Only the happy path is handled here, and no state changes before the
    move is known to be good, so the full path can redo the line from scratch.
    """
    x, y, z, a, b, c, i, j, f = v
    if x != x and y != y and z != z and a != a and b != b and c != c:  # NaN: absent
        if i == i or j == j or g >= 0:
            return None
        st.feed = f  # the line is F alone
        return NOTHING
    motion = st.motion if g < 0 else g * 10
    if motion is None or motion > 30:
        return None
    feed = st.feed if f != f else f
    t = list(st.p)
    if st.absolute:  # unrolled: a loop over the six made parse_file slower
        if x == x:
            t[0] = x
        if y == y:
            t[1] = y
        if z == z:
            t[2] = z
        if a == a:
            t[3] = a
        if b == b:
            t[4] = b
        if c == c:
            t[5] = c
    else:
        for k in range(6):
            if v[k] == v[k]:
                t[k] += v[k]
    if motion < 20:
        if i == i or j == j:
            return None
        if motion == 0:
            move: Move = Rapid(line, st.machine(t), st.path)
        elif feed <= 0:
            return None
        else:
            move = Feed(line, st.machine(t), feed * st.scale, None, st.path)
    else:
        if st.plane != 170 or (i != i and j != j) or feed <= 0:
            return None
        p = st.p
        ci = i if i == i else 0.0
        cj = j if j == j else 0.0
        center = (ci, cj) if st.arc_absolute else (p[0] + ci, p[1] + cj)
        try:
            arcs.center_from_offsets((p[0], p[1]), (t[0], t[1]), center, st.scale != 1.0, "XY")
        except arcs.ArcError:
            return None
        move = arc_move(st, line, t, center, 170, motion == 20, 1, feed * st.scale, None)
    st.feed = feed
    st.p = t
    st.motion = motion
    if st.cycle:
        st.cycle.clear()
    return move
