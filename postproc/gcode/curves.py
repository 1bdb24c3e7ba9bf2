"""Curves: G5 cubic and G5.1 quadratic splines, G5.2/G5.3 NURBS, as arcs within tolerance.

LinuxCNC reads each curve as a NURBS in the XY plane: G5 ``I J P Q X Y`` is the cubic
Bézier from the current point with control points current + (I, J) and end + (P, Q)
(without I and J, the first control point mirrors the previous G5's last, so that
consecutive G5s join smoothly); G5.1 ``I J X Y`` is the quadratic one with control
point current + (I, J); G5.2 ``X Y P [L]`` starts a NURBS of order L (default 3)
whose control points (the current point first, weight P) the following lines give,
and G5.3 ends it. The knot vector is LinuxCNC's: clamped and uniform.

The curve is evaluated exactly (de Boor, rational) and approximated by *biarcs*:
pairs of circular arcs meeting with a common tangent, each pair matching the curve's
end points and end tangents, so the path is tangent-continuous and needs no corner
blending. Intervals are halved until every arc lies within the tolerance of the curve
(both ways: curve samples to the arcs and arc samples to the curve), the tolerance
being G64 P when given and the interpreter's ``curve_tolerance`` (the machine's blend
tolerance, in a post) otherwise. Z, A, B and C stay where they are, as LinuxCNC
requires of a curve.
"""

from __future__ import annotations

import math
from itertools import pairwise

from ..canon import Feed
from . import moves
from .block import Block
from .budget import MAX_BLOCK_MOVES
from .setup import Setup

SAMPLES = 16
"""Curve points checked per interval, and arc points per arc."""
MAX_DEPTH = 24
"""How many times an interval may be halved before the curve is refused."""


class CurveError(ValueError):
    """A curve that cannot be followed within tolerance."""


def knots(n: int, k: int) -> list[float]:
    """LinuxCNC's knot vector for control points 0..n and order k."""
    return [
        0.0 if i < k else float(i - k + 1) if i <= n else float(n - k + 2) for i in range(n + k + 1)
    ]


def nurbs_point(
    points: list[tuple[float, float, float]], k: int, t: list[float], u: float
) -> tuple[float, float]:
    """The point at parameter u of the NURBS (x, y, weight) of order k (de Boor)."""
    n = len(points) - 1
    umax = t[n + 1]
    u = min(max(u, 0.0), umax)
    s = k - 1
    while s < n and not t[s] <= u < t[s + 1]:
        s += 1
    d = [
        (points[j][0] * points[j][2], points[j][1] * points[j][2], points[j][2])
        for j in range(s - k + 1, s + 1)
    ]
    for r in range(1, k):
        for j in range(k - 1, r - 1, -1):
            i = j + s - k + 1
            denom = t[i + k - r] - t[i]
            a = 0.0 if denom == 0.0 else (u - t[i]) / denom
            d[j] = (
                (1 - a) * d[j - 1][0] + a * d[j][0],
                (1 - a) * d[j - 1][1] + a * d[j][1],
                (1 - a) * d[j - 1][2] + a * d[j][2],
            )
    x, y, w = d[k - 1]
    return x / w, y / w


class Spline:
    """One curve: control points (x, y, weight) and order, evaluated on [0, umax]."""

    def __init__(self, points: list[tuple[float, float, float]], order: int) -> None:
        self.points = points
        self.order = order
        self.t = knots(len(points) - 1, order)
        self.umax = self.t[len(points)]

    def at(self, u: float) -> tuple[float, float]:
        return nurbs_point(self.points, self.order, self.t, u)

    def tangent(self, u: float) -> tuple[float, float]:
        """The unit tangent at u (one-sided differences at the ends; a zero derivative,
        as where a control point coincides with an end, takes the next direction)."""
        h = self.umax * 1e-6
        for step in (h, 10 * h, 100 * h, 1000 * h):
            a = self.at(max(u - step, 0.0))
            b = self.at(min(u + step, self.umax))
            dx, dy = b[0] - a[0], b[1] - a[1]
            length = math.hypot(dx, dy)
            if length > 1e-14:
                return dx / length, dy / length
        return 1.0, 0.0


