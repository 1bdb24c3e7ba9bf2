"""Rotations in the one convention of the package: R = Rz(yaw)·Ry(pitch)·Rx(roll).

Roll, pitch and yaw are in degrees at the interface. R maps top-plate-frame
vectors into the base frame (fixed-axis X, then Y, then Z; equivalently
intrinsic Z-Y'-X''). Everything here is batched over a leading axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .convention import euler_from_entries, rotation_entries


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
    out = np.degrees(euler_from_entries(M.reshape(-1, 9).T).T)
    return out[0] if single else out
