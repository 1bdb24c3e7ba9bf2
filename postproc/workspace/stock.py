"""What stock fits: the largest axis-aligned box and the largest upright cylinder inside.

Both are found on the grid's full cells (a cell whose eight nodes are inside) and
then grown continuously. For every run of layers z0..z1, the cells full in all of
them form a plane mask; its largest rectangle (the histogram method, one row at a
time) and its largest inscribed disc (the exact squared distance transform,
separable in two passes) give the best box and cylinder over those layers, and
the best of all runs wins (volume). Each face of the winner is then pushed out by
bisection, to the tolerance, while the new face and the strip it sweeps stay
inside at samples h/2 apart; the cylinder's radius likewise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..runtime.compiled import compiled
from .grid import Grid
from .margins import Evaluator


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: ``low`` and ``high`` corners (3,), mm."""

    low: NDArray[np.float64]
    high: NDArray[np.float64]

    @property
    def center(self) -> NDArray[np.float64]:
        return 0.5 * (self.low + self.high)

    @property
    def size(self) -> NDArray[np.float64]:
        return self.high - self.low


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder: ``center`` (3,) at mid height, ``radius`` and ``height``, mm."""

    center: NDArray[np.float64]
    radius: float
    height: float


def full_cells(inside: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(nz−1, ny−1, nx−1): the cells whose eight corner nodes are all inside."""
    f = inside[:-1] & inside[1:]
    f = f[:, :-1] & f[:, 1:]
    return f[:, :, :-1] & f[:, :, 1:]


def largest_box(ev: Evaluator, grid: Grid, inside: NDArray[np.bool_], tolerance: float) -> Box:
    """The largest box found (volume), grown to the tolerance."""
    cells = np.ascontiguousarray(full_cells(inside))
    best = np.zeros(7, dtype=np.int64)  # volume, z0, z1, y0, y1, x0, x1
    _box_search(cells, best)
    if best[0] == 0:
        return Box(np.zeros(3), np.zeros(3))
    _, z0, z1, y0, y1, x0, x1 = best
    low = grid.origin + grid.h * np.array([x0, y0, z0], dtype=np.float64)
    high = grid.origin + grid.h * np.array([x1 + 1, y1 + 1, z1 + 1], dtype=np.float64)
    for _ in range(2):
        for axis in range(3):
            for sign in (-1.0, 1.0):
                low, high = _grow_box(ev, low, high, axis, sign, grid.h, tolerance)
    return Box(low, high)


def _grow_box(
    ev: Evaluator, low: NDArray, high: NDArray, axis: int, sign: float, h: float, tol: float
) -> tuple[NDArray, NDArray]:
    """Push one face out (``sign`` −1: the low face) as far as the box stays inside."""

    def fits(delta: float) -> bool:
        lo, hi = low.copy(), high.copy()
        if sign > 0:
            hi[axis] += delta
        else:
            lo[axis] -= delta
        new = hi[axis] if sign > 0 else lo[axis]
        old = high[axis] if sign > 0 else low[axis]
        pts = [_face(lo, hi, axis, new, h)]
        for level in np.linspace(old, new, 3)[1:]:
            pts.append(_ring(lo, hi, axis, level, h))
        return bool(ev.inside(np.vstack(pts)).all())

    good = _grow(fits, h, tol)
    low, high = low.copy(), high.copy()
    if sign > 0:
        high[axis] += good
    else:
        low[axis] -= good
    return low, high


def _face(lo: NDArray, hi: NDArray, axis: int, at: float, h: float) -> NDArray:
    """Samples at most h/2 apart over the box's face normal to ``axis`` at ``at``."""
    a, b = [k for k in range(3) if k != axis]
    u = np.linspace(lo[a], hi[a], max(math.ceil((hi[a] - lo[a]) / (h / 2)), 1) + 1)
    v = np.linspace(lo[b], hi[b], max(math.ceil((hi[b] - lo[b]) / (h / 2)), 1) + 1)
    U, V = np.meshgrid(u, v, indexing="ij")
    p = np.empty((U.size, 3))
    p[:, a], p[:, b], p[:, axis] = U.ravel(), V.ravel(), at
    return p


