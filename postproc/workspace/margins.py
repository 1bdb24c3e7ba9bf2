"""Every limit the checks hold, at part points for plate orientations: the margins kernel.

For a fixed tool tip t and a plate orientation R, the part point p (plate frame,
mm) is at the tool when the plate's origin is T = t − R·p. Leg i's vector is then

    d_i = T + R·P_i − B_i = R·(C_i − p),   C_i = P_i + Rᵀ·(t − B_i),

so its length is |C_i − p|: in the part frame each leg's stroke is a spherical
shell about C_i, and the constant-orientation workspace is the intersection of
six shells (Merlet's geometric view), further cut by the joint cones (apex C_i),
the clearance between legs and the condition number.

A margin is positive inside its limit, in mm or near it: the stroke's is the
distance to the shell, a joint's is its cosine's margin times the leg's length
over the cone's sine (the arc at the joint to first order), the clearance's is
the gap less the leg diameter, the condition number's is the characteristic
length times the margin of its reciprocal. Only the sign decides membership;
the values serve the searches that look for the most interior point.
"""

from __future__ import annotations

import itertools
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..machine import Machine
from ..machine import kinematics as kin
from ..machine.kernels import angular_row, segment_gap, singular_extremes
from ..machine.rotation import matrix_from_rpy
from ..runtime.compiled import compiled
from ..runtime.processes import cores

CONDITION = 39
"""The code of the condition number; the others are per leg or per pair (see :func:`name`)."""
JACOBI_TOL = 1e-10
_PI = np.array([i for i, _ in kin.LEG_PAIRS])
_PJ = np.array([j for _, j in kin.LEG_PAIRS])


def name(code: int) -> str:
    """The limit a margin code names: "stroke leg 3", "base joint leg 2", "clearance legs
    1-4", "condition" (legs 1-based)."""
    if code < 12:
        return f"stroke leg {code % 6 + 1}"
    if code < 24:
        return f"{'base' if code < 18 else 'plate'} joint leg {code % 6 + 1}"
    if code < CONDITION:
        i, j = kin.LEG_PAIRS[code - 24]
        return f"clearance legs {i + 1}-{j + 1}"
    return "condition"


def detail(code: int) -> dict[str, object]:
    """The limit of a margin code as fields: ``limit``, and ``legs`` and ``end`` where
    they apply."""
    if code < 12:
        return {
            "limit": "stroke",
            "legs": [code % 6 + 1],
            "end": "retracted" if code < 6 else "extended",
        }
    if code < 24:
        return {"limit": "base_angle" if code < 18 else "plate_angle", "legs": [code % 6 + 1]}
    if code < CONDITION:
        i, j = kin.LEG_PAIRS[code - 24]
        return {"limit": "clearance", "legs": [i + 1, j + 1]}
    return {"limit": "condition"}


@dataclass(frozen=True)
class Orientations:
    """Plate orientations packed for the kernel: per orientation (k, 45) R's row-major
    entries, the shell centres C_i (6 × 3) and the base cone axes seen from the plate
    Rᵀ·a_i (6 × 3). ``rpy_deg`` (k, 3) are the poses' roll, pitch, yaw."""

    rpy_deg: NDArray[np.float64]
    packed: NDArray[np.float64]

    @classmethod
    def of(cls, machine: Machine, rpy_deg: NDArray[np.float64]) -> Orientations:
        """The orientations (k, 3) of the plate as pose angles (deg)."""
        rpy = np.atleast_2d(np.asarray(rpy_deg, dtype=np.float64))
        R = matrix_from_rpy(rpy).reshape(-1, 3, 3)
        return cls.of_matrices(machine, R, rpy)

    @classmethod
    def of_matrices(
        cls, machine: Machine, R: NDArray[np.float64], rpy_deg: NDArray[np.float64]
    ) -> Orientations:
        """The orientations given as rotation matrices (k, 3, 3) and their angles (k, 3)."""
        reach = machine.tool_tip - machine.base_joints  # (6, 3): t − B_i
        C = machine.plate_joints[None] + np.einsum("kji,nj->kni", R, reach)
        A = np.einsum("kji,nj->kni", R, machine.base_axes)
        packed = np.concatenate([R.reshape(-1, 9), C.reshape(-1, 18), A.reshape(-1, 18)], axis=1)
        return cls(
            np.asarray(rpy_deg, dtype=np.float64).reshape(-1, 3), np.ascontiguousarray(packed)
        )

    def __len__(self) -> int:
        return len(self.packed)


