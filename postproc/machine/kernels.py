"""Compiled kernels of the bed's geometry: the conventions compiled inline, and the loops.

Every array here is laid out component-major: a rotation is its nine row-major
entries ``(9, n)``, a vector field over six legs is ``(3, 6, n)``, so each entry
is one contiguous row and the loops vectorise over samples. Angles are radians
inside these kernels; the degree interfaces live in their callers.

The conventions themselves are stated once, in :mod:`.convention`; here each is
compiled inline for the kernels that call it sample by sample (the planner, the
checks, the workspace), beside the kernels of this module. Importing this module
loads numba: only what runs a kernel imports it.
"""

from __future__ import annotations

import math

import numpy as np

from ..runtime.compiled import compiled
from . import convention

rotation_of = compiled(inline="always")(convention.rotation_of)
euler_of = compiled(inline="always")(convention.euler_of)
leg_vector = compiled(inline="always")(convention.leg_vector)
angular_row = compiled(inline="always")(convention.angular_row)
rate_axes_of = compiled(inline="always")(convention.rate_axes_of)


@compiled(inline="always", error_model="numpy")
def segment_gap(p1, q1, p2, q2):  # pragma: no cover - compiled
    """Least distance between segments p1–q1 and p2–q2 (each a (3,) array).

    The closest points are p1 + s·(q1 − p1) and p2 + t·(q2 − p2): s from the
    unclamped infinite-line solution, clamped to [0, 1]; t follows, and where it
    leaves [0, 1] it is clamped and s solved again (parallel segments: s = 0).
    """
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = min(1.0, max(0.0, (b * f - c * e) / denom)) if denom > 1e-12 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        s = min(1.0, max(0.0, -c / a))
    elif t > 1.0:
        s = min(1.0, max(0.0, (b - c) / a))
    t = min(1.0, max(0.0, t))
    gx = rx + s * d1x - t * d2x
    gy = ry + s * d1y - t * d2y
    gz = rz + s * d1z - t * d2z
    return math.sqrt(gx * gx + gy * gy + gz * gz)


@compiled(inline="always")
def singular_extremes(A, tol):  # pragma: no cover - compiled
    """Largest and smallest singular values of the 6×6 A, which it overwrites.

    One-sided (Hestenes) Jacobi: plane rotations make the columns orthogonal, and their
    norms are then the singular values, each to high relative accuracy (the matrix is
    never squared). It stops once every column pair's cosine is below ``tol``.
    """
    for _sweep in range(60):
        worst = 0.0
        for p in range(5):
            for c in range(p + 1, 6):
                a = b = g = 0.0
                for r in range(6):
                    a += A[r, p] * A[r, p]
                    b += A[r, c] * A[r, c]
                    g += A[r, p] * A[r, c]
                if g == 0.0:  # orthogonal already (or a zero column)
                    continue
                cos = abs(g) / math.sqrt(a * b)
                worst = max(worst, cos)
                if cos < tol:
                    continue
                zeta = (b - a) / (2.0 * g)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for r in range(6):
                    x, y = A[r, p], A[r, c]
                    A[r, p] = cs * x - sn * y
                    A[r, c] = sn * x + cs * y
        if worst < tol:
            break
    hi, lo = 0.0, np.inf
    for c in range(6):
        s = math.sqrt(
            A[0, c] ** 2 + A[1, c] ** 2 + A[2, c] ** 2 + A[3, c] ** 2 + A[4, c] ** 2 + A[5, c] ** 2
        )
        hi, lo = max(hi, s), min(lo, s)
    return hi, lo


