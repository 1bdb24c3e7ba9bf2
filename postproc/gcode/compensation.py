"""Cutter radius compensation (G40, G41, G42, G41.1, G42.1), as LinuxCNC computes it.

With compensation on, the program gives the part's outline and the tool's centre runs
one tool radius beside it, left (G41) or right (G42) of the direction of travel. The
radius is half the diameter of the tool the D word names in the tool table (G41/G42;
without D, the tool in the spindle), or half of D itself (G41.1/G42.1); a negative
radius swaps the side. Only the XY plane is compensated (G18 compensation is for
lathes).

LinuxCNC's algorithm, followed here step for step:

- The first move after compensation is turned on (the *entry* move, a line or an arc)
  goes from the uncompensated current point to the compensated end of the first
  programmed element; it must be longer than the radius.
- Each later move ends at its compensated end point. Where two elements meet at a
  convex corner an arc about the programmed corner point joins them (for G0, a
  straight traverse); where they meet at a concave corner the previous compensated
  element is shortened to where the two offset elements cross. That is why the last
  move is held back in a queue until the next one is known; the queue also holds the
  non-motion commands that come meanwhile, so the order of everything is kept.
- A concave corner the tool cannot reach without gouging the part (an offset element
  reversed, or no crossing at all) is refused at the line, in LinuxCNC's words.
- G40 flushes the queue with the last move ending at its compensated point; the next
  move (the *exit* move, which must be straight) then runs from there to its
  programmed, uncompensated end.
"""

from __future__ import annotations

import math

from ..canon import Arc, Feed, Move, Rapid
from . import arcs, moves
from .block import Block
from .setup import Held, Setup

SMALL = 0.05
"""LinuxCNC's TOLERANCE_CONCAVE_CORNER (rad): corners this close to straight need no arc."""


# -- output ------------------------------------------------------------------


def flush(st: Setup) -> list[Move]:
    """What is held, out now (at the end of the program)."""
    _dequeue(st)
    out = list(st.out)
    st.out.clear()
    return out


def end_program(st: Setup) -> None:
    """M2/M30: the held moves go out as they are, and compensation is off."""
    c = st.cutter
    _dequeue(st)
    c.side = None
    c.first = True
    c.prog = None


def _dequeue(st: Setup) -> None:
    c = st.cutter
    c.endpoint = None
    queue, c.queue = c.queue, []
    out = st.out
    for q in queue:
        out.append(_canon(st, q) if isinstance(q, Held) else q)


def _canon(st: Setup, q: Held) -> Move:
    end = st.machine(q.end)
    if q.rate and q.start is not None:  # G93: LinuxCNC keeps the programmed rate
        q.time = max(_held_length(q), 1e-9) / q.rate
    if q.center is None:
        if q.rapid:
            return Rapid(q.line, end, q.path)
        return Feed(q.line, end, q.feed, q.time, q.path)
    c = list(q.end)
    c[0], c[1] = q.center
    cm = st.machine(c)
    return Arc(
        q.line,
        end,
        q.feed,
        q.time,
        q.path,
        (cm[0], cm[1], cm[2]),
        "XY",
        "ccw" if q.turn > 0 else "cw",
        abs(q.turn),
    )


def _hold(st: Setup, q: Held) -> None:
    c = st.cutter
    if c.endpoint is not None:
        q.start = (c.endpoint[0], c.endpoint[1], st.p[2])
    q.rate = c.rate
    c.queue.append(q)


def _set_endpoint(st: Setup, x: float, y: float) -> None:
    c = st.cutter
    c.endpoint = (x, y)