@dataclass(frozen=True)
class Limits:
    """The machine's limits as the kernel takes them (see :func:`vector`)."""

    min_length: float
    max_length: float
    base_angle_deg: float
    plate_angle_deg: float
    clearance_mm: float
    max_condition: float

    @classmethod
    def of(cls, machine: Machine) -> Limits:
        """The limits the checks hold on ``machine``."""
        s = machine.spec
        return cls(
            machine.min_length,
            machine.max_length,
            s.base.max_joint_angle_deg,
            s.plate.max_joint_angle_deg,
            s.legs.diameter_mm,
            s.control.max_condition,
        )

    def vector(self, machine: Machine) -> NDArray[np.float64]:
        """[lmin, lmax, cos and sine of each cone, clearance, 1/condition, L]."""
        b, p = math.radians(self.base_angle_deg), math.radians(self.plate_angle_deg)
        return np.array(
            [
                self.min_length,
                self.max_length,
                math.cos(b),
                max(math.sin(b), 1e-9),
                math.cos(p),
                max(math.sin(p), 1e-9),
                self.clearance_mm,
                1.0 / self.max_condition,
                machine.characteristic_length,
            ]
        )


PARALLEL = 4096
"""Points from which a call is split across the cores (the kernel runs without the GIL)."""


@lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=_cores(), thread_name_prefix="workspace")


def _cores() -> int:
    return min(cores(), 8)


def _split(n: int) -> list[tuple[int, int]]:
    """Contiguous parts of n points, one per core when there are enough to pay for it."""
    k = _cores() if n >= PARALLEL else 1
    edges = np.linspace(0, n, k + 1).astype(int)
    return list(itertools.pairwise(edges.tolist()))


