"""Timed trajectory: canonical moves in, machine positions sampled at a fixed cycle out.

Each motion is a segment with a trapezoidal speed profile along its path
length (mm, or deg for a move of the rotary axes alone). Look-ahead runs over a
buffer of segments with the junction speeds of grbl's junction-deviation model:
a corner between two blended segments is taken at the speed at which a circle
deviating ``δ`` from the corner would be followed at the path acceleration; the
path itself still passes through every programmed point. G61/G61.1 moves,
dwells and program stops end at rest. Arcs are sampled on their exact circle
(or helix); A/B/C move linearly with the path.

Both look-ahead passes are closed-form prefix/suffix minima (vectorised), so the
planner costs a few numpy passes per buffer of segments. Only segments whose
speed profile can no longer change are released, and memory stays bounded.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .canon import Arc, Dwell, Event, Feed, Move, PathControl, Rapid
from .machine import Machine

_PLANE_AXES = {"XY": (0, 1, 2), "ZX": (2, 0, 1), "YZ": (1, 2, 0)}
_PLANE_CODE = {"XY": 0, "ZX": 1, "YZ": 2}
_AXES_OF = np.array([_PLANE_AXES[p] for p in ("XY", "ZX", "YZ")])
_KIND_LINE, _KIND_ARC, _KIND_HOLD = 0, 1, 2
_EPS = 1e-9


class SampleBlock(NamedTuple):
    """A run of consecutive samples: times (s), G-code lines and machine positions."""

    t: NDArray[np.float64]
    line: NDArray[np.int64]
    pos: NDArray[np.float64]
    """(n, 6): x, y, z in mm and a, b, c in deg, machine coordinates."""


@dataclass(frozen=True)
class Limits:
    """Path limits from the machine file, in mm/s, mm/s², deg/s, deg/s²."""

    rapid: float
    max_feed: float
    accel: float
    rapid_rot: float
    accel_rot: float
    deviation: float
    rot_scale: float
    """mm per deg used to weigh rotary axes in junction angles (the plate radius)."""

    @classmethod
    def of(cls, machine: Machine) -> Limits:
        m = machine.spec.motion
        return cls(
            rapid=m.rapid_mm_min / 60.0,
            max_feed=m.max_feed_mm_min / 60.0,
            accel=m.max_accel_mm_s2,
            rapid_rot=m.rapid_deg_min / 60.0,
            accel_rot=m.max_accel_deg_s2,
            deviation=m.junction_deviation_mm,
            rot_scale=machine.characteristic_length * math.pi / 180.0,
        )


class _Rows:
    """Raw segment fields appended per move: flat lists, cheap in the move loop.

    Each row is a segment from the previous row's end (``start`` for the first)
    to its own end. ``path`` indexes ``paths`` (the distinct path-control modes);
    arc parameters are kept only for arc rows, with their row numbers.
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

    def __len__(self) -> int:
        return len(self.kind)


