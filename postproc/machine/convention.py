"""The package's conventions, each stated once, for numpy arrays and compiled kernels alike.

Every array here is laid out component-major: a rotation is its nine row-major
entries ``(9, n)``, a vector field over six legs is ``(3, 6, n)``, so each entry
is one contiguous row. Each statement below is plain arithmetic on its arguments,
so the same function serves numpy (``j`` a slice: whole rows at once, the
element-wise maps here) and the compiled kernels (:mod:`.kernels` compiles each
inline; ``j`` one sample), and gives the same bits both ways. Angles are radians
here; the degree interfaces live in the callers. Nothing here loads the compiler.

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

ALL = slice(None)
"""``j`` for every sample at once (numpy)."""


def rotation_of(cr, sr, cp, sp, cy, sy, out, j):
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


def rotation_entries(angles_rad: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill the first n columns of ``out`` (9, m ≥ n) with the row-major entries of R for
    roll, pitch, yaw ``(3, n)``."""
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    rotation_of(c[0], s[0], c[1], s[1], c[2], s[2], out, slice(0, angles_rad.shape[1]))


def euler_of(f0, f1, f3, f4, f6, f7, f8):
    """Roll, pitch, yaw (rad) of R from its row-major entries 0, 1, 3, 4, 6, 7, 8: the one
    statement of the extraction. Pitch is in [-π/2, π/2]; at gimbal lock roll is 0."""
    pitch = math.asin(min(1.0, max(-1.0, -f6)))
    if math.hypot(f0, f3) < 1e-12:
        return 0.0, pitch, math.atan2(-f1, f4)
    return math.atan2(f7, f8), pitch, math.atan2(f3, f0)


def euler_from_entries(f: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roll, pitch, yaw (3, n) in radians from row-major rotation entries ``f`` (≥ 9, n),
    one sample after another (few at a time: the compiled planner has its own loop)."""
    rows = f[:9].T.tolist()
    return (
        np.array([euler_of(e[0], e[1], e[3], e[4], e[6], e[7], e[8]) for e in rows])
        .reshape(-1, 3)
        .T
    )


def leg_vector(f, j, px, py, pz, bx, by, bz):
    """d = R·P + T − B for plate joint P and base joint B at sample j of features f (12, n)
    (R's row-major entries, then T): the one statement of a leg's vector."""
    return (
        f[0, j] * px + f[1, j] * py + f[2, j] * pz + f[9, j] - bx,
        f[3, j] * px + f[4, j] * py + f[5, j] * pz + f[10, j] - by,
        f[6, j] * px + f[7, j] * py + f[8, j] * pz + f[11, j] - bz,
    )


def rate_axes_of(cp, sp, cy, sy, out, j):
    """E for R = Rz(yaw)·Ry(pitch)·Rx(roll) from the cosines and sines of pitch and yaw:
    its row-major entries into out[0..8, j]. Column k is the spatial angular velocity
    per unit rate of roll, pitch, yaw: (cy·cp, sy·cp, −sp), (−sy, cy, 0), (0, 0, 1)."""
    out[0, j], out[1, j], out[2, j] = cy * cp, -sy, 0.0
    out[3, j], out[4, j], out[5, j] = sy * cp, cy, 0.0
    out[6, j], out[7, j], out[8, j] = -sp, 0.0, 1.0


def euler_rate_axes(pitch: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """E (3, 3, n): column k is the angular velocity per unit rate of roll, pitch, yaw."""
    out = np.empty((9, len(pitch)))
    rate_axes_of(np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw), out, ALL)
    return out.reshape(3, 3, -1)


def angular_row(rx, ry, rz, ux, uy, uz):
    """The angular half of one twist row, w = r × u with r = B − T."""
    return ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux


def angular_rows(r: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The angular half of the twist rows, w = r × u (3, 6, n), with r = B − T (3, 6, n)."""
    w = np.empty(np.broadcast_shapes(r.shape, u.shape))
    w[0], w[1], w[2] = angular_row(r[0], r[1], r[2], u[0], u[1], u[2])
    return w
