"""Fixed-tool pose mapping: a machine position on the plate to a top-plate pose.

Machine coordinates are coordinates on the top plate: the point of the
workpiece the tool should be cutting. The tool tip is fixed in the base frame:
at ``tool.tip_mm`` with no tool length offset, elsewhere on the tool's axis with
one (:meth:`Machine.tip_at`), so the bed must carry that point to it. For a
machine position p (mm) and rotary axes A, B, C (deg):

    R = Rz(C)·Ry(B)·Rx(A)·R_home,   T = tip − R·p,

and the pose is (T, R) in the package convention (see docs/posemap.md). A, B, C
thus turn the workpiece about the tool tip (tool-centre-point semantics).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..runtime.compiled import compiled
from .kernels import euler_of, rotation_of
from .model import Machine
from .rotation import matrix_from_rpy


def features(
    machine: Machine, pos: NDArray[np.float64], tip: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """(12, n): the row-major entries of R and then T, for positions pos (n, 6) and the
    tool tip of each (n, 3; None: every one at ``tool.tip_mm``)."""
    f = np.empty((12, len(pos)))
    turned = bool(np.any(machine.home[3:] != 0.0))
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    each = tip is not None
    tips = np.ascontiguousarray(tip if each else machine.tool_tip[None], dtype=np.float64)
    _feature_rows(pos, turned, machine.home_rotation, tips, each, f)
    return f


@compiled()
def _feature_rows(pos, turned, R_home, tips, each, f):  # pragma: no cover - compiled
    k = math.pi / 180.0
    for j in range(pos.shape[0]):
        tip = tips[j if each else 0]
        r, p, y = pos[j, 3] * k, pos[j, 4] * k, pos[j, 5] * k
        rotation_of(
            math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y), f, j
        )
        for row in range(3 if turned else 0):  # R = R_e·R_home
            e0, e1, e2 = f[3 * row, j], f[3 * row + 1, j], f[3 * row + 2, j]
            for c in range(3):
                f[3 * row + c, j] = e0 * R_home[0, c] + e1 * R_home[1, c] + e2 * R_home[2, c]
        px, py, pz = pos[j, 0], pos[j, 1], pos[j, 2]
        for row in range(3):  # T = tip − R·p
            f[9 + row, j] = tip[row] - (
                f[3 * row, j] * px + f[3 * row + 1, j] * py + f[3 * row + 2, j] * pz
            )


def poses(machine: Machine, feats: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses (6, n) ``x, y, z, roll, pitch, yaw`` (mm, deg) from features (12, n).

    Pitch is in [-90, 90]; at ±90 (gimbal lock) roll is 0 and yaw carries the turn.
    """
    out = np.empty((6, feats.shape[1]))
    f = np.ascontiguousarray(feats)
    _pose_rows(f, f.view(np.int64), out)
    return out


@compiled()
def _pose_rows(f, bits, out):  # pragma: no cover - compiled
    """Angles copied from the sample before where its rotation is bit for bit the same."""
    k = 180.0 / math.pi
    for j in range(f.shape[1]):
        out[0, j], out[1, j], out[2, j] = f[9, j], f[10, j], f[11, j]
        same = j > 0
        q = 0
        while same and q < 9:
            same = bits[q, j] == bits[q, j - 1]
            q += 1
        if same:
            out[3, j], out[4, j], out[5, j] = out[3, j - 1], out[4, j - 1], out[5, j - 1]
        else:
            roll, pitch, yaw = euler_of(
                f[0, j], f[1, j], f[3, j], f[4, j], f[6, j], f[7, j], f[8, j]
            )
            out[3, j], out[4, j], out[5, j] = roll * k, pitch * k, yaw * k


def home_position(machine: Machine) -> NDArray[np.float64]:
    """The machine position (A = B = C = 0) that puts the plate at its home pose."""
    p = machine.home_rotation.T @ (machine.tool_tip - machine.home[:3])
    return np.concatenate([p, np.zeros(3)])


def retipped(
    machine: Machine, pos: tuple[float, ...], old: tuple[float, ...], new: tuple[float, ...]
) -> NDArray[np.float64]:
    """The machine position (6,) that keeps the plate's pose at ``pos`` when the tool tip
    moves from ``old`` to ``new`` (base frame, mm): tip − R·p stays, so
    p' = p + Rᵀ·(new − old), with A, B, C unchanged."""
    p = np.array(pos, dtype=np.float64)
    R = matrix_from_rpy(p[3:]) @ machine.home_rotation
    p[:3] += R.T @ (np.array(new) - np.array(old))
    return p
