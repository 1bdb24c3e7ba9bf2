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

from .machine import Machine
from .rotation import matrix_from_rpy, rotation_entries, rpy_from_matrix


def features(machine: Machine, pos: NDArray[np.float64]) -> NDArray[np.float64]:
    """(12, n): the row-major entries of R and then T, for positions pos (n, 6)."""
    n = len(pos)
    f = np.empty((12, n))
    rotation_entries(np.radians(pos[:, 3:].T), f)
    home = machine.home[3:]
    if np.any(home != 0.0):
        R_home = matrix_from_rpy(home)
        R = np.einsum("ijn,jk->ikn", f[:9].reshape(3, 3, n), R_home)
        f[:9] = R.reshape(9, n)
    R = f[:9].reshape(3, 3, n)
    f[9:] = machine.tool_tip[:, None] - np.einsum("ijn,nj->in", R, pos[:, :3])
    return f


def poses(machine: Machine, feats: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses (n, 6) ``x, y, z, roll, pitch, yaw`` (mm, deg) from features (12, n)."""
    n = feats.shape[1]
    R = feats[:9].T.reshape(n, 3, 3)
    return np.column_stack([feats[9:].T, rpy_from_matrix(R).reshape(n, 3)])


def home_position(machine: Machine) -> NDArray[np.float64]:
    """The machine position (A = B = C = 0) that puts the plate at its home pose."""
    R_home = matrix_from_rpy(machine.home[3:])
    p = R_home.T @ (machine.tool_tip - machine.home[:3])
    return np.concatenate([p, np.zeros(3)])