def _move_endpoint_and_flush(st: Setup, block: Block, x: float, y: float) -> None:
    """Move the held moves' end to (x, y), refusing what would gouge; then out."""
    c = st.cutter
    inches = st.scale != 1.0
    for q in c.queue:
        if not isinstance(q, Held):
            continue
        if q.center is not None:
            cx, cy = q.center
            r1 = math.hypot(q.end[0] - cx, q.end[1] - cy)
            r2 = math.hypot(x - cx, y - cy)
            sweep = 0.0 if c.endpoint is None else find_turn(*c.endpoint, cx, cy, q.turn, x, y)
            if abs(r1 - r2) > 0.01:
                raise st.error(
                    block,
                    "cutter compensation has generated an invalid arc with mismatched "
                    f"radii r1 {r1:f} r2 {r2:f}",
                )
            slack = 0.001 if inches else 0.0254
            if q.sweep != 0.0 and c.endpoint is not None and abs(sweep) > abs(q.sweep) + slack:
                raise st.error(
                    block,
                    "Arc move in concave corner cannot be reached by the tool without gouging",
                )
        elif c.endpoint is not None:
            x1, y1 = q.direction
            x2, y2 = x - c.endpoint[0], y - c.endpoint[1]
            if x1 * x2 + y1 * y2 < 0:
                what = "Straight traverse" if q.rapid else "Straight feed"
                raise st.error(
                    block,
                    f"{what} in concave corner cannot be reached by the tool without gouging",
                )
        q.end[0], q.end[1] = x, y
    _dequeue(st)
    _set_endpoint(st, x, y)


# -- switching on and off ----------------------------------------------------------


def set_mode(st: Setup, block: Block, code: int) -> None:
    """G40, G41, G42, G41.1, G42.1."""
    c = st.cutter
    if code == 400:
        if c.side is not None and c.radius > 0.0 and not c.first:
            cx, cy = st.p[0], st.p[1]
            _move_endpoint_and_flush(st, block, cx, cy)
            _dequeue(st)
            assert c.prog is not None
            st.physical = (st.machine(st.p), tuple(st.tlo))
            st.p = list(c.prog)
            c.arc_not_allowed = True
        c.side = None
        c.first = True
        c.prog = None
        return
    if st.plane != 170:
        raise st.error(
            block,
            "Radius compensation only in XY plane here (G18 compensation is for lathes)",
            "G",
        )
    if c.side is not None:
        raise st.error(block, "Cannot turn cutter radius comp on when already on", "G")
    w = block.words
    if code in (411, 421):
        if "d" not in w:
            raise st.error(block, f"G{code // 10}.1 with no D word", "G")
        if "l" in w:
            raise st.error(block, f"G{code // 10}.1 with L word, but plane is not G18", "L")
        radius = w["d"] / 2.0
    else:
        if "d" in w:
            d = w["d"]
            number = int(d + 0.5)
            if abs(number - d) >= 0.0001:
                raise st.error(block, f"G{code // 10} requires D word to be a whole number", "D")
            if number < 0:
                raise st.error(block, "Negative D word tool radius index used", "D")
            tool = st.tool(block, number, "D")
        else:
            tool = st.spindle_tool
        if tool.orientation not in (0, 9):
            raise st.error(block, f"G{code // 10} with lathe tool, but plane is not G18", "G")
        radius = tool.diameter / st.scale / 2.0
    side = "left" if code in (410, 411) else "right"
    if radius < 0.0:
        radius = -radius
        side = "right" if side == "left" else "left"
    c.radius = radius
    c.side = side
    c.first = True
    c.prog = list(st.p)


# -- straight moves ------------------------------------------------------------------


def straight(st: Setup, block: Block, motion: int, target: list[float]) -> None:
    """A G0/G1 to programmed point ``target`` with compensation on."""
    c = st.cutter
    c.arc_not_allowed = False
    if c.radius <= 0.0:  # LinuxCNC: a zero radius compensates nothing (no entry move
        moves.straight(st, block, motion, target)  # is made: the programmed point is st.p)
        c.prog = list(st.p)
        return
    feed, time = (None, None) if motion == 0 else moves.rate(st, block, "g1")
    c.rate = 0.0
    if time is not None:
        base = c.prog if not c.first and c.prog is not None else st.p
        length = math.dist(base[:3], target[:3])
        c.rate = max(length, 0.1 / 60 * time) / time
    if c.first:
        _entry_line(st, block, motion, target, feed, time)
    else:
        _line(st, block, motion, target, feed, time)


