"""G5, G5.1 and G5.2/G5.3 against two implementations written here: the exact curve
(Bernstein form for the splines, the Cox-de Boor basis for NURBS) and LinuxCNC's own
approximation of it (emccanon's NURBS_FEED: four divisions per control point, each a
biarc between curve points with finite-difference tangents).

Our arcs must stay within the tolerance of the exact curve both ways (every arc point
near the curve, every curve point near the arcs), and LinuxCNC's approximation within
the tolerance of ours.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from postproc.canon import Arc, Feed
from postproc.gcode import GCodeError, parse_text

CURVES = {
    # G5 chain: the second one takes its first control point mirrored from the first's last
    "cubic": (
        "G0 X0 Y0\nG5 I10 J20 P-10 Q20 X30 Y0 F600\nG5 P-5 Q-10 X50 Y10\n",
        [
            ("bezier", [(0, 0), (10, 20), (20, 20), (30, 0)]),
            ("bezier", [(30, 0), (40, -20), (45, 0), (50, 10)]),
        ],
    ),
    "quadratic": (
        "G0 X5 Y5\nG5.1 I10 J15 X20 Y0 F600\nG5.1 I5 J-10 X30 Y-5\n",
        [
            ("bezier", [(5, 5), (15, 20), (20, 0)]),
            ("bezier", [(20, 0), (25, -10), (30, -5)]),
        ],
    ),
    "nurbs3": (
        "G0 X0 Y0\nG5.2 X10 Y20 P2 F600\nX20 Y-10 P1\nX30 Y15 P3\nX40 Y0 P1\nG5.3\n",
        [("nurbs", ([(0, 0, 1), (10, 20, 2), (20, -10, 1), (30, 15, 3), (40, 0, 1)], 3))],
    ),
    "nurbs4": (
        "G0 X-10 Y0\nG5.2 X-5 Y12 P1 L4 F600\nX5 Y12 P0.5\nX10 Y-6 P2\nX20 Y0 P1\nX25 Y8 P1\n"
        "G5.3\n",
        [
            (
                "nurbs",
                ([(-10, 0, 1), (-5, 12, 1), (5, 12, 0.5), (10, -6, 2), (20, 0, 1), (25, 8, 1)], 4),
            )
        ],
    ),
}


def _bezier(points, u):
    """Bernstein form of the Bézier with these control points at parameters u."""
    p = np.array(points, dtype=float)
    n = len(p) - 1
    u = np.asarray(u)[:, None]
    return sum(math.comb(n, i) * u**i * (1 - u) ** (n - i) * p[i] for i in range(n + 1))


def _knots(n, k):
    """LinuxCNC's knot vector (clamped, uniform) for control points 0..n, order k."""
    return [0 if i < k else (i - k + 1 if i <= n else n - k + 2) for i in range(n + k + 1)]


def _basis(i, k, u, t):
    """Cox-de Boor basis N_{i,k} at parameters u (an array), half-open spans (the last
    one closed)."""
    if k == 1:
        last = (u == t[-1]) & (t[i] < t[i + 1] == t[-1])
        return np.where(((t[i] <= u) & (u < t[i + 1])) | last, 1.0, 0.0)
    out = np.zeros_like(u)
    if t[i + k - 1] > t[i]:
        out += (u - t[i]) / (t[i + k - 1] - t[i]) * _basis(i, k - 1, u, t)
    if t[i + k] > t[i + 1]:
        out += (t[i + k] - u) / (t[i + k] - t[i + 1]) * _basis(i + 1, k - 1, u, t)
    return out


def _nurbs(cps, k, u):
    """The rational B-spline at parameters u in [0, umax]: points (len(u), 2)."""
    n = len(cps) - 1
    t = _knots(n, k)
    u = np.asarray(u, dtype=float)
    c = np.array(cps, dtype=float)
    w = np.array([_basis(i, k, u, t) * c[i, 2] for i in range(n + 1)])  # (n + 1, m)
    return (w.T @ c[:, :2]) / w.sum(axis=0)[:, None]


def exact(curves, count=4000):
    """Points along the exact curves, in order."""
    pts = []
    for kind, spec in curves:
        if kind == "bezier":
            pts.append(_bezier(spec, np.linspace(0.0, 1.0, count)))
        else:
            cps, k = spec
            umax = len(cps) - k + 1
            pts.append(_nurbs(cps, k, np.linspace(0.0, umax, count)))
    return np.vstack(pts)


