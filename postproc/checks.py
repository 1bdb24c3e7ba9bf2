"""Limit checks on every sample, merged into violation spans traceable to G-code lines.

Quantities (each against the machine file): leg ``length`` (retracted .. retracted
+ stroke), leg ``speed`` and ``accel`` (differences of consecutive setpoints, as a
drive receives them), ``base_angle`` and ``plate_angle`` (joint cones),
``condition`` (homogeneous Jacobian condition number, near-singular poses) and
``clearance`` (least distance between leg axes against the leg diameter).

The condition number and the clearance are exact on every sample without an
SVD or a segment-distance computation per sample: both are computed exactly at
anchor samples (every 32nd), and between anchors bounded from them with
Lipschitz bounds (singular values move by at most the Frobenius norm of the
Jacobian's change; segment distances by at most the joints' displacement). A
sample is computed exactly wherever its bound could reach the limit or the
extreme reported so far.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import kinematics as kin
from .machine import Machine

ANCHOR = 32


def _tail(diffs: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """The last n rows of diffs, zero-padded in front (no earlier sample to difference)."""
    out = np.zeros((n, diffs.shape[1]))
    k = min(n, len(diffs))
    if k:
        out[n - k :] = diffs[len(diffs) - k :]
    return out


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
    base_angle_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    plate_angle_max: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    condition_max: float = 0.0
    clearance_min: float = np.inf
    pose_min: NDArray[np.float64] = field(default_factory=lambda: np.full(6, np.inf))
    pose_max: NDArray[np.float64] = field(default_factory=lambda: np.full(6, -np.inf))


class Checker:
    """Checks sample blocks in order, keeping the state that spans block boundaries."""

    def __init__(self, machine: Machine, dt: float) -> None:
        self.m = machine
        self.dt = dt
        spec = machine.spec
        self.limits = {
            "speed": spec.legs.max_speed_mm_s,
            "accel": spec.legs.max_accel_mm_s2,
            "base_angle": spec.base.max_joint_angle_deg,
            "plate_angle": spec.plate.max_joint_angle_deg,
            "condition": spec.control.max_condition,
            "clearance": spec.legs.diameter_mm,
        }
        self.stats = Stats()
        self.spans: list[Span] = []
        self._open: dict[tuple, _Open] = {}
        self._prev = np.empty((0, 6))  # the last two lengths of the previous block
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
        """Check one block: features (12, n), leg vectors d (3, 6, n), lengths (n, 6)."""
        st = self.stats
        n = len(t)
        np.minimum(st.pose_min, pose.min(axis=0), out=st.pose_min)
        np.maximum(st.pose_max, pose.max(axis=0), out=st.pose_max)
        np.minimum(st.length_min, lengths.min(axis=0), out=st.length_min)
        np.maximum(st.length_max, lengths.max(axis=0), out=st.length_max)
        m = self.m
        self._check("length", t, line, lengths < m.min_length, lengths, m.min_length, low=True)
        self._check("length", t, line, lengths > m.max_length, lengths, m.max_length)

        hist = np.concatenate([self._prev, lengths])
        speed = _tail(np.diff(hist, axis=0) / self.dt, n)
        accel = _tail(np.diff(hist, 2, axis=0) / self.dt**2, n)
        self._prev = hist[-2:]
        abs_v, abs_a = np.abs(speed), np.abs(accel)
        self.last_speed, self.last_accel = abs_v, abs_a
        np.maximum(st.speed_max, abs_v.max(axis=0), out=st.speed_max)
        np.maximum(st.accel_max, abs_a.max(axis=0), out=st.accel_max)
        self._check("speed", t, line, abs_v > self.limits["speed"], abs_v, self.limits["speed"])
        self._check("accel", t, line, abs_a > self.limits["accel"], abs_a, self.limits["accel"])

        u = d / lengths.T[None]
        base_cos = np.einsum("cin,ic->in", u, m.base_axes)
        R = feats[:9].reshape(3, 3, n)
        plate_axes = np.einsum("jkn,ik->jin", R, m.plate_axes)
        plate_cos = np.einsum("cin,cin->in", u, plate_axes)
        base_ang = np.degrees(np.arccos(np.clip(base_cos, -1, 1))).T
        plate_ang = np.degrees(np.arccos(np.clip(plate_cos, -1, 1))).T
        np.maximum(st.base_angle_max, base_ang.max(axis=0), out=st.base_angle_max)
        np.maximum(st.plate_angle_max, plate_ang.max(axis=0), out=st.plate_angle_max)
        lim = self.limits
        self._check(
            "base_angle", t, line, base_ang > lim["base_angle"], base_ang, lim["base_angle"]
        )
        self._check(
            "plate_angle", t, line, plate_ang > lim["plate_angle"], plate_ang, lim["plate_angle"]
        )

        cond = self._condition(u, feats[9:], n)
        self._check("condition", t, line, cond > lim["condition"], cond, lim["condition"])
        dist, pair = self._clearance(d, feats[9:], n)
        self._check(
            "clearance", t, line, dist < lim["clearance"], dist, lim["clearance"], True, pair
        )
        self._k0 += n

    def _condition(self, u: NDArray, T: NDArray, n: int) -> NDArray[np.float64]:
        """Per sample: the exact condition number where it matters, an upper bound elsewhere."""
        w = np.cross(self._B - T[:, None, :], u, axis=0) / self._L
        J = np.concatenate([u, w], axis=0).transpose(2, 1, 0)  # (n, leg, col)
        anchors = np.arange(0, n, ANCHOR)
        sv = np.linalg.svd(J[anchors], compute_uv=False)
        a_of = np.arange(n) // ANCHOR
        delta = np.sqrt(np.einsum("nij,nij->n", J - J[anchors][a_of], J - J[anchors][a_of]))
        smax, smin = sv[a_of, 0], sv[a_of, -1]
        with np.errstate(divide="ignore"):
            bound = np.where(smin > delta, (smax + delta) / (smin - delta), np.inf)
        exact_anchor = np.where(sv[:, -1] > 0, sv[:, 0] / np.maximum(sv[:, -1], 1e-300), np.inf)
        best = max(float(exact_anchor.max()), self.stats.condition_max)
        need = np.flatnonzero(
            (bound > min(best, self.limits["condition"])) & (np.arange(n) % ANCHOR != 0)
        )
        cond = bound.copy()
        cond[anchors] = exact_anchor
        if len(need):
            s = np.linalg.svd(J[need], compute_uv=False)
            cond[need] = np.where(s[:, -1] > 0, s[:, 0] / np.maximum(s[:, -1], 1e-300), np.inf)
        exact = np.zeros(n, dtype=bool)
        exact[anchors] = True
        exact[need] = True
        self.stats.condition_max = max(self.stats.condition_max, float(cond[exact].max()))
        return np.where(exact, cond, 0.0)

    def _clearance(self, d: NDArray, T: NDArray, n: int) -> tuple[NDArray, NDArray]:
        """Least leg-axis distance per sample (exact where it could matter) and its pair."""
        B = self.m.base_joints
        top = (d + self._B).transpose(2, 1, 0)  # (n, leg, 3) plate joints in the base frame
        anchors = np.arange(0, n, ANCHOR)

        def exact(idx: NDArray) -> NDArray:
            g = top[idx]
            return kin._segment_distance(B[_PAIR_I], g[:, _PAIR_I], B[_PAIR_J], g[:, _PAIR_J])

        da = exact(anchors)  # (a, 15)
        a_of = np.arange(n) // ANCHOR
        eps = np.linalg.norm(top - top[anchors][a_of], axis=2).max(axis=1)
        lower = da.min(axis=1)[a_of] - 2 * eps
        best = min(float(da.min()), self.stats.clearance_min)
        need = np.flatnonzero(
            (lower < max(best, self.limits["clearance"])) & (np.arange(n) % ANCHOR != 0)
        )
        dist = np.full(n, np.inf)
        pair = np.zeros(n, dtype=np.int64)
        dist[anchors] = da.min(axis=1)
        pair[anchors] = da.argmin(axis=1)
        if len(need):
            dn = exact(need)
            dist[need] = dn.min(axis=1)
            pair[need] = dn.argmin(axis=1)
        self.stats.clearance_min = min(self.stats.clearance_min, float(dist.min()))
        return dist, pair

    # -- spans --------------------------------------------------------------------

    def _check(
        self,
        quantity: str,
        t: NDArray,
        line: NDArray,
        mask: NDArray,
        value: NDArray,
        limit: float,
        low: bool = False,
        pair: NDArray | None = None,
    ) -> None:
        """Open, extend and close the spans of one quantity; ``low``: smaller is worse."""
        if mask.ndim == 1:
            mask, value = mask[:, None], value[:, None]
        n = len(mask)
        for col in range(mask.shape[1]):
            key = (quantity, col, low)
            idx = np.flatnonzero(mask[:, col])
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
                vals = value[run, col]
                w = int(run[np.argmin(vals) if low else np.argmax(vals)])
                worst = float(value[w, col])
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
                        else (col + 1 if mask.shape[1] == 6 else None, None)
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