def biarc(
    p0: tuple[float, float],
    t0: tuple[float, float],
    p4: tuple[float, float],
    t4: tuple[float, float],
) -> list[tuple] | None:
    """Two arcs from p0 (tangent t0) to p4 (tangent t4) meeting tangentially, as
    ``(end, center or None, ccw)`` pieces (a piece with no centre is a line); None when
    the pair cannot be built."""
    vx, vy = p0[0] - p4[0], p0[1] - p4[1]
    c = vx * vx + vy * vy
    if c == 0.0:
        return []
    b = 2 * (vx * (t0[0] + t4[0]) + vy * (t0[1] + t4[1]))
    a = 2 * (t0[0] * t4[0] + t0[1] * t4[1] - 1)
    if abs(a) < 1e-12:
        if b == 0.0:
            return None
        beta = -c / b
    else:
        disc = b * b - 4 * a * c
        if disc < 0:
            return None
        root = math.sqrt(disc)
        b1, b2 = (-b - root) / (2 * a), (-b + root) / (2 * a)
        if b1 > 0 and b2 > 0:
            return None
        beta = max(b1, b2)
    if beta <= 0:
        return None
    alpha = beta
    p1 = (p0[0] + alpha * t0[0], p0[1] + alpha * t0[1])
    p3 = (p4[0] - beta * t4[0], p4[1] - beta * t4[1])
    p2 = (
        (p1[0] * beta + p3[0] * alpha) / (alpha + beta),
        (p1[1] * beta + p3[1] * alpha) / (alpha + beta),
    )
    tm = (p3[0] - p2[0], p3[1] - p2[1])
    length = math.hypot(*tm)
    if length == 0.0:
        return None
    tm = (tm[0] / length, tm[1] / length)
    return [_arc(p0, p2, t0), _arc(p2, p4, tm)]


def _arc(p0: tuple[float, float], p1: tuple[float, float], d: tuple[float, float]) -> tuple:
    """The arc from p0 to p1 leaving p0 along d: (end, centre, ccw), a line if straight."""
    x, y = p1[0] - p0[0], p1[1] - p0[1]
    den = 2 * (y * d[0] - x * d[1])
    if abs(den) <= 1e-9 * max(1.0, x * x + y * y):
        return (p1, None, True)
    r = -(x * x + y * y) / den
    center = (p0[0] + d[1] * r, p0[1] - d[0] * r)
    return (p1, center, r < 0)


def _on_piece(q: tuple[float, float], start: tuple[float, float], piece: tuple) -> float:
    """Distance from q to one piece (arc or line) starting at ``start``."""
    end, center, ccw = piece
    if center is None:
        dx, dy = end[0] - start[0], end[1] - start[1]
        dd = dx * dx + dy * dy
        s = (
            0.0
            if dd == 0
            else min(max(((q[0] - start[0]) * dx + (q[1] - start[1]) * dy) / dd, 0.0), 1.0)
        )
        return math.hypot(q[0] - start[0] - s * dx, q[1] - start[1] - s * dy)
    radius = math.hypot(start[0] - center[0], start[1] - center[1])
    a0 = math.atan2(start[1] - center[1], start[0] - center[0])
    sweep = _sweep(start, end, center, ccw)
    aq = math.atan2(q[1] - center[1], q[0] - center[0])
    rel = (aq - a0) % (2 * math.pi) if sweep >= 0 else (a0 - aq) % (2 * math.pi)
    if rel <= abs(sweep):
        return abs(math.hypot(q[0] - center[0], q[1] - center[1]) - radius)
    return min(
        math.hypot(q[0] - start[0], q[1] - start[1]), math.hypot(q[0] - end[0], q[1] - end[1])
    )


def _sweep(start, end, center, ccw: bool) -> float:
    a0 = math.atan2(start[1] - center[1], start[0] - center[0])
    a1 = math.atan2(end[1] - center[1], end[0] - center[0])
    if ccw:
        return (a1 - a0) % (2 * math.pi)
    return -((a0 - a1) % (2 * math.pi))


