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

from . import kinematics as kin
from .kernels import angular_rows
from .machine import Machine

COND_ANCHOR = 32
GAP_ANCHOR = 32


def _tail(diffs: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """The last n columns of diffs (6, m), zero-padded in front (no earlier sample)."""
    out = np.zeros((diffs.shape[0], n))
    k = min(n, diffs.shape[1])
    if k:
        out[:, n - k :] = diffs[:, diffs.shape[1] - k :]
    return out


def _jacobians(u: NDArray, w: NDArray, idx: NDArray) -> NDArray:
    """Homogeneous twist Jacobians (m, 6, 6) at samples idx: row i = [u_i, w_i]."""
    J = np.empty((len(idx), 6, 6))
    J[:, :, :3] = u[:, :, idx].transpose(2, 1, 0)
    J[:, :, 3:] = w[:, :, idx].transpose(2, 1, 0)
    return J


def _ratio(sv: NDArray) -> NDArray:
    """σmax/σmin per row of singular values; inf where singular."""
    with np.errstate(divide="ignore"):
        return np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], np.inf)


def _pair(index: int) -> tuple[int, tuple[int, int]]:
    """(first leg, (leg, leg)) 1-based for a LEG_PAIRS index."""
    i, j = kin.LEG_PAIRS[int(index)]
    return i + 1, (i + 1, j + 1)