class Evaluator:
    """Margins of every limit at part points, for one set of orientations of one machine.

    ``counted`` is how many (point, orientation) pairs were evaluated so far.
    """

    def __init__(self, machine: Machine, orientations: Orientations, limits: Limits | None = None):
        self.machine = machine
        self.orientations = orientations
        self.limits = limits or Limits.of(machine)
        self._lim = self.limits.vector(machine)
        self._tip = np.ascontiguousarray(machine.tool_tip, dtype=np.float64)
        self.counted = 0

    def __call__(
        self, points: NDArray[np.float64], full: bool = False
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Least margin (n,) and its limit's code (n,) at points (n, 3).

        With ``full`` every orientation is evaluated and the margin is the least one.
        Else only its sign is certain: a point stops at the first orientation where it
        is outside (the margin and code are then that one's), and inside, the condition
        number is computed only where its bound does not clear the limit.
        """
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        n = len(p)
        margin = np.empty(n)
        code = np.empty(n, dtype=np.int64)
        m = self.machine
        parts = _split(n)
        counts = np.zeros(len(parts), dtype=np.int64)

        def run(k: int) -> None:
            a, b = parts[k]
            _margins(
                p[a:b], self.orientations.packed, m.base_joints, m.plate_axes, self._tip,
                self._lim, _PI, _PJ, full, margin[a:b], code[a:b], counts[k:k + 1],
            )  # fmt: skip

        if len(parts) == 1:
            run(0)
        else:
            list(_pool().map(run, range(len(parts))))
        self.counted += int(counts.sum())
        return margin, code

    def inside(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each point (n, 3) is within every limit at every orientation."""
        return self(points)[0] >= 0.0


@compiled(nogil=True, error_model="numpy")
def _margins(
    p, orient, base, plate_axes, tip, lim, pi, pj, full, margin, code, counts
):  # pragma: no cover - compiled
    """The kernel of :class:`Evaluator`: the cheap limits (stroke, cones, clearance)
    first; the condition number last, and exactly only where :func:`_ratio_above`
    cannot certify that it clears the limit (or, with ``full``, the least margin)."""
    lmin, lmax = lim[0], lim[1]
    cb, sb, cp, sp = lim[2], lim[3], lim[4], lim[5]
    gap_min, inv_cond, L = lim[6], lim[7], lim[8]
    A = np.empty((6, 6))
    M = np.empty((6, 6))
    top = np.empty((6, 3))
    d = np.empty((6, 3))
    evaluated = 0
    for n in range(p.shape[0]):
        px, py, pz = p[n, 0], p[n, 1], p[n, 2]
        best = np.inf
        best_code = -1
        for o in range(orient.shape[0]):
            evaluated += 1
            R = orient[o]
            m = np.inf
            mc = -1
            for i in range(6):
                wx = R[9 + 3 * i] - px
                wy = R[10 + 3 * i] - py
                wz = R[11 + 3 * i] - pz
                q = math.sqrt(wx * wx + wy * wy + wz * wz)
                if q - lmin < m:
                    m, mc = q - lmin, i
                if lmax - q < m:
                    m, mc = lmax - q, 6 + i
                c = (wx * R[27 + 3 * i] + wy * R[28 + 3 * i] + wz * R[29 + 3 * i]) / q
                if (c - cb) * q / sb < m:
                    m, mc = (c - cb) * q / sb, 12 + i
                c = (wx * plate_axes[i, 0] + wy * plate_axes[i, 1] + wz * plate_axes[i, 2]) / q
                if (c - cp) * q / sp < m:
                    m, mc = (c - cp) * q / sp, 18 + i
                # the leg in the base frame, d = R·(C_i − p)
                d[i, 0] = R[0] * wx + R[1] * wy + R[2] * wz
                d[i, 1] = R[3] * wx + R[4] * wy + R[5] * wz
                d[i, 2] = R[6] * wx + R[7] * wy + R[8] * wz
            if m >= 0.0 or full:
                for i in range(6):
                    top[i, 0] = base[i, 0] + d[i, 0]
                    top[i, 1] = base[i, 1] + d[i, 1]
                    top[i, 2] = base[i, 2] + d[i, 2]
                for k in range(len(pi)):
                    g = segment_gap(base[pi[k]], top[pi[k]], base[pj[k]], top[pj[k]]) - gap_min
                    if g < m:
                        m, mc = g, 24 + k
            if m >= 0.0 or full:
                # twist rows [u, (B − T) × u / L], T = t − R·p
                tx = tip[0] - (R[0] * px + R[1] * py + R[2] * pz)
                ty = tip[1] - (R[3] * px + R[4] * py + R[5] * pz)
                tz = tip[2] - (R[6] * px + R[7] * py + R[8] * pz)
                for i in range(6):
                    q = math.sqrt(d[i, 0] ** 2 + d[i, 1] ** 2 + d[i, 2] ** 2)
                    ux, uy, uz = d[i, 0] / q, d[i, 1] / q, d[i, 2] / q
                    ax, ay, az = angular_row(
                        base[i, 0] - tx, base[i, 1] - ty, base[i, 2] - tz, ux, uy, uz
                    )
                    A[i, 0], A[i, 1], A[i, 2] = ux, uy, uz
                    A[i, 3], A[i, 4], A[i, 5] = ax / L, ay / L, az / L
                need = inv_cond + (m / L if full else 0.0)  # σmin/σmax that clears m
                if not _ratio_above(A, M, need):
                    hi, lo = singular_extremes(A, JACOBI_TOL)
                    g = L * (lo / hi - inv_cond)
                    if g < m:
                        m, mc = g, CONDITION
            if m < best:
                best, best_code = m, mc
            if best < 0.0 and not full:
                break
        margin[n], code[n] = best, best_code
    counts[0] = evaluated


@compiled(inline="always")
def _ratio_above(A, G, r):  # pragma: no cover - compiled
    """Whether σmin/σmax of the 6×6 A is certainly above r, without its singular values.

    With G = AᵀA, σmax² = λmax(G) ≤ ‖G‖_F; so if G − r²‖G‖_F·I is positive definite
    (its Cholesky factorisation in G succeeds), λmin(G) > r²σmax²: a few hundred
    operations where one-sided Jacobi takes thousands, and exact wherever it fails.
    """
    fro = 0.0
    for a in range(6):
        for b in range(a, 6):
            v = 0.0
            for k in range(6):
                v += A[k, a] * A[k, b]
            G[a, b] = v
            fro += v * v if a == b else 2.0 * v * v
    shift = r * r * math.sqrt(fro)
    for a in range(6):
        G[a, a] -= shift
    for j in range(6):  # Cholesky on the upper triangle, in place
        v = G[j, j]
        for k in range(j):
            v -= G[k, j] * G[k, j]
        if not v > 0.0:
            return False
        v = math.sqrt(v)
        G[j, j] = v
        for i in range(j + 1, 6):
            w = G[j, i]
            for k in range(j):
                w -= G[k, j] * G[k, i]
            G[j, i] = w / v
    return True
