"""Limit checks on every sample, merged into violation spans traceable to G-code lines.

Quantities (each against the machine file): leg ``length`` (retracted .. retracted
+ stroke), leg ``speed`` and ``accel`` (differences of consecutive setpoints, as a
drive receives them), ``base_angle`` and ``plate_angle`` (joint cones),
``condition`` (homogeneous Jacobian condition number, near-singular poses) and
``clearance`` (least distance between leg axes against the leg diameter).

The condition number and the clearance are certified on every sample without an
SVD or a segment-distance computation per sample: both are computed exactly at
anchor samples (every 32nd) and bounded between anchors (singular values move by at most the
Frobenius norm of the Jacobian's change, Weyl; a segment distance by at most the
joints' displacement). Every sample whose bound could reach its limit is
computed exactly, so no violation is missed or invented. The reported extremes
``condition_max`` and ``clearance_min`` are over the exactly computed samples;
``condition_bound`` and ``clearance_bound`` are certified over all samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..machine import Machine
from ..machine import kinematics as kin
from ..machine.kernels import angular_row, leg_vector, segment_gap, singular_extremes
from ..runtime.compiled import compiled

SPANS_KEPT = 1000
"""Violation spans a report lists (the first that end); past them they are counted."""
COND_ANCHOR = 32
GAP_ANCHOR = 32


def _ratio(sv: NDArray) -> NDArray:
    """σmax/σmin per row of (σmax, σmin); inf where singular."""
    with np.errstate(divide="ignore"):
        return np.where(sv[:, 1] > 0, sv[:, 0] / sv[:, 1], np.inf)


def _pair(index: int) -> tuple[int, tuple[int, int]]:
    """(first leg, (leg, leg)) 1-based for a LEG_PAIRS index."""
    i, j = kin.LEG_PAIRS[int(index)]
    return i + 1, (i + 1, j + 1)


_PAIR_I = np.array([i for i, _ in kin.LEG_PAIRS])
_PAIR_J = np.array([j for _, j in kin.LEG_PAIRS])


class _Pass:
    """What the compiled pass gives for one block of n samples: per leg (6, n) the
    lengths, the speed, acceleration and jerk (differences of the setpoints over dt,
    dt², dt³) and the cosines of both joint angles; per sample (n,) each sample's
    Jacobian change and joint drift summed from its anchor.

    The buffers are kept from block to block (fresh ones would cost a page fault per
    4 kB, more than the pass itself) and viewed contiguously at each block's length.
    """

    ROWS = 6 * 6 + 2

    def __init__(self) -> None:
        self._buf = np.empty(0)

    def view(self, n: int) -> None:
        """Point the fields at the first n samples of each buffer row (grown as needed)."""
        if self._buf.size < self.ROWS * n:
            self._buf = np.empty(self.ROWS * n)
        b = self._buf[: self.ROWS * n]
        legs = b[: 36 * n].reshape(6, 6, n)
        self.lengths, self.v, self.a, self.jerk, self.cos_base, self.cos_plate = legs
        self.cond_delta, self.gap_delta = b[36 * n :].reshape(2, n)


@compiled(error_model="numpy")
def _sample_pass(
    f,
    plate,
    base,
    base_axes,
    plate_axes,
    inv_L,
    inv_dt,
    hist,
    cond_every,
    gap_every,
    lengths,
    v,
    a,
    jerk,
    cos_base,
    cos_plate,
    cond_delta,
    gap_delta,
):  # pragma: no cover - compiled
    """Every per-sample quantity of one block from its features f (12, n), into the
    arrays of a :class:`_Pass`; ``hist`` (6, 3) carries each leg's last three lengths,
    newest first, across blocks (NaN: no such sample, so no difference yet).

    The Jacobian's rows are [u_i, w_i] with w_i = (B_i − T) × u_i / L; a sample's step
    is the Frobenius norm of its change from the previous sample, summed from the
    block's anchor (every ``cond_every`` samples) into ``cond_delta``; ``gap_delta`` is
    twice the summed largest plate-joint step from the anchor (every ``gap_every``).
    Leg by leg over the samples, so the loop vectorises.
    """
    n = f.shape[1]
    step2 = np.empty(n)  # squared Jacobian change from the previous sample
    drift2 = np.empty(n)  # squared largest plate-joint step from the previous sample
    for j in range(n):  # (zeroed here: see ``compiled`` on np.zeros in kernels)
        step2[j], drift2[j] = 0.0, 0.0
    for i in range(6):
        Px, Py, Pz = plate[i, 0], plate[i, 1], plate[i, 2]
        Bx, By, Bz = base[i, 0], base[i, 1], base[i, 2]
        bx, by, bz = base_axes[i, 0], base_axes[i, 1], base_axes[i, 2]
        px, py, pz = plate_axes[i, 0], plate_axes[i, 1], plate_axes[i, 2]
        k1, k2, k3 = inv_dt[0], inv_dt[1], inv_dt[2]
        h1, h2, h3 = hist[i, 0], hist[i, 1], hist[i, 2]
        p0 = p1 = p2 = p3 = p4 = p5 = p6 = p7 = p8 = 0.0  # u, w, d of the previous sample
        for j in range(n):
            dx, dy, dz = leg_vector(f, j, Px, Py, Pz, Bx, By, Bz)
            q = math.sqrt(dx * dx + dy * dy + dz * dz)
            lengths[i, j] = q
            d1 = q - h1
            d2 = d1 - (h1 - h2)
            d3 = d2 - ((h1 - h2) - (h2 - h3))
            v[i, j] = abs(d1) * k1 if h1 == h1 else 0.0
            a[i, j] = abs(d2) * k2 if h2 == h2 else 0.0
            jerk[i, j] = abs(d3) * k3 if h3 == h3 else 0.0
            h3, h2, h1 = h2, h1, q
            # joint cone cosines: u against the base axis and the plate axis carried by R
            ux, uy, uz = dx / q, dy / q, dz / q
            cos_base[i, j] = ux * bx + uy * by + uz * bz
            cos_plate[i, j] = (
                ux * (f[0, j] * px + f[1, j] * py + f[2, j] * pz)
                + uy * (f[3, j] * px + f[4, j] * py + f[5, j] * pz)
                + uz * (f[6, j] * px + f[7, j] * py + f[8, j] * pz)
            )
            # the Jacobian row's change and the plate joint's step since the last sample
            wx, wy, wz = angular_row(Bx - f[9, j], By - f[10, j], Bz - f[11, j], ux, uy, uz)
            wx, wy, wz = wx * inv_L, wy * inv_L, wz * inv_L
            e0, e1, e2, e3, e4, e5 = ux - p0, uy - p1, uz - p2, wx - p3, wy - p4, wz - p5
            step2[j] += e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4 + e5 * e5
            ex, ey, ez = dx - p6, dy - p7, dz - p8
            drift2[j] = max(drift2[j], ex * ex + ey * ey + ez * ez)
            p0, p1, p2, p3, p4, p5, p6, p7, p8 = ux, uy, uz, wx, wy, wz, dx, dy, dz
        hist[i, 0], hist[i, 1], hist[i, 2] = h1, h2, h3
    c_acc = 0.0
    g_acc = 0.0
    for j in range(n):
        c_acc = 0.0 if j % cond_every == 0 else c_acc + math.sqrt(step2[j])
        g_acc = 0.0 if j % gap_every == 0 else g_acc + math.sqrt(drift2[j])
        cond_delta[j] = c_acc
        gap_delta[j] = 2.0 * g_acc


JACOBI_TOL = 1e-10
"""One-sided Jacobi stops once every column pair's cosine is below this: the singular
values' relative error goes as its square, far below the double rounding that remains."""


