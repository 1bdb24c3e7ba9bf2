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
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..canon import Arc, Event, Feed, Move, Rapid
from . import arcs

if TYPE_CHECKING:
    from .interpreter import Block, Interpreter

SMALL = 0.05
"""LinuxCNC's TOLERANCE_CONCAVE_CORNER (rad): corners this close to straight need no arc."""
_BYPASS = frozenset(("message", "debug"))
"""Events LinuxCNC issues at once even while a move is held (MESSAGE is not queued)."""


@dataclass
class _Held:
    """A compensated move held back: a straight move (``center`` None) with its
    programmed direction, or an arc with its centre, turn and original sweep; all in
    program coordinates."""

    rapid: bool
    end: list[float]
    direction: tuple[float, float]
    line: int
    path: object
    feed: float | None = None
    time: float | None = None
    center: tuple[float, float] | None = None
    turn: int = 0
    sweep: float = 0.0
    start: tuple[float, float, float] | None = None
    rate: float = 0.0  # G93: the programmed move's speed (program units/s), kept when moved


class Compensation:
    """The compensation state of one run, and the moves it holds back."""

    def __init__(self, it: Interpreter) -> None:
        self.it = it
        self.side: str | None = None  # "left", "right", or None when off
        self.radius = 0.0  # program units
        self.first = True
        self.prog: list[float] | None = None  # the programmed point, while on
        self.queue: list[_Held | Move] = []
        self.endpoint: tuple[float, float] | None = None
        self.arc_not_allowed = False
        self._rate = 0.0

    @property
    def code(self) -> int:
        """400, 410 or 420: LinuxCNC's #<_ccomp>."""
        return {None: 400, "left": 410, "right": 420}[self.side]

    def programmed(self) -> list[float] | None:
        """The programmed point moves are measured from, while it differs from the
        tool's (after the entry move)."""
        return self.prog if self.side is not None and not self.first else None

    # -- output ------------------------------------------------------------------

    def emit(self, move: Move) -> None:
        """A canonical move or event out, after the moves held back."""
        if self.queue and not (type(move) is Event and move.name in _BYPASS):
            self.queue.append(move)
        else:
            self.it._out.append(move)

    def flush(self) -> list[Move]:
        """What is held, out now (at the end of the program)."""
        self._dequeue()
        out = list(self.it._out)
        self.it._out.clear()
        return out

    def end_program(self) -> None:
        """M2/M30: the held moves go out as they are, and compensation is off."""
        self._dequeue()
        self.side = None
        self.first = True
        self.prog = None

    def _dequeue(self) -> None:
        self.endpoint = None
        queue, self.queue = self.queue, []
        out = self.it._out
        for q in queue:
            out.append(self._canon(q) if isinstance(q, _Held) else q)

    def _canon(self, q: _Held) -> Move:
        it = self.it
        end = it.machine(q.end)
        if q.rate and q.start is not None:  # G93: LinuxCNC keeps the programmed rate
            q.time = max(_held_length(q), 1e-9) / q.rate
        if q.center is None:
            if q.rapid:
                return Rapid(q.line, end, q.path)
            return Feed(q.line, end, q.feed, q.time, q.path)
        c = list(q.end)
        c[0], c[1] = q.center
        cm = it.machine(c)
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

    def _hold(self, q: _Held) -> None:
        if self.endpoint is not None:
            q.start = (self.endpoint[0], self.endpoint[1], self.it.p[2])
        q.rate = self._rate
        self.queue.append(q)

    def _set_endpoint(self, x: float, y: float) -> None:
        self.endpoint = (x, y)

    def _move_endpoint_and_flush(self, block: Block, x: float, y: float) -> None:
        """Move the held moves' end to (x, y), refusing what would gouge; then out."""
        inches = self.it.scale != 1.0
        for q in self.queue:
            if not isinstance(q, _Held):
                continue
            if q.center is not None:
                cx, cy = q.center
                r1 = math.hypot(q.end[0] - cx, q.end[1] - cy)
                r2 = math.hypot(x - cx, y - cy)
                if self.endpoint is not None:
                    sweep = find_turn(*self.endpoint, cx, cy, q.turn, x, y)
                else:
                    sweep = 0.0
                if abs(r1 - r2) > 0.01:
                    raise self.it.error(
                        block,
                        "cutter compensation has generated an invalid arc with mismatched "
                        f"radii r1 {r1:f} r2 {r2:f}",
                    )
                slack = 0.001 if inches else 0.0254
                if (
                    q.sweep != 0.0
                    and self.endpoint is not None
                    and abs(sweep) > abs(q.sweep) + slack
                ):
                    raise self.it.error(
                        block,
                        "Arc move in concave corner cannot be reached by the tool without gouging",
                    )
            elif self.endpoint is not None:
                x1, y1 = q.direction
                x2, y2 = x - self.endpoint[0], y - self.endpoint[1]
                if x1 * x2 + y1 * y2 < 0:
                    what = "Straight traverse" if q.rapid else "Straight feed"
                    raise self.it.error(
                        block,
                        f"{what} in concave corner cannot be reached by the tool without gouging",
                    )
            q.end[0], q.end[1] = x, y
        self._dequeue()
        self._set_endpoint(x, y)

    # -- switching on and off ----------------------------------------------------------

    def set_mode(self, block: Block, code: int) -> None:
        """G40, G41, G42, G41.1, G42.1."""
        it = self.it
        if code == 400:
            if self.side is not None and self.radius > 0.0 and not self.first:
                cx, cy = it.p[0], it.p[1]
                self._move_endpoint_and_flush(block, cx, cy)
                self._dequeue()
                assert self.prog is not None
                it.physical = (it.machine(it.p), tuple(it.tlo))
                it.p = list(self.prog)
                self.arc_not_allowed = True
            self.side = None
            self.first = True
            self.prog = None
            return
        if it.plane != 170:
            raise it.error(
                block,
                "Radius compensation only in XY plane here (G18 compensation is for lathes)",
                "G",
            )
        if self.side is not None:
            raise it.error(block, "Cannot turn cutter radius comp on when already on", "G")
        w = block.words
        if code in (411, 421):
            if "d" not in w:
                raise it.error(block, f"G{code // 10}.1 with no D word", "G")
            if "l" in w:
                raise it.error(block, f"G{code // 10}.1 with L word, but plane is not G18", "L")
            radius = w["d"] / 2.0
        else:
            if "d" in w:
                d = w["d"]
                number = int(d + 0.5)
                if abs(number - d) >= 0.0001:
                    raise it.error(
                        block, f"G{code // 10} requires D word to be a whole number", "D"
                    )
                if number < 0:
                    raise it.error(block, "Negative D word tool radius index used", "D")
                tool = it._tool(block, number, "D")
            else:
                tool = it.spindle_tool
            if tool.orientation not in (0, 9):
                raise it.error(block, f"G{code // 10} with lathe tool, but plane is not G18", "G")
            radius = tool.diameter / it.scale / 2.0
        side = "left" if code in (410, 411) else "right"
        if radius < 0.0:
            radius = -radius
            side = "right" if side == "left" else "left"
        self.radius = radius
        self.side = side
        self.first = True
        self.prog = list(it.p)

    # -- straight moves ------------------------------------------------------------------

    def straight(self, block: Block, motion: int, target: list[float]) -> None:
        """A G0/G1 to programmed point ``target`` with compensation on."""
        it = self.it
        self.arc_not_allowed = False
        if self.radius <= 0.0:  # LinuxCNC: a zero radius compensates nothing
            side, self.side = self.side, None
            try:
                it.straight(block, motion, target)
            finally:
                self.side = side
            self.prog = list(it.p)
            return
        feed, time = (None, None) if motion == 0 else it.rate(block, "g1")
        self._rate = 0.0
        if time is not None:
            base = self.prog if not self.first and self.prog is not None else it.p
            length = math.dist(base[:3], target[:3])
            self._rate = max(length, 0.1 / 60 * time) / time
        if self.first:
            self._entry_line(block, motion, target, feed, time)
        else:
            self._line(block, motion, target, feed, time)

    def _entry_line(self, block, motion, target, feed, time) -> None:
        it = self.it
        cx, cy = it.p[0], it.p[1]
        px, py = target[0], target[1]
        if math.hypot(px - cx, py - cy) <= self.radius * (1.0 - 1e-12):
            raise it.error(
                block,
                "Length of cutter compensation entry move is not greater than the tool radius",
            )
        alpha = math.atan2(py - cy, px - cx) + (
            math.pi / 2 if self.side == "left" else -math.pi / 2
        )
        end = list(target)
        end[0] = px + self.radius * math.cos(alpha)
        end[1] = py + self.radius * math.sin(alpha)
        self._set_endpoint(cx, cy)
        self._hold(
            _Held(
                motion == 0,
                end,
                (math.cos(alpha), math.sin(alpha)),
                it.move_line,
                it.path,
                feed,
                time,
            )
        )
        self.first = False
        it.p = list(end)
        self.prog = list(target)

    def _line(self, block, motion, target, feed, time) -> None:
        it = self.it
        cx, cy, cz = it.p[0], it.p[1], it.p[2]
        assert self.prog is not None
        opx, opy = self.prog[0], self.prog[1]
        px, py = target[0], target[1]
        r = self.radius
        end = list(target)
        if px == opx and py == opy:  # no XY motion
            end[0], end[1] = cx, cy
            self._hold(_Held(motion == 0, end, (0.0, 0.0), it.move_line, it.path, feed, time))
            it.p = end
            self.prog = list(target)
            return
        left = self.side == "left"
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
        front = self._front()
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
            self._move_endpoint_and_flush(block, cx, cy)
            if motion == 10:
                self._hold(
                    _Held(
                        False, [mid[0], mid[1], cz, *it.p[3:]], (0.0, 0.0), it.move_line, it.path,
                        feed, time, (opx, opy), -1 if left else 1, 0.0,
                    )
                )  # fmt: skip
            else:
                self._hold(
                    _Held(True, [mid[0], mid[1], cz, *it.p[3:]], (0.0, 0.0), it.move_line, it.path)
                )
            self._dequeue()
            self._set_endpoint(*mid)
        elif concave:
            if front is None or front.center is None:  # line to line
                half = (beta + math.pi) / 2.0
                if half == 0.0:
                    raise it.error(
                        block, "Zero degree inside corner is invalid for cutter compensation"
                    )
                retreat = r / math.tan(half)
                m = (cx + retreat * math.cos(theta + gamma), cy + retreat * math.sin(theta + gamma))
                self._move_endpoint_and_flush(block, *m)
            else:  # arc to line
                m = self._arc_to_line(block, front, px, py, opx, opy)
                self._move_endpoint_and_flush(block, *m)
        else:  # straight on, or a tangent arc to line
            self._dequeue()
            self._set_endpoint(cx, cy)
        self._hold(_Held(motion == 0, end, (px - opx, py - opy), it.move_line, it.path, feed, time))
        it.p = end
        self.prog = list(target)

    def _front(self) -> _Held | None:
        return self.queue[0] if self.queue and isinstance(self.queue[0], _Held) else None

    def _arc_to_line(self, block, prev: _Held, px, py, opx, opy) -> tuple[float, float]:
        """Where a held compensated arc meets the offset of a line at a concave corner."""
        r = self.radius
        assert prev.center is not None
        c1, c2 = prev.center
        oldrad = math.hypot(c2 - prev.end[1], c1 - prev.end[0])
        base = math.atan2(py - opy, px - opx)
        theta = base + math.pi / 2 if prev.turn > 0 else base - math.pi / 2
        phi = math.atan2(c2 - opy, c1 - opx)
        inside = _inside(self.side, prev.turn)
        uncomp = oldrad + r if inside else oldrad - r
        d = uncomp * math.cos(theta - phi)
        message = (
            "Arc to straight motion makes a corner the compensated tool can't fit in "
            "without gouging"
        )
        if inside:
            ratio = (d - r) / oldrad
            if not -1.0 <= ratio <= 1.0:
                raise self.it.error(block, message)
            sign = -1.0 if prev.turn > 0 else 1.0
        else:
            ratio = (d + r) / oldrad
            if not -1.0 <= ratio <= 1.0:
                raise self.it.error(block, message)
            sign = 1.0 if prev.turn > 0 else -1.0
        angle = sign * math.acos(ratio) + theta + math.pi
        return c1 + oldrad * math.cos(angle), c2 + oldrad * math.sin(angle)

    # -- arcs ------------------------------------------------------------------------------

    def arc(self, block: Block, motion: int, turns: int) -> None:
        """A G2/G3 with compensation on (XY plane)."""
        it = self.it
        if self.radius <= 0.0:
            side, self.side = self.side, None
            try:
                it.arc(block, motion)
            finally:
                self.side = side
            self.prog = list(it.p)
            return
        feed, time = it.rate(block, "arc")
        target = it.target(block)
        self._rate = 0.0
        if time is not None:
            self._rate = self._arc_rate(block, motion, turns, target, time)
        if self.first:
            self._entry_arc(block, motion, turns, target, feed, time)
        else:
            self._arc(block, motion, turns, target, feed, time)

    def _arc_rate(self, block, motion, turns, target, time) -> float:
        """G93: the programmed arc's speed, its length over its time."""
        it = self.it
        base = self.prog if not self.first and self.prog is not None else it.p
        (cx, cy), turn = self._center(
            block, motion, (base[0], base[1]), (target[0], target[1]), turns
        )
        sweep = find_turn(base[0], base[1], cx, cy, turn, target[0], target[1])
        radius = math.hypot(base[0] - cx, base[1] - cy)
        length = math.hypot(radius * sweep, target[2] - base[2])
        return max(length, 0.1 / 60 * time) / time

    def _center(self, block, motion, start, end, turns) -> tuple[tuple[float, float], int]:
        """The programmed arc's centre and signed turn (LinuxCNC's arc_data_r/_ijk)."""
        it = self.it
        w = block.words
        inches = it.scale != 1.0
        clockwise = motion == 20
        try:
            if "r" in w:
                if abs(w["r"]) <= self.radius * (1 - 1e-12) and _inside(
                    self.side, -1 if clockwise else 1
                ):
                    raise arcs.ArcError("Tool radius not less than arc radius with comp")
                center = arcs.center_from_radius(start, end, w["r"], clockwise, inches)
            else:
                i, j = w.get("i", 0.0), w.get("j", 0.0)
                center = (i, j) if it.arc_absolute else (start[0] + i, start[1] + j)
                center = arcs.center_from_offsets(start, end, center, inches, "XY")
        except arcs.ArcError as exc:
            raise it.error(block, str(exc), "R" if "r" in w else "G") from None
        return center, (-turns if clockwise else turns)

    def _entry_arc(self, block, motion, turns, target, feed, time) -> None:
        it = self.it
        r = self.radius
        cx, cy = it.p[0], it.p[1]
        ex, ey = target[0], target[1]
        if math.hypot(ex - cx, ey - cy) <= r * (1.0 - 1e-12):
            raise it.error(
                block, "Radius of cutter compensation entry arc is not greater than the tool radius"
            )
        (ccx, ccy), turn = self._center(block, motion, (cx, cy), (ex, ey), turns)
        if (
            "r" not in block.words
            and math.hypot(ccx - cx, ccy - cy) <= r * (1 - 1e-12)
            and _inside(self.side, turn)
        ):
            raise it.error(block, "Tool radius not less than arc radius with comp")
        if _inside(self.side, turn):
            gamma = math.atan2(ccy - ey, ccx - ex)
        else:
            gamma = math.atan2(ey - ccy, ex - ccx)
        self.first = False
        self.prog = list(target)
        end = list(target)
        end[0] = ex + r * math.cos(gamma)
        end[1] = ey + r * math.sin(gamma)
        b_len = math.hypot(cy - end[1], cx - end[0]) / 2.0
        ab = math.atan2(ccy - end[1], ccx - end[0])
        a_ang = math.atan2(cy - end[1], cx - end[0]) - ab
        if abs(math.cos(a_ang)) < 0.0001:
            raise it.error(block, "Tool radius not less than arc radius with comp")
        c_len = b_len / math.cos(a_ang)
        center = (end[0] + c_len * math.cos(ab), end[1] + c_len * math.sin(ab))
        self._hold(
            _Held(
                False, end, (0.0, 0.0), it.move_line, it.path, feed, time, center, turn,
                find_turn(cx, cy, *center, turn, end[0], end[1]),
            )
        )  # fmt: skip
        it.p = end

    def _arc(self, block, motion, turns, target, feed, time) -> None:
        it = self.it
        r = self.radius
        assert self.prog is not None
        opx, opy = self.prog[0], self.prog[1]
        cx, cy, cz = it.p[0], it.p[1], it.p[2]
        ex, ey = target[0], target[1]
        (ccx, ccy), turn = self._center(block, motion, (opx, opy), (ex, ey), turns)
        left = self.side == "left"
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
                raise it.error(block, "Tool radius not less than arc radius with comp")
        else:
            gamma = math.atan2(ey - ccy, ex - ccx)
            delta += math.pi
        end = list(target)
        end[0] = ex + r * math.cos(gamma)
        end[1] = ey + r * math.sin(gamma)
        center = (ccx, ccy)
        sweep = find_turn(opx, opy, ccx, ccy, turn, ex, ey)
        main = _Held(False, end, (0.0, 0.0), it.move_line, it.path, feed, time, center, turn, sweep)
        front = self._front()
        if (
            beta < -SMALL
            or beta > math.pi + SMALL
            or (abs(beta - math.pi) < SMALL and not _inside(self.side, turn))
        ):  # concave
            if front is None or front.center is None:
                m = self._line_to_arc(block, turn, arc_radius, theta, beta, center)
            else:
                m = self._arc_to_arc(block, front, turn, arc_radius, center)
            self._move_endpoint_and_flush(block, *m)
            self._hold(main)
        elif beta > SMALL:  # convex: an arc round the corner, then the arc
            mid = (opx + r * math.cos(delta), opy + r * math.sin(delta))
            self._dequeue()
            self._hold(
                _Held(
                    False, [mid[0], mid[1], cz, *it.p[3:]], (0.0, 0.0), it.move_line, it.path,
                    feed, time, (opx, opy), -1 if left else 1, 0.0,
                )
            )  # fmt: skip
            self._dequeue()
            self._set_endpoint(*mid)
            self._hold(main)
        else:
            self._dequeue()
            self._set_endpoint(cx, cy)
            self._hold(main)
        self.prog = list(target)
        it.p = end

    def _line_to_arc(self, block, turn, arc_radius, theta, beta, center) -> tuple[float, float]:
        r = self.radius
        cy = arc_radius * math.sin(beta - math.pi / 2)
        message = "Arc move in concave corner cannot be reached by the tool without gouging"
        if _inside(self.side, turn):
            dist = arc_radius - r
            ratio = (cy + r) / dist
            if not -1.0 <= ratio <= 1.0:
                raise self.it.error(block, message)
            angle = theta + math.asin(ratio) if turn > 0 else theta - math.asin(ratio)
        else:
            dist = arc_radius + r
            ratio = (cy - r) / dist
            if not -1.0 <= ratio <= 1.0:
                raise self.it.error(block, message)
            angle = (
                theta + math.pi - math.asin(ratio)
                if turn > 0
                else theta + math.pi + math.asin(ratio)
            )
        return center[0] + dist * math.cos(angle), center[1] + dist * math.sin(angle)

    def _arc_to_arc(self, block, prev: _Held, turn, arc_radius, center) -> tuple[float, float]:
        r = self.radius
        assert prev.center is not None
        p1, p2 = prev.center
        oldrad = math.hypot(p2 - prev.end[1], p1 - prev.end[0])
        newrad = arc_radius - r if _inside(self.side, turn) else arc_radius + r
        cc = math.hypot(p2 - center[1], p1 - center[0])
        if oldrad == 0 or cc == 0:
            raise self.it.error(
                block, "Arc to arc motion is invalid because the arcs have the same center"
            )
        a = (oldrad * oldrad + cc * cc - newrad * newrad) / (2 * oldrad * cc)
        if not -1.0 <= a <= 1.0:
            raise self.it.error(
                block,
                "Arc to arc motion makes a corner the compensated tool can't fit in "
                "without gouging",
            )
        pullback = math.acos(a)
        cc_dir = math.atan2(center[1] - p2, center[0] - p1)
        if _inside(self.side, prev.turn):
            direction = cc_dir + pullback if turn > 0 else cc_dir - pullback
        else:
            direction = cc_dir - pullback if turn > 0 else cc_dir + pullback
        return p1 + oldrad * math.cos(direction), p2 + oldrad * math.sin(direction)


def _held_length(q: _Held) -> float:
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
