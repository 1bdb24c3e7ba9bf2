"""Kinematics against independent computations: a per-pose reference, round trips, FD."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.machine import kinematics as kin
from postproc.machine.rotation import matrix_from_rpy, rpy_from_matrix


def _reference_rotation(roll, pitch, yaw):
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) built from elementary matrices, per pose."""
    r, p, y = map(math.radians, (roll, pitch, yaw))
    Rx = [[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]]
    Ry = [[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]]
    Rz = [[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]]

    def mul(A, B):
        return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

    return mul(Rz, mul(Ry, Rx))


def _reference_ik(m, pose):
    """Paper eq 5 one pose at a time, in plain Python floats."""
    x, y, z, roll, pitch, yaw = pose
    R = _reference_rotation(roll, pitch, yaw)
    out = []
    for P, B in zip(m.plate_joints.tolist(), m.base_joints.tolist(), strict=True):
        d = [(x, y, z)[j] + sum(R[j][k] * P[k] for k in range(3)) - B[j] for j in range(3)]
        out.append(math.sqrt(sum(c * c for c in d)))
    return out


def _workspace(rng, n, span=1.0):
    return np.column_stack(
        [
            rng.uniform(-40, 40, (n, 2)) * span,
            430 + rng.uniform(-35, 45, n) * span,
            rng.uniform(-10, 10, (n, 3)) * span,
        ]
    )


def test_inverse_matches_per_pose_reference(paper):
    rng = np.random.default_rng(7)
    poses = _workspace(rng, 300, span=2.0)
    ours = kin.inverse(paper, poses)
    ref = np.array([_reference_ik(paper, p) for p in poses.tolist()])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)


def test_inverse_across_chunk_boundaries(paper):
    rng = np.random.default_rng(8)
    poses = _workspace(rng, kin.CHUNK * 2 + 17)
    whole = kin.inverse(paper, poses)
    parts = np.concatenate(
        [kin.inverse(paper, poses[i : i + 1000]) for i in range(0, len(poses), 1000)]
    )
    np.testing.assert_array_equal(whole, parts)
    assert whole.shape == (len(poses), 6)


def test_rotation_matrix_matches_reference_and_inverts():
    rng = np.random.default_rng(9)
    rpy = np.column_stack(
        [rng.uniform(-180, 180, 200), rng.uniform(-89, 89, 200), rng.uniform(-180, 180, 200)]
    )
    R = matrix_from_rpy(rpy)
    ref = np.array([_reference_rotation(*a) for a in rpy.tolist()])
    np.testing.assert_allclose(R, ref, atol=1e-15)
    np.testing.assert_allclose(rpy_from_matrix(R), rpy, atol=1e-9)


def test_forward_inverts_inverse_over_workspace(paper):
    rng = np.random.default_rng(10)
    poses = _workspace(rng, 20000)
    res = kin.forward(paper, kin.inverse(paper, poses))
    assert res.converged.all()
    np.testing.assert_allclose(res.poses, poses, rtol=0, atol=1e-9)
    assert np.all(res.residual <= 1e-11)


def test_forward_from_a_guess(paper):
    rng = np.random.default_rng(11)
    poses = _workspace(rng, 100)
    guess = poses + rng.normal(0, 0.5, poses.shape)
    res = kin.forward(paper, kin.inverse(paper, poses), guess=guess)
    assert res.converged.all()
    np.testing.assert_allclose(res.poses, poses, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-50, 50), min_size=2, max_size=2),
    st.floats(390, 490),
    st.lists(st.floats(-12, 12), min_size=3, max_size=3),
)
def test_property_round_trip(paper, xy, z, rpy):
    pose = np.array([*xy, z, *rpy])
    res = kin.forward(paper, kin.inverse(paper, pose))
    assert res.converged[0]
    np.testing.assert_allclose(res.poses[0], pose, atol=1e-9)


def test_forward_never_returns_unreachable_as_good(paper):
    lengths = np.array(
        [
            [10.0] * 6,  # far too short to reach any pose
            [432.46, 432.46, 432.46, 432.46, 432.46, 2000.0],  # one leg no pose satisfies
            [np.nan] * 6,
            [432.4632888396958] * 6,  # home, for contrast
        ]
    )
    res = kin.forward(paper, lengths)
    assert res.converged.tolist() == [False, False, False, True]
    assert np.isnan(res.poses[:3]).all()
    np.testing.assert_allclose(res.poses[3], paper.home, atol=1e-9)


def test_jacobian_matches_finite_differences(paper):
    rng = np.random.default_rng(12)
    poses = _workspace(rng, 50)
    J = kin.jacobian(paper, poses)
    h = 1e-5
    for k in range(6):
        dp = np.zeros(6)
        dp[k] = h
        fd = (kin.inverse(paper, poses + dp) - kin.inverse(paper, poses - dp)) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, atol=1e-7)


