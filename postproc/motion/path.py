"""The geometric path: canonical moves become pieces (lines, arcs, corner blends).

Every piece is parameterised by ``s``, arc length in the weighted metric
ds² = dx² + dy² + dz² + k²·(da² + db² + dc²), where k (mm per deg, the plate
radius × π/180) lets the rotary axes count at the plate's rim. A move of the
rotary axes alone thus has a length too, and corners between any two moves are
treated alike. ``P(s)`` is the machine position (x, y, z in mm, a, b, c in deg);
:func:`evaluate` gives P and its first two derivatives along s.

Corners. Where a move ends under G64 and the next one does not continue along
its tangent, the corner is cut: both moves are trimmed by the same distance d
and a quintic blend joins the trim points, matching position, tangent and
curvature of both moves (so the path is C² in s: no velocity step and no
acceleration step from geometry). d is the largest value, at most half of
either move, for which every point of the blend stays within the tolerance
(G64 P, else ``motion.blend_tolerance_mm``) of the programmed path, the
deviation measured in the weighted metric. G61 stops at every corner that is not
tangent, G61.1 at every corner, and so do dwells and program stops; arcs stay
on their circle or helix and untrimmed programmed points are passed exactly.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, fields
from functools import cache

import numpy as np
from numpy.typing import NDArray

from ..canon import Arc, Dwell, Event, Feed, Move, PathControl, Rapid
from ..machine import Machine
from ..machine.posemap import retipped
from ..runtime.compiled import compiled

KIND_LINE, KIND_ARC, KIND_BLEND, KIND_HOLD = 0, 1, 2, 3
PLANE_AXES = {"XY": (0, 1, 2), "ZX": (2, 0, 1), "YZ": (1, 2, 0)}
PLANE_CODE = {"XY": 0, "ZX": 1, "YZ": 2}
AXES_OF = np.array([PLANE_AXES[p] for p in ("XY", "ZX", "YZ")])
BLEND_TENSION = 0.8
"""The blend's end tangents are 0.8·(2d) long: the least peak curvature for a given
deviation over turns of 10°-135° (measured; the curve is then close to unit speed)."""
BLEND_SAMPLES = (17, 33)
"""Points of each blend checked against the tolerance: a line-line blend is symmetric
(its farthest point, the middle, is a sample), a blend with an arc is not."""
TOLERANCE_SAFETY = 0.98
"""Blends aim this far inside the tolerance, for the points between the checked ones."""
STRAIGHT = 1e-9
"""Turns (1 − cos) below this are tangent: no blend, no stop."""
REVERSAL = -0.9995
"""Turns sharper than about 178° stop instead of blending."""
_EPS = 1e-9
BUFFER = 4096
"""Canonical moves per buffer of the path stage (the planner's look-ahead grows from it)."""


class MoveRows:
    """Raw move fields appended per canonical move: flat lists, cheap in the move loop.

    Each row runs from the previous row's end (``start`` for the first) to its own end.
    ``path`` indexes the distinct path-control modes (−1 for holds); arc parameters are
    kept for arc rows only, with their row numbers.
    """

    def __init__(self, start: tuple) -> None:
        self.start = start
        self.kind: list[int] = []
        self.end: list[float] = []  # six values per row
        self.line: list[int] = []
        self.speed: list[float] = []  # mm/s (deg/s); −T for a G93 move of T s; nan: rapid
        self.path: list[int] = []
        self.hold: list[float] = []
        self.arc_rows: list[int] = []
        self.arc: list[tuple] = []  # (plane code, centre a, centre b, sign, turns)
        self.tip: list[int] = []  # index of the row's tool tip in the builder's tips

    def __len__(self) -> int:
        return len(self.kind)

    def last(self) -> MoveRows:
        """The last row alone, as the first row of a new buffer."""
        n = len(self.kind)
        rows = MoveRows(tuple(self.end[6 * n - 12 : 6 * n - 6]) if n > 1 else self.start)
        rows.kind.append(self.kind[-1])
        rows.end.extend(self.end[-6:])
        rows.line.append(self.line[-1])
        rows.speed.append(self.speed[-1])
        rows.path.append(self.path[-1])
        rows.hold.append(self.hold[-1])
        rows.tip.append(self.tip[-1])
        if self.arc_rows and self.arc_rows[-1] == n - 1:
            rows.arc_rows.append(0)
            rows.arc.append(self.arc[-1])
        return rows


def path_blocks(
    moves: Iterable[Move],
    limits,
    start: tuple[float, ...],
    machine: Machine,
    buffer: int = BUFFER,
) -> Iterator[tuple[Pieces | None, bool]]:
    """The path of a move stream, buffer by buffer: (pieces or None, final).

    ``limits`` supplies the feeds, the weighting and the default tolerance (the
    planner's ``Limits``); ``start`` is the machine position before the first move;
    ``machine`` places the tool's tip under each tool offset. The last item has
    ``final`` True and closes the path at rest.

    A change of tool offset (a ``tool_offset`` event that moves the tip) is an exact
    stop: a hold whose position is the one that keeps the plate where it stands with
    the new tip (:func:`~postproc.machine.posemap.retipped`), so the next move goes
    on from there; every piece carries the tip it is cut with.
    """
    here = start
    rows = MoveRows(here)
    modes: dict[PathControl, int] = {}
    tip = tuple(float(v) for v in machine.tool_tip)
    tips: dict[tuple, int] = {tip: 0}
    builder = PathBuilder(limits, modes, tips)
    for m in moves:
        cls = type(m)
        if cls is Event and m.name == "tool_offset":
            new = tuple(float(v) for v in machine.tip_at(m.value["offset"]))
            if new == tip:
                continue
            here = tuple(float(v) for v in retipped(machine, here, tip, new))
            tip = new
            rows.kind.append(KIND_HOLD)
            rows.end.extend(here)
            rows.line.append(m.line)
            rows.speed.append(0.0)
            rows.path.append(-1)
            rows.hold.append(0.0)
            rows.tip.append(tips.setdefault(tip, len(tips)))
        elif cls is Feed or cls is Arc or cls is Rapid:
            end = m.end
            if end == here and cls is not Arc:
                continue
            if cls is Rapid:
                rows.speed.append(math.nan)
            elif m.time is not None:
                rows.speed.append(-m.time)
            else:
                rows.speed.append(m.feed / 60.0)
            mode = modes.get(m.path)
            if mode is None:
                mode = modes[m.path] = len(modes)
            rows.path.append(mode)
            if cls is Arc:
                rows.arc_rows.append(len(rows.kind))
                a, b, _ = PLANE_AXES[m.plane]
                sign = 1.0 if m.direction == "ccw" else -1.0
                rows.arc.append((PLANE_CODE[m.plane], m.center[a], m.center[b], sign, m.turns))
                rows.kind.append(KIND_ARC)
            else:
                rows.kind.append(KIND_LINE)
            rows.end.extend(end)
            rows.line.append(m.line)
            rows.hold.append(0.0)
            rows.tip.append(tips[tip])
            here = end
        elif cls is Dwell or (cls is Event and m.stops_motion):
            rows.kind.append(KIND_HOLD)
            rows.end.extend(here)
            rows.line.append(m.line)
            rows.speed.append(0.0)
            rows.path.append(-1)
            rows.hold.append(m.seconds if cls is Dwell else 0.0)
            rows.tip.append(tips[tip])
        else:
            continue
        if len(rows.kind) >= buffer:
            yield builder.feed(rows, final=False), False
            rows = builder.held or MoveRows(here)
    yield builder.feed(rows, final=True), True


@dataclass
class Pieces:
    """Path pieces, structure of arrays; piece i is used over s in [s0[i], s1[i]].

    Lines: P(s) = p0 + (s/length)·d. Arcs: angle θ0 + σ·sweep, radius r0 + σ·dr about
    (ca, cb) in their plane, the other coordinates p0 + σ·d, σ = s/length. Blends:
    P = Σ coef[j]·u^j with u = s/length. Holds have no extent and last ``hold`` s.
    ``line_a`` is the line of the first half of a piece, ``line_b`` of the second;
    ``feed`` caps the xyz speed and ``feed_rot`` the a, b, c speed (mm/s, deg/s);
    ``turn`` is how far the tangent turns along the whole piece (rad: an arc's sweep,
    a blend's corner). ``programmed`` is the feed the program asked for (mm/s, or deg/s for a, b, c
    alone; NaN for rapids and holds); ``stop`` says the motion must be at rest at
    the piece's end.
    """

    kind: NDArray[np.int64]
    s0: NDArray[np.float64]
    s1: NDArray[np.float64]
    length: NDArray[np.float64]
    p0: NDArray[np.float64]
    d: NDArray[np.float64]
    arc: NDArray[np.float64]
    coef: NDArray[np.float64]
    line_a: NDArray[np.int64]
    line_b: NDArray[np.int64]
    feed: NDArray[np.float64]
    feed_rot: NDArray[np.float64]
    programmed: NDArray[np.float64]
    turn: NDArray[np.float64]
    hold: NDArray[np.float64]
    stop: NDArray[np.bool_]
    tip: NDArray[np.float64]
    done: NDArray[np.int64]
    """Leading grid intervals of the piece already planned (a piece split between buffers
    keeps its grid, so buffering never changes the plan)."""

    def __len__(self) -> int:
        return len(self.kind)

    def arrays(self) -> dict[str, NDArray]:
        """Every field by name (the arrays themselves)."""
        return {f.name: getattr(self, f.name) for f in fields(Pieces)}

    def take(self, idx: NDArray[np.int64] | slice) -> Pieces:
        """The pieces at ``idx`` (copies)."""
        return Pieces(**{f.name: np.array(getattr(self, f.name)[idx]) for f in fields(Pieces)})

    @staticmethod
    def placed(parts: list[Pieces], at: list[NDArray[np.int64]]) -> Pieces:
        """One run of pieces with part k's pieces at positions at[k] (together a
        permutation of the whole run)."""
        total = sum(len(p) for p in parts)
        out = {}
        for f in fields(Pieces):
            first = getattr(parts[0], f.name)
            full = np.empty((total, *first.shape[1:]), dtype=first.dtype)
            for p, where in zip(parts, at, strict=True):
                full[where] = getattr(p, f.name)
            out[f.name] = full
        return Pieces(**out)

    @staticmethod
    def concat(parts: list[Pieces]) -> Pieces:
        """One run of pieces from several, in order."""
        return Pieces(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Pieces)}
        )