@dataclass
class _Timed:
    """Committed segments with their profiles, ready for sampling."""

    t0: NDArray[np.float64]
    dur: NDArray[np.float64]
    v0: NDArray[np.float64]
    vc: NDArray[np.float64]
    acc: NDArray[np.float64]
    ta: NDArray[np.float64]
    tc: NDArray[np.float64]
    length: NDArray[np.float64]
    line: NDArray[np.int64]
    p0: NDArray[np.float64]
    d: NDArray[np.float64]
    is_arc: NDArray[np.bool_]
    arc: NDArray[np.float64]  # (n, 7): plane, ca, cb, r0, dr, theta0, sweep

    def __len__(self) -> int:
        return len(self.t0)

    def positions(self, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Positions (n, 6) and segment indices at times t (within these segments)."""
        idx = np.searchsorted(self.t0, t, side="right") - 1
        np.clip(idx, 0, len(self.t0) - 1, out=idx)
        tau = np.clip(t - self.t0[idx], 0.0, self.dur[idx])
        v0, vc, a = self.v0[idx], self.vc[idx], self.acc[idx]
        ta, tc = self.ta[idx], self.tc[idx]
        s_acc = v0 * np.minimum(tau, ta) + 0.5 * a * np.minimum(tau, ta) ** 2
        s_cru = vc * np.clip(tau - ta, 0.0, tc)
        td = np.clip(tau - ta - tc, 0.0, None)
        s_dec = vc * td - 0.5 * a * td**2
        s = s_acc + s_cru + s_dec
        length = self.length[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(length > 0, np.clip(s / length, 0.0, 1.0), 0.0)
        pos = self.p0[idx] + frac[:, None] * self.d[idx]
        arcs = np.flatnonzero(self.is_arc[idx])
        if len(arcs):
            g = self.arc[idx[arcs]]
            f = frac[arcs]
            theta = g[:, 5] + f * g[:, 6]
            r = g[:, 3] + f * g[:, 4]
            axes = _AXES_OF[g[:, 0].astype(np.int64)]
            pos[arcs, axes[:, 0]] = g[:, 1] + r * np.cos(theta)
            pos[arcs, axes[:, 1]] = g[:, 2] + r * np.sin(theta)
        return pos, idx


class Planner:
    """Plans and samples a stream of canonical moves for one machine.

    ``rate_hz`` overrides the machine's cycle; ``feed_scale`` maps G-code lines
    to a factor (≤ 1) on their programmed feed (used by fit-feed);
    ``start`` is the machine position before the first move.
    """

    BUFFER = 4096
    CHUNK = 16384

    def __init__(
        self,
        machine: Machine,
        rate_hz: float | None = None,
        feed_scale: Mapping[int, float] | None = None,
        start: Iterable[float] | None = None,
    ) -> None:
        self.limits = Limits.of(machine)
        self.dt = 1.0 / rate_hz if rate_hz else machine.cycle_s
        self.feed_scale = dict(feed_scale or {})
        self.start = tuple(float(v) for v in start) if start is not None else (0.0,) * 6
        self.duration = 0.0
        self.sample_count = 0
        self.paths: dict[PathControl, int] = {}

    # -- moves to rows --------------------------------------------------------------

    def samples(self, moves: Iterable[Move]) -> Iterator[SampleBlock]:
        """Sample blocks (at most CHUNK samples each) covering the whole program."""
        here = self.start
        rows = _Rows(here)
        carry = _Carry(self)
        paths: dict[PathControl, int] = {}
        self.paths = paths
        for m in moves:
            cls = type(m)
            if cls is Feed or cls is Arc or cls is Rapid:
                end = m.end
                if end == here and cls is not Arc:
                    continue
                if cls is Rapid:
                    rows.speed.append(math.nan)
                elif m.time is not None:
                    rows.speed.append(-m.time)
                else:
                    rows.speed.append(m.feed / 60.0)
                path = paths.get(m.path)
                if path is None:
                    path = paths[m.path] = len(paths)
                rows.path.append(path)
                if cls is Arc:
                    rows.arc_rows.append(len(rows.kind))
                    a, b, _ = _PLANE_AXES[m.plane]
                    sign = 1.0 if m.direction == "ccw" else -1.0
                    rows.arc.append((_PLANE_CODE[m.plane], m.center[a], m.center[b], sign, m.turns))
                    rows.kind.append(_KIND_ARC)
                else:
                    rows.kind.append(_KIND_LINE)
                rows.end.extend(end)
                rows.line.append(m.line)
                rows.hold.append(0.0)
                here = end
            elif cls is Dwell or (cls is Event and m.stops_motion):
                rows.kind.append(_KIND_HOLD)
                rows.end.extend(here)
                rows.line.append(m.line)
                rows.speed.append(0.0)
                rows.path.append(-1)
                rows.hold.append(m.seconds if cls is Dwell else 0.0)
            else:
                continue
            if len(rows.kind) >= self.BUFFER:
                yield from carry.feed(rows, final=False)
                rows = _Rows(here)
        yield from carry.feed(rows, final=True)
        self.duration = carry.t_end
        self.sample_count = carry.k


class _Carry:
    """Look-ahead state between buffers: uncommitted segments and the sample clock."""

    def __init__(self, planner: Planner) -> None:
        self.p = planner
        self.pending: dict[str, NDArray] | None = None
        self.w_start = 0.0  # entry speed² of the first pending segment
        self.t_end = 0.0
        self.k = 0  # next sample index (time k·dt)
        self.last_pos = np.array(planner.start, dtype=np.float64)
        self.last_line = 0
        self.out_t: list[NDArray] = []
        self.out_line: list[NDArray] = []
        self.out_pos: list[NDArray] = []
        self.out_n = 0

    def feed(self, rows: _Rows, final: bool) -> Iterator[SampleBlock]:
        segs = _geometry(rows, self.p) if len(rows) else None
        if self.pending is not None and segs is not None:
            segs = {k: np.concatenate([self.pending[k], segs[k]]) for k in segs}
        elif segs is None:
            segs = self.pending
        self.pending = None
        if segs is not None and len(segs["length"]):
            commit, w = _plan(segs, self.w_start, final)
            if commit < len(segs["length"]):
                self.pending = {k: v[commit:] for k, v in segs.items()}
            if commit:
                done = {k: v[:commit] for k, v in segs.items()}
                timed = _profile(done, w[: commit + 1], self.w_start, self.t_end)
                self.w_start = float(w[commit])
                self.t_end = float(timed.t0[-1] + timed.dur[-1])
                yield from self._sample(timed)
        if final:
            yield from self._finish()

    def _sample(self, timed: _Timed) -> Iterator[SampleBlock]:
        dt = self.p.dt
        k_end = math.ceil(self.t_end / dt - 1e-9)
        while self.k < k_end:
            n = min(k_end - self.k, Planner.CHUNK - self.out_n)
            t = (self.k + np.arange(n)) * dt
            pos, idx = timed.positions(t)
            self.out_t.append(t)
            self.out_line.append(timed.line[idx])
            self.out_pos.append(pos)
            self.out_n += n
            self.k += n
            if self.out_n >= Planner.CHUNK:
                yield self._flush()
        self.last_pos = timed.p0[-1] + timed.d[-1]
        if timed.is_arc[-1]:
            self.last_pos = timed.positions(np.array([self.t_end]))[0][0]
        self.last_line = int(timed.line[-1])

    def _finish(self) -> Iterator[SampleBlock]:
        """The closing sample at the first cycle at or after the end, holding the end point."""
        self.out_t.append(np.array([self.k * self.p.dt]))
        self.out_line.append(np.array([self.last_line], dtype=np.int64))
        self.out_pos.append(self.last_pos[None, :].copy())
        self.out_n += 1
        self.k += 1
        yield self._flush()

    def _flush(self) -> SampleBlock:
        block = SampleBlock(
            np.concatenate(self.out_t),
            np.concatenate(self.out_line).astype(np.int64),
            np.concatenate(self.out_pos),
        )
        self.out_t, self.out_line, self.out_pos, self.out_n = [], [], [], 0
        return block


def _geometry(rows: _Rows, planner: Planner) -> dict[str, NDArray]:
    """Lengths, speed and acceleration limits, tangents and arc parameters per segment."""
    lim = planner.limits
    kind = np.array(rows.kind, dtype=np.int64)
    n = len(kind)
    p1 = np.array(rows.end, dtype=np.float64).reshape(n, 6)
    p0 = np.empty_like(p1)
    p0[0] = rows.start
    p0[1:] = p1[:-1]
    d = p1 - p0
    is_arc = kind == _KIND_ARC
    lin = np.linalg.norm(d[:, :3], axis=1)
    rot = np.linalg.norm(d[:, 3:], axis=1)
    arc = np.zeros((n, 7))
    t_in = np.zeros((n, 6))
    t_out = np.zeros((n, 6))
    scale6 = np.array([1.0, 1.0, 1.0, lim.rot_scale, lim.rot_scale, lim.rot_scale])
    t_line = d * scale6
    norm = np.linalg.norm(t_line, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_line = np.where(norm > 0, t_line / norm, 0.0)
    t_in[:] = t_line
    t_out[:] = t_line
    r_min = np.full(n, np.inf)
    if rows.arc_rows:
        ia = np.array(rows.arc_rows, dtype=np.int64)
        a_raw = np.array(rows.arc, dtype=np.float64)
        plane = a_raw[:, 0].astype(np.int64)
        axes = _AXES_OF[plane]
        ca, cb, sign, turns = a_raw[:, 1], a_raw[:, 2], a_raw[:, 3], a_raw[:, 4]
        rows_ = np.arange(len(ia))
        sa = p0[ia, axes[:, 0]] - ca
        sb = p0[ia, axes[:, 1]] - cb
        ea = p1[ia, axes[:, 0]] - ca
        eb = p1[ia, axes[:, 1]] - cb
        r0 = np.hypot(sa, sb)
        r1 = np.hypot(ea, eb)
        th0 = np.arctan2(sb, sa)
        th1 = np.arctan2(eb, ea)
        sweep = np.mod(sign * (th1 - th0), 2 * np.pi)
        same = np.hypot(ea - sa, eb - sb) < _EPS
        sweep = np.where(same | (sweep < 1e-12), 2 * np.pi, sweep) + 2 * np.pi * (turns - 1)
        sweep *= sign
        planar = np.abs(sweep) * 0.5 * (r0 + r1)
        axial = d[ia, axes[:, 2]]
        lin[ia] = np.hypot(planar, axial)
        arc[ia] = np.column_stack([plane, ca, cb, r0, r1 - r0, th0, sweep])
        d[ia, axes[:, 0]] = 0.0  # the in-plane motion comes from the angle, not from d
        d[ia, axes[:, 1]] = 0.0
        r_min[ia] = np.minimum(r0, r1)
        for tangent, th, r in ((t_in, th0, r0), (t_out, th0 + sweep, r1)):
            vec = np.zeros((len(ia), 6))
            vec[rows_, axes[:, 0]] = -np.sin(th) * r * sweep
            vec[rows_, axes[:, 1]] = np.cos(th) * r * sweep
            vec[rows_, axes[:, 2]] = axial
            vec[:, 3:] = (p1[ia, 3:] - p0[ia, 3:]) * lim.rot_scale
            tangent[ia] = vec / np.linalg.norm(vec, axis=1, keepdims=True)
    hold = kind == _KIND_HOLD
    pure_rot = (lin < _EPS) & (rot > _EPS) & ~hold
    length = np.where(pure_rot, rot, lin)
    length[hold] = 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        rot_per = np.where(length > 0, rot / length, 0.0)  # deg per path unit
        rot_cap_v = np.where(rot_per > 0, lim.rapid_rot / rot_per, np.inf)
        rot_cap_a = np.where(rot_per > 0, lim.accel_rot / rot_per, np.inf)
    speed = np.array(rows.speed, dtype=np.float64)
    rapid = np.isnan(speed)
    inverse = speed < 0
    acc = np.where(pure_rot, lim.accel_rot, np.minimum(lim.accel, rot_cap_a))
    acc = np.where(is_arc, acc * math.sqrt(3) / 2, acc)
    with np.errstate(invalid="ignore", divide="ignore"):
        vmax = np.where(rapid, np.where(pure_rot, lim.rapid_rot, lim.rapid), speed)
        # G93: the cruise speed that covers L in the programmed time T from rest to rest,
        # v = (aT − √(a²T² − 4aL)) / 2; the fastest triangle when T is too short for that.
        T = -speed
        disc = (acc * T) ** 2 - 4 * acc * length
        v_time = np.where(
            disc >= 0, (acc * T - np.sqrt(np.maximum(disc, 0))) / 2, np.sqrt(acc * length)
        )
        vmax = np.where(inverse, v_time, vmax)
    vmax = np.where(~rapid & ~pure_rot, np.minimum(vmax, lim.max_feed), vmax)
    vmax = np.minimum(vmax, rot_cap_v)
    if planner.feed_scale:
        lines = np.array(rows.line, dtype=np.int64)
        factor = np.array([planner.feed_scale.get(int(li), 1.0) for li in lines])
        vmax = vmax * factor
    vmax = np.minimum(vmax, np.sqrt(0.5 * lim.accel * r_min))
    vmax[hold] = 0.0
    modes = list(planner.paths)
    exact_of = np.array([p.exact for p in modes] + [True])
    dev_of = np.array(
        [lim.deviation if p.tolerance is None else p.tolerance for p in modes] + [0.0]
    )
    path = np.array(rows.path, dtype=np.int64)  # −1 (holds) picks the last entry
    return {
        "length": length,
        "vmax": vmax,
        "acc": acc,
        "exact": exact_of[path],
        "deviation": dev_of[path],
        "hold": np.array(rows.hold, dtype=np.float64),
        "is_hold": hold,
        "t_in": t_in,
        "t_out": t_out,
        "line": np.array(rows.line, dtype=np.int64),
        "p0": p0,
        "d": d,
        "is_arc": is_arc,
        "arc": arc,
    }


def _junction_caps(segs: dict[str, NDArray]) -> NDArray[np.float64]:
    """Max entry speed² at each junction i (between segment i-1 and i), i = 1..n-1."""
    vmax = segs["vmax"]
    cos = np.einsum("ij,ij->i", segs["t_out"][:-1], segs["t_in"][1:])
    sin_half = np.sqrt(np.clip(0.5 * (1.0 + cos), 0.0, 1.0))  # grbl: sin(θ/2), θ the turn
    acc = np.minimum(segs["acc"][:-1], segs["acc"][1:])
    with np.errstate(divide="ignore"):
        w = np.where(
            sin_half >= 1.0 - 1e-12,
            np.inf,
            acc * segs["deviation"][:-1] * sin_half / (1.0 - sin_half),
        )
    w = np.minimum(w, np.minimum(vmax[:-1], vmax[1:]) ** 2)
    stop = segs["exact"][:-1] | segs["is_hold"][:-1] | segs["is_hold"][1:]
    return np.where(stop, 0.0, w)


def _passes(caps: NDArray[np.float64], dist: NDArray[np.float64]) -> NDArray[np.float64]:
    """Speed² at every junction under the caps and the acceleration distances 2·a·L.

    Backward B_i = min(C_i, B_{i+1} + D_i) and forward F_{i+1} = min(B_{i+1}, F_i + D_i)
    are min-plus recurrences; with prefix sums P they are a suffix and a prefix
    minimum: B_i = min_{j≥i}(C_j + P_j) − P_i and F_i = P_i + min_{j≤i}(B_j − P_j).
    """
    P = np.concatenate([[0.0], np.cumsum(dist)])
    back = np.minimum.accumulate((caps + P)[::-1])[::-1] - P
    return np.maximum(P + np.minimum.accumulate(back - P), 0.0)


def _plan(segs: dict[str, NDArray], w_start: float, final: bool) -> tuple[int, NDArray]:
    """How many leading segments are final, and the speed² at every junction.

    Planned twice, once stopping at the end of the buffer and once with the end
    left open: where the two agree, moves still to come cannot change the
    profile, so those segments can be released.
    """
    n = len(segs["length"])
    vmax2 = segs["vmax"] ** 2
    caps = np.empty(n + 1)
    caps[0] = w_start
    caps[1:n] = np.minimum(_junction_caps(segs), np.minimum(vmax2[:-1], vmax2[1:]))
    caps[n] = 0.0
    dist = 2.0 * segs["acc"] * segs["length"]
    w = _passes(caps, dist)
    if final:
        return n, w
    open_caps = caps.copy()
    open_caps[n] = vmax2[-1]
    w_open = _passes(open_caps, dist)
    differ = np.flatnonzero(np.abs(w_open - w) > 1e-9 * (1.0 + w_open))
    commit = max(int(differ[0]) - 1, 0) if len(differ) else n
    return commit, w


def _profile(segs: dict[str, NDArray], w: NDArray, w_in0: float, t_start: float) -> _Timed:
    """Trapezoids (accelerate, cruise, decelerate) for committed segments; w: junction speed²."""
    w0 = w[:-1].copy()
    w1 = w[1:].copy()
    w0[0] = w_in0
    length = segs["length"]
    a = segs["acc"]
    vmax = segs["vmax"]
    v0 = np.sqrt(w0)
    v1 = np.sqrt(w1)
    vc = np.minimum(vmax, np.sqrt(np.maximum((2 * a * length + w0 + w1) / 2, 0.0)))
    vc = np.maximum(vc, np.maximum(v0, v1))
    with np.errstate(invalid="ignore", divide="ignore"):
        ta = np.where(a > 0, (vc - v0) / a, 0.0)
        td = np.where(a > 0, (vc - v1) / a, 0.0)
        s_ad = np.where(a > 0, (2 * vc**2 - w0 - w1) / (2 * a), 0.0)
        tc = np.where(vc > 0, np.maximum(length - s_ad, 0.0) / vc, 0.0)
    hold = segs["is_hold"]
    ta[hold] = td[hold] = 0.0
    tc[hold] = segs["hold"][hold]
    dur = ta + tc + td
    t0 = t_start + np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    return _Timed(
        t0=t0,
        dur=dur,
        v0=np.where(hold, 0.0, v0),
        vc=np.where(hold, 0.0, vc),
        acc=a,
        ta=ta,
        tc=np.where(hold, 0.0, tc),
        length=length,
        line=segs["line"],
        p0=segs["p0"],
        d=segs["d"],
        is_arc=segs["is_arc"],
        arc=segs["arc"],
    )
