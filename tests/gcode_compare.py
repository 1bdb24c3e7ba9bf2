"""Our canonical moves in the form :mod:`rs274_oracle` reads rs274's, and the comparison.

Moves become (kind, end, extra) tuples: rapid, feed (mm/min; a G93 move's feed is its
length over its time), arc (plane, centre a, centre b, signed turns), dwell (seconds),
message (MSG and DEBUG text, both MESSAGE to rs274) and tool_offset. The moves a G5.x
curve was approximated by collapse into one ``curve`` entry, since rs274 prints a
curve as NURBS_FEED without its points (the curves are compared on their own, in
tests/test_gcode_curves.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from postproc.canon import Arc, Dwell, Event, Feed, Move, Rapid


def ours(
    moves: Iterable[Move], start=(0.0,) * 6, curve_lines: frozenset[int] = frozenset()
) -> list[tuple]:
    """Canonical moves as comparable tuples; moves of a line in ``curve_lines`` (a line
    holding G5, G5.1 or G5.3) are one curve entry per line."""
    out: list[tuple] = []
    prev = tuple(start)
    last_curve = None
    for mv in moves:
        if mv.line in curve_lines and isinstance(mv, Feed):
            if last_curve != mv.line or not out or out[-1][0] != "curve":
                out.append(("curve", None, None))
            last_curve = mv.line
            prev = mv.end
            continue
        last_curve = None
        if isinstance(mv, Arc):
            idx = {"XY": (0, 1), "ZX": (2, 0), "YZ": (1, 2)}[mv.plane]
            rot = mv.turns if mv.direction == "ccw" else -mv.turns
            out.append(("arc", mv.end, (mv.plane, mv.center[idx[0]], mv.center[idx[1]], rot)))
        elif isinstance(mv, Feed):
            if mv.time is not None:
                length = math.dist(prev[:3], mv.end[:3])
                out.append(("feed", mv.end, length / mv.time * 60.0))
            else:
                out.append(("feed", mv.end, mv.feed))
        elif isinstance(mv, Rapid):
            out.append(("rapid", mv.end, None))
        elif isinstance(mv, Dwell):
            out.append(("dwell", None, mv.seconds))
        elif isinstance(mv, Event) and mv.name in ("message", "debug"):
            out.append(("message", None, mv.value))
        elif isinstance(mv, Event) and mv.name == "tool_offset":
            out.append(("tool_offset", None, tuple(mv.value["offset"])))
        prev = mv.end
    return out


def same(a, b, tol: float) -> bool:
    """Equal within ``tol`` (relative above 1000), element by element."""
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y, tol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and isinstance(b, float | int):
        return abs(a - b) <= tol * max(1.0, abs(a)) if abs(a) > 1e3 else abs(a - b) <= tol
    return a == b


def first_difference(mine: list[tuple], theirs: list[tuple], tol: float) -> str | None:
    """Where two motion lists part, in words; None when they agree."""
    for k, (o, t) in enumerate(zip(mine, theirs, strict=False)):
        if not same(o, t, tol):
            return f"entry {k}: ours {o} != rs274 {t}"
    if len(mine) != len(theirs):
        return f"ours has {len(mine)} entries, rs274 {len(theirs)}"
    return None