@compiled()
def _singular_extremes(f, idx, plate, base, inv_L, out):  # pragma: no cover - compiled
    """Largest and smallest singular values out (m, 2) of the homogeneous twist Jacobian
    at samples idx (row i = [u_i, w_i / L]).

    By one-sided Jacobi (:func:`~postproc.machine.kernels.singular_extremes`): about
    half the time of LAPACK's SVD through numpy, whose call overhead dominates at 6×6.
    """
    A = np.empty((6, 6))
    for k in range(len(idx)):
        j = idx[k]
        tx, ty, tz = f[9, j], f[10, j], f[11, j]
        for i in range(6):
            dx, dy, dz = leg_vector(
                f, j, plate[i, 0], plate[i, 1], plate[i, 2], base[i, 0], base[i, 1], base[i, 2]
            )
            q = math.sqrt(dx * dx + dy * dy + dz * dz)
            ux, uy, uz = dx / q, dy / q, dz / q
            wx, wy, wz = angular_row(base[i, 0] - tx, base[i, 1] - ty, base[i, 2] - tz, ux, uy, uz)
            A[i, 0], A[i, 1], A[i, 2] = ux, uy, uz
            A[i, 3], A[i, 4], A[i, 5] = wx * inv_L, wy * inv_L, wz * inv_L
        hi, lo = singular_extremes(A, JACOBI_TOL)
        out[k, 0], out[k, 1] = hi, lo


