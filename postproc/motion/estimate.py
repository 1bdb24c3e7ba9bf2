"""A lower bound on a program's duration from its canonical moves, without planning it.

Each move takes at least its length at the fastest speed it may run: a feed move
its length at its feed (or its G93 time), a rapid at the machine's rapid rate,
an arc the length of its sweep (every turn of it, at the smaller of its two radii)
at its feed, a rotary-only move its turn at the rotary rapid rate, a dwell its
seconds. Accelerations only add to
that, so a job whose bound is over a cap is over it for sure; the service refuses
it before any sample is written and measures progress against it.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..canon import Arc, Dwell, Feed, Move, Rapid
from ..machine import Machine


@dataclass
class DurationBound:
    """``total`` s, and ``by_line[k]``: the bound of everything up to and with line k."""

    total: float
    by_line: NDArray[np.float64]

    def remaining(self, line: int) -> float:
        """The bound of what comes after ``line``."""
        k = min(max(line, 0), len(self.by_line) - 1)
        return max(self.total - float(self.by_line[k]), 0.0)

    def of_line(self, line: int) -> float:
        """The bound of ``line`` itself."""
        k = min(max(line, 0), len(self.by_line) - 1)
        return float(self.by_line[k] - (self.by_line[k - 1] if k else 0.0))


def duration_bound(
    machine: Machine, moves: Iterable[Move], start: Iterable[float]
) -> DurationBound:
    """The bound of the moves from ``start`` (machine position, mm and deg)."""
    motion = machine.spec.motion
    rapid = motion.rapid_mm_min / 60.0
    rapid_rot = motion.rapid_deg_min / 60.0
    max_feed = motion.max_feed_mm_min / 60.0
    here = tuple(start)
    per_line = array("d", bytes(8 * 1024))  # by line: its lines bound it, not its moves
    for m in moves:
        cls = type(m)
        t = 0.0
        if cls is Dwell:
            t = m.seconds
        elif cls is Feed or cls is Arc or cls is Rapid:
            end = m.end
            d = _arc_length(here, m) if cls is Arc else math.dist(here[:3], end[:3])
            turn = math.dist(here[3:6], end[3:6])
            if cls is Rapid:
                t = max(d / rapid, turn / rapid_rot)
            elif m.time is not None:
                t = m.time
            else:
                feed = min(m.feed / 60.0, max_feed) if m.feed else max_feed
                t = max(d / feed, turn / rapid_rot)
            here = end
        if t > 0.0:
            line = m.line
            if line >= len(per_line):
                per_line.frombytes(bytes(8 * max(line + 1 - len(per_line), len(per_line))))
            per_line[line] += t
    used = np.flatnonzero(per_line)
    if not len(used):
        return DurationBound(0.0, np.zeros(1))
    by_line = np.cumsum(per_line[: used[-1] + 1])
    return DurationBound(float(by_line[-1]), by_line)


_PLANE_AXES = {"XY": (0, 1, 2), "ZX": (2, 0, 1), "YZ": (1, 2, 0)}


def _arc_length(here: tuple[float, ...], m: Arc) -> float:
    """A lower bound on the arc's length from ``here``: its sweep (the angle to the end
    in its direction, a whole turn when start and end coincide in the plane, and 360°
    for each further turn) at the smaller radius, with the helical rise beside it."""
    a, b, n = _PLANE_AXES[m.plane]
    ca, cb = m.center[a], m.center[b]
    sa, sb = here[a] - ca, here[b] - cb
    ea, eb = m.end[a] - ca, m.end[b] - cb
    sign = 1.0 if m.direction == "ccw" else -1.0
    sweep = (sign * (math.atan2(eb, ea) - math.atan2(sb, sa))) % (2 * math.pi)
    if sweep < 1e-12 or math.hypot(ea - sa, eb - sb) < 1e-9:
        sweep = 2 * math.pi
    sweep += 2 * math.pi * (m.turns - 1)
    radius = min(math.hypot(sa, sb), math.hypot(ea, eb))
    return math.hypot(radius * sweep, m.end[n] - here[n])
