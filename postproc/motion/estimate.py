"""A lower bound on a program's duration from its canonical moves, without planning it.

Each move takes at least its length at the fastest speed it may run: a feed move
its length at its feed (or its G93 time), a rapid at the machine's rapid rate,
an arc its chord (shorter than the arc) at its feed, a rotary-only move its
turn at the rotary rapid rate, a dwell its seconds. Accelerations only add to
that, so a job whose bound is over a cap is over it for sure; the service refuses
it before any sample is written and measures progress against it.
"""

from __future__ import annotations

import math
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
    lines: list[int] = []
    times: list[float] = []
    for m in moves:
        cls = type(m)
        t = 0.0
        if cls is Dwell:
            t = m.seconds
        elif cls is Feed or cls is Arc or cls is Rapid:
            end = m.end
            d = math.dist(here[:3], end[:3])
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
            lines.append(m.line)
            times.append(t)
    if not lines:
        return DurationBound(0.0, np.zeros(1))
    size = max(lines) + 1
    per_line = np.bincount(np.array(lines), weights=np.array(times), minlength=size)
    by_line = np.cumsum(per_line)
    return DurationBound(float(by_line[-1]), by_line)