@compiled(fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})
def leg_rates(P, dP, ddP, base, plate, tip, R_home, R_work, q1, q2, J):  # pragma: no cover
    """dq/ds and d²q/ds² of the six legs at one path point, into ``q1``/``q2`` (6,), and
    the legs' Jacobian J (6, 6) = ∂q/∂P there (per mm of x, y, z; per deg of a, b, c), so
    that q' = J·P' and q'' = J·P'' + (the part from the path's speed alone).

    ``R_work`` (9, 4) is scratch space: column 0 R_e's entries, column 1 R's, column 2
    the angles R was built for and their sines and cosines, column 3 E's entries, so
    calls at the same angles reuse them (NaN-filled to start).

    The plate carries workpiece point p = P[:3] to the fixed tool tip: R = R_e·R_home
    with R_e from a, b, c = P[3:] (deg; roll, pitch, yaw), T = tip − R·p, so the leg
    vector is d = tip − B + g with g = R·(P_i − p). With θ the angles in rad,
    ω = E·θ' and α = E·θ'' + E'·θ' (' the derivative along the path):
        d'  = ω × g − R·p'
        d'' = α × g + ω × (ω × g) − 2 ω × (R·p') − R·p''
        q' = n·d',   q'' = n·d'' + (|d'|² − q'²)/q,   n = d/q,
    and ∂q/∂p = −Rᵀn, ∂q/∂θ_j = (g × n)·E_j (E_j column j of E, per rad).
    """
    k = math.pi / 180.0
    W = R_work
    if W[0, 2] != P[3] or W[1, 2] != P[4] or W[2, 2] != P[5]:
        cr, sr = math.cos(P[3] * k), math.sin(P[3] * k)
        cp, sp = math.cos(P[4] * k), math.sin(P[4] * k)
        cy, sy = math.cos(P[5] * k), math.sin(P[5] * k)
        rotation_of(cr, sr, cp, sp, cy, sy, W, 0)  # R_e into column 0
        for r in range(3):
            for c in range(3):
                W[3 * r + c, 1] = (
                    W[3 * r, 0] * R_home[0, c]
                    + W[3 * r + 1, 0] * R_home[1, c]
                    + W[3 * r + 2, 0] * R_home[2, c]
                )
        W[0, 2], W[1, 2], W[2, 2] = P[3], P[4], P[5]
        W[3, 2], W[4, 2], W[5, 2], W[6, 2] = cp, sp, cy, sy
        rate_axes_of(cp, sp, cy, sy, W, 3)  # E into column 3
    cp, sp, cy, sy = W[3, 2], W[4, 2], W[5, 2], W[6, 2]
    R00, R01, R02 = W[0, 1], W[1, 1], W[2, 1]
    R10, R11, R12 = W[3, 1], W[4, 1], W[5, 1]
    R20, R21, R22 = W[6, 1], W[7, 1], W[8, 1]
    dr, dpi, dya = dP[3] * k, dP[4] * k, dP[5] * k
    er, epi, eya = ddP[3] * k, ddP[4] * k, ddP[5] * k
    # ω = E·θ', α = E·θ'' + E'·θ' (E' from E's columns by the chain rule)
    w0 = W[0, 3] * dr + W[1, 3] * dpi + W[2, 3] * dya
    w1 = W[3, 3] * dr + W[4, 3] * dpi + W[5, 3] * dya
    w2 = W[6, 3] * dr + W[7, 3] * dpi + W[8, 3] * dya
    a0 = W[0, 3] * er + W[1, 3] * epi + W[2, 3] * eya
    a1 = W[3, 3] * er + W[4, 3] * epi + W[5, 3] * eya
    a2 = W[6, 3] * er + W[7, 3] * epi + W[8, 3] * eya
    a0 += (-sy * cp * dya - cy * sp * dpi) * dr - cy * dya * dpi
    a1 += (cy * cp * dya - sy * sp * dpi) * dr - sy * dya * dpi
    a2 += -cp * dpi * dr
    v0 = R00 * dP[0] + R01 * dP[1] + R02 * dP[2]
    v1 = R10 * dP[0] + R11 * dP[1] + R12 * dP[2]
    v2 = R20 * dP[0] + R21 * dP[1] + R22 * dP[2]
    c0 = R00 * ddP[0] + R01 * ddP[1] + R02 * ddP[2]
    c1 = R10 * ddP[0] + R11 * ddP[1] + R12 * ddP[2]
    c2 = R20 * ddP[0] + R21 * ddP[1] + R22 * ddP[2]
    for i in range(6):
        rx, ry, rz = plate[i, 0] - P[0], plate[i, 1] - P[1], plate[i, 2] - P[2]
        gx = R00 * rx + R01 * ry + R02 * rz
        gy = R10 * rx + R11 * ry + R12 * rz
        gz = R20 * rx + R21 * ry + R22 * rz
        dx, dy, dz = tip[0] - base[i, 0] + gx, tip[1] - base[i, 1] + gy, tip[2] - base[i, 2] + gz
        q = math.sqrt(dx * dx + dy * dy + dz * dz)
        # ω × g
        cx, cyy, cz = w1 * gz - w2 * gy, w2 * gx - w0 * gz, w0 * gy - w1 * gx
        d1x, d1y, d1z = cx - v0, cyy - v1, cz - v2
        # α × g + ω × (ω × g) − 2 ω × v − R·p''
        d2x = a1 * gz - a2 * gy + (w1 * cz - w2 * cyy) - 2 * (w1 * v2 - w2 * v1) - c0
        d2y = a2 * gx - a0 * gz + (w2 * cx - w0 * cz) - 2 * (w2 * v0 - w0 * v2) - c1
        d2z = a0 * gy - a1 * gx + (w0 * cyy - w1 * cx) - 2 * (w0 * v1 - w1 * v0) - c2
        r1 = (dx * d1x + dy * d1y + dz * d1z) / q
        q1[i] = r1
        nx, ny, nz = dx / q, dy / q, dz / q
        J[i, 0] = -(R00 * nx + R10 * ny + R20 * nz)
        J[i, 1] = -(R01 * nx + R11 * ny + R21 * nz)
        J[i, 2] = -(R02 * nx + R12 * ny + R22 * nz)
        mx, my, mz = gy * nz - gz * ny, gz * nx - gx * nz, gx * ny - gy * nx
        for j in range(3):
            J[i, 3 + j] = k * (W[j, 3] * mx + W[3 + j, 3] * my + W[6 + j, 3] * mz)
        q2[i] = (dx * d2x + dy * d2y + dz * d2z) / q + (
            d1x * d1x + d1y * d1y + d1z * d1z - r1 * r1
        ) / q


@compiled()
def segment_rows(p1, q1, p2, q2, out):  # pragma: no cover - compiled
    """out[k]: the least distance between segments p1[k]–q1[k] and p2[k]–q2[k]."""
    for k in range(len(out)):
        out[k] = segment_gap(p1[k], q1[k], p2[k], q2[k])
