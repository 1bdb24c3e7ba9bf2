"""Rotations in the one convention of the package: R = Rz(yaw)·Ry(pitch)·Rx(roll).

Roll, pitch and yaw are in degrees at the interface. R maps top-plate-frame
vectors into the base frame (fixed-axis X, then Y, then Z; equivalently
intrinsic Z-Y'-X''). Everything here is batched over a leading axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rotation_entries(angles_rad: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """Fill ``out`` (9, n) with the row-major entries of R for ``angles_rad`` (3, n).

    Structure-of-arrays layout: each entry is one contiguous row, which is what
    the vectorised kinematics want (no strided access in the hot loop).
    """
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


def matrix_from_rpy(rpy_deg: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (N, 3, 3) from roll, pitch, yaw in degrees (N, 3) or (3,)."""
    rpy = np.asarray(rpy_deg, dtype=np.float64)
    single = rpy.ndim == 1
    rpy = np.atleast_2d(rpy)
    entries = np.empty((9, len(rpy)))
    rotation_entries(np.radians(rpy.T), entries)
    R = entries.T.reshape(-1, 3, 3)
    return R[0] if single else R


def rpy_from_matrix(R: ArrayLike) -> NDArray[np.float64]:
    """Roll, pitch, yaw in degrees (N, 3) from rotation matrices (N, 3, 3) or (3, 3).

    Pitch is returned in [-90, 90]; at pitch = ±90 (gimbal lock) roll is set to 0
    and yaw carries the whole rotation about the vertical.
    """
    M = np.asarray(R, dtype=np.float64)
    single = M.ndim == 2
    M = M.reshape(-1, 3, 3)
    pitch = np.arcsin(np.clip(-M[:, 2, 0], -1.0, 1.0))
    cp = np.hypot(M[:, 0, 0], M[:, 1, 0])
    locked = cp < 1e-12
    roll = np.where(locked, 0.0, np.arctan2(M[:, 2, 1], M[:, 2, 2]))
    yaw = np.where(locked, np.arctan2(-M[:, 0, 1], M[:, 1, 1]), np.arctan2(M[:, 1, 0], M[:, 0, 0]))
    out = np.degrees(np.column_stack([roll, pitch, yaw]))
    return out[0] if single else out
