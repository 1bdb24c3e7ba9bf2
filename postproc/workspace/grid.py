"""The workspace on a grid: where it lies, which nodes are in it, and its exact chords.

The grid is cubic with spacing h over a box found in two passes: the box that the
outer shells allow (each leg's ball of its longest length), sampled coarsely, and
then the box of the coarse nodes inside, grown by a coarse step (and again
wherever a node on the fine box's faces is still inside). Along every grid line
in x, each change between an inside and an outside node is refined by bisection
to a bracket far below the tolerance, so the line's chords (its intervals inside)
are exact to the tolerance; the volume is their lengths summed over the lines,
each standing for an h × h cell of the y-z plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .margins import Evaluator

COARSE = 40
"""Coarse nodes along the longest side of the outer shells' box."""
FINER = 16
"""The chords' brackets end this many times below the tolerance."""


@dataclass(frozen=True)
class Grid:
    """Nodes origin + h·(ix, iy, iz), ix < nx and so on; arrays over nodes are (nz, ny, nx)."""

    origin: NDArray[np.float64]
    h: float
    shape: tuple[int, int, int]  # (nz, ny, nx)

    @classmethod
    def over(cls, lo: NDArray, hi: NDArray, cells: int) -> Grid:
        """A grid whose nodes cover [lo, hi] with ``cells`` steps along its longest side."""
        h = float(np.max(hi - lo)) / cells
        n = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(int) + 1, 2)
        return cls(np.asarray(lo, dtype=np.float64), h, (int(n[2]), int(n[1]), int(n[0])))

    def axis(self, k: int) -> NDArray[np.float64]:
        """Node coordinates along x (0), y (1) or z (2)."""
        return self.origin[k] + self.h * np.arange(self.shape[2 - k])

    def nodes(self) -> NDArray[np.float64]:
        """Every node (N, 3), x fastest."""
        z, y, x = np.meshgrid(self.axis(2), self.axis(1), self.axis(0), indexing="ij")
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)

    def nodes_at(self, flat: NDArray[np.int64]) -> NDArray[np.float64]:
        """The nodes (m, 3) at flat indices into the (nz, ny, nx) arrays."""
        iz, iy, ix = np.unravel_index(flat, self.shape)
        return self.origin + self.h * np.stack([ix, iy, iz], axis=1)