_PAIR_I = np.array([i for i, _ in kin.LEG_PAIRS])
_PAIR_J = np.array([j for _, j in kin.LEG_PAIRS])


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
        self._open: dict[tuple, _Open] = {}
        self._prev = np.empty((6, 0))  # the last three lengths of the previous block
        self._k0 = 0  # global index of the block's first sample
        self._B = machine.base_joints.T[:, :, None]
        self._L = machine.characteristic_length

    # -- per block -----------------------------------------------------------------

    def update(
        self,
        t: NDArray[np.float64],
        line: NDArray[np.int64],
        pose: NDArray[np.float64],
        feats: NDArray[np.float64],
        d: NDArray[np.float64],
        lengths: NDArray[np.float64],
    ) -> None:
        """Check one block: poses (6, n), features (12, n), legs (3, 6, n), lengths (6, n)."""
        n = len(t)
        self._legs(t, line, pose, lengths, n)
        u = d / lengths[None]
        self._angles(t, line, u, feats, n)
        self._gaps(t, line, d, n)
        self._platform(t, line, u, feats, n)
        self._k0 += n

    def _legs(self, t: NDArray, line: NDArray, pose: NDArray, lengths: NDArray, n: int) -> None:
        """Pose bounds; leg stroke, speed and acceleration."""
        st = self.stats
        lim = self.limits
        m = self.m
        np.minimum(st.pose_min, pose.min(axis=1), out=st.pose_min)
        np.maximum(st.pose_max, pose.max(axis=1), out=st.pose_max)
        lo, hi = lengths.min(axis=1), lengths.max(axis=1)
        np.minimum(st.length_min, lo, out=st.length_min)
        np.maximum(st.length_max, hi, out=st.length_max)
        self._check(
            "length",
            t,
            line,
            lengths < m.min_length,
            lengths,
            m.min_length,
            True,
            lo.min() < m.min_length,
        )
        self._check(
            "length",
            t,
            line,
            lengths > m.max_length,
            lengths,
            m.max_length,
            False,
            hi.max() > m.max_length,
        )

        hist = np.concatenate([self._prev, lengths], axis=1)
        d1 = np.diff(hist, axis=1)
        d2 = np.diff(d1, axis=1)  # what np.diff(hist, 2) computes, without starting over
        v = np.abs(_tail(d1, n)) * (1.0 / self.dt)
        a = np.abs(_tail(d2, n)) * (1.0 / self.dt**2)
        j = np.abs(_tail(np.diff(d2, axis=1), n)) * (1.0 / self.dt**3)
        self._prev = hist[:, -3:]
        v_hi, a_hi = v.max(axis=1), a.max(axis=1)
        np.maximum(st.speed_max, v_hi, out=st.speed_max)
        np.maximum(st.accel_max, a_hi, out=st.accel_max)
        np.maximum(st.jerk_max, j.max(axis=1), out=st.jerk_max)
        self._check(
            "speed", t, line, v > lim["speed"], v, lim["speed"], False, v_hi.max() > lim["speed"]
        )
        self._check(
            "accel", t, line, a > lim["accel"], a, lim["accel"], False, a_hi.max() > lim["accel"]
        )

    def _angles(self, t: NDArray, line: NDArray, u: NDArray, feats: NDArray, n: int) -> None:
        """Joint cone angles at both ends of every leg."""
        st = self.stats
        lim = self.limits
        for name, cos, out in (
            ("base_angle", self._base_cos(u), st.base_angle_max),
            ("plate_angle", self._plate_cos(u, feats, n), st.plate_angle_max),
        ):
            low_cos = cos.min(axis=1)
            np.maximum(out, np.degrees(np.arccos(np.clip(low_cos, -1.0, 1.0))), out=out)
            limit_cos = np.cos(np.radians(lim[name]))
            hot = bool(low_cos.min() < limit_cos)
            ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) if hot else cos
            self._check(name, t, line, cos < limit_cos, ang, lim[name], False, hot)

    def _platform(self, t: NDArray, line: NDArray, u: NDArray, feats: NDArray, n: int) -> None:
        """Condition number of the Jacobian (near-singular poses)."""
        lim = self.limits
        w, dj = self._steps(u, feats[9:], n)
        cond = self._condition(u, w, dj, n)
        hot = bool(cond.max() > lim["condition"])
        self._check(
            "condition", t, line, cond > lim["condition"], cond, lim["condition"], False, hot
        )

    def _gaps(self, t: NDArray, line: NDArray, d: NDArray, n: int) -> None:
        """Least distance between leg axes against the leg diameter."""
        lim = self.limits
        dg = np.diff(d, axis=2)
        eps = np.concatenate([[0.0], np.sqrt(np.einsum("cin,cin->in", dg, dg)).max(axis=0)])
        dist, pair = self._clearance(d, eps, n)
        hot = bool(dist.min() < lim["clearance"])
        self._check(
            "clearance", t, line, dist < lim["clearance"], dist, lim["clearance"], True, hot, pair
        )

    def _base_cos(self, u: NDArray) -> NDArray:
        """cos of each leg's angle to its base joint axis, (6, n)."""
        axes = self.m.base_axes
        if np.all(axes == (0.0, 0.0, 1.0)):
            return u[2]
        return np.einsum("cin,ic->in", u, axes)

    def _plate_cos(self, u: NDArray, feats: NDArray, n: int) -> NDArray:
        """cos of each leg's angle to its plate joint axis carried by R, (6, n)."""
        axes = self.m.plate_axes
        if np.all(axes == (0.0, 0.0, 1.0)):  # R·ẑ is R's third column: entries 2, 5, 8
            return u[0] * feats[2] + u[1] * feats[5] + u[2] * feats[8]
        R = feats[:9].reshape(3, 3, n)
        return np.einsum("cin,ckn,ik->in", u, R, axes)

    def _steps(self, u: NDArray, T: NDArray, n: int) -> tuple[NDArray, NDArray]:
        """The Jacobians' angular rows w_i = (B_i − T) × u_i / L (3, 6, n) and the
        Frobenius norm of each sample's Jacobian change from the previous one (n,)."""
        w = angular_rows(self._B - T[:, None, :], u)
        w *= 1.0 / self._L
        du = np.diff(u.reshape(18, n), axis=1)
        dw = np.diff(w.reshape(18, n), axis=1)
        dj = np.sqrt(np.einsum("kn,kn->n", du, du) + np.einsum("kn,kn->n", dw, dw))
        return w, np.concatenate([[0.0], dj])

    def _since_anchor(self, step: NDArray, group: int) -> NDArray:
        """Sum of steps from the start of each sample's group of ``group`` samples to it."""
        c = np.cumsum(step)
        n = len(c)
        pad = -n % group
        cg = np.concatenate([c, np.full(pad, c[-1])]).reshape(-1, group)
        return (cg - cg[:, :1]).reshape(-1)[:n]

    def _condition(self, u: NDArray, w: NDArray, dj: NDArray, n: int) -> NDArray[np.float64]:
        """Condition number per sample: exact at anchors and wherever the limit is in reach.

        A sample's Jacobian differs from its anchor's by at most the summed steps
        ``dj`` (triangle inequality), and singular values move by at most that
        (Weyl). Elsewhere the value is 0, certified below the limit.
        """
        anchors = np.arange(0, n, COND_ANCHOR)
        sv = np.linalg.svd(_jacobians(u, w, anchors), compute_uv=False)
        delta = self._since_anchor(dj, COND_ANCHOR)
        smax = np.repeat(sv[:, 0], COND_ANCHOR)[:n]
        smin = np.repeat(sv[:, -1], COND_ANCHOR)[:n]
        with np.errstate(divide="ignore"):
            bound = np.where(smin > delta, (smax + delta) / (smin - delta), np.inf)
        cond = np.zeros(n)
        cond[anchors] = _ratio(sv)
        need = np.flatnonzero(bound > self.limits["condition"])
        need = need[need % COND_ANCHOR != 0]
        if len(need):
            cond[need] = _ratio(np.linalg.svd(_jacobians(u, w, need), compute_uv=False))
        bound[anchors] = cond[anchors]
        bound[need] = cond[need]
        st = self.stats
        st.condition_max = max(st.condition_max, float(cond.max()))
        st.condition_bound = max(st.condition_bound, float(bound.max()))
        return cond

    def _clearance(self, d: NDArray, eps_step: NDArray, n: int) -> tuple[NDArray, NDArray]:
        """Least leg-axis distance per sample (exact where the limit is in reach) and its pair.

        Between anchors every plate joint moves at most the summed largest step, and
        a segment distance by at most twice that. Elsewhere the value is +inf,
        certified above the limit.
        """
        anchors = np.arange(0, n, GAP_ANCHOR)
        da = self._segments(d[:, :, anchors] + self._B)
        lower = np.repeat(da.min(axis=1), GAP_ANCHOR)[:n] - 2 * self._since_anchor(
            eps_step, GAP_ANCHOR
        )
        dist = np.full(n, np.inf)
        pair = np.zeros(n, dtype=np.int64)
        dist[anchors] = da.min(axis=1)
        pair[anchors] = da.argmin(axis=1)
        need = np.flatnonzero(lower < self.limits["clearance"])
        need = need[need % GAP_ANCHOR != 0]
        if len(need):
            dn = self._segments(d[:, :, need] + self._B)
            dist[need] = dn.min(axis=1)
            pair[need] = dn.argmin(axis=1)
        lower[anchors] = dist[anchors]
        lower[need] = dist[need]
        st = self.stats
        st.clearance_min = min(st.clearance_min, float(dist.min()))
        st.clearance_bound = min(st.clearance_bound, float(lower.min()))
        return dist, pair

    def _segments(self, top: NDArray) -> NDArray:
        """Distances (m, 15) of all leg pairs for plate joints ``top`` (3, 6, m)."""
        B = self.m.base_joints
        g = top.transpose(2, 1, 0)
        return kin._segment_distance(B[_PAIR_I], g[:, _PAIR_I], B[_PAIR_J], g[:, _PAIR_J])

    # -- spans --------------------------------------------------------------------

    def _check(
        self,
        quantity: str,
        t: NDArray,
        line: NDArray,
        mask: NDArray,
        value: NDArray,
        limit: float,
        low: bool,
        hot: bool,
        pair: NDArray | None = None,
    ) -> None:
        """Open, extend and close the spans of one quantity (mask, value: (k, n) or (n,)).

        ``low``: smaller is worse; ``hot``: any sample of the block violates (else the
        call only closes spans left open by the previous block).
        """
        if not hot:
            for key in [k for k in self._open if k[0] == quantity and k[2] == low]:
                self.spans.append(self._open.pop(key).span)
            return
        if mask.ndim == 1:
            mask, value = mask[None], value[None]
        n = mask.shape[1]
        for col in range(mask.shape[0]):
            key = (quantity, col, low)
            idx = np.flatnonzero(mask[col])
            opened = self._open.pop(key, None)
            if not len(idx):
                if opened is not None:
                    self.spans.append(opened.span)
                continue
            cut = np.flatnonzero(np.diff(idx) > 1) + 1
            runs = np.split(idx, cut)
            if opened is not None and not (runs[0][0] == 0 and opened.last_k == self._k0 - 1):
                self.spans.append(opened.span)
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
                    self.spans.append(sp)

    def finish(self) -> list[Span]:
        """Close open spans; all spans in time order."""
        for op in self._open.values():
            self.spans.append(op.span)
        self._open.clear()
        return sorted(self.spans, key=lambda s: (s.t_start, s.quantity, s.leg or 0))


