"""Timed trajectory: canonical moves in, machine positions sampled at a fixed cycle out.

Three stages, buffer by buffer (memory stays flat in program length):

1. :mod:`postproc.path` turns moves into a C² path of lines, arcs and corner
   blends within the G64 tolerance.
2. The path is cut into a grid and every limit is written as a constraint on
   (ṡ², s̈) there: the programmed feed (G94 mm/min, G93 length over time, G0 at
   the rapid rate), the rotary rate, per-axis accelerations, and every leg's
   speed and acceleration through the kinematics along the path (dq/ds, d²q/ds²).
3. :mod:`postproc.topp` finds the time-optimal profile under all of them; it is a
   continuous-time trajectory (constant s̈ on each grid interval), sampled at k·dt.

Because the trajectory is continuous, a program has the same duration (within a
cycle) and the same verdict at any rate, and the finite differences the drives
see are bounded by the continuous speeds and accelerations. Leg limits are
planned at ``PLAN_MARGIN`` of the machine's, for the stretches between grid points.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from itertools import pairwise
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..canon import Move
from ..errors import InputError
from ..machine import Machine
from ..machine.kernels import leg_rates
from ..runtime.compiled import compiled
from .path import BUFFER, KIND_BLEND, KIND_HOLD, Pieces, evaluate, path_blocks, point
from .topp import solve

RATE_HZ = (1.0, 100_000.0)
"""The sample rates a job may ask for (Hz): the planner's time step must be finite and
a cycle no longer than a second."""
PLAN_MARGIN = 0.99
"""Leg and axis speeds and accelerations are planned at this share of their limits,
for the stretches between the grid points where the constraints are enforced."""
LINE_STEP = 2.0
"""Longest grid interval on lines and arcs (mm in the weighted metric)."""
GROWTH = 1.5
"""Ratio of consecutive grid intervals near the ends of lines and arcs."""
ARC_STEP = 0.1
"""Largest swept angle of a grid interval on an arc (rad)."""
BLEND_INTERVALS = (2, 24)
BLEND_TURN = math.radians(3.0)
"""A corner blend's curvature rises and falls within it: one grid interval per 3° of
its turn, 2 to 24 of them, each constrained at its ends and middle with the bulge
between them added (see ``_constraints``)."""
FEED_KEPT = 0.999
"""A line whose peak speed stays below this share of its feed is reported as slowed."""
SLOWED_KEPT = 1000
"""At most this many slowed lines are kept for the report (the most slowed)."""
MAX_RUN_INTERVALS = 500_000
"""The most grid intervals planned at once (each takes some hundreds of bytes while it
is planned): longer runs of pieces are planned one after another, and one move that
needs more is refused at its line."""


class SampleBlock(NamedTuple):
    """A run of consecutive samples: times (s), G-code lines, machine positions and the
    tool tip each is cut with."""

    t: NDArray[np.float64]
    line: NDArray[np.int64]
    pos: NDArray[np.float64]
    """(n, 6): x, y, z in mm and a, b, c in deg, machine coordinates."""
    tip: NDArray[np.float64] | None = None
    """(n, 3): the tool tip in the base frame (mm); None when it is ``tool.tip_mm``
    throughout (no tool offset)."""


@dataclass(frozen=True)
class Limits:
    """Path and leg limits the planner works to, in mm/s, mm/s², deg/s, deg/s², mm.

    Accelerations and leg limits are the machine file's times ``PLAN_MARGIN``.
    """

    rapid: float
    max_feed: float
    accel: float
    rapid_rot: float
    accel_rot: float
    tolerance: float
    rot_scale: float
    """mm per deg: the rotary axes count at the plate radius in the path metric."""
    leg_speed: float
    leg_accel: float

    @classmethod
    def of(cls, machine: Machine) -> Limits:
        m = machine.spec.motion
        return cls(
            rapid=m.rapid_mm_min / 60.0,
            max_feed=m.max_feed_mm_min / 60.0,
            accel=m.max_accel_mm_s2 * PLAN_MARGIN,
            rapid_rot=m.rapid_deg_min / 60.0,
            accel_rot=m.max_accel_deg_s2 * PLAN_MARGIN,
            tolerance=m.blend_tolerance_mm,
            rot_scale=machine.characteristic_length * math.pi / 180.0,
            leg_speed=machine.spec.legs.max_speed_mm_s * PLAN_MARGIN,
            leg_accel=machine.spec.legs.max_accel_mm_s2 * PLAN_MARGIN,
        )


class Planner:
    """Plans and samples a stream of canonical moves for one machine.

    ``rate_hz`` overrides the machine's cycle; ``start`` is the machine position
    before the first move (the interpreter must be seeded with the same one).
    After :meth:`samples` is consumed, ``duration``, ``sample_count`` and
    ``slowed`` (line → percent of the programmed feed reached, for lines whose
    limits kept them below it) describe the plan.
    """

    BUFFER = BUFFER
    CHUNK = 16384

    def __init__(
        self,
        machine: Machine,
        rate_hz: float | None = None,
        start: Iterable[float] | None = None,
        source: str = "<program>",
    ) -> None:
        self.machine = machine
        self.source = source  # the program's name, for a move refused at its line
        self.limits = Limits.of(machine)
        self.dt = 1.0 / rate_hz if rate_hz else machine.cycle_s
        self.start = tuple(float(v) for v in start) if start is not None else (0.0,) * 6
        self.duration = 0.0
        self.sample_count = 0
        self.slowed: dict[int, float] = {}
        self.slowed_count = 0

    def samples(self, moves: Iterable[Move]) -> Iterator[SampleBlock]:
        """Sample blocks (at most CHUNK samples each) covering the whole program."""
        return self.timed(path_blocks(moves, self.limits, self.start, self.machine, self.BUFFER))

    def timed(self, blocks: Iterable[tuple[Pieces | None, bool]]) -> Iterator[SampleBlock]:
        """Sample blocks of a path given as :func:`postproc.path.path_blocks` yields it
        (here or from a worker process); the last block must be the final one."""
        timeline = _Timeline(self)
        for pieces, final in blocks:
            yield from timeline.feed(pieces, final)
        self.duration = timeline.t_end
        self.sample_count = timeline.k
        self.slowed = timeline.slowed()
        self.slowed_count = timeline.slowed_count


@dataclass
class _Grid:
    """Grid intervals over a run of pieces, with their constraints."""

    piece: NDArray[np.int64]
    step: NDArray[np.int64]
    """Each interval's index within its piece's grid."""
    sa: NDArray[np.float64]
    sb: NDArray[np.float64]
    delta: NDArray[np.float64]
    hold: NDArray[np.float64]
    line: NDArray[np.int64]
    programmed: NDArray[np.float64]
    """The feed the program asked for on each interval's line (NaN: none)."""
    xcap: NDArray[np.float64]
    offs: NDArray[np.int64]
    used: NDArray[np.int64]
    """Interval i's constraints |A·u + B·x| ≤ H are entries offs[i] .. used[i] − 1."""
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    H: NDArray[np.float64]
    speed_of: NDArray[np.float64]
    """(N, 2): path speed per unit ṡ at each interval's ends, in the feed's metric."""