def _unit(v):
    h = math.hypot(*v)
    return (v[0] / h, v[1] / h) if h else v


def _emc_arc(p0, p1, d):
    """emccanon's arc(): from p0 to p1 leaving along d, as (centre, ccw) or None (a line)."""
    x, y = p1[0] - p0[0], p1[1] - p0[1]
    den = 2 * (y * d[0] - x * d[1])
    if abs(den) <= 1e-6:
        return None
    r = -(x * x + y * y) / den
    return (p0[0] + d[1] * r, p0[1] - d[0] * r), r < 0


def _emc_biarc(p0, ts, p4, te):
    """emccanon's biarc(): two (start, end, arc) pieces, or None where it gives up."""
    ts, te = _unit(ts), _unit(te)
    vx, vy = p0[0] - p4[0], p0[1] - p4[1]
    c = vx * vx + vy * vy
    b = 2 * (vx * (ts[0] + te[0]) + vy * (ts[1] + te[1]))
    a = 2 * (ts[0] * te[0] + ts[1] * te[1] - 1)
    disc = b * b - 4 * a * c
    if disc < 0:
        return None
    beta1, beta2 = (-b - math.sqrt(disc)) / 2 / a, (-b + math.sqrt(disc)) / 2 / a
    if beta1 > 0 and beta2 > 0:
        return None
    beta = max(beta1, beta2)
    alpha = beta
    p1 = (p0[0] + alpha * ts[0], p0[1] + alpha * ts[1])
    p3 = (p4[0] - beta * te[0], p4[1] - beta * te[1])
    p2 = ((p1[0] * beta + p3[0] * alpha) / (2 * beta), (p1[1] * beta + p3[1] * alpha) / (2 * beta))
    tm = _unit((p3[0] - p2[0], p3[1] - p2[1]))
    return [(p0, p2, _emc_arc(p0, p2, ts)), (p2, p4, _emc_arc(p2, p4, tm))]


def linuxcnc(curves):
    """LinuxCNC's pieces for the curves: NURBS_FEED's biarcs (a spline is its NURBS)."""
    pieces = []
    for kind, spec in curves:
        if kind == "bezier":
            cps, k = [(x, y, 1.0) for x, y in spec], len(spec)
        else:
            cps, k = spec
        n = len(cps) - 1
        umax = n - k + 2
        div = len(cps) * 4

        def point(u, cps=cps, k=k, umax=umax):
            return tuple(_nurbs(cps, k, [min(max(u, 0.0), umax)])[0])

        def tangent(u, point=point, umax=umax):
            lo, hi = max(0.0, u - 1e-5), min(umax, u + 1e-5)
            a, b = point(lo), point(hi)
            return _unit(((b[0] - a[0]) / (hi - lo), (b[1] - a[1]) / (hi - lo)))

        p0, t0 = point(0.0), tangent(0.0)
        for i in range(1, div + 1):
            u = umax * i / div
            p1, t1 = point(u), tangent(u)
            got = _emc_biarc(p0, t0, p1, t1)
            assert got is not None, "LinuxCNC's biarc gave up: pick another test curve"
            pieces += got
            p0, t0 = p1, t1
    return pieces


def _piece_points(start, end, arc, count=200):
    if arc is None:
        f = np.linspace(0.0, 1.0, count)[:, None]
        return np.array(start) + f * (np.array(end) - np.array(start))
    (cx, cy), ccw = arc
    a0 = math.atan2(start[1] - cy, start[0] - cx)
    a1 = math.atan2(end[1] - cy, end[0] - cx)
    sweep = (a1 - a0) % (2 * math.pi) if ccw else -((a0 - a1) % (2 * math.pi))
    r = math.hypot(start[0] - cx, start[1] - cy)
    th = a0 + np.linspace(0.0, 1.0, count) * sweep
    return np.column_stack([cx + r * np.cos(th), cy + r * np.sin(th)])


def ours(program):
    """Our moves of the program's curve lines as (start, end, arc) pieces."""
    pieces, here = [], None
    for m in parse_text("G21 G90 G17\n" + program + "M2\n"):
        end = m.end[:2]
        if isinstance(m, Arc):
            pieces.append((here, end, (m.center[:2], m.direction == "ccw")))
        elif isinstance(m, Feed) and here is not None:
            pieces.append((here, end, None))
        here = end
    return pieces


def points_of(pieces, count=200):
    return np.vstack([_piece_points(s, e, a, count) for s, e, a in pieces])