def _piece_points(start, piece, n: int) -> list[tuple[float, float]]:
    end, center, ccw = piece
    if center is None:
        return [
            (start[0] + (end[0] - start[0]) * i / n, start[1] + (end[1] - start[1]) * i / n)
            for i in range(1, n)
        ]
    radius = math.hypot(start[0] - center[0], start[1] - center[1])
    a0 = math.atan2(start[1] - center[1], start[0] - center[0])
    sweep = _sweep(start, end, center, ccw)
    return [
        (
            center[0] + radius * math.cos(a0 + sweep * i / n),
            center[1] + radius * math.sin(a0 + sweep * i / n),
        )
        for i in range(1, n)
    ]


def _to_polyline(q: tuple[float, float], pts: list[tuple[float, float]]) -> float:
    best = math.inf
    for a, b in pairwise(pts):
        best = min(best, _on_piece(q, a, (b, None, True)))
    return best


def approximate(spline: Spline, tolerance: float) -> list[tuple]:
    """Arcs and lines ``(end, center or None, ccw)`` following the spline within
    ``tolerance``, from its start to its end."""
    out: list[tuple] = []
    stack = [(0.0, spline.umax, 0)]
    while stack:
        if len(out) + len(stack) > MAX_BLOCK_MOVES:  # (each still on the stack is a piece)
            raise CurveError(
                f"the curve needs over {MAX_BLOCK_MOVES:,} arcs and lines to stay within "
                "tolerance, more than one block may make (a looser G64 P, or split it)"
            )
        u0, u1, depth = stack.pop()
        p0, p1 = spline.at(u0), spline.at(u1)
        pieces = biarc(p0, spline.tangent(u0), p1, spline.tangent(u1))
        if pieces is not None and _within(spline, u0, u1, p0, pieces, tolerance):
            out.extend(pieces)
            continue
        if depth >= MAX_DEPTH:
            if math.hypot(p1[0] - p0[0], p1[1] - p0[1]) <= tolerance:
                out.append((p1, None, True))
                continue
            raise CurveError("the curve cannot be followed within tolerance (a cusp?)")
        mid = 0.5 * (u0 + u1)
        stack.append((mid, u1, depth + 1))
        stack.append((u0, mid, depth + 1))
    return out