@compiled()
def _pair_distances(f, idx, plate, base, pi, pj, out):  # pragma: no cover - compiled
    """Least distances out (m, pairs) between the leg segments of pairs (pi, pj) at idx."""
    top = np.empty((6, 3))
    for k in range(len(idx)):
        j = idx[k]
        for i in range(6):
            dx, dy, dz = leg_vector(
                f, j, plate[i, 0], plate[i, 1], plate[i, 2], base[i, 0], base[i, 1], base[i, 2]
            )
            top[i, 0], top[i, 1], top[i, 2] = base[i, 0] + dx, base[i, 1] + dy, base[i, 2] + dz
        for p in range(len(pi)):
            out[k, p] = segment_gap(base[pi[p]], top[pi[p]], base[pj[p]], top[pj[p]])


@dataclass
class Span:
    """One run of consecutive violating samples of one quantity on one leg (or pair)."""

    quantity: str
    leg: int | None
    limit: float
    worst: float
    t_start: float
    t_end: float
    lines: list[int]
    pair: tuple[int, int] | None = None

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "line": self.lines[0],
            "lines": self.lines,
            "leg": self.leg,
            "quantity": self.quantity,
            "worst": self.worst,
            "limit": self.limit,
            "t_start": self.t_start,
            "t_end": self.t_end,
        }
        if self.pair is not None:
            d["pair"] = list(self.pair)
        return d


@dataclass
class _Open:
    span: Span
    last_k: int


@dataclass
class Stats:
    """Extremes over the whole path."""

    length_min: NDArray[np.float64] = field(default_factory=lambda: np.full(6, np.inf))
    length_max: NDArray[np.float64] = field(default_factory=lambda: np.full(6, -np.inf))
    speed_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    accel_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    jerk_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    """Peak third difference of each leg's setpoints over dt³ (reported, not limited)."""
    base_angle_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    plate_angle_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    condition_max: float = 0.0
    condition_bound: float = 0.0
    """Certified upper bound of the condition number over every sample."""
    clearance_min: float = np.inf
    clearance_bound: float = np.inf
    """Certified lower bound of the leg-axis distance over every sample."""
    pose_min: NDArray[np.float64] = field(default_factory=lambda: np.full(6, np.inf))
    pose_max: NDArray[np.float64] = field(default_factory=lambda: np.full(6, -np.inf))
    violation_count: int = 0
    """Every violation span, also those past the ``SPANS_KEPT`` listed."""