def _ring(lo: NDArray, hi: NDArray, axis: int, at: float, h: float) -> NDArray:
    """Samples at most h/2 apart around the box's section normal to ``axis`` at ``at``."""
    a, b = [k for k in range(3) if k != axis]
    edges = []
    for k, other in ((a, b), (b, a)):
        t = np.linspace(lo[k], hi[k], max(math.ceil((hi[k] - lo[k]) / (h / 2)), 1) + 1)
        for end in (lo[other], hi[other]):
            p = np.empty((len(t), 3))
            p[:, k], p[:, other], p[:, axis] = t, end, at
            edges.append(p)
    return np.vstack(edges)


@compiled(nogil=True)
def _box_search(cells, best):  # pragma: no cover - compiled
    """The largest box of full cells into best: (volume, z0, z1, y0, y1, x0, x1)."""
    nz, ny, nx = cells.shape
    acc = np.empty((ny, nx), dtype=np.bool_)
    heights = np.empty(nx, dtype=np.int64)
    stack = np.empty(nx + 1, dtype=np.int64)
    for z0 in range(nz):
        acc[:, :] = cells[z0]
        for z1 in range(z0, nz):
            if z1 > z0:
                _narrow(acc, cells[z1])
            layers = z1 - z0 + 1
            heights[:] = 0
            found = False
            for y in range(ny):
                for x in range(nx):
                    heights[x] = heights[x] + 1 if acc[y, x] else 0
                    found = found or acc[y, x]
                top = 0  # largest rectangle under the histogram ending at row y
                for x in range(nx + 1):
                    hx = heights[x] if x < nx else 0
                    while top > 0 and heights[stack[top - 1]] >= hx:
                        hgt = heights[stack[top - 1]]
                        top -= 1
                        left = stack[top - 1] + 1 if top > 0 else 0
                        vol = hgt * (x - left) * layers
                        if vol > best[0]:
                            best[0], best[1], best[2] = vol, z0, z1
                            best[3], best[4], best[5], best[6] = y - hgt + 1, y, left, x - 1
                    stack[top] = x
                    top += 1
            if not found:
                break


def largest_cylinder(
    ev: Evaluator, grid: Grid, inside: NDArray[np.bool_], tolerance: float
) -> Cylinder:
    """The largest upright cylinder found (volume), grown to the tolerance."""
    cells = np.ascontiguousarray(full_cells(inside))
    best = np.zeros(6)  # volume (cells³), z0, z1, cy, cx, radius (cells)
    _cylinder_search(cells, best)
    if best[0] <= 0:
        return Cylinder(np.zeros(3), 0.0, 0.0)
    _, z0, z1, cy, cx, r = best
    h = grid.h
    center = grid.origin + h * np.array([cx + 0.5, cy + 0.5, 0.0])
    bottom, top = grid.origin[2] + h * z0, grid.origin[2] + h * (z1 + 1)
    radius = r * h
    radius += _grow(lambda d: _cylinder_fits(ev, center, radius + d, bottom, top, h), h, tolerance)
    for _ in range(2):
        top += _grow(lambda d, t=top: _disc_fits(ev, center, radius, t, t + d, h), h, tolerance)
        bottom -= _grow(
            lambda d, b=bottom: _disc_fits(ev, center, radius, b - d, b, h), h, tolerance
        )
    c = np.array([center[0], center[1], 0.5 * (bottom + top)])
    return Cylinder(c, float(radius), float(top - bottom))


def _grow(fits, h: float, tol: float) -> float:
    """The largest push out (≥ 0) that ``fits``, by doubling from h and then bisection."""
    good, bad = 0.0, h
    while fits(bad):
        good, bad = bad, 2 * bad
    while bad - good > tol / 2:
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if fits(mid) else (good, mid)
    return good


