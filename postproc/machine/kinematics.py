"""Batched hexapod kinematics: inverse, forward, Jacobians, joint angles, leg clearance.

Poses are (N, 6) arrays ``x, y, z, roll, pitch, yaw`` (mm, deg) in the package
convention (R = Rz(yaw)·Ry(pitch)·Rx(roll), see :mod:`postproc.rotation`); leg
lengths are (N, 6) joint-to-joint distances in mm. Leg i runs from base joint
B_i to plate joint P_i:  d_i = T + R·P_i − B_i,  l_i = |d_i|  (paper eq 5).
Every function is vectorised over N and works in fixed-size chunks, so memory
stays bounded and no Python loop runs per pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .convention import ALL, angular_rows, euler_rate_axes, leg_vector, rotation_entries
from .model import Machine

CHUNK = 8192
"""Poses per inner block: small enough that every temporary stays in cache."""

LEG_PAIRS: tuple[tuple[int, int], ...] = tuple(combinations(range(6), 2))
"""The 15 leg pairs (0-based) that :func:`leg_distances` reports, in this order."""


def _as_poses(poses: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 6:
        raise ValueError(f"poses must have shape (N, 6), got {np.shape(poses)}")
    return p


@lru_cache(maxsize=32)
def _ik_tables(machine: Machine) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Linear map from [R entries (9), T (3)] to the 18 plate-joint coordinates, and B.

    Row 6*j + i of the map gives coordinate j (x, y, z) of joint i in the base
    frame: (R·P_i + T)_j = sum_k R_jk P_ik + T_j. Grouping by coordinate first
    lets the squared lengths be summed over contiguous blocks.
    """
    P = machine.plate_joints
    M = np.zeros((18, 12))
    for i in range(6):
        for j in range(3):
            M[6 * j + i, 3 * j : 3 * j + 3] = P[i]
            M[6 * j + i, 9 + j] = 1.0
    return M, machine.base_joints.T.ravel().copy()