PIECE_ROWS: dict[str, tuple[tuple[int, ...], type]] = {
    "kind": ((), np.int64),
    "s0": ((), np.float64),
    "s1": ((), np.float64),
    "length": ((), np.float64),
    "p0": ((6,), np.float64),
    "d": ((6,), np.float64),
    "arc": ((7,), np.float64),
    "coef": ((6, 6), np.float64),
    "line_a": ((), np.int64),
    "line_b": ((), np.int64),
    "feed": ((), np.float64),
    "feed_rot": ((), np.float64),
    "programmed": ((2,), np.float64),
    "turn": ((), np.float64),
    "hold": ((), np.float64),
    "stop": ((), np.bool_),
    "tip": ((3,), np.float64),
    "done": ((), np.int64),
}
"""One piece of each :class:`Pieces` field: its shape and dtype."""
BLOCK_PIECES = 2 * BUFFER
"""The most pieces :func:`path_blocks` yields at once: a block's moves (``BUFFER`` at
most) and a blend between each two."""


def evaluate(
    pc: Pieces, idx: NDArray[np.int64], s: NDArray[np.float64], order: int = 2
) -> tuple[NDArray[np.float64], ...]:
    """P (n, 6) and, up to ``order``, dP/ds and d²P/ds² at local parameters s of pieces idx."""
    n = len(idx)
    out = np.empty((order + 1, n, 6))
    _evaluate(
        pc.kind,
        pc.length,
        pc.p0,
        pc.d,
        pc.arc,
        pc.coef,
        np.ascontiguousarray(idx, dtype=np.int64),
        np.ascontiguousarray(s, dtype=np.float64),
        order,
        out,
    )
    return tuple(out[: order + 1])