def _entry_line(st: Setup, block, motion, target, feed, time) -> None:
    c = st.cutter
    cx, cy = st.p[0], st.p[1]
    px, py = target[0], target[1]
    if math.hypot(px - cx, py - cy) <= c.radius * (1.0 - 1e-12):
        raise st.error(
            block,
            "Length of cutter compensation entry move is not greater than the tool radius",
        )
    alpha = math.atan2(py - cy, px - cx) + (math.pi / 2 if c.side == "left" else -math.pi / 2)
    end = list(target)
    end[0] = px + c.radius * math.cos(alpha)
    end[1] = py + c.radius * math.sin(alpha)
    _set_endpoint(st, cx, cy)
    _hold(
        st,
        Held(
            motion == 0,
            end,
            (math.cos(alpha), math.sin(alpha)),
            st.move_line,
            st.path,
            feed,
            time,
        ),
    )
    c.first = False
    st.p = list(end)
    c.prog = list(target)


def _line(st: Setup, block, motion, target, feed, time) -> None:
    c = st.cutter
    cx, cy, cz = st.p[0], st.p[1], st.p[2]
    assert c.prog is not None
    opx, opy = c.prog[0], c.prog[1]
    px, py = target[0], target[1]
    r = c.radius
    end = list(target)
    if px == opx and py == opy:  # no XY motion
        end[0], end[1] = cx, cy
        _hold(st, Held(motion == 0, end, (0.0, 0.0), st.move_line, st.path, feed, time))
        st.p = end
        c.prog = list(target)
        return
    left = c.side == "left"
    theta = math.atan2(cy - opy, cx - opx)
    alpha = math.atan2(py - opy, px - opx)
    if left:
        if theta < alpha:
            theta += 2 * math.pi
        beta = theta - alpha - math.pi / 2
        gamma = math.pi / 2
    else:
        if alpha < theta:
            alpha += 2 * math.pi
        beta = alpha - theta - math.pi / 2
        gamma = -math.pi / 2
    end[0] = px + r * math.cos(alpha + gamma)
    end[1] = py + r * math.sin(alpha + gamma)
    mid = (opx + r * math.cos(alpha + gamma), opy + r * math.sin(alpha + gamma))
    front = _front(st)
    if beta < -SMALL or beta > math.pi + SMALL:
        concave = True
    elif (
        beta > math.pi - SMALL
        and front is not None
        and front.center is not None
        and ((not left and front.turn > 0) or (left and front.turn < 0))
    ):
        concave = True  # an "h" shape: stay above and beside, not loop around
    else:
        concave = False
    if not concave and beta > SMALL:  # a convex corner: go round it
        _move_endpoint_and_flush(st, block, cx, cy)
        if motion == 10:
            _hold(st,
                Held(
                    False, [mid[0], mid[1], cz, *st.p[3:]], (0.0, 0.0), st.move_line, st.path,
                    feed, time, (opx, opy), -1 if left else 1, 0.0,
                )
            )  # fmt: skip
        else:
            _hold(
                st, Held(True, [mid[0], mid[1], cz, *st.p[3:]], (0.0, 0.0), st.move_line, st.path)
            )
        _dequeue(st)
        _set_endpoint(st, *mid)
    elif concave:
        if front is None or front.center is None:  # line to line
            half = (beta + math.pi) / 2.0
            if half == 0.0:
                raise st.error(
                    block, "Zero degree inside corner is invalid for cutter compensation"
                )
            retreat = r / math.tan(half)
            m = (cx + retreat * math.cos(theta + gamma), cy + retreat * math.sin(theta + gamma))
            _move_endpoint_and_flush(st, block, *m)
        else:  # arc to line
            m = _arc_to_line(st, block, front, px, py, opx, opy)
            _move_endpoint_and_flush(st, block, *m)
    else:  # straight on, or a tangent arc to line
        _dequeue(st)
        _set_endpoint(st, cx, cy)
    _hold(st, Held(motion == 0, end, (px - opx, py - opy), st.move_line, st.path, feed, time))
    st.p = end
    c.prog = list(target)