def distance_to_polyline(q, line):
    """Distance of each point q (m, 2) to the polyline (k, 2): exactly, to the segments
    at its 8 vertices nearest each point (the polylines here are far denser than they
    bend)."""
    from scipy.spatial import cKDTree

    _, near = cKDTree(line).query(q, k=min(8, len(line)))
    best = np.full(len(q), np.inf)
    for j in near.T:
        for a_i in (np.maximum(j - 1, 0), j):
            b_i = np.minimum(a_i + 1, len(line) - 1)
            a, d = line[a_i], line[b_i] - line[a_i]
            t = np.clip(((q - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0.0, 1.0)
            best = np.minimum(best, np.hypot(*(q - a - t[:, None] * d).T))
    return best


@pytest.mark.parametrize("tol", [0.01, 0.001])
@pytest.mark.parametrize("name", sorted(CURVES))
def test_curves_stay_within_tolerance_of_the_exact_curve_both_ways(name, tol):
    program, curves = CURVES[name]
    pieces = ours(f"G64 P{tol}\n" + program)
    curve = exact(curves)
    path = points_of(pieces, 400)
    assert np.allclose(path[0], curve[0], atol=1e-9) and np.allclose(path[-1], curve[-1])
    assert distance_to_polyline(path, curve).max() <= tol * 1.001
    assert distance_to_polyline(curve, path).max() <= tol * 1.001
    if tol == 0.001:  # tighter means more arcs: the tolerance is what sets their number
        assert len(pieces) > len(ours("G64 P0.01\n" + program))


LINUXCNC_COARSER = {"nurbs3"}
"""Curves that LinuxCNC's fixed four biarcs per control point follow less closely than
the default blend tolerance (0.01 mm): 0.011 mm off the curve for nurbs3."""


@pytest.mark.parametrize("name", sorted(CURVES))
def test_linuxcnc_approximation_lies_within_tolerance_of_ours(name):
    """At the default blend tolerance, LinuxCNC's arcs and ours lie within it of each
    other; where LinuxCNC's own arcs stray further from the curve than that (it divides
    by the control points, whatever the tolerance), ours are the closer ones."""
    program, curves = CURVES[name]
    tol = 0.01
    ref = points_of(linuxcnc(curves), 100)
    mine = points_of(ours(f"G64 P{tol}\n" + program), 400)
    curve = exact(curves)
    own = distance_to_polyline(ref, curve).max()
    if name in LINUXCNC_COARSER:
        assert own > tol
        assert distance_to_polyline(mine, curve).max() < own
    else:
        assert own < tol / 2
        assert distance_to_polyline(ref, mine).max() <= tol
        assert distance_to_polyline(mine, ref).max() <= tol


def test_the_machine_blend_tolerance_applies_without_g64_p():
    program, curves = CURVES["cubic"]
    for tol in (0.02, 0.002):
        pieces = [m for m in parse_text("G21 G90 G17\n" + program + "M2\n", curve_tolerance=tol)]
        path = []
        here = None
        for m in pieces:
            if isinstance(m, Arc):
                path.append(_piece_points(here, m.end[:2], (m.center[:2], m.direction == "ccw")))
            here = m.end[:2]
        dev = distance_to_polyline(np.vstack(path), exact(curves)).max()
        assert tol / 50 < dev <= tol * 1.001  # used, not merely met


@pytest.mark.parametrize(
    ("program", "message"),
    [
        ("G0 X0 Y0\nG18 G5 I1 J1 P1 Q1 X3 Y0 F100\n", "Splines must be in the XY plane"),
        ("G0 X0 Y0\nG5 I1 J1 P1 Q1 X3 Z1 F100\n", "Splines may not have motion in Z"),
        ("G0 X0 Y0\nG5.1 I1 X3 Y1 F100\n", "Must specify both I and J with G5.1"),
        ("G0 X0 Y0\nG5 I1 J1 X3 Y1 F100\n", "Must specify both P and Q with G5"),
        ("G0 X0 Y0\nG5.3\n", "Cannot use G5.3 without G5.2 first"),
        ("G0 X0 Y0\nG5.2 X1 Y1 P1 L4 F100\nX2 Y0 P1\nG5.3\n", "You must specify a number of"),
    ],
)
def test_bad_curves_are_refused_as_linuxcnc_refuses_them(program, message):
    with pytest.raises(GCodeError) as err:
        list(parse_text("G21 G90 G17\n" + program + "M2\n"))
    assert err.value.message.startswith(message)
    assert err.value.line == program.count("\n") + 1  # the last line, after G21 G90 G17