@compiled()
def point(kind, length, p0, d, arc, coef, i, s, P, dP, ddP):  # pragma: no cover - compiled
    """P, dP/ds and d²P/ds² of piece i at local parameter s, into P, dP, ddP (6,).

    Always all three, so that every caller shares one compiled body, cached once: a
    caller passing the order it needs as a constant had a specialisation of its own
    compiled on a first run, in each process, to save a few multiplications per point."""
    L = length[i]
    sig = s / L if L > 0.0 else 0.0
    L1, L2 = (L, L * L) if L > 0.0 else (np.inf, np.inf)  # no extent: no derivatives
    k = kind[i]
    if k == KIND_BLEND:
        u = sig
        for a in range(6):
            c0, c1, c2 = coef[i, 0, a], coef[i, 1, a], coef[i, 2, a]
            c3, c4, c5 = coef[i, 3, a], coef[i, 4, a], coef[i, 5, a]
            P[a] = c0 + u * (c1 + u * (c2 + u * (c3 + u * (c4 + u * c5))))
            dP[a] = (c1 + u * (2 * c2 + u * (3 * c3 + u * (4 * c4 + u * 5 * c5)))) / L1
            ddP[a] = (2 * c2 + u * (6 * c3 + u * (12 * c4 + u * 20 * c5))) / L2
        return
    for a in range(6):
        P[a] = p0[i, a] + sig * d[i, a]
        dP[a] = d[i, a] / L1
        ddP[a] = 0.0
    if k == KIND_ARC:
        plane = int(arc[i, 0])
        ax0 = 0 if plane == 0 else (2 if plane == 1 else 1)
        ax1 = 1 if plane == 0 else (0 if plane == 1 else 2)
        sweep, dr = arc[i, 6], arc[i, 4]
        th = arc[i, 5] + sig * sweep
        r = arc[i, 3] + sig * dr
        c, sn = math.cos(th), math.sin(th)
        P[ax0] = arc[i, 1] + r * c
        P[ax1] = arc[i, 2] + r * sn
        dP[ax0] = (dr * c - r * sn * sweep) / L1
        dP[ax1] = (dr * sn + r * c * sweep) / L1
        ddP[ax0] = (-2 * dr * sn * sweep - r * c * sweep * sweep) / L2
        ddP[ax1] = (2 * dr * c * sweep - r * sn * sweep * sweep) / L2