class _Timeline:
    """Look-ahead state between buffers: uncommitted pieces, the entry ṡ² and the clock."""

    def __init__(self, planner: Planner) -> None:
        self.p = planner
        self.pending: Pieces | None = None
        self.x_start = 0.0
        self.t_end = 0.0
        self.k = 0  # next sample index (time k·dt)
        self.last_pos = np.array(planner.start, dtype=np.float64)
        self.last_tip = planner.machine.tool_tip
        self.last_line = 0
        self._new_buffers()
        self.slowed_lines = np.empty(0, dtype=np.int64)  # the most slowed lines so far
        self.slowed_kept = np.empty(0)  # and the share of their feed they reached
        self.slowed_count = 0
        self.line_peak: tuple[int, float] | None = None  # the last line's peak, still open

    def feed(self, new: Pieces | None, final: bool) -> Iterator[SampleBlock]:
        """Plan ``new`` after what is pending, in runs of at most ``MAX_RUN_INTERVALS``
        grid intervals (so memory stays bounded however long a piece is), and sample
        what is final."""
        if new is not None and len(new):
            counts = interval_counts(self.p.limits, new)
            over = np.flatnonzero(~(counts <= MAX_RUN_INTERVALS))
            if len(over):
                k = int(over[0])
                raise InputError(
                    f"this move needs {counts[k]:,.0f} planning intervals, over the "
                    f"{MAX_RUN_INTERVALS:,} one move may take (a move or arc this long: "
                    "split it over several blocks)",
                    self.p.source,
                    int(new.line_a[k]),
                )
            ends = np.cumsum(counts)
            cuts = np.searchsorted(ends, np.arange(1, math.ceil(ends[-1] / MAX_RUN_INTERVALS))
                                   * MAX_RUN_INTERVALS, side="right")  # fmt: skip
            bounds = [0, *np.unique(cuts[(cuts > 0) & (cuts < len(new))]).tolist(), len(new)]
            runs = [new.take(slice(a, b)) for a, b in pairwise(bounds)]
        else:
            runs = [None]
        for k, run in enumerate(runs):
            yield from self._plan(run, final and k == len(runs) - 1)
        if final:
            self._close_line()
            yield from self._finish()

    def _plan(self, new: Pieces | None, final: bool) -> Iterator[SampleBlock]:
        """Plan ``new`` after what is pending; sample what is final, keep the rest."""
        parts = [p for p in (self.pending, new) if p is not None and len(p)]
        self.pending = None
        if parts:
            pieces = Pieces.concat(parts) if len(parts) > 1 else parts[0]
            grid = _grid(self.p.machine, self.p.limits, pieces)
            commit, x = solve(grid, self.x_start, final)
            n = len(grid.delta)
            if commit < n:
                rest = pieces.take(slice(int(grid.piece[commit]), None))
                rest.done[0] = grid.step[commit]
                self.pending = rest
            if commit:
                self.x_start = float(x[commit])
                yield from self._sample(pieces, grid, x, commit)

    def _sample(self, pieces: Pieces, g: _Grid, x: NDArray, n: int) -> Iterator[SampleBlock]:
        """Samples of the first n intervals, timed from the profile x."""
        self._count_slowed(g, x, n)
        v = np.sqrt(x[: n + 1])
        delta = g.delta[:n]
        with np.errstate(invalid="ignore", divide="ignore"):
            dur = np.where(delta > 0, 2.0 * delta / (v[:-1] + v[1:]), g.hold[:n])
            acc = np.where(delta > 0, (x[1 : n + 1] - x[:n]) / (2.0 * delta), 0.0)
        t0 = self.t_end + np.concatenate([[0.0], np.cumsum(dur)[:-1]])
        self.t_end = float(t0[-1] + dur[-1])
        dt = self.p.dt
        k_end = math.ceil(self.t_end / dt - 1e-9)
        i = 0
        while self.k < k_end:
            m = min(k_end - self.k, Planner.CHUNK - self.out_n)
            i = _fill(
                pieces.kind, pieces.length, pieces.p0, pieces.d, pieces.arc, pieces.coef,
                pieces.line_a, pieces.line_b, pieces.tip, g.piece, g.sa, g.sb, t0, dur, v, acc,
                self.k, dt, i, self.out_n, m, self.out_t, self.out_line, self.out_pos,
                self.out_tip,
            )  # fmt: skip
            self.out_n += m
            self.k += m
            if self.out_n >= Planner.CHUNK:
                yield self._flush()
        last = n - 1
        (end,) = evaluate(pieces, g.piece[last : last + 1], g.sb[last : last + 1], 0)
        self.last_pos = end[0]
        self.last_tip = pieces.tip[g.piece[last]]
        self.last_line = int(g.line[last])

    def _count_slowed(self, g: _Grid, x: NDArray, n: int) -> None:
        """Per line, the peak speed reached over the programmed feed; keep the slowed ones."""
        prog = g.programmed[:n]
        with np.errstate(invalid="ignore", divide="ignore"):
            reach = np.maximum(
                np.sqrt(x[:n]) * g.speed_of[:n, 0], np.sqrt(x[1 : n + 1]) * g.speed_of[:n, 1]
            )
            kept = reach / prog
        line = g.line[:n]
        ok = np.isfinite(kept)
        if not ok.any():
            return
        line, kept = line[ok], kept[ok]
        starts = np.flatnonzero(np.concatenate([[True], line[1:] != line[:-1]]))
        peaks = np.maximum.reduceat(kept, starts)
        lines = line[starts]
        if self.line_peak is not None:
            if lines[0] == self.line_peak[0]:
                peaks[0] = max(peaks[0], self.line_peak[1])
            else:
                self._close_line()
        self._slowed(lines[:-1], peaks[:-1])
        self.line_peak = (int(lines[-1]), float(peaks[-1]))

    def _close_line(self) -> None:
        if self.line_peak is not None:
            self._slowed(np.array([self.line_peak[0]]), np.array([self.line_peak[1]]))
            self.line_peak = None

    def _slowed(self, lines: NDArray[np.int64], kept: NDArray[np.float64]) -> None:
        """Count the finished lines below their feed; keep the SLOWED_KEPT most slowed."""
        low = kept < FEED_KEPT
        self.slowed_count += int(low.sum())
        self.slowed_lines = np.concatenate([self.slowed_lines, lines[low]])
        self.slowed_kept = np.concatenate([self.slowed_kept, kept[low]])
        if len(self.slowed_kept) > 2 * SLOWED_KEPT:
            self._prune()

    def _prune(self) -> None:
        if len(self.slowed_kept) > SLOWED_KEPT:
            top = np.argpartition(self.slowed_kept, SLOWED_KEPT)[:SLOWED_KEPT]
            self.slowed_lines, self.slowed_kept = self.slowed_lines[top], self.slowed_kept[top]

    def slowed(self) -> dict[int, float]:
        """Line → percent of the programmed feed reached, the most slowed, by line."""
        self._prune()
        order = np.argsort(self.slowed_lines, kind="stable")
        return {
            int(li): 100.0 * float(k)
            for li, k in zip(self.slowed_lines[order], self.slowed_kept[order], strict=True)
        }

    def _finish(self) -> Iterator[SampleBlock]:
        """The closing sample at the first cycle at or after the end, holding the end point."""
        j = self.out_n
        self.out_t[j] = self.k * self.p.dt
        self.out_line[j] = self.last_line
        self.out_pos[j] = self.last_pos
        self.out_tip[j] = self.last_tip
        self.out_n += 1
        self.k += 1
        yield self._flush()

    def _new_buffers(self) -> None:
        self.out_t = np.empty(Planner.CHUNK)
        self.out_line = np.empty(Planner.CHUNK, dtype=np.int64)
        self.out_pos = np.empty((Planner.CHUNK, 6))
        self.out_tip = np.empty((Planner.CHUNK, 3))
        self.out_n = 0

    def _flush(self) -> SampleBlock:
        n = self.out_n
        tip = self.out_tip[:n]
        same = bool(np.all(tip == self.p.machine.tool_tip))
        block = SampleBlock(
            self.out_t[:n], self.out_line[:n], self.out_pos[:n], None if same else tip
        )
        self._new_buffers()
        return block