def home_report(machine: Machine) -> list[tuple[str, str]]:
    """Problems (field, message) with the machine at its own home pose; empty when usable."""
    home = machine.home[None, :]
    problems: list[tuple[str, str]] = []
    for i in range(6):
        for j in range(i + 1, 6):
            same_base = np.allclose(machine.base_joints[i], machine.base_joints[j], atol=1e-9)
            same_plate = np.allclose(machine.plate_joints[i], machine.plate_joints[j], atol=1e-9)
            if same_base and same_plate:
                problems.append(
                    (
                        "plate.joints",
                        f"legs {i + 1} and {j + 1} join the same two points (singular)",
                    )
                )
    lengths = kin.inverse(machine, home)[0]
    for i, length in enumerate(lengths):
        if not machine.min_length <= length <= machine.max_length:
            problems.append(
                (
                    "home.pose",
                    f"leg {i + 1} is {length:.3f} mm at home, outside the stroke "
                    f"{machine.min_length:g}..{machine.max_length:g} mm",
                )
            )
    base_a, plate_a = kin.joint_angles(machine, home)
    for label, angles, limit in (
        ("base", base_a[0], machine.spec.base.max_joint_angle_deg),
        ("plate", plate_a[0], machine.spec.plate.max_joint_angle_deg),
    ):
        for i, a in enumerate(angles):
            if a > limit:
                problems.append(
                    (
                        "home.pose",
                        f"{label} joint {i + 1} is at {a:.2f} deg at home, over {limit:g}",
                    )
                )
    cond = float(kin.condition(machine, home)[0])
    if not math.isfinite(cond) or cond > machine.spec.control.max_condition:
        problems.append(
            (
                "control.max_condition",
                f"condition number {cond:.4g} at home exceeds "
                f"{machine.spec.control.max_condition:g} (near-singular layout)",
            )
        )
    return problems