def _front(st: Setup) -> Held | None:
    c = st.cutter
    return c.queue[0] if c.queue and isinstance(c.queue[0], Held) else None


def _arc_to_line(st: Setup, block, prev: Held, px, py, opx, opy) -> tuple[float, float]:
    """Where a held compensated arc meets the offset of a line at a concave corner."""
    c = st.cutter
    r = c.radius
    assert prev.center is not None
    c1, c2 = prev.center
    oldrad = math.hypot(c2 - prev.end[1], c1 - prev.end[0])
    base = math.atan2(py - opy, px - opx)
    theta = base + math.pi / 2 if prev.turn > 0 else base - math.pi / 2
    phi = math.atan2(c2 - opy, c1 - opx)
    inside = _inside(c.side, prev.turn)
    uncomp = oldrad + r if inside else oldrad - r
    d = uncomp * math.cos(theta - phi)
    message = (
        "Arc to straight motion makes a corner the compensated tool can't fit in without gouging"
    )
    if inside:
        ratio = (d - r) / oldrad
        if not -1.0 <= ratio <= 1.0:
            raise st.error(block, message)
        sign = -1.0 if prev.turn > 0 else 1.0
    else:
        ratio = (d + r) / oldrad
        if not -1.0 <= ratio <= 1.0:
            raise st.error(block, message)
        sign = 1.0 if prev.turn > 0 else -1.0
    angle = sign * math.acos(ratio) + theta + math.pi
    return c1 + oldrad * math.cos(angle), c2 + oldrad * math.sin(angle)


# -- arcs ------------------------------------------------------------------------------


def arc(st: Setup, block: Block, motion: int, turns: int) -> None:
    """A G2/G3 with compensation on (XY plane)."""
    c = st.cutter
    if c.radius <= 0.0:  # as for a straight move
        moves.arc(st, block, motion, turns)
        c.prog = list(st.p)
        return
    feed, time = moves.rate(st, block, "arc")
    target = moves.target_of(st, block)
    c.rate = 0.0
    if time is not None:
        c.rate = _arc_rate(st, block, motion, turns, target, time)
    if c.first:
        _entry_arc(st, block, motion, turns, target, feed, time)
    else:
        _arc(st, block, motion, turns, target, feed, time)


def _arc_rate(st: Setup, block, motion, turns, target, time) -> float:
    """G93: the programmed arc's speed, its length over its time."""
    c = st.cutter
    base = c.prog if not c.first and c.prog is not None else st.p
    (cx, cy), turn = _center(st, block, motion, (base[0], base[1]), (target[0], target[1]), turns)
    sweep = find_turn(base[0], base[1], cx, cy, turn, target[0], target[1])
    radius = math.hypot(base[0] - cx, base[1] - cy)
    length = math.hypot(radius * sweep, target[2] - base[2])
    return max(length, 0.1 / 60 * time) / time


def _center(st: Setup, block, motion, start, end, turns) -> tuple[tuple[float, float], int]:
    """The programmed arc's centre and signed turn (LinuxCNC's arc_data_r/_ijk)."""
    c = st.cutter
    w = block.words
    inches = st.scale != 1.0
    clockwise = motion == 20
    try:
        if "r" in w:
            if abs(w["r"]) <= c.radius * (1 - 1e-12) and _inside(c.side, -1 if clockwise else 1):
                raise arcs.ArcError("Tool radius not less than arc radius with comp")
            center = arcs.center_from_radius(start, end, w["r"], clockwise, inches)
        else:
            i, j = w.get("i", 0.0), w.get("j", 0.0)
            center = (i, j) if st.arc_absolute else (start[0] + i, start[1] + j)
            center = arcs.center_from_offsets(start, end, center, inches, "XY")
    except arcs.ArcError as exc:
        raise st.error(block, str(exc), "R" if "r" in w else "G") from None
    return center, (-turns if clockwise else turns)