def _circle(center: NDArray, radius: float, z: float, h: float) -> NDArray:
    n = max(math.ceil(2 * math.pi * radius / (h / 2)), 8)
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.stack(
        [center[0] + radius * np.cos(a), center[1] + radius * np.sin(a), np.full(n, z)], 1
    )


def _cylinder_fits(ev: Evaluator, center, radius, bottom, top, h) -> bool:
    zs = np.linspace(bottom, top, max(math.ceil((top - bottom) / (h / 2)), 1) + 1)
    return bool(ev.inside(np.vstack([_circle(center, radius, z, h) for z in zs])).all())


def _disc_fits(ev: Evaluator, center, radius, bottom, top, h) -> bool:
    """The slab between bottom and top: its rim at three levels and the discs at its ends."""
    rings = [_circle(center, radius, z, h) for z in np.linspace(bottom, top, 3)]
    for z in (bottom, top):
        for r in np.arange(h / 2, radius, h / 2):
            rings.append(_circle(center, r, z, h))
        rings.append(np.array([[center[0], center[1], z]]))
    return bool(ev.inside(np.vstack(rings)).all())


@compiled(nogil=True)
def _cylinder_search(cells, best):  # pragma: no cover - compiled
    """The largest cylinder of full cells into best: (volume, z0, z1, cy, cx, radius),
    the radius in cells, certain to clear every cell that is not full."""
    nz, ny, nx = cells.shape
    acc = np.empty((ny, nx), dtype=np.bool_)
    d2 = np.empty((ny, nx))
    big = float(nx * nx + ny * ny) + 1.0
    for z0 in range(nz):
        acc[:, :] = cells[z0]
        for z1 in range(z0, nz):
            if z1 > z0:
                _narrow(acc, cells[z1])
            _distance2(acc, big, d2)
            top, ty, tx = 0.0, 0, 0
            for y in range(ny):
                for x in range(nx):
                    if d2[y, x] > top:
                        top, ty, tx = d2[y, x], y, x
            r = math.sqrt(top) - math.sqrt(0.5)  # to the nearest cell not full, clear of it
            if r <= 0.0:
                break
            vol = math.pi * r * r * (z1 - z0 + 1)
            if vol > best[0]:
                best[0], best[1], best[2], best[3], best[4], best[5] = vol, z0, z1, ty, tx, r


@compiled(inline="always")
def _narrow(acc, layer):  # pragma: no cover - compiled
    """acc &= layer: the cells full in every layer of the run so far."""
    for y in range(acc.shape[0]):
        for x in range(acc.shape[1]):
            acc[y, x] = acc[y, x] and layer[y, x]


@compiled(inline="always")
def _distance2(mask, big, out):  # pragma: no cover - compiled
    """Squared distance (cells) from each cell centre to the nearest cell not in the mask
    (beyond the edge counts as not), by exact 1-D transforms along rows then columns."""
    ny, nx = mask.shape
    n = max(nx, ny) + 2
    f = np.empty(n)
    g = np.empty(n)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1)
    for y in range(ny):
        for x in range(nx + 2):  # padded: cells −1 and nx are outside
            f[x] = 0.0 if x == 0 or x == nx + 1 or not mask[y, x - 1] else big
        _transform(f, nx + 2, g, v, z)
        for x in range(nx):
            out[y, x] = g[x + 1]
    for x in range(nx):
        for y in range(ny + 2):
            f[y] = 0.0 if y == 0 or y == ny + 1 else out[y - 1, x]
        _transform(f, ny + 2, g, v, z)
        for y in range(ny):
            out[y, x] = g[y + 1]


@compiled(inline="always")
def _transform(f, n, d, v, z):  # pragma: no cover - compiled
    """Felzenszwalb and Huttenlocher's 1-D squared distance transform of f[:n] into d."""
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for q in range(1, n):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        d[q] = (q - v[k]) * (q - v[k]) + f[v[k]]