def test_twist_jacobian_matches_small_motion(paper):
    rng = np.random.default_rng(13)
    poses = _workspace(rng, 30)
    J = kin.twist_jacobian(paper, poses)
    R = matrix_from_rpy(poses[:, 3:])
    h = 1e-6
    for k in range(6):
        twist = np.zeros(6)
        twist[k] = 1.0
        moved = []
        for sign in (1, -1):
            w = sign * h * twist[3:]
            angle = np.linalg.norm(w)
            K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
            dR = np.eye(3) + K + (K @ K) * (0.5 if angle == 0 else (1 - math.cos(angle)) / angle**2)
            p = poses.copy()
            p[:, :3] += sign * h * twist[:3]
            p[:, 3:] = rpy_from_matrix(dR @ R)
            moved.append(kin.inverse(paper, p))
        fd = (moved[0] - moved[1]) / (2 * h)
        np.testing.assert_allclose(J @ twist, fd, atol=2e-6)


def test_condition_is_svd_ratio_and_blows_up_when_singular(paper, table2):
    rng = np.random.default_rng(14)
    poses = _workspace(rng, 20)
    J = kin.twist_jacobian(paper, poses)
    J[:, :, 3:] /= np.mean(np.hypot(paper.plate_joints[:, 0], paper.plate_joints[:, 1]))
    sv = np.linalg.svd(J, compute_uv=False)
    np.testing.assert_allclose(kin.condition(paper, poses), sv[:, 0] / sv[:, -1], rtol=1e-12)
    assert kin.condition(table2, table2.home)[0] > 1e12


def test_joint_angles_hand_derived_at_home(paper):
    # At home every leg has a horizontal run |P1 - B1| and a rise of 430 mm.
    a = math.radians(12.5)
    run = math.hypot(101.6 - 139.7 * math.cos(a), 139.7 * math.sin(a))
    expected = math.degrees(math.atan2(run, 430.0))
    base, plate = kin.joint_angles(paper, paper.home)
    np.testing.assert_allclose(base, expected, atol=1e-9)
    np.testing.assert_allclose(plate, expected, atol=1e-9)
    # With roll = pitch = 0 the plate axis stays vertical: both ends see the same angle.
    base_y, plate_y = kin.joint_angles(paper, [10, -5, 440, 0, 0, 17])
    np.testing.assert_allclose(base_y, plate_y, atol=1e-9)
    # Rolling by 5° tilts the plate axis by 5°: on the sphere the two angles then differ by
    # at most 5° (triangle inequality), and by something for legs off the roll axis.
    base_r, plate_r = kin.joint_angles(paper, [0, 0, 430, 5, 0, 0])
    assert np.all(np.abs(plate_r - base_r) <= 5 + 1e-9)
    assert np.max(np.abs(plate_r - base_r)) > 1.0


def _reference_segment_distance(p1, q1, p2, q2):
    """Min of the four endpoint-to-segment distances and the interior critical point."""

    def point_seg(p, a, b):
        ab = b - a
        t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
        return np.linalg.norm(p - (a + t * ab))

    cands = [
        point_seg(p1, p2, q2),
        point_seg(q1, p2, q2),
        point_seg(p2, p1, q1),
        point_seg(q2, p1, q1),
    ]
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    A = np.array([[d1 @ d1, -d1 @ d2], [-d1 @ d2, d2 @ d2]])
    if abs(np.linalg.det(A)) > 1e-12:
        s, t = np.linalg.solve(A, [-d1 @ r, d2 @ r])
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(np.linalg.norm(p1 + s * d1 - p2 - t * d2))
    return min(cands)


