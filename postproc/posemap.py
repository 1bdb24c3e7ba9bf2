"""Fixed-tool pose mapping: a machine position on the plate to a top-plate pose.

Machine coordinates are coordinates on the top plate: the point of the
workpiece the tool should be cutting. The tool tip is fixed at ``tool.tip_mm``
in the base frame, so the bed must carry that point to it. For a machine
position p (mm) and rotary axes A, B, C (deg):

    R = Rz(C)·Ry(B)·Rx(A)·R_home,   T = tip − R·p,

and the pose is (T, R) in the package convention (see docs/posemap.md). A, B, C
thus turn the workpiece about the tool tip (tool-centre-point semantics).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .kernels import euler_from_entries, rotation_entries
from .machine import Machine
from .rotation import matrix_from_rpy


def features(machine: Machine, pos: NDArray[np.float64]) -> NDArray[np.float64]:
    """(12, n): the row-major entries of R and then T, for positions pos (n, 6)."""
    n = len(pos)
    cols = np.ascontiguousarray(pos.T)
    f = np.empty((12, n))
    rotation_entries(np.radians(cols[3:]), f)
    home = machine.home[3:]
    if np.any(home != 0.0):
        R_home = matrix_from_rpy(home)
        f[:9] = np.einsum("ijn,jk->ikn", f[:9].reshape(3, 3, n), R_home).reshape(9, n)
    px, py, pz = cols[0], cols[1], cols[2]
    tip = machine.tool_tip
    for j in range(3):
        np.subtract(tip[j], f[3 * j] * px + f[3 * j + 1] * py + f[3 * j + 2] * pz, out=f[9 + j])
    return f


def poses(machine: Machine, feats: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses (6, n) ``x, y, z, roll, pitch, yaw`` (mm, deg) from features (12, n).

    Pitch is in [-90, 90]; at ±90 (gimbal lock) roll is 0 and yaw carries the turn.
    """
    out = np.empty((6, feats.shape[1]))
    out[:3] = feats[9:]
    out[3:] = np.degrees(euler_from_entries(feats))
    return out


def home_position(machine: Machine) -> NDArray[np.float64]:
    """The machine position (A = B = C = 0) that puts the plate at its home pose."""
    R_home = matrix_from_rpy(machine.home[3:])
    p = R_home.T @ (machine.tool_tip - machine.home[:3])
    return np.concatenate([p, np.zeros(3)])