def _within(
    spline: Spline, u0: float, u1: float, p0, pieces: list[tuple], tolerance: float
) -> bool:
    curve = [spline.at(u0 + (u1 - u0) * i / SAMPLES) for i in range(SAMPLES + 1)]
    if not pieces:  # the interval's ends coincide: nothing to draw if the curve stays
        return all(math.hypot(q[0] - p0[0], q[1] - p0[1]) <= tolerance for q in curve)
    starts = [p0] + [p[0] for p in pieces[:-1]]
    for q in curve[1:-1]:
        if min(_on_piece(q, s, p) for s, p in zip(starts, pieces, strict=True)) > tolerance:
            return False
    for s, p in zip(starts, pieces, strict=True):
        for q in _piece_points(s, p, SAMPLES // 2):
            if _to_polyline(q, curve) > tolerance:
                return False
    return True


def motion(st: Setup, block: Block, motion: int) -> None:
    """G5, G5.1 (one curve each) or a G5.2 control point."""
    cv = st.curve
    w = block.words
    if motion == 52:
        _nurbs_point(st, block)
        return
    if st.cutter.side is not None:
        raise st.error(block, "Cannot convert spline with cutter radius compensation", "G")
    _feed_check(st, block)
    if st.plane != 170:
        raise st.error(block, "Splines must be in the XY plane", "G")
    for letter in "zabc":
        if letter in w:
            raise st.error(block, "Splines may not have motion in Z, A, B, or C", letter)
    x0, y0 = st.p[0], st.p[1]
    target = moves.target_of(st, block)
    if motion == 51:
        if "i" not in w or "j" not in w:
            raise st.error(block, "Must specify both I and J with G5.1", "G")
        points = [(x0, y0, 1.0), (x0 + w["i"], y0 + w["j"], 1.0), (target[0], target[1], 1.0)]
        _emit(st, block, Spline(points, 3), target)
        return
    if ("i" in w) != ("j" in w):
        raise st.error(block, "Must specify both I and J, or neither", "I" if "i" in w else "J")
    i, j = (w["i"], w["j"]) if "i" in w else cv.last
    if "p" not in w or "q" not in w:
        raise st.error(block, "Must specify both P and Q with G5", "G")
    points = [
        (x0, y0, 1.0),
        (x0 + i, y0 + j, 1.0),
        (target[0] + w["p"], target[1] + w["q"], 1.0),
        (target[0], target[1], 1.0),
    ]
    cv.last = (-w["p"], -w["q"])
    _emit(st, block, Spline(points, 4), target)


def _feed_check(st: Setup, block: Block) -> None:
    if st.inverse_time:
        if "f" not in block.words:
            raise st.error(block, "F word missing with inverse time arc move", "G")
    elif st.feed <= 0:
        raise st.error(block, "Cannot make arc with zero feed rate", "G")


def _nurbs_point(st: Setup, block: Block) -> None:
    cv = st.curve
    w = block.words
    has_x, has_y = "x" in w, "y" in w
    if has_x != has_y:
        raise st.error(block, "You must specify both X and Y coordinates for Control Points", "G")
    p = w.get("p", -1.0)
    if not has_x and p > 0 and cv.points and st.motion == 52:
        raise st.error(block, "Can specify P without X and Y only for the first control point", "P")
    if p <= 0 and cv.points and st.motion == 52:
        raise st.error(block, "Must specify positive weight P for every Control Point", "P")
    if not st.inverse_time and st.feed <= 0:
        raise st.error(block, "Cannot make a NURBS with 0 feedrate", "G")
    if st.motion != 52:
        cv.points = []
    if not cv.points:
        weight = p if not has_x and p > 0 else 1.0
        cv.points.append((st.p[0], st.p[1], weight))
        cv.order = 3
    if "l" in w and w["l"] > 3:
        cv.order = int(w["l"])
    if has_x:
        target = moves.target_of(st, block)
        cv.points.append((target[0], target[1], p))


def end(st: Setup, block: Block) -> None:
    """G5.3: the NURBS collected since G5.2, out."""
    cv = st.curve
    if st.motion != 52:
        raise st.error(block, "Cannot use G5.3 without G5.2 first", "G")
    if len(cv.points) < cv.order:
        raise st.error(
            block,
            "You must specify a number of control points at least equal to the order "
            f"L = {cv.order}",
            "G",
        )
    points, cv.points = cv.points, []
    target = list(st.p)
    target[0], target[1] = points[-1][0], points[-1][1]
    _emit(st, block, Spline(points, cv.order), target)
    st.motion = None


def _emit(st: Setup, block: Block, spline: Spline, target: list[float]) -> None:
    cv = st.curve
    tol_mm = st.path.tolerance if st.path.mode == "G64" and st.path.tolerance else cv.tolerance
    try:
        pieces = approximate(spline, tol_mm / st.scale)
    except CurveError as exc:
        raise st.error(block, str(exc), "G") from None
    feed, time = moves.rate(st, block, "arc")
    total = 0.0
    if time is not None:
        start = (st.p[0], st.p[1])
        lengths = []
        for piece in pieces:
            lengths.append(_length(start, piece))
            start = piece[0]
        total = sum(lengths) or 1.0
    start = (st.p[0], st.p[1])
    for k, piece in enumerate(pieces):
        end, center, ccw = piece
        p = list(st.p)
        p[0], p[1] = end
        if k == len(pieces) - 1:
            p[0], p[1] = target[0], target[1]
        share = None if time is None else time * _length(start, piece) / total
        if center is None:
            st.emit(Feed(st.move_line, st.machine(p), feed, share, st.path))
            st.p = p
        else:
            moves.emit_arc(st, p, center, not ccw, 1, feed, share)
        start = end


def _length(start, piece) -> float:
    end, center, ccw = piece
    if center is None:
        return math.hypot(end[0] - start[0], end[1] - start[1])
    radius = math.hypot(start[0] - center[0], start[1] - center[1])
    return radius * abs(_sweep(start, end, center, ccw))