def test_segment_distance_matches_reference():
    rng = np.random.default_rng(15)
    pts = rng.normal(0, 10, (500, 4, 3))
    pts[:50, 3] = pts[:50, 2] + (pts[:50, 1] - pts[:50, 0])  # parallel pairs
    ours = kin._segment_distance(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    ref = [_reference_segment_distance(*p) for p in pts]
    np.testing.assert_allclose(ours, ref, atol=1e-9)


def test_leg_distances_hand_case(paper):
    d = kin.leg_distances(paper, paper.home)[0]
    assert d.shape == (len(kin.LEG_PAIRS),)
    # Legs 1 and 2 come closest at their base joints, 2 R sin(17.5°) apart.
    i = kin.LEG_PAIRS.index((0, 1))
    assert d[i] == pytest.approx(2 * 139.7 * math.sin(math.radians(17.5)), abs=1e-6)


def test_leg_derivatives_along_a_path_match_finite_differences(paper):
    """dq/ds and d²q/ds² of the kernel against central differences of the IK of the mapped
    poses along a helix that also turns A, B and C (a second computation, by definition)."""
    from postproc.machine.kernels import leg_rates
    from postproc.machine.rotation import matrix_from_rpy
    from postproc.pipeline import map_block

    def path(s):
        s = np.asarray(s, dtype=np.float64)
        return np.column_stack(
            [
                20 * np.cos(s / 20),
                20 * np.sin(s / 20),
                40 + 0.3 * s,
                8 * np.sin(s / 15),
                -5 + 0.2 * s,
                10 * np.cos(s / 25),
            ]
        )

    s = np.linspace(0.0, 60.0, 13)
    h = 1e-3
    P = path(s)
    dP = (path(s + h) - path(s - h)) / (2 * h)
    ddP = (path(s + h) - 2 * P + path(s - h)) / h**2
    q1, q2 = np.empty((6, len(s))), np.empty((6, len(s)))
    jac = np.empty((len(s), 6, 6))
    R_home = matrix_from_rpy(paper.home[3:])
    for k in range(len(s)):
        out1, out2 = np.empty(6), np.empty(6)
        args = (
            paper.base_joints,
            paper.plate_joints,
            paper.tool_tip,
            R_home,
            np.full((9, 4), np.nan),
        )
        leg_rates(P[k], dP[k], ddP[k], *args, out1, out2, jac[k])
        q1[:, k], q2[:, k] = out1, out2
    legs = [map_block(paper, path(s + k * h))[1] for k in (-1, 0, 1)]
    np.testing.assert_allclose(q1, (legs[2] - legs[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(q2, (legs[2] - 2 * legs[1] + legs[0]) / h**2, atol=2e-4)
    assert np.abs(q2).max() > 1e-3  # the case is not trivially flat
    # the Jacobian, axis by axis, against central differences of the IK of the positions
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        fd = (map_block(paper, P + e)[1] - map_block(paper, P - e)[1]) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j].T, fd, atol=1e-6)


def test_leg_lengths_from_features_match_the_inverse(paper):
    """The compiled lengths from [R entries, T] against the closed-form inverse of the same
    poses."""
    from postproc.machine.rotation import matrix_from_rpy

    rng = np.random.default_rng(7)
    poses = np.column_stack(
        [rng.uniform(-20, 20, (50, 2)), rng.uniform(420, 460, 50), rng.uniform(-8, 8, (50, 3))]
    )
    feats = np.vstack(
        [np.stack([matrix_from_rpy(p[3:]).ravel() for p in poses], axis=1), poses[:, :3].T]
    )
    lengths = kin.leg_lengths(paper, feats)
    np.testing.assert_allclose(lengths.T, kin.inverse(paper, poses), atol=1e-9)


def test_each_convention_gives_the_same_bits_in_numpy_and_compiled():
    """machine/convention.py states each convention once; numpy runs it over whole rows,
    the kernels compile it inline and run it sample by sample: the two agree bit for
    bit (rotation, Euler rate axes, leg vectors, twist rows, Euler extraction), gimbal
    lock included."""
    from numba import njit

    from postproc.machine import convention, kernels

    @njit
    def per_sample(angles, f, plate, base, out_r, out_e, out_d, out_w, out_rpy):
        for j in range(angles.shape[1]):
            r, p, y = angles[0, j], angles[1, j], angles[2, j]
            cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
            cy, sy = np.cos(y), np.sin(y)
            kernels.rotation_of(cr, sr, cp, sp, cy, sy, out_r, j)
            kernels.rate_axes_of(cp, sp, cy, sy, out_e, j)
            out_d[0, j], out_d[1, j], out_d[2, j] = kernels.leg_vector(
                f, j, plate[0], plate[1], plate[2], base[0], base[1], base[2]
            )
            out_w[0, j], out_w[1, j], out_w[2, j] = kernels.angular_row(
                f[9, j], f[10, j], f[11, j], out_d[0, j], out_d[1, j], out_d[2, j]
            )
            e = out_r
            out_rpy[0, j], out_rpy[1, j], out_rpy[2, j] = kernels.euler_of(
                e[0, j], e[1, j], e[3, j], e[4, j], e[6, j], e[7, j], e[8, j]
            )

    rng = np.random.default_rng(7)
    n = 400
    angles = rng.uniform(-3.2, 3.2, (3, n))
    angles[1, :20] = np.pi / 2  # gimbal lock: roll is 0, yaw takes the turn
    f = rng.normal(0.0, 100.0, (12, n))
    plate, base = np.array([120.0, -35.5, 8.0]), np.array([-210.0, 40.25, 0.0])
    outs = [np.empty((9, n)), np.empty((9, n)), np.empty((3, n)), np.empty((3, n))]
    rpy = np.empty((3, n))
    per_sample(angles, f, plate, base, *outs, rpy)

    R = np.empty((9, n))
    convention.rotation_entries(angles, R)
    E = convention.euler_rate_axes(angles[1], angles[2]).reshape(9, n)
    d = np.array(convention.leg_vector(f, convention.ALL, *plate, *base))
    w = np.array(convention.angular_row(f[9], f[10], f[11], *d))
    for mine, theirs in zip((R, E, d, w), outs, strict=True):
        assert np.array_equal(mine, theirs)
    assert np.array_equal(convention.euler_from_entries(R), rpy)
    assert np.all(rpy[0, :20] == 0.0)
