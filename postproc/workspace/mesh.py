"""The workspace's boundary as a closed triangle mesh, and binary STL in and out.

Marching tetrahedra on the grid: each cube splits into the six tetrahedra of
Kuhn's triangulation (the paths from its corner 000 to 111 along the axes), which
agree across every face, so the surface has no cracks and every edge is shared
by two triangles. A tetrahedron with one corner on the other side from the rest
gives one triangle, one with two on each side two; their corners are the exact
crossings of its edges, each found by bisection to the tolerance and shared by
every tetrahedron on that edge. Triangles face out (inside to outside).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..runtime.compiled import compiled
from .grid import FINER, Grid, bisect
from .margins import Evaluator

STEPS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 1, 1]], dtype=np.int64
)
"""The seven edge directions of Kuhn's triangulation (x, y, z)."""
PATHS = np.array(list(itertools.permutations(range(3))), dtype=np.int64)
"""The six tetrahedra of a cube, as the order its path takes the axes."""


def mesh(
    ev: Evaluator, grid: Grid, inside: NDArray[np.bool_], tolerance: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (v, 3) and outward triangles (t, 3) of the boundary of the inside nodes."""
    nz, ny, nx = grid.shape
    ids = np.full((7, nz, ny, nx), -1, dtype=np.int64)
    inner, outer = [], []
    count = 0
    for t, (sx, sy, sz) in enumerate(STEPS):
        a = inside[: nz - sz, : ny - sy, : nx - sx]
        b = inside[sz:, sy:, sx:]
        k = np.argwhere(a != b)  # (iz, iy, ix) of the edge's first node
        if not len(k):
            continue
        ids[t][tuple(k.T)] = np.arange(count, count + len(k))
        count += len(k)
        p0 = grid.origin + grid.h * k[:, ::-1]
        p1 = p0 + grid.h * np.array([sx, sy, sz])
        first_in = a[tuple(k.T)][:, None]
        inner.append(np.where(first_in, p0, p1))
        outer.append(np.where(first_in, p1, p0))
    if not count:
        return np.empty((0, 3)), np.empty((0, 3), dtype=np.int64)
    inn, out = np.vstack(inner), np.vstack(outer)
    vertices, _ = bisect(ev, inn, out, tolerance / FINER, np.zeros(len(inn), dtype=np.int64))
    tris = np.empty((12 * count, 3), dtype=np.int64)
    n = _triangles(np.ascontiguousarray(inside), ids, PATHS, tris)
    tris = tris[:n]
    # face out: the normal points the way the surface leaves the inside
    a, b, c = vertices[tris[:, 0]], vertices[tris[:, 1]], vertices[tris[:, 2]]
    normal = np.cross(b - a, c - a)
    toward = (out - inn)[tris[:, 0]]  # inside to outside, along the first corner's edge
    flip = np.einsum("ij,ij->i", normal, toward) < 0
    tris[flip] = tris[flip][:, ::-1]
    return vertices, tris


@compiled(nogil=True)
def _triangles(inside, ids, paths, tris):  # pragma: no cover - compiled
    """The triangles (corner edge ids) of every tetrahedron the boundary cuts; their count."""
    nz, ny, nx = inside.shape
    corner = np.empty((4, 3), dtype=np.int64)
    flag = np.empty(4, dtype=np.bool_)
    n = 0
    for z in range(nz - 1):
        for y in range(ny - 1):
            for x in range(nx - 1):
                for t in range(6):
                    corner[0, 0], corner[0, 1], corner[0, 2] = x, y, z
                    for s in range(3):
                        for c in range(3):
                            corner[s + 1, c] = corner[s, c]
                        corner[s + 1, paths[t, s]] += 1
                    k = 0
                    for s in range(4):
                        flag[s] = inside[corner[s, 2], corner[s, 1], corner[s, 0]]
                        k += flag[s]
                    if k == 0 or k == 4:
                        continue
                    if k == 1 or k == 3:
                        lone = 0
                        for s in range(4):
                            if flag[s] == (k == 1):
                                lone = s
                        e = 0
                        for s in range(4):
                            if s != lone:
                                tris[n, e] = _edge(ids, corner, lone, s)
                                e += 1
                        n += 1
                    else:
                        a0, a1, b0, b1 = -1, -1, -1, -1
                        for s in range(4):
                            if flag[s]:
                                if a0 < 0:
                                    a0 = s
                                else:
                                    a1 = s
                            elif b0 < 0:
                                b0 = s
                            else:
                                b1 = s
                        # the quad a0b0, a0b1, a1b1, a1b0 in order around its rim
                        q0 = _edge(ids, corner, a0, b0)
                        q1 = _edge(ids, corner, a0, b1)
                        q2 = _edge(ids, corner, a1, b1)
                        q3 = _edge(ids, corner, a1, b0)
                        tris[n, 0], tris[n, 1], tris[n, 2] = q0, q1, q2
                        tris[n + 1, 0], tris[n + 1, 1], tris[n + 1, 2] = q0, q2, q3
                        n += 2
    return n


@compiled(inline="always")
def _edge(ids, corner, i, j):  # pragma: no cover - compiled
    """The vertex id on the edge between tetrahedron corners i and j."""
    lo, hi = (i, j) if i < j else (j, i)  # along the path, the later corner is the larger
    dx = corner[hi, 0] - corner[lo, 0]
    dy = corner[hi, 1] - corner[lo, 1]
    dz = corner[hi, 2] - corner[lo, 2]
    if dx + dy + dz == 3:
        t = 6
    elif dx + dy + dz == 1:
        t = 0 if dx else (1 if dy else 2)
    else:
        t = 3 if dz == 0 else (4 if dy == 0 else 5)
    return ids[t, corner[lo, 2], corner[lo, 1], corner[lo, 0]]


def enclosed_volume(vertices: NDArray[np.float64], tris: NDArray[np.int64]) -> float:
    """The volume a closed outward mesh encloses (divergence theorem)."""
    a, b, c = vertices[tris[:, 0]], vertices[tris[:, 1]], vertices[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


_STL = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attr", "<u2")])


def write_stl(
    path: Path, vertices: NDArray[np.float64], tris: NDArray[np.int64], title: str
) -> None:
    """Binary STL, mm, the facets' normals outward."""
    rec = np.zeros(len(tris), dtype=_STL)
    corners = vertices[tris]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    rec["normal"] = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rec["corners"] = corners
    head = title.encode("ascii", "replace")[:80].ljust(80, b" ")
    with open(path, "wb") as f:
        f.write(head)
        f.write(np.uint32(len(tris)).tobytes())
        f.write(rec.tobytes())


def read_stl(path: Path) -> NDArray[np.float32]:
    """The triangles' corners (t, 3, 3) of a binary STL."""
    data = Path(path).read_bytes()
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    return np.frombuffer(data, dtype=_STL, count=n, offset=84)["corners"]