def limits_of(machine: Machine) -> dict[str, float]:
    """The machine's limit of each checked quantity but the stroke (mm, s, deg)."""
    spec = machine.spec
    return {
        "speed": spec.legs.max_speed_mm_s,
        "accel": spec.legs.max_accel_mm_s2,
        "base_angle": spec.base.max_joint_angle_deg,
        "plate_angle": spec.plate.max_joint_angle_deg,
        "condition": spec.control.max_condition,
        "clearance": spec.legs.diameter_mm,
    }


class Checker:
    """Checks sample blocks in order, keeping the state that spans block boundaries."""

    def __init__(self, machine: Machine, dt: float) -> None:
        self.m = machine
        self.dt = dt
        self.limits = limits_of(machine)
        self.stats = Stats()
        self.spans: list[Span] = []
        self.span_count = 0
        self._open: dict[tuple, _Open] = {}
        # each leg's last three lengths, newest first (NaN: no such sample yet)
        self._hist = np.full((6, 3), np.nan)
        self._k0 = 0  # global index of the block's first sample
        self._pass = _Pass()
        self._inv_dt = np.array([1.0 / dt, 1.0 / dt**2, 1.0 / dt**3])  # speed, accel, jerk
        self._L = machine.characteristic_length

    # -- per block -----------------------------------------------------------------

    def update(
        self,
        t: NDArray[np.float64],
        line: NDArray[np.int64],
        pose: NDArray[np.float64],
        feats: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Check one block of poses (6, n) and their features (12, n); its leg lengths (6, n).

        One compiled pass over the samples gives every per-sample quantity; masks and
        spans are built only for a quantity the block breaks, and the condition number
        and clearance exactly only where needed.
        """
        n = len(t)
        m = self.m
        f = np.ascontiguousarray(feats)
        s = self._pass
        s.view(n)
        _sample_pass(
            f,
            m.plate_joints,
            m.base_joints,
            m.base_axes,
            m.plate_axes,
            1.0 / self._L,
            self._inv_dt,
            self._hist,
            COND_ANCHOR,
            GAP_ANCHOR,
            s.lengths,
            s.v,
            s.a,
            s.jerk,
            s.cos_base,
            s.cos_plate,
            s.cond_delta,
            s.gap_delta,
        )
        self._legs(t, line, pose, s)
        self._angles(t, line, s)
        self._platform(t, line, f, s.cond_delta, n)
        self._gaps(t, line, f, s.gap_delta, n)
        self._k0 += n
        return s.lengths.copy()

    def _legs(self, t: NDArray, line: NDArray, pose: NDArray, s: _Pass) -> None:
        """Pose bounds; leg stroke, speed and acceleration."""
        st = self.stats
        lim = self.limits
        m = self.m
        np.minimum(st.pose_min, pose.min(axis=1), out=st.pose_min)
        np.maximum(st.pose_max, pose.max(axis=1), out=st.pose_max)
        L = s.lengths
        lo, hi, v_hi, a_hi = L.min(axis=1), L.max(axis=1), s.v.max(axis=1), s.a.max(axis=1)
        j_hi = s.jerk.max(axis=1)
        np.minimum(st.length_min, lo, out=st.length_min)
        np.maximum(st.length_max, hi, out=st.length_max)
        np.maximum(st.speed_max, v_hi, out=st.speed_max)
        np.maximum(st.accel_max, a_hi, out=st.accel_max)
        np.maximum(st.jerk_max, j_hi, out=st.jerk_max)
        for quantity, value, limit, low, hot in (
            ("length", L, m.min_length, True, lo.min() < m.min_length),
            ("length", L, m.max_length, False, hi.max() > m.max_length),
            ("speed", s.v, lim["speed"], False, v_hi.max() > lim["speed"]),
            ("accel", s.a, lim["accel"], False, a_hi.max() > lim["accel"]),
        ):
            self._check(quantity, t, line, value, limit, low, hot)

    def _angles(self, t: NDArray, line: NDArray, s: _Pass) -> None:
        """Joint cone angles at both ends of every leg."""
        st = self.stats
        lim = self.limits
        for name, cos, out in (
            ("base_angle", s.cos_base, st.base_angle_max),
            ("plate_angle", s.cos_plate, st.plate_angle_max),
        ):
            low_cos = cos.min(axis=1)
            np.maximum(out, np.degrees(np.arccos(np.clip(low_cos, -1.0, 1.0))), out=out)
            hot = bool(low_cos.min() < np.cos(np.radians(lim[name])))
            ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) if hot else cos
            self._check(name, t, line, ang, lim[name], False, hot)

    def _platform(self, t: NDArray, line: NDArray, f: NDArray, delta: NDArray, n: int) -> None:
        """Condition number of the Jacobian (near-singular poses)."""
        limit = self.limits["condition"]
        cond = self._condition(f, delta, n)
        self._check("condition", t, line, cond, limit, False, bool(cond.max() > limit))

    def _gaps(self, t: NDArray, line: NDArray, f: NDArray, delta: NDArray, n: int) -> None:
        """Least distance between leg axes against the leg diameter."""
        limit = self.limits["clearance"]
        dist, pair = self._clearance(f, delta, n)
        self._check("clearance", t, line, dist, limit, True, bool(dist.min() < limit), pair)

    def _singular(self, f: NDArray, idx: NDArray) -> NDArray:
        """Largest and smallest singular values (m, 2) of the Jacobians at samples idx."""
        m = self.m
        out = np.empty((len(idx), 2))
        _singular_extremes(f, idx, m.plate_joints, m.base_joints, 1.0 / self._L, out)
        return out

    def _segments(self, f: NDArray, idx: NDArray) -> NDArray:
        """Distances (m, 15) of all leg pairs at samples idx."""
        m = self.m
        out = np.empty((len(idx), len(_PAIR_I)))
        _pair_distances(f, idx, m.plate_joints, m.base_joints, _PAIR_I, _PAIR_J, out)
        return out

    def _condition(self, f: NDArray, delta: NDArray, n: int) -> NDArray[np.float64]:
        """Condition number per sample: exact at anchors and wherever the limit is in reach.

        A sample's Jacobian differs from its anchor's by at most ``delta``, the summed
        Frobenius norms of its steps since the anchor (triangle inequality), and singular
        values move by at most that (Weyl). Elsewhere the value is 0, certified below
        the limit.
        """
        anchors = np.arange(0, n, COND_ANCHOR)
        sv = self._singular(f, anchors)
        smax = np.repeat(sv[:, 0], COND_ANCHOR)[:n]
        smin = np.repeat(sv[:, 1], COND_ANCHOR)[:n]
        with np.errstate(divide="ignore"):
            bound = np.where(smin > delta, (smax + delta) / (smin - delta), np.inf)
        cond = np.zeros(n)
        cond[anchors] = _ratio(sv)
        need = np.flatnonzero(bound > self.limits["condition"])
        need = need[need % COND_ANCHOR != 0]
        if len(need):
            cond[need] = _ratio(self._singular(f, need))
        bound[anchors] = cond[anchors]
        bound[need] = cond[need]
        st = self.stats
        st.condition_max = max(st.condition_max, float(cond.max()))
        st.condition_bound = max(st.condition_bound, float(bound.max()))
        return cond

    def _clearance(self, f: NDArray, delta: NDArray, n: int) -> tuple[NDArray, NDArray]:
        """Least leg-axis distance per sample (exact where the limit is in reach) and its pair.

        Between anchors every plate joint moves at most the summed largest step, and
        a segment distance by at most twice that (``delta``). Elsewhere the value is
        +inf, certified above the limit.
        """
        anchors = np.arange(0, n, GAP_ANCHOR)
        da = self._segments(f, anchors)
        lower = np.repeat(da.min(axis=1), GAP_ANCHOR)[:n] - delta
        dist = np.full(n, np.inf)
        pair = np.zeros(n, dtype=np.int64)
        dist[anchors] = da.min(axis=1)
        pair[anchors] = da.argmin(axis=1)
        need = np.flatnonzero(lower < self.limits["clearance"])
        need = need[need % GAP_ANCHOR != 0]
        if len(need):
            dn = self._segments(f, need)
            dist[need] = dn.min(axis=1)
            pair[need] = dn.argmin(axis=1)
        lower[anchors] = dist[anchors]
        lower[need] = dist[need]
        st = self.stats
        st.clearance_min = min(st.clearance_min, float(dist.min()))
        st.clearance_bound = min(st.clearance_bound, float(lower.min()))
        return dist, pair

    # -- spans --------------------------------------------------------------------

    def _check(
        self,
        quantity: str,
        t: NDArray,
        line: NDArray,
        value: NDArray,
        limit: float,
        low: bool,
        hot: bool,
        pair: NDArray | None = None,
    ) -> None:
        """Open, extend and close the spans of one quantity (value: (k, n) or (n,)).

        ``low``: smaller is worse (a sample violates below ``limit``, else above);
        ``hot``: any sample of the block violates (else the call only closes spans
        left open by the previous block).
        """
        if not hot:
            for key in [k for k in self._open if k[0] == quantity and k[2] == low]:
                self._close(self._open.pop(key).span)
            return
        if value.ndim == 1:
            value = value[None]
        mask = value < limit if low else value > limit
        n = mask.shape[1]
        for col in range(mask.shape[0]):
            key = (quantity, col, low)
            idx = np.flatnonzero(mask[col])
            opened = self._open.pop(key, None)
            if not len(idx):
                if opened is not None:
                    self._close(opened.span)
                continue
            cut = np.flatnonzero(np.diff(idx) > 1) + 1
            runs = np.split(idx, cut)
            if opened is not None and not (runs[0][0] == 0 and opened.last_k == self._k0 - 1):
                self._close(opened.span)
                opened = None
            for r_i, run in enumerate(runs):
                vals = value[col, run]
                w = int(run[np.argmin(vals) if low else np.argmax(vals)])
                worst = float(value[col, w])
                lines = np.unique(line[run]).tolist()
                if r_i == 0 and opened is not None:
                    sp = opened.span
                    if (worst < sp.worst) if low else (worst > sp.worst):
                        sp.worst = worst
                        if pair is not None:
                            sp.leg, sp.pair = _pair(pair[w])
                    sp.t_end = float(t[run[-1]])
                    sp.lines = sorted(set(sp.lines).union(lines))
                else:
                    leg, pr = (
                        _pair(pair[w])
                        if pair is not None
                        else (col + 1 if mask.shape[0] == 6 else None, None)
                    )
                    sp = Span(
                        quantity,
                        leg,
                        float(limit),
                        worst,
                        float(t[run[0]]),
                        float(t[run[-1]]),
                        lines,
                        pr,
                    )
                if run[-1] == n - 1:
                    self._open[key] = _Open(sp, self._k0 + n - 1)
                else:
                    self._close(sp)

    def _close(self, span: Span) -> None:
        """A span has ended: kept if fewer than ``SPANS_KEPT`` are, counted always."""
        self.span_count += 1
        if len(self.spans) < SPANS_KEPT:
            self.spans.append(span)

    def finish(self) -> list[Span]:
        """Close open spans; the spans kept, in time order (``span_count`` says how
        many there were)."""
        for op in self._open.values():
            self._close(op.span)
        self._open.clear()
        self.stats.violation_count = self.span_count
        return sorted(self.spans, key=lambda s: (s.t_start, s.quantity, s.leg or 0))
