"""Structure-of-arrays kernels: each convention of the package computed in one place.

Every array here is laid out component-major: a rotation is its nine row-major
entries ``(9, n)``, a vector field over six legs is ``(3, 6, n)``, so each entry
is one contiguous row and the loops vectorise over samples. Angles are radians
inside these kernels; the degree interfaces live in their callers.

Conventions (stated once, here and in docs/kinematics.md):

- R = Rz(yaw)·Ry(pitch)·Rx(roll), mapping top-plate vectors into the base frame.
- Euler extraction returns pitch in [-π/2, π/2]; at gimbal lock (cos pitch = 0)
  roll is 0 and yaw carries the whole turn about the vertical.
- The spatial angular velocity of R for Euler rates (ṙ, ṗ, ẏ) is
  ω = ṙ·Rz·Ry·x̂ + ṗ·Rz·ŷ + ẏ·ẑ = E(pitch, yaw)·(ṙ, ṗ, ẏ).
- A leg's twist row is [u, (B − T) × u]: u the leg's unit vector, B its base
  joint, T the plate origin; l̇ = u·v + ((B − T) × u)·ω for the plate's linear
  velocity v and angular velocity ω, both in the base frame. (It equals
  (R·P) × u, since the leg vector d = T + R·P − B is parallel to u.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..runtime.compiled import compiled


@compiled(inline="always")
def rotation_of(cr, sr, cp, sp, cy, sy, out, j):  # pragma: no cover - compiled
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) from the cosines and sines of roll, pitch and yaw:
    its row-major entries into out[0..8, j]. The one statement of the convention."""
    out[0, j] = cy * cp
    out[1, j] = cy * sp * sr - sy * cr
    out[2, j] = cy * sp * cr + sy * sr
    out[3, j] = sy * cp
    out[4, j] = sy * sp * sr + cy * cr
    out[5, j] = sy * sp * cr - cy * sr
    out[6, j] = -sp
    out[7, j] = cp * sr
    out[8, j] = cp * cr


@compiled()
def _rotation_rows(angles, out):  # pragma: no cover - compiled
    for j in range(angles.shape[1]):
        r, p, y = angles[0, j], angles[1, j], angles[2, j]
        rotation_of(
            math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y), out, j
        )


def rotation_entries(angles_rad: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill the first n columns of ``out`` (9, m ≥ n, C order) with the row-major entries
    of R for roll, pitch, yaw ``(3, n)`` (the angles in any layout: one compiled signature)."""
    _rotation_rows(np.ascontiguousarray(angles_rad), out)


@compiled(inline="always")
def euler_of(f0, f1, f3, f4, f6, f7, f8):  # pragma: no cover - compiled
    """Roll, pitch, yaw (rad) of R from its row-major entries 0, 1, 3, 4, 6, 7, 8: the one
    statement of the extraction. Pitch is in [-π/2, π/2]; at gimbal lock roll is 0."""
    pitch = math.asin(min(1.0, max(-1.0, -f6)))
    if math.hypot(f0, f3) < 1e-12:
        return 0.0, pitch, math.atan2(-f1, f4)
    return math.atan2(f7, f8), pitch, math.atan2(f3, f0)


@compiled()
def _euler_rows(f, out):  # pragma: no cover - compiled
    for j in range(f.shape[1]):
        out[0, j], out[1, j], out[2, j] = euler_of(
            f[0, j], f[1, j], f[3, j], f[4, j], f[6, j], f[7, j], f[8, j]
        )


def euler_from_entries(f: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roll, pitch, yaw (3, n) in radians from row-major rotation entries ``f`` (≥ 9, n)."""
    out = np.empty((3, f.shape[1]))
    _euler_rows(np.ascontiguousarray(f[:9]), out)
    return out


@compiled(inline="always")
def leg_vector(f, j, px, py, pz, bx, by, bz):  # pragma: no cover - compiled
    """d = R·P + T − B for plate joint P and base joint B at sample j of features f (12, n)
    (R's row-major entries, then T): the one statement of a leg's vector."""
    return (
        f[0, j] * px + f[1, j] * py + f[2, j] * pz + f[9, j] - bx,
        f[3, j] * px + f[4, j] * py + f[5, j] * pz + f[10, j] - by,
        f[6, j] * px + f[7, j] * py + f[8, j] * pz + f[11, j] - bz,
    )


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


@compiled(inline="always")
def rate_axes_of(cp, sp, cy, sy, out, j):  # pragma: no cover - compiled
    """E for R = Rz(yaw)·Ry(pitch)·Rx(roll) from the cosines and sines of pitch and yaw:
    its row-major entries into out[0..8, j]. Column k is the spatial angular velocity
    per unit rate of roll, pitch, yaw: (cy·cp, sy·cp, −sp), (−sy, cy, 0), (0, 0, 1)."""
    out[0, j], out[1, j], out[2, j] = cy * cp, -sy, 0.0
    out[3, j], out[4, j], out[5, j] = sy * cp, cy, 0.0
    out[6, j], out[7, j], out[8, j] = -sp, 0.0, 1.0


@compiled()
def _rate_axes_rows(pitch, yaw, out):  # pragma: no cover - compiled
    for j in range(len(pitch)):
        rate_axes_of(
            math.cos(pitch[j]), math.sin(pitch[j]), math.cos(yaw[j]), math.sin(yaw[j]), out, j
        )


def euler_rate_axes(pitch: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """E (3, 3, n): column k is the angular velocity per unit rate of roll, pitch, yaw."""
    out = np.empty((9, len(pitch)))
    _rate_axes_rows(np.ascontiguousarray(pitch), np.ascontiguousarray(yaw), out)
    return out.reshape(3, 3, -1)


@compiled(inline="always")
def angular_row(rx, ry, rz, ux, uy, uz):  # pragma: no cover - compiled
    """The angular half of one twist row, w = r × u with r = B − T: what
    :func:`angular_rows` computes for arrays, for compiled callers."""
    return ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux


def angular_rows(r: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The angular half of the twist rows, w = r × u (3, 6, n), with r = B − T (3, 6, n)."""
    w = np.empty(np.broadcast_shapes(r.shape, u.shape))
    np.subtract(r[1] * u[2], r[2] * u[1], out=w[0])
    np.subtract(r[2] * u[0], r[0] * u[2], out=w[1])
    np.subtract(r[0] * u[1], r[1] * u[0], out=w[2])
    return w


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