def central(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point (3,) of points (m, 3) nearest their mean (city-block): where a search
    among them starts."""
    return points[np.argmin(np.abs(points - points.mean(axis=0)).sum(axis=1))]


def shells_box(ev: Evaluator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The box that every leg's longest reach allows at every orientation."""
    C = ev.orientations.packed[:, 9:27].reshape(-1, 3)
    r = ev.limits.max_length
    return C.max(axis=0) - r, C.min(axis=0) + r


def locate(ev: Evaluator, cells: int) -> tuple[Grid, NDArray[np.bool_], NDArray[np.int64]] | None:
    """The fine grid around the workspace, its nodes' membership and the code of the
    limit each outside node breaks; None if no coarse node is inside."""
    lo, hi = shells_box(ev)
    if np.any(hi <= lo):
        return None
    coarse = Grid.over(lo, hi, COARSE)
    inside = ev.inside(coarse.nodes()).reshape(coarse.shape)
    if not inside.any():
        return None
    k = np.argwhere(inside)  # (iz, iy, ix)
    step = coarse.h
    lo = coarse.origin + step * k.min(axis=0)[::-1] - step
    hi = coarse.origin + step * k.max(axis=0)[::-1] + step
    for _ in range(8):
        grid = Grid.over(lo, hi, cells)
        margin, code = ev(grid.nodes())
        inside = (margin >= 0.0).reshape(grid.shape)
        grow = _touching(inside)
        if not grow.any():
            return grid, inside, code.reshape(grid.shape)
        extent = hi - lo
        lo = lo - 0.25 * extent * grow[0]
        hi = hi + 0.25 * extent * grow[1]
    raise RuntimeError("the workspace keeps reaching the grid's faces")  # pragma: no cover


def _touching(inside: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(2, 3): whether any node on the low / high face of x, y, z is inside."""
    out = np.zeros((2, 3), dtype=bool)
    for k, ax in enumerate((2, 1, 0)):
        out[0, k] = inside.take(0, axis=ax).any()
        out[1, k] = inside.take(-1, axis=ax).any()
    return out


@dataclass
class Crossings:
    """Boundary points where grid lines along one axis cross it: ``points`` (m, 3) within the
    tolerance / FINER of the boundary, ``code`` (m,) the limit outside, ``entering``
    (m,) whether the line enters the workspace there (going up the axis) and ``line``
    (m,) the line's index among the grid's lines along that axis."""

    points: NDArray[np.float64]
    code: NDArray[np.int64]
    entering: NDArray[np.bool_]
    line: NDArray[np.int64]


def bisect(
    ev: Evaluator, inner: NDArray[np.float64], outer: NDArray[np.float64], width: float, code0
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Points between inside points ``inner`` and outside points ``outer`` (m, 3) within
    ``width`` of the boundary, each with the code of the limit its last outside point
    broke (``code0`` at ``outer``)."""
    a, b = inner.copy(), outer.copy()
    code = np.asarray(code0, dtype=np.int64).copy()
    span = float(np.max(np.linalg.norm(b - a, axis=1))) if len(a) else 0.0
    while span > width:
        mid = 0.5 * (a + b)
        margin, c = ev(mid)
        ok = margin >= 0.0
        a[ok] = mid[ok]
        b[~ok] = mid[~ok]
        code[~ok] = c[~ok]
        span *= 0.5
    return 0.5 * (a + b), code


def crossings(
    ev: Evaluator, grid: Grid, inside: NDArray[np.bool_], axis: int, tolerance: float,
    code: NDArray[np.int64] | None = None,
) -> Crossings:  # fmt: skip
    """The refined crossings of every grid line along ``axis`` (0 = x)."""
    moved = np.moveaxis(inside, 2 - axis, -1)  # lines last
    lines = moved.reshape(-1, moved.shape[-1])
    li, k = np.nonzero(lines[:, 1:] != lines[:, :-1])
    entering = ~lines[li, k]
    shape = moved.shape[:-1]
    other = np.unravel_index(li, shape)  # indices of the two other axes, slowest first
    idx = np.zeros((len(li), 3), dtype=np.int64)  # (iz, iy, ix)
    rest = [a for a in (0, 1, 2) if a != 2 - axis]
    idx[:, rest[0]], idx[:, rest[1]] = other
    lo_idx, hi_idx = idx.copy(), idx.copy()
    lo_idx[:, 2 - axis], hi_idx[:, 2 - axis] = k, k + 1
    lo = grid.origin + grid.h * lo_idx[:, ::-1]
    hi = grid.origin + grid.h * hi_idx[:, ::-1]
    inner = np.where(entering[:, None], hi, lo)
    outer = np.where(entering[:, None], lo, hi)
    if code is None:
        code0 = ev(outer)[1]
    else:
        out_idx = np.where(entering[:, None], lo_idx, hi_idx)
        code0 = code[out_idx[:, 0], out_idx[:, 1], out_idx[:, 2]]
    pts, codes = bisect(ev, inner, outer, tolerance / FINER, code0)
    return Crossings(pts, codes, entering, li)


def chord_volume(grid: Grid, x: Crossings) -> float:
    """The volume from the x-lines' crossings: each line's entering and leaving points
    pair up in order; their lengths summed, times h²."""
    order = np.lexsort((x.points[:, 0], x.line))
    enter = x.entering[order]
    pos = x.points[order, 0]
    if len(pos) % 2 or np.any(enter[0::2] != True) or np.any(enter[1::2]):  # noqa: E712
        raise AssertionError("unpaired crossings")  # pragma: no cover - grid faces are outside
    return float(np.sum(pos[1::2] - pos[0::2]) * grid.h * grid.h)