def inverse(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """Leg lengths (N, 6) in mm for poses (N, 6): |T + R·P_i − B_i| (paper eq 5).

    Each sample is computed element-wise, so a pose gives the same bits in any batch
    (a matrix product through BLAS did not: its blocking depends on the batch's
    length, and one length in a thousand came out an ulp off).
    """
    p = _as_poses(poses)
    n_all = len(p)
    out = np.empty((n_all, 6))
    F = np.empty((12, CHUNK))
    for start in range(0, n_all, CHUNK):
        block = p[start : start + CHUNK]
        n = len(block)
        rotation_entries(np.radians(block[:, 3:].T), F)
        F[9:, :n] = block[:, :3].T
        out[start : start + n] = leg_lengths(machine, F[:, :n]).T
    return out


def leg_lengths(machine: Machine, features: NDArray[np.float64]) -> NDArray[np.float64]:
    """Leg lengths (6, n) from features (12, n): |T + R·P_i − B_i|, each leg's row at
    once (element-wise: a sample's lengths are the same bits in any batch)."""
    out = np.empty((6, features.shape[1]))
    for i in range(6):
        (px, py, pz), (bx, by, bz) = machine.plate_joints[i], machine.base_joints[i]
        dx, dy, dz = leg_vector(features, ALL, px, py, pz, bx, by, bz)
        np.sqrt(dx * dx + dy * dy + dz * dz, out=out[i])
    return out


def extension(machine: Machine, lengths: ArrayLike) -> NDArray[np.float64]:
    """Extension (length minus retracted length) in mm."""
    return np.asarray(lengths, dtype=np.float64) - machine.retracted


def _frames(
    machine: Machine, p: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Rotations (n, 3, 3), plate joints in the base frame minus T (n, 6, 3), legs d (n, 6, 3)."""
    ent = np.empty((9, len(p)))
    rotation_entries(np.radians(p[:, 3:].T), ent)
    R = ent.T.reshape(-1, 3, 3)
    rp = np.einsum("njk,ik->nij", R, machine.plate_joints)
    d = rp + p[:, None, :3] - machine.base_joints
    return R, rp, d


def plate_joints(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """Plate joints in the base frame (N, 6, 3), mm: T + R·P_i, to draw or place the plate."""
    p = _as_poses(poses)
    _, rp, _ = _frames(machine, p)
    return rp + p[:, None, :3]


def _twist_rows(
    machine: Machine, p: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Twist Jacobian (n, 6, 6) and leg lengths (n, 6): rows [u_i, (B_i − T) × u_i]."""
    _, _, d = _frames(machine, p)
    length = np.linalg.norm(d, axis=-1)
    u = (d / length[..., None]).transpose(2, 1, 0)
    r = machine.base_joints.T[:, :, None] - p[:, :3].T[:, None, :]
    w = angular_rows(r, u)
    J = np.concatenate([u, w]).transpose(2, 1, 0)
    return J, length


def _chunked(fn, p: NDArray[np.float64], size: int = 65536) -> NDArray[np.float64]:
    if len(p) <= size:
        return fn(p)
    return np.concatenate([fn(p[s : s + size]) for s in range(0, len(p), size)])


def twist_jacobian(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """J (N, 6, 6) with l̇ = J·[v; ω]: v in mm/s, ω in rad/s, both in the base frame.

    Row i is [u_i, (R·P_i) × u_i] with u_i the unit vector of leg i; this is the
    parametrisation-free "inverse Jacobian" of a parallel manipulator.
    """
    return _chunked(lambda q: _twist_rows(machine, q)[0], _as_poses(poses))


def _pose_jacobian_rad(machine: Machine, p: NDArray[np.float64]) -> tuple:
    J, length = _twist_rows(machine, p)
    a = np.radians(p[:, 3:])
    J[:, :, 3:] = J[:, :, 3:] @ euler_rate_axes(a[:, 1], a[:, 2]).transpose(2, 0, 1)
    return J, length


def jacobian(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """dl/dpose (N, 6, 6): columns x, y, z in mm/mm and roll, pitch, yaw in mm/deg."""
    p = _as_poses(poses)
    J = _chunked(lambda q: _pose_jacobian_rad(machine, q)[0], p)
    J[:, :, 3:] *= np.pi / 180.0
    return J


def condition(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """Condition number (N,) of the dimensionally homogeneous twist Jacobian.

    The rotational columns are divided by the machine's characteristic length
    (the mean plate-joint radius), so translations and rotations weigh alike and
    the figure does not depend on units or on the angle parametrisation. It is
    infinite at a singular pose.
    """

    def block(q: NDArray[np.float64]) -> NDArray[np.float64]:
        J = _twist_rows(machine, q)[0]
        J[:, :, 3:] /= machine.characteristic_length
        sv = np.linalg.svd(J, compute_uv=False)
        with np.errstate(divide="ignore"):
            return np.where(sv[:, -1] > 0, sv[:, 0] / sv[:, -1], np.inf)

    return _chunked(block, _as_poses(poses))


def joint_angles(
    machine: Machine, poses: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cone angles (deg) of every leg at its base joint and at its plate joint, each (N, 6).

    The base angle is between the leg line and the base joint's axis (in the base
    frame); the plate angle is between the leg line and the plate joint's axis
    carried by R. Zero means the leg runs along the joint's axis.
    """
    p = _as_poses(poses)

    def block(q: NDArray[np.float64]) -> NDArray[np.float64]:
        R, _, d = _frames(machine, q)
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)
        base_cos = np.einsum("nij,ij->ni", u, machine.base_axes)
        plate_axes = np.einsum("njk,ik->nij", R, machine.plate_axes)
        plate_cos = np.einsum("nij,nij->ni", u, plate_axes)
        return np.degrees(np.arccos(np.clip(np.stack([base_cos, plate_cos], 1), -1.0, 1.0)))

    both = _chunked(block, p)
    return both[:, 0], both[:, 1]


def _segment_distance(
    p1: NDArray[np.float64],
    q1: NDArray[np.float64],
    p2: NDArray[np.float64],
    q2: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Least distance between segments p1-q1 and p2-q2, batched over leading axes."""
    arrays = np.broadcast_arrays(p1, q1, p2, q2)
    shape = arrays[0].shape[:-1]
    flat = [np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3) for x in arrays]
    out = np.empty(len(flat[0]))
    from .kernels import segment_rows  # (the compiler loads where a kernel runs)

    segment_rows(*flat, out)
    return out.reshape(shape)


def leg_distances(machine: Machine, poses: ArrayLike) -> NDArray[np.float64]:
    """Least distance (N, 15) in mm between the joint-to-joint segments of each leg pair.

    Columns follow :data:`LEG_PAIRS`. Subtract the leg diameter for the clearance
    between actuator bodies.
    """
    i_idx = np.array([i for i, _ in LEG_PAIRS])
    j_idx = np.array([j for _, j in LEG_PAIRS])

    def block(q: NDArray[np.float64]) -> NDArray[np.float64]:
        top = plate_joints(machine, q)
        B = machine.base_joints
        return _segment_distance(B[i_idx], top[:, i_idx], B[j_idx], top[:, j_idx])

    return _chunked(block, _as_poses(poses))


@dataclass(frozen=True)
class ForwardResult:
    """Forward kinematics output: poses (N, 6) with NaN rows where not converged."""

    poses: NDArray[np.float64]
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    residual: NDArray[np.float64]
    """Largest leg-length residual |l(pose) − l| in mm per sample (NaN if diverged)."""


@lru_cache(maxsize=32)
def _preconditioner(machine: Machine) -> NDArray[np.float64]:
    """Inverse of the pose Jacobian (angles in rad) at home: makes each Newton system ≈ I."""
    J, _ = _pose_jacobian_rad(machine, machine.home[None, :])
    return np.linalg.inv(J[0])


def forward(
    machine: Machine,
    lengths: ArrayLike,
    guess: ArrayLike | None = None,
    tol: float = 1e-11,
    max_iter: int = 30,
) -> ForwardResult:
    """Poses from leg lengths by batched Newton-Raphson with the analytic Jacobian.

    Seeds every sample from ``guess`` ((6,) or (N, 6)), or takes the first step
    from the home pose (where the Jacobian is known in advance),
    iterates only the samples not yet converged, and stops at ``max_iter``. A
    sample converges when every leg residual is within ``tol`` mm; any other
    sample (no convergence, a singular Jacobian, a length no pose reaches) gets a
    NaN pose and ``converged = False``, never a plausible-looking wrong answer.
    """
    L = np.asarray(lengths, dtype=np.float64)
    if L.ndim == 1:
        L = L[None, :]
    if L.ndim != 2 or L.shape[1] != 6:
        raise ValueError(f"lengths must have shape (N, 6), got {np.shape(lengths)}")
    n = len(L)
    K = _preconditioner(machine)
    seed = machine.home if guess is None else np.asarray(guess, dtype=np.float64)
    q = np.array(np.broadcast_to(seed, (n, 6)), dtype=np.float64)
    q[:, 3:] = np.radians(q[:, 3:])
    if guess is None:
        # The first Newton step from home needs no Jacobian evaluation: it is K·(L − L_home).
        l_home = inverse(machine, machine.home)[0]
        q += np.clip((L - l_home) @ K.T, -_MAX_STEP.T, _MAX_STEP.T)
    converged = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)
    residual = np.full(n, np.nan)
    M, b = _ik_tables(machine)
    for start in range(0, n, CHUNK):
        sl = slice(start, min(start + CHUNK, n))
        qT = np.ascontiguousarray(q[sl].T)
        conv, its, res = _newton_block(machine, K, M, b, L[sl].T, qT, tol, max_iter)
        q[sl] = qT.T
        converged[sl], iterations[sl], residual[sl] = conv, its, res
    q[:, 3:] = np.degrees(q[:, 3:])
    q[~converged] = np.nan
    return ForwardResult(q, converged, iterations, residual)


_MAX_STEP = np.array([100.0, 100.0, 100.0, 0.5, 0.5, 0.5])[:, None]
"""Largest Newton step per coordinate (mm, rad): keeps a bad start from flying off."""


def _newton_block(machine, K, M, b, L, q, tol, max_iter):
    """Newton iterations on one block, structure-of-arrays: q (6, n) in mm and rad, in place.

    Each step solves K·J·Δ = −K·f by Gaussian elimination vectorised over the
    samples; K (the inverse Jacobian at home) makes the system close to the
    identity, so elimination needs no pivoting. A sample whose pivot is still
    small falls back to LAPACK's pivoted solve.
    """
    n = q.shape[1]
    converged = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)
    residual = np.full(n, np.nan)
    B = machine.base_joints.T[:, :, None]
    active = np.flatnonzero(np.all(np.isfinite(L), axis=0))
    for it in range(max_iter + 1):
        if len(active) == 0:
            break
        qa = q[:, active]
        m = len(active)
        F = np.empty((12, m))
        rotation_entries(qa[3:], F)
        F[9:] = qa[:3]
        d = (M @ F - b[:, None]).reshape(3, 6, m)
        length = np.sqrt(np.einsum("cim,cim->im", d, d))
        f = length - L[:, active]
        err = np.max(np.abs(f), axis=0)
        residual[active] = err
        iterations[active] = it
        done = err <= tol
        converged[active[done]] = True
        keep = ~done & np.isfinite(err)
        if it == max_iter or not keep.any():
            break
        if not keep.all():
            active, qa, d, length, f = (
                active[keep],
                qa[:, keep],
                d[:, :, keep],
                length[:, keep],
                f[:, keep],
            )
        u = d / length
        r = B - qa[:3, None, :]
        JT = np.empty((6, 6, len(active)))
        JT[:3] = u
        np.einsum("ckm,cim->kim", euler_rate_axes(qa[4], qa[5]), angular_rows(r, u), out=JT[3:])
        step, bad = _solve_unpivoted(np.matmul(K, JT), -(K @ f))
        if bad.any():
            step[:, bad] = _solve_pivoted(JT[:, :, bad].transpose(2, 1, 0), -f[:, bad].T).T
        np.clip(step, -_MAX_STEP, _MAX_STEP, out=step)
        q[:, active] = qa + step
    return converged, iterations, residual


def _solve_unpivoted(AT: NDArray[np.float64], rhs: NDArray[np.float64]):
    """Solve A_k·x_k = rhs_k for every sample k by elimination without pivoting.

    ``AT`` (6, 6, n) holds the transposed matrices (AT[c, i] = A[i, c]); it and
    ``rhs`` (6, n) are overwritten. Returns x (6, n) and a mask of the samples
    whose pivots fell below 1e-6 (their x is not to be used).
    """
    bad = np.zeros(AT.shape[2], dtype=bool)
    for k in range(6):
        piv = AT[k, k]
        small = np.abs(piv) < 1e-6
        if small.any():
            bad |= small
            piv[small] = 1.0
        factor = AT[k, k + 1 :] / piv
        AT[k + 1 :, k + 1 :] -= AT[k + 1 :, k][:, None] * factor[None]
        rhs[k + 1 :] -= factor * rhs[k]
    x = np.empty_like(rhs)
    for k in range(5, -1, -1):
        x[k] = (rhs[k] - np.einsum("jn,jn->n", AT[k + 1 :, k], x[k + 1 :])) / AT[k, k]
    return x, bad


def _solve_pivoted(J: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least-squares step per sample (n, 6, 6)·x = (n, 6) by pseudo-inverse (safe if singular)."""
    return (np.linalg.pinv(J) @ rhs[..., None])[..., 0]
