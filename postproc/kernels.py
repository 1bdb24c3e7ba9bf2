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

import numpy as np
from numpy.typing import NDArray


def rotation_entries(angles_rad: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill ``out`` (9, n) with the row-major entries of R for roll, pitch, yaw ``(3, n)``."""
    c = np.cos(angles_rad)
    s = np.sin(angles_rad)
    cr, cp, cy = c
    sr, sp, sy = s
    cysp = cy * sp
    sysp = sy * sp
    np.multiply(cy, cp, out=out[0])
    np.subtract(cysp * sr, sy * cr, out=out[1])
    np.add(cysp * cr, sy * sr, out=out[2])
    np.multiply(sy, cp, out=out[3])
    np.add(sysp * sr, cy * cr, out=out[4])
    np.subtract(sysp * cr, cy * sr, out=out[5])
    np.negative(sp, out=out[6])
    np.multiply(cp, sr, out=out[7])
    np.multiply(cp, cr, out=out[8])


def euler_from_entries(f: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roll, pitch, yaw (3, n) in radians from row-major rotation entries ``f`` (≥ 9, n)."""
    out = np.empty((3, f.shape[1]))
    out[1] = np.arcsin(np.clip(-f[6], -1.0, 1.0))
    locked = np.hypot(f[0], f[3]) < 1e-12
    out[0] = np.arctan2(f[7], f[8])
    out[2] = np.arctan2(f[3], f[0])
    if locked.any():
        out[0][locked] = 0.0
        out[2][locked] = np.arctan2(-f[1][locked], f[4][locked])
    return out


def euler_rate_axes(pitch: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """E (3, 3, n): column k is the angular velocity per unit rate of roll, pitch, yaw."""
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    E = np.zeros((3, 3, len(pitch)))
    E[0, 0], E[1, 0], E[2, 0] = cy * cp, sy * cp, -sp
    E[0, 1], E[1, 1] = -sy, cy
    E[2, 2] = 1.0
    return E


def angular_rows(r: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The angular half of the twist rows, w = r × u (3, 6, n), with r = B − T (3, 6, n)."""
    w = np.empty(np.broadcast_shapes(r.shape, u.shape))
    np.subtract(r[1] * u[2], r[2] * u[1], out=w[0])
    np.subtract(r[2] * u[0], r[0] * u[2], out=w[1])
    np.subtract(r[0] * u[1], r[1] * u[0], out=w[2])
    return w


def cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a × b over the leading component axis (3, ...)."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rotate(f: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """R·v (3, ...) for rotation entries ``f`` (9, n) and vectors v (3, n) or (3, k, n)."""
    R = f[:9].reshape(3, 3, *f.shape[1:])
    if v.ndim == 2:
        return np.einsum("ijn,jn->in", R, v)
    return np.einsum("ijn,jkn->ikn", R, v)


def leg_path_derivatives(
    f: NDArray[np.float64],
    d: NDArray[np.float64],
    plate_joints: NDArray[np.float64],
    p: NDArray[np.float64],
    dp: NDArray[np.float64],
    ddp: NDArray[np.float64],
    rate_axes: NDArray[np.float64],
    dangles: NDArray[np.float64],
    ddangles: NDArray[np.float64],
    pitch: NDArray[np.float64],
    yaw: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Leg lengths q (6, n) and their first and second derivatives along a path parameter.

    The plate carries workpiece point p to the fixed tool tip: R = R_e(angles)·R_home,
    T = tip − R·p, so the leg vector is d = tip − B + R·(P − p). With ω = E·θ' and
    α = E·θ'' + E'·θ' (θ the Euler angles in rad, ' the derivative along the path):
        d'  = ω × g − R·p',                      g = R·(P − p)
        d'' = α × g + ω × (ω × g) − 2 ω × (R·p') − R·p''
        q' = n·d',   q'' = n·d'' + (|d'|² − q'²)/q,   n = d/q.
    ``f`` (9, n) holds R's entries, ``d`` (3, 6, n) the leg vectors, ``p``/``dp``/``ddp``
    (3, n) the point and its derivatives, ``dangles``/``ddangles`` (3, n) θ' and θ''.
    """
    n = f.shape[1]
    q = np.sqrt(np.einsum("cin,cin->in", d, d))
    nrm = d / q
    g = rotate(f, plate_joints.T[:, :, None] - p[:, None, :])
    omega = np.einsum("ijn,jn->in", rate_axes, dangles)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    dpi, dya = dangles[1], dangles[2]
    dE0 = np.stack([-sy * cp * dya - cy * sp * dpi, cy * cp * dya - sy * sp * dpi, -cp * dpi])
    dE1 = np.stack([-cy * dya, -sy * dya, np.zeros(n)])
    alpha = np.einsum("ijn,jn->in", rate_axes, ddangles) + dE0 * dangles[0] + dE1 * dangles[1]
    v = rotate(f, dp)
    a = rotate(f, ddp)
    w = omega[:, None, :]
    wg = cross(w, g)
    d1 = wg - v[:, None, :]
    d2 = cross(alpha[:, None, :], g) + cross(w, wg) - 2.0 * cross(w, v[:, None, :]) - a[:, None, :]
    q1 = np.einsum("cin,cin->in", nrm, d1)
    q2 = np.einsum("cin,cin->in", nrm, d2) + (np.einsum("cin,cin->in", d1, d1) - q1 * q1) / q
    return q, q1, q2
