"""The dexterous curve: the volume reachable at every tilt up to θ, and the tilt where it ends.

The plate's orientation is R = Rz(ψ')·Rot(a, θ')·R₀: R₀ the orientation mapped,
a tilt θ' ≤ θ about a horizontal axis a = (cos φ, sin φ, 0) of the base frame and
a turn ψ' within ±ψ about the vertical. The set is sampled: φ every
360°/AZIMUTHS, θ' at steps of at most LEVEL and at θ itself, ψ' at steps of at
most LEVEL and at ±ψ. A point is dexterous at θ when it is inside at every
sample, so the volume cannot grow with θ: each step keeps the grid nodes and the
chords of the step before and cuts them by the orientations it adds.

The tilt where the set vanishes is bracketed and bisected to TILT_TOL: a tilt is
still reachable when a grid node or, failing that, the most interior point found
by a compass search from the last one (the largest least margin over every
sampled orientation) is inside at it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..machine import Machine
from ..machine.rotation import matrix_from_rpy, rpy_from_matrix
from .grid import Grid, central, chord_volume, crossings
from .margins import Evaluator, Limits, Orientations

AZIMUTHS = 24
"""Tilt axes sampled around the vertical (every 15°)."""
LEVEL = 3.0
"""Largest step (deg) between sampled tilts, and between sampled turns within ±ψ."""
TILT_TOL = 0.01
"""The vanishing tilt is bracketed to this (deg)."""
MAX_TILT = 90.0


@dataclass(frozen=True)
class Dexterous:
    """The curve ``tilt_deg`` (k,) against ``volume_mm3`` (k,), the tilt where it is
    null, and the last point found dexterous (at ``null_tilt_deg`` − TILT_TOL)."""

    tilt_deg: NDArray[np.float64]
    volume_mm3: NDArray[np.float64]
    null_tilt_deg: float
    last_point: NDArray[np.float64]
    evaluations: int


def orientations(
    machine: Machine, rpy0: NDArray[np.float64], tilts: NDArray[np.float64], yaw: float
) -> Orientations:
    """The sampled orientations at the given tilts (deg), largest first (they bind first)."""
    R0 = matrix_from_rpy(rpy0)
    turns = _steps(yaw) if yaw > 0 else np.zeros(1)
    mats = []
    for theta in sorted(np.asarray(tilts, dtype=np.float64), reverse=True):
        phis = [0.0] if theta == 0.0 else np.arange(AZIMUTHS) * (2 * math.pi / AZIMUTHS)
        for phi in phis:
            tilt = _axis_angle(np.array([math.cos(phi), math.sin(phi), 0.0]), math.radians(theta))
            for psi in turns:
                mats.append(matrix_from_rpy([0.0, 0.0, psi]) @ tilt @ R0)
    R = np.array(mats)
    return Orientations.of_matrices(machine, R, rpy_from_matrix(R))


def _steps(span: float) -> NDArray[np.float64]:
    """−span..span at steps of at most LEVEL, both ends included."""
    n = max(math.ceil(2 * span / LEVEL), 1)
    return np.linspace(-span, span, n + 1)


def _axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def levels(upto: float, after: float = 0.0) -> NDArray[np.float64]:
    """The sampled tilts in (after, upto], evenly at most LEVEL apart and ending at upto;
    [0] for the untilted orientation alone (upto 0)."""
    if upto <= 0.0:
        return np.zeros(1)
    n = max(math.ceil((upto - after) / LEVEL - 1e-9), 1)
    return after + (upto - after) * np.arange(1, n + 1) / n


def curve(
    machine: Machine,
    rpy0: NDArray[np.float64],
    yaw: float,
    grid: Grid,
    inside0: NDArray[np.bool_],
    steps: int,
    tolerance: float,
    limits: Limits | None = None,
    progress: Callable[[float], None] | None = None,
) -> Dexterous:
    """The dexterous curve on ``grid``, whose nodes ``inside0`` are those inside at R₀."""
    evaluations = 0

    def evaluator(tilts: NDArray[np.float64]) -> Evaluator:
        return Evaluator(machine, orientations(machine, rpy0, tilts, yaw), limits)

    null, last, counted = null_tilt(evaluator, grid, inside0, tolerance)
    evaluations += counted
    if null == 0.0:
        return Dexterous(np.zeros(1), np.zeros(1), 0.0, last, evaluations)
    tilts = np.linspace(0.0, null, steps + 1)
    volumes = np.zeros(len(tilts))
    inside = inside0.copy()
    done = np.empty(0)
    for k, theta in enumerate(tilts):
        new = levels(theta, float(done.max()) if len(done) else 0.0)
        if k == steps:  # what the search found null, so the last volume is that one's
            new = np.union1d(new, levels(null))
        done = np.concatenate([new, done])
        ev_new = evaluator(new)
        idx = np.flatnonzero(inside.ravel())
        keep = ev_new.inside(grid.nodes_at(idx))
        inside.reshape(-1)[idx[~keep]] = False  # (a view: the copy is contiguous)
        evaluations += ev_new.counted
        if inside.any():
            ev_all = evaluator(done)
            volumes[k] = chord_volume(grid, crossings(ev_all, grid, inside, 0, tolerance))
            evaluations += ev_all.counted
        if progress is not None:
            progress((k + 1) / len(tilts))
    return Dexterous(tilts, volumes, null, last, evaluations)


def null_tilt(
    evaluator: Callable[[NDArray[np.float64]], Evaluator],
    grid: Grid,
    inside0: NDArray[np.bool_],
    tolerance: float,
) -> tuple[float, NDArray[np.float64], int]:
    """The tilt (deg) where the dexterous set vanishes, the last point found in it, and
    the evaluations spent."""
    counted = 0
    candidates = grid.nodes_at(np.flatnonzero(inside0.ravel()))
    point = central(candidates)

    def reachable(theta: float) -> tuple[bool, NDArray[np.float64]]:
        """Whether the set at theta holds a point: the most interior point searched from
        the last one, else any node of those inside at the last tilt found reachable."""
        nonlocal counted, candidates
        ev = evaluator(levels(theta))
        best, margin = _most_interior(ev, point, grid.h, tolerance)
        ok = margin >= 0.0
        if not ok:
            found = candidates[ev.inside(candidates)]
            ok = len(found) > 0
            if ok:
                candidates = found
                best = central(found)
        counted += ev.counted
        return ok, best

    ok, best = reachable(0.0)  # a turn within ±yaw alone may leave nothing
    if not ok:
        return 0.0, point, counted
    lo, hi, point = 0.0, 1.0, best
    while True:
        ok, best = reachable(hi)
        if not ok:
            break
        lo, point = hi, best
        if hi >= MAX_TILT:
            return MAX_TILT, point, counted
        hi = min(2 * hi, MAX_TILT)
    while hi - lo > TILT_TOL:
        mid = 0.5 * (lo + hi)
        ok, best = reachable(mid)
        if ok:
            lo, point = mid, best
        else:
            hi = mid
    return hi, point, counted


def _most_interior(
    ev: Evaluator, start: NDArray[np.float64], h: float, tolerance: float
) -> tuple[NDArray[np.float64], float]:
    """Compass search for the largest least margin over the evaluator's orientations."""
    p = np.asarray(start, dtype=np.float64).copy()
    score = float(ev(p[None], full=True)[0][0])
    step = 2 * h
    moves = np.vstack([np.eye(3), -np.eye(3)])
    while step >= tolerance / 4:
        trial = p + step * moves
        m = ev(trial, full=True)[0]
        k = int(np.argmax(m))
        if m[k] > score:
            p, score = trial[k], float(m[k])
            if score >= 0.0:
                break
        else:
            step /= 2
    return p, score
