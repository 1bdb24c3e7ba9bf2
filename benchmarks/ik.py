"""IK and FK throughput at 10^6 poses, beside a plain einsum IK in the same run.

Run: python benchmarks/ik.py [--n 1000000] [--threads 1]
Prints poses/s for each and the largest disagreement between the two IKs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--n", type=int, default=1_000_000)
parser.add_argument("--threads", default="1", help="BLAS threads (default 1: one core)")
parser.add_argument("--repeat", type=int, default=3)
args = parser.parse_args()
os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = args.threads

import numpy as np  # noqa: E402  (after the thread setting)

from postproc import machine  # noqa: E402
from postproc.machine import kinematics as kin  # noqa: E402
from postproc.machine.rotation import matrix_from_rpy  # noqa: E402


def elementary(axis, angle_deg):
    """Stacked elementary rotations (N, 3, 3) about one axis."""
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    rows = {
        "x": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
        "y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
        "z": [[c, -s, zero], [s, c, zero], [zero, zero, one]],
    }[axis]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def plain_einsum_ik(m, poses):
    """The textbook vectorised IK: R = Rz·Ry·Rx stacked, legs by einsum (N,6,3), norms."""
    R = elementary("z", poses[:, 5]) @ elementary("y", poses[:, 4]) @ elementary("x", poses[:, 3])
    legs = np.einsum("nij,kj->nki", R, m.plate_joints) + poses[:, None, :3] - m.base_joints
    return np.sqrt(np.einsum("nki,nki->nk", legs, legs))


def einsum_ik_fast_rotation(m, poses):
    """The same einsum IK with this package's rotation builder, to separate the two gains."""
    R = matrix_from_rpy(poses[:, 3:])
    legs = np.einsum("nij,kj->nki", R, m.plate_joints) + poses[:, None, :3] - m.base_joints
    return np.sqrt(np.einsum("nki,nki->nk", legs, legs))


def best(fn, *a):
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        out = fn(*a)
        times.append(time.perf_counter() - t)
    return min(times), out


m = machine.load("paper")
rng = np.random.default_rng(0)
n = args.n
poses = np.column_stack(
    [rng.uniform(-40, 40, (n, 2)), rng.uniform(395, 475, n), rng.uniform(-10, 10, (n, 3))]
)
t_plain, l_plain = best(plain_einsum_ik, m, poses)
t_mid, _ = best(einsum_ik_fast_rotation, m, poses)
t_ik, lengths = best(kin.inverse, m, poses)
t_fk, res = best(kin.forward, m, lengths)

print(
    f"hexapod-post kinematics benchmark, {n:,} poses, BLAS threads {args.threads}, "
    f"numpy {np.__version__}, python {sys.version.split()[0]}"
)
print(f"plain einsum IK : {n / t_plain / 1e6:8.2f} M poses/s")
print(f"einsum IK, fast R: {n / t_mid / 1e6:7.2f} M poses/s")
print(f"inverse (IK)    : {n / t_ik / 1e6:8.2f} M poses/s  ({t_plain / t_ik:.1f}x plain)")
print(
    f"forward (FK)    : {n / t_fk / 1e6:8.2f} M poses/s  "
    f"(converged {res.converged.mean():.4%}, mean Newton steps {res.iterations.mean():.2f})"
)
print(f"IK agreement    : max |inverse - plain| = {np.abs(lengths - l_plain).max():.3g} mm")
print(f"FK round trip   : max |FK(IK(p)) - p|   = {np.nanmax(np.abs(res.poses - poses)):.3g}")