def _entry_arc(st: Setup, block, motion, turns, target, feed, time) -> None:
    c = st.cutter
    r = c.radius
    cx, cy = st.p[0], st.p[1]
    ex, ey = target[0], target[1]
    if math.hypot(ex - cx, ey - cy) <= r * (1.0 - 1e-12):
        raise st.error(
            block, "Radius of cutter compensation entry arc is not greater than the tool radius"
        )
    (ccx, ccy), turn = _center(st, block, motion, (cx, cy), (ex, ey), turns)
    if (
        "r" not in block.words
        and math.hypot(ccx - cx, ccy - cy) <= r * (1 - 1e-12)
        and _inside(c.side, turn)
    ):
        raise st.error(block, "Tool radius not less than arc radius with comp")
    if _inside(c.side, turn):
        gamma = math.atan2(ccy - ey, ccx - ex)
    else:
        gamma = math.atan2(ey - ccy, ex - ccx)
    c.first = False
    c.prog = list(target)
    end = list(target)
    end[0] = ex + r * math.cos(gamma)
    end[1] = ey + r * math.sin(gamma)
    b_len = math.hypot(cy - end[1], cx - end[0]) / 2.0
    ab = math.atan2(ccy - end[1], ccx - end[0])
    a_ang = math.atan2(cy - end[1], cx - end[0]) - ab
    if abs(math.cos(a_ang)) < 0.0001:
        raise st.error(block, "Tool radius not less than arc radius with comp")
    c_len = b_len / math.cos(a_ang)
    center = (end[0] + c_len * math.cos(ab), end[1] + c_len * math.sin(ab))
    _hold(st,
        Held(
            False, end, (0.0, 0.0), st.move_line, st.path, feed, time, center, turn,
            find_turn(cx, cy, *center, turn, end[0], end[1]),
        )
    )  # fmt: skip
    st.p = end


def _arc(st: Setup, block, motion, turns, target, feed, time) -> None:
    c = st.cutter
    r = c.radius
    assert c.prog is not None
    opx, opy = c.prog[0], c.prog[1]
    cx, cy, cz = st.p[0], st.p[1], st.p[2]
    ex, ey = target[0], target[1]
    (ccx, ccy), turn = _center(st, block, motion, (opx, opy), (ex, ey), turns)
    left = c.side == "left"
    arc_radius = math.hypot(ccx - ex, ccy - ey)
    theta = math.atan2(cy - opy, cx - opx)
    theta = theta - math.pi / 2 if left else theta + math.pi / 2
    delta = math.atan2(ccy - opy, ccx - opx)
    alpha = delta - math.pi / 2 if motion == 30 else delta + math.pi / 2
    beta = theta - alpha if left else alpha - theta
    if beta > 1.5 * math.pi:
        beta -= 2 * math.pi
    elif beta < -math.pi / 2:
        beta += 2 * math.pi
    inside = (left and motion == 30) or (not left and motion == 20)
    if inside:
        gamma = math.atan2(ccy - ey, ccx - ex)
        if arc_radius <= r * (1 - 1e-12):
            raise st.error(block, "Tool radius not less than arc radius with comp")
    else:
        gamma = math.atan2(ey - ccy, ex - ccx)
        delta += math.pi
    end = list(target)
    end[0] = ex + r * math.cos(gamma)
    end[1] = ey + r * math.sin(gamma)
    center = (ccx, ccy)
    sweep = find_turn(opx, opy, ccx, ccy, turn, ex, ey)
    main = Held(False, end, (0.0, 0.0), st.move_line, st.path, feed, time, center, turn, sweep)
    front = _front(st)
    if (
        beta < -SMALL
        or beta > math.pi + SMALL
        or (abs(beta - math.pi) < SMALL and not _inside(c.side, turn))
    ):  # concave
        if front is None or front.center is None:
            m = _line_to_arc(st, block, turn, arc_radius, theta, beta, center)
        else:
            m = _arc_to_arc(st, block, front, turn, arc_radius, center)
        _move_endpoint_and_flush(st, block, *m)
        _hold(st, main)
    elif beta > SMALL:  # convex: an arc round the corner, then the arc
        mid = (opx + r * math.cos(delta), opy + r * math.sin(delta))
        _dequeue(st)
        _hold(st,
            Held(
                False, [mid[0], mid[1], cz, *st.p[3:]], (0.0, 0.0), st.move_line, st.path,
                feed, time, (opx, opy), -1 if left else 1, 0.0,
            )
        )  # fmt: skip
        _dequeue(st)
        _set_endpoint(st, *mid)
        _hold(st, main)
    else:
        _dequeue(st)
        _set_endpoint(st, cx, cy)
        _hold(st, main)
    c.prog = list(target)
    st.p = end