@compiled()
def _fill(
    kind, length, p0, d, arc, coef, line_a, line_b, tip, piece, sa, sb, t0, dur, v, acc,
    k0, dt, i, j0, m, out_t, out_line, out_pos, out_tip,
):  # fmt: skip  # pragma: no cover - compiled
    """Samples k0 … k0 + m − 1 (times k·dt) into rows j0 … of the outputs: the interval
    each falls in (from interval i on: times only grow), s there under its constant s̈,
    the position, the line and the tool tip. Returns the interval the last sample fell in."""
    P, dP, ddP = np.empty(6), np.empty(6), np.empty(6)
    n = len(t0)
    for j in range(m):
        t = (k0 + j) * dt
        while i + 1 < n and t0[i + 1] <= t:
            i += 1
        tau = min(max(t - t0[i], 0.0), dur[i])
        s = max(min(sa[i] + v[i] * tau + 0.5 * acc[i] * tau * tau, sb[i]), sa[i])
        p = piece[i]
        point(kind, length, p0, d, arc, coef, p, s, P, dP, ddP)
        out_t[j0 + j] = t
        for a in range(6):
            out_pos[j0 + j, a] = P[a]
        for a in range(3):
            out_tip[j0 + j, a] = tip[p, a]
        # a blend's second half belongs to the move after it
        out_line[j0 + j] = line_b[p] if s >= 0.5 * length[p] else line_a[p]
    return i