@compiled()
def _evaluate(kind, length, p0, d, arc, coef, idx, s, order, out):  # pragma: no cover
    P, dP, ddP = np.empty(6), np.empty(6), np.empty(6)
    for j in range(len(idx)):
        point(kind, length, p0, d, arc, coef, idx[j], s[j], P, dP, ddP)
        for a in range(6):
            out[0, j, a] = P[a]
        if order >= 1:
            for a in range(6):
                out[1, j, a] = dP[a]
        if order >= 2:
            for a in range(6):
                out[2, j, a] = ddP[a]


def quintic(
    A: NDArray, dA: NDArray, ddA: NDArray, B: NDArray, dB: NDArray, ddB: NDArray, lam: NDArray
) -> NDArray[np.float64]:
    """Coefficients (m, 6, 6) of the quintics in u ∈ [0, 1] with s = λ·u that match
    position, first and second s-derivatives at both ends (A at u = 0, B at u = 1)."""
    lam = lam[:, None]
    c0, c1, c2 = A, dA * lam, 0.5 * ddA * lam**2
    D = B - (c0 + c1 + c2)
    V = dB * lam - (c1 + 2 * c2)
    W = ddB * lam**2 - 2 * c2
    c3 = 10 * D - 4 * V + 0.5 * W
    c4 = -15 * D + 7 * V - W
    c5 = 6 * D - 3 * V + 0.5 * W
    return np.stack([c0, c1, c2, c3, c4, c5], axis=1)


@compiled()
def _to_polyline(pt, prog, c, w):  # pragma: no cover - compiled
    """Weighted distance from point ``pt`` to the polyline prog[c] (k, 6)."""
    best = 1e300
    for j in range(prog.shape[1] - 1):
        dd = 0.0
        dq = 0.0
        for a in range(6):
            e = (prog[c, j + 1, a] - prog[c, j, a]) * w[a]
            dd += e * e
            dq += e * (pt[a] - prog[c, j, a] * w[a])
        t = 0.0 if dd <= 0.0 else min(max(dq / dd, 0.0), 1.0)
        r2 = 0.0
        for a in range(6):
            e = pt[a] - (prog[c, j, a] + t * (prog[c, j + 1, a] - prog[c, j, a])) * w[a]
            r2 += e * e
        best = min(best, math.sqrt(r2))
    return best


@compiled()
def _deviation(coef, w, prog1, prog2, sag1, sag2, samples):  # pragma: no cover - compiled
    """Largest weighted distance from each blend to the programmed path it replaces
    (an upper bound: what the tolerance is checked against).

    ``prog1``/``prog2`` (m, k, 6) are points along the two replaced portions; the
    distance to a portion is bounded above by the distance to the polyline through
    them plus ``sag`` (how far the portion can bulge from that polyline). Each
    point of the blend's first half is measured to the first portion, of its second
    half to the second, and the middle point to both, keeping the larger: the
    distance to either portion bounds the distance to the path, and each half's is
    a smooth function of the blend parameter, whose peak the samples find (the
    nearer of the two is not: its peak is a kink where they cross, which can fall
    between two samples; a 160° arc-line corner once left its tolerance by 1.4 %
    that way).
    """
    m = coef.shape[0]
    out = np.empty(m)
    pt = np.empty(6)
    for c in range(m):
        worst = 0.0
        for k in range(samples):
            u = k / (samples - 1)
            for a in range(6):
                acc = coef[c, 5, a]
                for j in range(4, -1, -1):
                    acc = acc * u + coef[c, j, a]
                pt[a] = acc * w[a]
            if 2 * k < samples - 1:
                best = _to_polyline(pt, prog1, c, w) + sag1[c]
            elif 2 * k > samples - 1:
                best = _to_polyline(pt, prog2, c, w) + sag2[c]
            else:
                best = max(
                    _to_polyline(pt, prog1, c, w) + sag1[c],
                    _to_polyline(pt, prog2, c, w) + sag2[c],
                )
            if best > worst:
                worst = best
        out[c] = worst
    return out