def _line_to_arc(st: Setup, block, turn, arc_radius, theta, beta, center) -> tuple[float, float]:
    c = st.cutter
    r = c.radius
    cy = arc_radius * math.sin(beta - math.pi / 2)
    message = "Arc move in concave corner cannot be reached by the tool without gouging"
    if _inside(c.side, turn):
        dist = arc_radius - r
        ratio = (cy + r) / dist
        if not -1.0 <= ratio <= 1.0:
            raise st.error(block, message)
        angle = theta + math.asin(ratio) if turn > 0 else theta - math.asin(ratio)
    else:
        dist = arc_radius + r
        ratio = (cy - r) / dist
        if not -1.0 <= ratio <= 1.0:
            raise st.error(block, message)
        angle = (
            theta + math.pi - math.asin(ratio) if turn > 0 else theta + math.pi + math.asin(ratio)
        )
    return center[0] + dist * math.cos(angle), center[1] + dist * math.sin(angle)


def _arc_to_arc(st: Setup, block, prev: Held, turn, arc_radius, center) -> tuple[float, float]:
    c = st.cutter
    r = c.radius
    assert prev.center is not None
    p1, p2 = prev.center
    oldrad = math.hypot(p2 - prev.end[1], p1 - prev.end[0])
    newrad = arc_radius - r if _inside(c.side, turn) else arc_radius + r
    cc = math.hypot(p2 - center[1], p1 - center[0])
    if oldrad == 0 or cc == 0:
        raise st.error(block, "Arc to arc motion is invalid because the arcs have the same center")
    a = (oldrad * oldrad + cc * cc - newrad * newrad) / (2 * oldrad * cc)
    if not -1.0 <= a <= 1.0:
        raise st.error(
            block,
            "Arc to arc motion makes a corner the compensated tool can't fit in without gouging",
        )
    pullback = math.acos(a)
    cc_dir = math.atan2(center[1] - p2, center[0] - p1)
    if _inside(c.side, prev.turn):
        direction = cc_dir + pullback if turn > 0 else cc_dir - pullback
    else:
        direction = cc_dir - pullback if turn > 0 else cc_dir + pullback
    return p1 + oldrad * math.cos(direction), p2 + oldrad * math.sin(direction)


def _held_length(q: Held) -> float:
    """How long a held move is, from its start to its (possibly moved) end."""
    assert q.start is not None
    sx, sy, sz = q.start
    if q.center is None:
        return math.dist((sx, sy, sz), q.end[:3])
    cx, cy = q.center
    sweep = find_turn(sx, sy, cx, cy, q.turn, q.end[0], q.end[1])
    radius = math.hypot(sx - cx, sy - cy)
    return math.hypot(radius * sweep, q.end[2] - sz)


def _inside(side: str | None, turn: int) -> bool:
    """LinuxCNC's TOOL_INSIDE_ARC: the tool runs on the concave side of the arc."""
    return (side == "left" and turn > 0) or (side == "right" and turn < 0)


def find_turn(x1: float, y1: float, cx: float, cy: float, turn: int, x2: float, y2: float) -> float:
    """The signed sweep (rad, counterclockwise positive) of an arc of ``turn`` turns."""
    if turn == 0:
        return 0.0
    a = math.atan2(y1 - cy, x1 - cx)
    b = math.atan2(y2 - cy, x2 - cx)
    if turn > 0:
        if b <= a:
            b += 2 * math.pi
        return (b - a) + (turn - 1) * 2 * math.pi
    if a <= b:
        a += 2 * math.pi
    return (b - a) + (turn + 1) * 2 * math.pi
