"""How far the workspace reaches along each axis, and the limit that stops it there.

The extreme along +x is the largest x of a boundary point: over the lines along x,
the end of the chord that holds the extreme grid node, as a function of the
line's y and z. A compass search on y and z from that node's line maximises it,
each end found by marching out by h and bisecting to the tolerance; the limit
broken just beyond the end is the one that binds on that face. (A search from the
extreme node finds the extreme of the part of the boundary near it: a second,
farther lobe narrower than the grid would be missed.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .grid import FINER, Grid, bisect, central
from .margins import Evaluator

FACES = ("-x", "+x", "-y", "+y", "-z", "+z")


@dataclass(frozen=True)
class Extreme:
    """The workspace's reach along one face's direction: ``value`` (mm), the boundary
    ``point`` (3,) there and the ``code`` of the limit that binds."""

    value: float
    point: NDArray[np.float64]
    code: int


def extremes(
    ev: Evaluator, grid: Grid, inside: NDArray[np.bool_], tolerance: float
) -> dict[str, Extreme]:
    """The extreme of each face, keyed "-x", "+x", … (see :data:`FACES`)."""
    nodes = np.argwhere(inside)[:, ::-1]  # (ix, iy, iz)
    out = {}
    for face in FACES:
        axis = "xyz".index(face[1])
        sign = 1.0 if face[0] == "+" else -1.0
        key = sign * nodes[:, axis]
        best = nodes[key == key.max()]
        start = grid.origin + grid.h * central(best)
        out[face] = _search(ev, grid.h, start, axis, sign, tolerance)
    return out


def _search(
    ev: Evaluator, h: float, start: NDArray[np.float64], axis: int, sign: float, tolerance: float
) -> Extreme:
    """Compass search over the other two coordinates for the farthest chord end."""
    rest = [k for k in range(3) if k != axis]
    c0 = float(start[axis])

    def reach(uv: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], int]:
        p = np.empty(3)
        p[rest[0]], p[rest[1]] = uv
        p[axis] = c0
        if ev(p[None])[0][0] < 0.0:
            return -np.inf, p, -1
        inner = p.copy()
        while True:
            outer = inner.copy()
            outer[axis] += sign * h
            m, c = ev(outer[None])
            if m[0] < 0.0:
                break
            inner = outer
        pt, code = bisect(ev, inner[None], outer[None], tolerance / FINER, c)
        return sign * float(pt[0, axis]), pt[0], int(code[0])

    uv = start[rest].astype(np.float64)
    best = reach(uv)
    step = h
    moves = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    while step >= tolerance / 2:
        tried = [(reach(uv + step * d), d) for d in moves]
        (value, point, code), d = max(tried, key=lambda t: t[0][0])
        if value > best[0]:
            best, uv = (value, point, code), uv + step * d
        else:
            step /= 2
    return Extreme(sign * best[0], best[1], best[2])