GAIN_POINTS = 4097
"""Turns at which the line-line blend's gain is tabulated, from 0 to the reversal."""
GAIN_MARGIN = 1e-6
"""Relative margin on the interpolated gain: on a grid sixteen times finer the gain
exceeds the linear interpolation by 1e-7 at most (it is concave in the turn)."""


@cache
def _gain_table() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """GAIN_POINTS turns from 0 to the largest that blends (rad), and the deviation of
    the line-line blend of unit trim at each, measured as every blend is
    (:func:`_deviation`)."""
    top = math.acos(REVERSAL)
    th = np.linspace(0.0, top, GAIN_POINTS)
    n = len(th)
    t1, t2, zero = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    t1[:, 0] = 1.0
    t2[:, 0], t2[:, 1] = np.cos(th), np.sin(th)
    coef = quintic(-t1, t1, zero, t2, t2, zero, np.full(n, 2 * BLEND_TENSION))
    prog1 = np.ascontiguousarray(np.stack([-t1, zero], axis=1))
    prog2 = np.ascontiguousarray(np.stack([zero, t2], axis=1))
    none = np.zeros(n)
    gain = _deviation(coef, np.ones(6), prog1, prog2, none, none, BLEND_SAMPLES[0])
    return th, gain


def line_blend_gain(cos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Deviation per mm of trim of the blend between two lines whose tangents (in the
    weighted metric) have cosine ``cos``: the tabulated gain interpolated at the turn,
    with GAIN_MARGIN. The blend lies in the plane of the two tangents and scales with
    the trim about the corner, so its deviation is the trim times a function of the
    turn alone, tabulated once per process."""
    turns, gain = _gain_table()
    th = np.arccos(np.clip(cos, -1.0, 1.0))
    return np.interp(th, turns, gain) * (1.0 + GAIN_MARGIN)


class PathBuilder:
    """Canonical-move rows in, path pieces out, buffer by buffer.

    The last motion of a buffer is held back until the next buffer shows the corner
    at its end: :attr:`held` is that move's row, to start the next buffer's rows with.
    ``limits`` supplies the feeds and the weighting; ``modes`` is the planner's list
    of path-control modes (indexed by ``MoveRows.path``), ``tips`` of tool tips (by
    ``MoveRows.tip``).
    """

    def __init__(self, limits, modes: dict[PathControl, int], tips: dict[tuple, int]) -> None:
        self.lim = limits
        self.modes = modes
        self.tips = tips
        self.weight = np.array([1.0, 1.0, 1.0] + [limits.rot_scale] * 3)
        self.held: MoveRows | None = None
        self.carry_trim = 0.0

    def feed(self, rows: MoveRows, final: bool) -> Pieces | None:
        """Pieces for the rows (the held-back move, if any, first); None when nothing is
        ready."""
        if not len(rows):
            return None
        mv = self._moves(rows)
        n = len(mv["kind"])
        trim_in = np.zeros(n)
        trim_in[0] = self.carry_trim
        trim_out = np.zeros(n)
        stop = mv["stop_mode"].copy()
        ncorner = n - 1
        blend = None
        if ncorner > 0:
            blend, d, stops = self._corners(mv)
            trim_out[:-1] = d
            trim_in[1:] = d
            stop[:-1] |= stops
        keep = n if final else n - 1
        if not final and mv["kind"][-1] == KIND_HOLD:
            keep = n  # a hold has no corner to wait for
        self.held = None if keep == n else rows.last()
        self.carry_trim = float(trim_in[keep]) if keep < n else 0.0
        if final:
            stop[-1] = True
        return self._assemble(mv, keep, trim_in, trim_out, stop, blend)

    # -- moves -----------------------------------------------------------------------

    def _moves(self, rows: MoveRows) -> dict[str, NDArray]:
        """Per-move geometry: length, end tangents and curvatures, feeds, modes."""
        lim = self.lim
        kind = np.array(rows.kind, dtype=np.int64)
        n = len(kind)
        p1 = np.array(rows.end, dtype=np.float64).reshape(n, 6)
        p0 = np.empty_like(p1)
        p0[0] = rows.start
        p0[1:] = p1[:-1]
        hold = kind == KIND_HOLD
        p0[hold] = p1[hold]  # a hold stands at its own end (a new tip's, when it brings one)
        d = p1 - p0
        arc = np.zeros((n, 7))
        wd = d * self.weight
        length = np.sqrt(np.einsum("ij,ij->i", wd, wd))
        if rows.arc_rows:
            ia = np.array(rows.arc_rows, dtype=np.int64)
            a_raw = np.array(rows.arc, dtype=np.float64)
            ax = AXES_OF[a_raw[:, 0].astype(np.int64)]
            ca, cb, sign, turns = a_raw[:, 1], a_raw[:, 2], a_raw[:, 3], a_raw[:, 4]
            sa = p0[ia, ax[:, 0]] - ca
            sb = p0[ia, ax[:, 1]] - cb
            ea = p1[ia, ax[:, 0]] - ca
            eb = p1[ia, ax[:, 1]] - cb
            r0, r1 = np.hypot(sa, sb), np.hypot(ea, eb)
            th0 = np.arctan2(sb, sa)
            sweep = np.mod(sign * (np.arctan2(eb, ea) - th0), 2 * np.pi)
            same = np.hypot(ea - sa, eb - sb) < _EPS
            sweep = np.where(same | (sweep < 1e-12), 2 * np.pi, sweep) + 2 * np.pi * (turns - 1)
            sweep *= sign
            arc[ia] = np.column_stack([a_raw[:, 0], ca, cb, r0, r1 - r0, th0, sweep])
            d[ia, ax[:, 0]] = 0.0  # the in-plane motion comes from the angle
            d[ia, ax[:, 1]] = 0.0
            rest = d[ia] * self.weight
            planar = np.abs(sweep) * 0.5 * (r0 + r1)
            length[ia] = np.sqrt(planar**2 + np.einsum("ij,ij->i", rest, rest))
        length[hold] = 0.0
        xyz = np.linalg.norm(d[:, :3], axis=1)
        xyz[kind == KIND_ARC] = 1.0  # arcs always move in their plane
        pure_rot = (xyz < _EPS) & ~hold
        speed = np.array(rows.speed, dtype=np.float64)
        rapid = np.isnan(speed)
        span = np.where(pure_rot, np.linalg.norm(d[:, 3:], axis=1), xyz)  # in the feed's units
        if rows.arc_rows:
            g = arc[ia]
            span[ia] = np.hypot(np.abs(g[:, 6]) * (g[:, 3] + 0.5 * g[:, 4]), d[ia, ax[:, 2]])
        own = np.where(speed < 0, self._inverse_time(d, span, -speed, kind), speed)
        feed = np.where(rapid, lim.rapid, np.minimum(own, lim.max_feed))
        feed_rot = np.where(rapid, lim.rapid_rot, np.where(pure_rot, own, np.inf))
        feed = np.where(pure_rot, np.inf, feed)
        modes = list(self.modes)
        path = np.array(rows.path, dtype=np.int64)
        mode_code = np.array([{"G61": 1, "G61.1": 2}.get(p.mode, 0) for p in modes] + [2])[path]
        tol = np.array(
            [self.lim.tolerance if p.tolerance is None else p.tolerance for p in modes] + [0.0]
        )[path]
        mv = {
            "kind": kind,
            "p0": p0,
            "d": d,
            "arc": arc,
            "length": length,
            "line": np.array(rows.line, dtype=np.int64),
            "feed": np.where(hold, 0.0, feed),
            "feed_rot": np.where(hold, 0.0, feed_rot),
            "programmed": np.where(rapid | hold, np.nan, own),
            "hold": np.array(rows.hold, dtype=np.float64),
            "mode": mode_code,
            "tol": tol,
            "stop_mode": (mode_code == 2) | hold,
            "coef": np.zeros((n, 6, 6)),  # moves are no blends: for the evaluation kernel
            "tip": np.array(list(self.tips), dtype=np.float64)[np.array(rows.tip)],
        }
        return mv

    def _inverse_time(self, d, span, T, kind) -> NDArray[np.float64]:
        """G93: the cruise speed that covers each move in its programmed time T from rest
        to rest at the path acceleration, v = (aT − √(a²T² − 4aL))/2 (the fastest
        triangle when T is too short for that)."""
        lim = self.lim
        axis = np.array([lim.accel] * 3 + [lim.accel_rot] * 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            per_axis = np.where(np.abs(d) > 0, axis * span[:, None] / np.abs(d), np.inf)
            a = per_axis.min(axis=1)
            a = np.where(kind == KIND_ARC, lim.accel * math.sqrt(3) / 2, a)
            disc = (a * T) ** 2 - 4 * a * span
            return np.where(
                disc >= 0, (a * T - np.sqrt(np.maximum(disc, 0))) / 2, np.sqrt(a * span)
            )

    def _ends(self, mv: dict[str, NDArray], idx: NDArray, s: NDArray, order: int = 2) -> tuple:
        """P and its derivatives (to ``order``) of the untrimmed moves idx at parameters s."""
        out = np.empty((order + 1, len(idx), 6))
        _evaluate(
            mv["kind"], mv["length"], mv["p0"], mv["d"], mv["arc"], mv["coef"],
            np.ascontiguousarray(idx, dtype=np.int64), np.ascontiguousarray(s, dtype=np.float64),
            order, out,
        )  # fmt: skip
        return tuple(out)

    def _corners(self, mv: dict[str, NDArray]):
        """Blend trims d (n−1,) at every corner, stops where no blend can be made, and
        the blends' quintics (rows of the corners that have one)."""
        kind, L = mv["kind"], mv["length"]
        i0 = np.arange(len(kind) - 1)
        i1 = i0 + 1
        moving = (kind[i0] != KIND_HOLD) & (kind[i1] != KIND_HOLD) & (L[i0] > 0) & (L[i1] > 0)
        w = self.weight
        _, t_out = self._ends(mv, i0, L[i0], 1)
        _, t_in = self._ends(mv, i1, np.zeros(len(i1)), 1)
        wo, wi = t_out * w, t_in * w
        cos = np.einsum("ij,ij->i", wo, wi) / np.maximum(
            np.linalg.norm(wo, axis=1) * np.linalg.norm(wi, axis=1), 1e-300
        )
        tangent = moving & (cos >= 1.0 - STRAIGHT)
        mode = mv["mode"][i0]
        tol = mv["tol"][i0]
        want = moving & ~tangent & (mode == 0) & (tol > 0) & (cos > REVERSAL)
        d = np.zeros(len(i0))
        stops = ~moving | (mode == 2) | (~tangent & ~want)
        if not want.any():
            return None, d, stops
        c = np.flatnonzero(want)
        # half of each move, less what the corner at its other end already took
        room = np.minimum(0.5 * L[c], L[c + 1] * 0.5)
        dd = room.copy()
        target = tol[c] * TOLERANCE_SAFETY
        ok = np.zeros(len(c), dtype=bool)
        coef = np.zeros((len(c), 6, 6))
        # a line-line blend is the same curve at every scale about its corner, its shape
        # set by the turn alone: its deviation is d times the turn's gain
        straight = np.flatnonzero((kind[c] == KIND_LINE) & (kind[c + 1] == KIND_LINE))
        if len(straight):
            gain = line_blend_gain(cos[c[straight]])
            limit = target[straight] / np.maximum(gain, 1e-300) * (1 - 1e-9)
            dd[straight] = np.minimum(dd[straight], limit)
            coef[straight] = self._blend(mv, c[straight], dd[straight])
            ok[straight] = True
        for _ in range(12):  # with arcs the deviation is nearly proportional: verify each step
            todo = np.flatnonzero(~ok)
            if not len(todo):
                break
            dev, cf = self._blend_deviation(mv, c[todo], dd[todo], 5)
            coef[todo] = cf
            good = dev <= target[todo]
            ok[todo[good]] = True
            bad = todo[~good]
            dd[bad] *= np.minimum(target[bad] / np.maximum(dev[~good], 1e-300), 0.9) * 0.95
        failed = ~ok
        if failed.any():
            dd[failed] = 0.0
            stops[c[failed]] = True
        d[c] = dd
        turn = np.arccos(np.clip(cos[c[ok]], -1.0, 1.0))
        return (c[ok], dd[ok], coef[ok], turn), d, stops

    def _blend(self, mv, c: NDArray, dd: NDArray) -> NDArray[np.float64]:
        """The quintics of the blends with trims ``dd`` at corners c."""
        L = mv["length"]
        A, dA, ddA = self._ends(mv, c, L[c] - dd)
        B, dB, ddB = self._ends(mv, c + 1, dd)
        return quintic(A, dA, ddA, B, dB, ddB, 2 * BLEND_TENSION * dd)

    def _blend_deviation(self, mv, c: NDArray, dd: NDArray, k: int) -> tuple[NDArray, NDArray]:
        """Deviation of the blends with trims ``dd`` at corners c, and their quintics; the
        replaced portions are taken as polylines of k points (2 for lines: exact)."""
        L = mv["length"]
        coef = self._blend(mv, c, dd)
        f = np.linspace(0.0, 1.0, k)
        s1 = (L[c] - dd)[:, None] + f[None] * dd[:, None]
        s2 = f[None] * dd[:, None]
        reps = np.repeat(c, k)
        prog1 = self._ends(mv, reps, s1.ravel(), 0)[0].reshape(len(c), k, 6)
        prog2 = self._ends(mv, reps + 1, s2.ravel(), 0)[0].reshape(len(c), k, 6)
        sag1 = self._sagitta(mv, c, dd / (k - 1))
        sag2 = self._sagitta(mv, c + 1, dd / (k - 1))
        samples = BLEND_SAMPLES[0] if k == 2 else BLEND_SAMPLES[1]
        dev = _deviation(coef, self.weight, prog1, prog2, sag1, sag2, samples)
        return dev, coef

    def _sagitta(self, mv, idx: NDArray, step: NDArray) -> NDArray:
        """How far an arc can bulge from a chord of ``step`` length: r·(1 − cos(φ/2))."""
        sag = np.zeros(len(idx))
        arcs = mv["kind"][idx] == KIND_ARC
        if arcs.any():
            g = mv["arc"][idx[arcs]]
            r = np.maximum(g[:, 3], g[:, 3] + g[:, 4])
            phi = np.abs(g[:, 6]) * step[arcs] / mv["length"][idx[arcs]]
            sag[arcs] = r * (1 - np.cos(np.minimum(phi, np.pi) / 2)) + np.abs(g[:, 4]) * phi
        return sag

    def _assemble(self, mv, keep, trim_in, trim_out, stop, blend) -> Pieces:
        """Trimmed moves and blends interleaved in path order (each blend right after the
        move it leaves), leaving out pieces with nothing to do; one copy of each field."""
        s0 = trim_in[:keep]
        s1 = mv["length"][:keep] - trim_out[:keep]
        stop = stop[:keep]
        own = np.flatnonzero((mv["kind"][:keep] == KIND_HOLD) | (s1 - s0 > 1e-12) | stop)
        parts = [_as_pieces(mv, own, s0[own], s1[own], stop[own])]
        c = np.empty(0, dtype=np.int64)
        if blend is not None:
            c, dd, coef, turn = blend
            lam = 2 * BLEND_TENSION * dd
            sel = (c < keep) & (lam > 1e-12)
            c, lam, coef, turn = c[sel], lam[sel], coef[sel], turn[sel]
            m = len(c)
            parts.append(
                Pieces(
                    kind=np.full(m, KIND_BLEND),
                    s0=np.zeros(m),
                    s1=lam,
                    length=lam,
                    p0=np.zeros((m, 6)),
                    d=np.zeros((m, 6)),
                    arc=np.zeros((m, 7)),
                    coef=coef,
                    line_a=mv["line"][c],
                    line_b=mv["line"][c + 1],
                    feed=np.minimum(mv["feed"][c], mv["feed"][c + 1]),
                    feed_rot=np.minimum(mv["feed_rot"][c], mv["feed_rot"][c + 1]),
                    programmed=np.column_stack([mv["programmed"][c], mv["programmed"][c + 1]]),
                    turn=turn,
                    hold=np.zeros(m),
                    stop=np.zeros(m, dtype=bool),
                    tip=mv["tip"][c],  # a new tip comes with a hold: never inside a blend
                    done=np.zeros(m, dtype=np.int64),
                )
            )
        if len(c) == 0:
            return parts[0]
        # move i goes after the kept moves and blends before it; the blend at corner c
        # after the kept moves up to c and the blends before it
        at_own = np.arange(len(own)) + np.searchsorted(c, own, side="left")
        at_blend = np.searchsorted(own, c, side="right") + np.arange(len(c))
        return Pieces.placed(parts, [at_own, at_blend])


def _as_pieces(
    mv: dict[str, NDArray], idx: NDArray, s0: NDArray, s1: NDArray, stop: NDArray
) -> Pieces:
    """The moves at idx as pieces used over [s0, s1], ``stop`` where they must end at rest."""
    m = len(idx)
    line = mv["line"][idx]
    return Pieces(
        kind=mv["kind"][idx],
        s0=s0,
        s1=s1,
        length=mv["length"][idx],
        p0=mv["p0"][idx],
        d=mv["d"][idx],
        arc=mv["arc"][idx],
        coef=mv["coef"][idx],
        line_a=line,
        line_b=line,
        feed=mv["feed"][idx],
        feed_rot=mv["feed_rot"][idx],
        programmed=np.repeat(mv["programmed"][idx, None], 2, axis=1),
        turn=np.abs(mv["arc"][idx, 6]),
        hold=mv["hold"][idx],
        stop=stop,
        tip=mv["tip"][idx],
        done=np.zeros(m, dtype=np.int64),
    )