def _grid(machine: Machine, lim: Limits, pc: Pieces) -> _Grid:
    """Grid intervals over the pieces and every limit as constraints on (ṡ², s̈)."""
    piece, j, sa, sb = _spacing(lim, pc)
    hold = pc.kind == KIND_HOLD
    is_hold = hold[piece]
    delta = np.where(is_hold, 0.0, sb - sa)
    n = len(piece)
    # the line of each interval: blends give their first half to the move before
    second = 0.5 * (sa + sb) >= 0.5 * pc.length[piece]
    line = np.where(second, pc.line_b[piece], pc.line_a[piece])

    blend = pc.kind[piece] == KIND_BLEND
    most = np.where(blend, 24 * len(REACH_BLEND) + 1, 12 * len(REACH_ENDS))  # rows at most
    room = int(most[delta > 0].sum())
    offs, used = np.empty(n + 1, dtype=np.int64), np.empty(n, dtype=np.int64)
    A, B, H = np.empty(room), np.empty(room), np.empty(room)
    xcap = np.full(n + 1, np.inf)
    speed_of = np.zeros((n, 2))
    lims = np.array(
        [lim.leg_speed, lim.leg_accel, lim.accel, lim.accel_rot, lim.rapid_rot], dtype=np.float64
    )
    _constraints(
        pc.kind, pc.length, pc.p0, pc.d, pc.arc, pc.coef, pc.feed, pc.feed_rot,
        _legs_follow(machine, lim, pc),
        piece, sa, sb, delta,
        machine.base_joints, machine.plate_joints, pc.tip, machine.home_rotation,
        lims, xcap, speed_of, offs, used, A, B, H,
    )  # fmt: skip
    last_of_piece = np.flatnonzero(np.append(piece[1:] != piece[:-1], True))
    xcap[last_of_piece[pc.stop[piece[last_of_piece]]] + 1] = 0.0
    xcap[:n][is_hold] = 0.0
    xcap[1:][is_hold] = 0.0
    programmed = pc.programmed[piece, second.astype(np.int64)]
    return _Grid(
        piece,
        j,
        sa,
        sb,
        delta,
        pc.hold[piece],
        line,
        programmed,
        xcap,
        offs,
        used,
        A,
        B,
        H,
        speed_of,
    )


def _spacing(lim: Limits, pc: Pieces) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Grid intervals (piece, index in the piece's grid, s start, s end) over the pieces,
    as :func:`_layout` lays them out."""
    span, h0, G, ng, nm = _layout(lim, pc)
    count = 2 * ng + nm
    total = int(count.sum())
    piece = np.empty(total, dtype=np.int64)
    j = np.empty(total, dtype=np.int64)
    sa, sb = np.empty(total), np.empty(total)
    kept = _intervals(pc.s0, pc.s1, span, h0, G, ng, nm, pc.done, piece, j, sa, sb)
    return piece[:kept], j[:kept], sa[:kept], sb[:kept]


def interval_counts(lim: Limits, pc: Pieces) -> NDArray[np.float64]:
    """How many grid intervals each piece still has (those after its ``done``), before
    any is laid out: a float, so that a piece too long to count reads as infinite."""
    _, _, _, ng, nm = _layout(lim, pc, exact=False)
    return np.maximum(2.0 * ng + nm - pc.done, 0.0)


def _layout(lim: Limits, pc: Pieces, exact: bool = True) -> tuple[NDArray, ...]:
    """Each piece's span, first interval h0, graded length G, graded count ng (at each
    end) and even count nm.

    Lines and arcs are graded: intervals grow geometrically (× ``GROWTH``) from both
    ends, the first one an eighth of the distance the feed needs to come to rest, up
    to ``LINE_STEP`` (and ``ARC_STEP`` of turn), so that a ramp to or from a stop, a
    feed change or a slow corner is resolved as finely as a cruise is coarse. Blends
    get ``BLEND_INTERVALS`` by their turn; holds one interval of no extent. With
    ``exact`` the counts are integers (the pieces must be within ``MAX_RUN_INTERVALS``).
    """
    span = pc.s1 - pc.s0
    full = pc.length
    with np.errstate(invalid="ignore", divide="ignore"):
        h_max = np.minimum(LINE_STEP, np.where(pc.turn > 0, ARC_STEP * full / pc.turn, np.inf))
        v = np.where(np.isinf(pc.feed), pc.feed_rot * lim.rot_scale, pc.feed)
        h0 = np.clip(np.minimum(v, lim.rapid) ** 2 / (2 * lim.accel) / 8, 1e-4, h_max)
        ng = np.ceil(np.log(h_max / h0) / math.log(GROWTH))
        G = h0 * (GROWTH**ng - 1) / (GROWTH - 1)
        short = 2 * G > span
        ng = np.where(
            short,
            np.floor(np.log(np.maximum(span * (GROWTH - 1) / (2 * h0), 0) + 1) / math.log(GROWTH)),
            ng,
        )
        G = h0 * (GROWTH**ng - 1) / (GROWTH - 1)
        nm = np.where(short, 1, np.maximum(np.ceil((span - 2 * G) / h_max), 1))
    tiny = span < 4 * h0
    ng = np.where(tiny, 0, ng)
    nm = np.where(tiny, 2, nm)
    G = np.where(tiny, 0.0, G)
    blends = pc.kind == KIND_BLEND
    hold = pc.kind == KIND_HOLD
    ng[blends | hold] = 0
    G[blends | hold] = 0.0
    nm[blends] = np.clip(np.ceil(pc.turn[blends] / BLEND_TURN), *BLEND_INTERVALS)
    nm[hold] = 1
    if exact:
        ng = ng.astype(np.int64)
        nm = nm.astype(np.int64)
    return span, h0, G, ng, nm


@compiled()
def _intervals(s0, s1, span, h0, G, ng, nm, done, piece, j, sa, sb):  # pragma: no cover
    """Each piece's ng graded, nm even and ng graded intervals, from s0 to exactly s1,
    leaving out the first ``done`` of each; returns how many were written."""
    k = 0
    for p in range(len(ng)):
        g, m = ng[p], nm[p]
        count = 2 * g + m
        mid = (span[p] - 2.0 * G[p]) / m
        run = 0.0
        for i in range(count):
            if i < g:
                size = h0[p] * GROWTH**i
            elif i >= g + m:
                size = h0[p] * GROWTH ** (count - 1 - i)
            else:
                size = mid
            a = s0[p] + run
            run += size
            if i >= done[p]:
                piece[k], j[k] = p, i
                sa[k] = a
                sb[k] = s1[p] if i + 1 == count else s0[p] + run
                k += 1
    return k


def _legs_follow(machine: Machine, lim: Limits, pc: Pieces) -> NDArray[np.bool_]:
    """Pieces on which no leg limit can bind, so the kinematics need not be evaluated.

    On a piece that turns none of a, b, c, a leg's rate is q' = n·R·p' with n its unit
    vector, so |q'| ≤ |p'| and its speed never exceeds the path's: a feed below the
    legs' speed limit keeps them below it. Its acceleration is J·P̈ + (|p'|² − q'²)/q·ṡ²
    with Σ|J_j| ≤ √3 over x, y, z, so |q̈| ≤ √3·a + v²/q_min for path acceleration a
    and speed v ≤ feed, q_min the retracted length (shorter is a length violation the
    checks report). Where that stays under half the legs' limit (room for the stretch
    between grid points), the axes' own rows decide.
    """
    slow = pc.feed <= 0.999 * lim.leg_speed
    bound = math.sqrt(3.0) * lim.accel + pc.feed**2 / machine.min_length
    follow = slow & (bound <= 0.5 * lim.leg_accel)
    _unless_rotary(pc.d, pc.coef, follow)
    return follow


@compiled()
def _unless_rotary(d, coef, follow):  # pragma: no cover - compiled
    """Clear ``follow`` on the pieces that move a, b or c (a line's or arc's d, a blend's
    quintic beyond its constant term): one pass, where numpy's reductions over the
    strided a, b, c columns cost 0.5 ms a buffer."""
    for p in range(len(follow)):
        if follow[p]:
            for a in range(3, 6):
                moved = d[p, a] != 0.0
                for j in range(1, 6):
                    moved = moved or coef[p, j, a] != 0.0
                if moved:
                    follow[p] = False
                    break


REACH_ENDS = (0.0, 2.0)
REACH_BLEND = (0.0, 1.0, 2.0)


@compiled()
def _constraints(
    kind, length, p0, d, arc, coef, feed, feed_rot, follow, piece, sa, sb, delta,
    base, plate, tips, R_home, lims, xcap, speed_of, offs, used, A, B, H,
):  # fmt: skip  # pragma: no cover - compiled
    """Every limit as rows |A·u + B·x| ≤ H per interval, speed caps at the grid points.

    Interval i's rows start at ``offs[i]`` and end before ``used[i]``, written here one
    interval's after the other's (``offs[n]`` is the total): TOPP's passes then stream
    through them (with each interval's rows at room for the most it could have, they
    were a quarter of the arrays and solving took half as long again).

    Constraint points are each interval's ends, and in blends (whose curvature
    rises and falls) its middle too; x there is x_i + reach·Δ·u with reach 0 … 2.
    Each point gives the six legs' and the six axes' accelerations,
    q̈ = q'·u + q''·x; interior points also the speed caps as x_i + reach·Δ·u ≤ cap.
    In blends each acceleration row is imposed twice, padded by ± the bulge between
    points that the second difference over the three points shows (|Δ²f|/8: the
    most a quadratic through them rises above its chords).

    On pieces where ``follow`` says no leg limit can bind (see ``_legs_follow``) the
    legs are not evaluated at all. Elsewhere a leg's rows are left out where the axes'
    own rows already keep it within its limit: with J = ∂q/∂P, q̈ = J·P̈ + c·x, and
    every moving axis has |P̈_j| ≤ h_j at the same point, so |q̈| ≤ Σ_j |J_j|·h_j + |c|·X
    (plus the padding's |a|·U + |b|·X in blends), X the largest speed cap of the
    interval's points (x never exceeds it there) and U = X/(2Δ) the largest |u|
    between two such x.
    """
    leg_speed, leg_accel, accel, accel_rot, rapid_rot = lims[0], lims[1], lims[2], lims[3], lims[4]
    P, dP, ddP = np.empty(6), np.empty(6), np.empty(6)
    q1, q2, J = np.empty(6), np.empty(6), np.empty((6, 6))
    # (arrays filled by hand, not by np.full or np.array: see ``compiled``)
    R_work = np.empty((9, 4))
    for k in range(9):
        for c in range(4):
            R_work[k, c] = np.nan
    h_axis, h_moving = np.empty(6), np.empty(6)
    h_row = np.empty(12)  # the limit of each row: leg k at 2k, axis k at 2k + 1
    for k in range(6):
        h_axis[k] = accel if k < 3 else accel_rot
        h_row[2 * k], h_row[2 * k + 1] = leg_accel, h_axis[k]
    pad_a, pad_b = np.empty(12), np.empty(12)
    ends, inner = np.empty(len(REACH_ENDS)), np.empty(len(REACH_BLEND))
    for k in range(len(REACH_ENDS)):
        ends[k] = REACH_ENDS[k]
    for k in range(len(REACH_BLEND)):
        inner[k] = REACH_BLEND[k]
    end = np.empty((6, 6))  # dP, ddP, q1, q2, the legs' Σ|J_j|·h_j and c at the last end
    pa, pb = np.empty((len(inner), 12)), np.empty((len(inner), 12))  # rows a·u + b·x per point
    p_sum, p_c = np.empty((len(inner), 6)), np.empty((len(inner), 6))  # the legs' bound terms
    last_piece, last_s = -1, 0.0
    row = 0
    for i in range(len(piece)):
        offs[i] = row
        if delta[i] == 0.0:
            used[i] = row
            continue
        p = piece[i]
        watch_legs = not follow[p]
        reach = inner if kind[p] == KIND_BLEND else ends
        pt = 0
        x_top = 0.0
        for r in reach:
            s = sb[i] if r == 2.0 else sa[i] + 0.5 * r * delta[i]
            cached = r == 0.0 and p == last_piece and s == last_s  # where the last one ended
            if cached:
                for k in range(6):
                    dP[k], ddP[k], q1[k], q2[k] = end[0, k], end[1, k], end[2, k], end[3, k]
                    p_sum[pt, k], p_c[pt, k] = end[4, k], end[5, k]
            else:
                point(kind, length, p0, d, arc, coef, p, s, P, dP, ddP)
            if not watch_legs:
                for k in range(6):
                    q1[k], q2[k] = 0.0, 0.0
            elif not cached:
                leg_rates(P, dP, ddP, base, plate, tips[p], R_home, R_work, q1, q2, J)
                for j in range(6):  # an axis at rest adds nothing
                    h_moving[j] = h_axis[j] if dP[j] != 0.0 or ddP[j] != 0.0 else 0.0
                for k in range(6):
                    total, jdd = 0.0, 0.0
                    for j in range(6):
                        jdd += J[k, j] * ddP[j]
                        total += abs(J[k, j]) * h_moving[j]
                    p_sum[pt, k], p_c[pt, k] = total, abs(q2[k] - jdd)
            if r == 2.0:
                for k in range(6):
                    end[0, k], end[1, k], end[2, k], end[3, k] = dP[k], ddP[k], q1[k], q2[k]
                    end[4, k], end[5, k] = p_sum[pt, k], p_c[pt, k]
                last_piece, last_s = p, s
            vx = math.sqrt(dP[0] ** 2 + dP[1] ** 2 + dP[2] ** 2)
            vr = math.sqrt(dP[3] ** 2 + dP[4] ** 2 + dP[5] ** 2)
            cap = np.inf
            if vx > 0.0:
                cap = min(cap, (feed[p] / vx) ** 2)
            if vr > 0.0:
                cap = min(cap, (min(feed_rot[p], rapid_rot) / vr) ** 2)
            qm = 0.0
            for k in range(6):
                qm = max(qm, abs(q1[k]))
            if qm > 0.0:
                cap = min(cap, (leg_speed / qm) ** 2)
            ahead = r * delta[i]
            for k in range(6):
                pa[pt, 2 * k] = q1[k] + ahead * q2[k]
                pb[pt, 2 * k] = q2[k]
                pa[pt, 2 * k + 1] = dP[k] + ahead * ddP[k]
                pb[pt, 2 * k + 1] = ddP[k]
            metric = vr if math.isinf(feed[p]) else vx
            x_top = max(x_top, cap)
            if r == 0.0:
                xcap[i] = min(xcap[i], cap)
                speed_of[i, 0] = metric
            elif r == 2.0:
                xcap[i + 1] = min(xcap[i + 1], cap)
                speed_of[i, 1] = metric
            else:
                A[row], B[row], H[row] = ahead, 1.0, cap
                row += 1
            pt += 1
        # blends: each point's limits padded by the bulge a quadratic through it and its
        # neighbours has between points (|Δ²f|/8), both signs: f ± Δ²f/8 within ±h
        signs = 2 if pt > 2 else 1
        u_top = x_top / (2.0 * delta[i])
        for q in range(12):  # the pads: pt is 3 in blends, so one second difference each
            if signs == 2:
                pad_a[q] = 0.125 * (pa[0, q] - 2.0 * pa[1, q] + pa[2, q])
                pad_b[q] = 0.125 * (pb[0, q] - 2.0 * pb[1, q] + pb[2, q])
            else:
                pad_a[q], pad_b[q] = 0.0, 0.0
        for k in range(pt):
            for q in range(12):
                h = h_row[q]
                if q % 2 == 0 and not watch_legs:
                    continue
                if q % 2 == 0 and x_top < np.inf:
                    bound = p_sum[k, q // 2] + p_c[k, q // 2] * x_top
                    bound += abs(pad_a[q]) * u_top + abs(pad_b[q]) * x_top
                    if bound < h * (1.0 - 1e-9):  # the axes' rows keep this leg within h
                        continue
                for sign in range(signs):
                    f = 1.0 if sign == 0 else -1.0
                    a, b = pa[k, q] + f * pad_a[q], pb[k, q] + f * pad_b[q]
                    if a != 0.0 or b != 0.0:  # an axis that does not move adds no row
                        A[row], B[row], H[row] = a, b, h
                        row += 1
        used[i] = row
    offs[len(piece)] = row
