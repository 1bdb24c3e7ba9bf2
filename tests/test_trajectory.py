"""The planner against hand-derived profiles, the programmed geometry and its own buffering."""

import itertools
import math

import numpy as np
import pytest

from postproc import machine
from postproc.gcode import parse_text
from postproc.motion.trajectory import PLAN_MARGIN, Planner


@pytest.fixture(scope="module")
def m():
    return machine.load("paper")


def sample(m, text, start=None, **kw):
    planner = Planner(m, start=start, **kw)
    blocks = list(planner.samples(parse_text(text, position=start)))
    t = np.concatenate([b.t for b in blocks])
    pos = np.concatenate([b.pos for b in blocks])
    line = np.concatenate([b.line for b in blocks])
    return planner, t, pos, line


def to_segments(points, segments):
    """Least distance (n,) from points (n, 3) to any of the segments [(a, b), ...]."""
    best = np.full(len(points), np.inf)
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        ab = b - a
        t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return best


def test_straight_feed_ramps_cruises_and_takes_the_right_time(m):
    planner, t, pos, _ = sample(m, "G1 X100 F600\n")
    v, a = 600 / 60, m.spec.motion.max_accel_mm_s2 * PLAN_MARGIN
    expected = 2 * v / a + (100 - v * v / a) / v  # two ramps of v/a s and v²/2a mm, then cruise
    # the grid resolves the ramps to a few per mille of their time
    assert planner.duration == pytest.approx(expected, abs=0.02 * 2 * v / a)
    speed = np.diff(pos[:, 0]) / planner.dt
    ramp = math.ceil(v / a / planner.dt) + 2
    np.testing.assert_allclose(speed[ramp:-ramp], v, rtol=1e-9)
    assert speed.max() <= v * (1 + 1e-9)
    assert np.all(np.abs(np.diff(speed)) / planner.dt <= a * (1 + 1e-9))
    assert pos[-1, 0] == 100.0 and t[-1] >= planner.duration
    np.testing.assert_allclose(np.diff(t), planner.dt)


def test_arc_samples_lie_on_the_circle_and_helix(m):
    _, _, pos, line = sample(
        m, "G61.1\nG0 X10 Y0 Z0\nG3 X-10 Y0 Z-4 I-10 J0 F300\nG2 X10 Y0 R10 P2\n"
    )
    for ln in (3, 4):
        on = line == ln
        np.testing.assert_allclose(np.hypot(pos[on, 0], pos[on, 1]), 10.0, atol=1e-9)
    on = line == 3
    angle = np.unwrap(np.arctan2(pos[on, 1], pos[on, 0]))
    # helix: Z falls linearly with the swept angle, 4 mm over π
    np.testing.assert_allclose(pos[on, 2], -4.0 * angle / math.pi, atol=1e-9)


@pytest.mark.parametrize("tol", [0.01, 0.05, 0.5])
def test_corner_blends_stay_within_the_tolerance_and_never_stop(m, tol):
    corners = [(0, 0, 0), (20, 0, 0), (20, 20, 0), (5, 5, 0), (5, 30, 0)]
    text = f"G64 P{tol}\nG1 X20 F1200\nG1 Y20\nG1 X5 Y5\nG1 Y30\n"
    planner, _t, pos, _ = sample(m, text)
    dev = to_segments(pos[:, :3], list(itertools.pairwise(corners)))
    assert dev.max() <= tol
    assert dev.max() >= 0.5 * tol  # the blends use their room: not a stop in disguise
    speed = np.linalg.norm(np.diff(pos[:, :3], axis=0), axis=1) / planner.dt
    k = [int(np.argmin(np.linalg.norm(pos[:, :3] - c, axis=1))) for c in corners[1:-1]]
    assert min(speed[i] for i in k) > 1.0  # through every corner at speed
    # per axis, acceleration within the limit: no velocity step anywhere
    acc = np.abs(np.diff(pos[:, :3], 2, axis=0)) / planner.dt**2
    assert acc.max() <= m.spec.motion.max_accel_mm_s2


def test_exact_modes_stop_at_corners(m):
    for mode in ("G61", "G61.1"):
        planner, _, pos, _ = sample(m, mode + "\nG1 X20 F1200\nG1 Y20\n")
        a, dt = m.spec.motion.max_accel_mm_s2, planner.dt
        k = int(np.argmin(np.linalg.norm(pos[:, :3] - (20, 0, 0), axis=1)))
        # at rest on the corner between two samples: within a cycle's travel from rest
        assert np.linalg.norm(pos[k, :3] - (20, 0, 0)) <= 0.5 * a * dt**2
        assert np.linalg.norm(pos[k + 1, :3] - pos[k, :3]) <= a * dt**2
        assert (
            to_segments(pos[:, :3], [((0, 0, 0), (20, 0, 0)), ((20, 0, 0), (20, 20, 0))]).max()
            < 1e-9
        )


@pytest.mark.parametrize(
    "text",
    [
        "G1 X40 F1500\n",
        "G2 X20 Y0 I10 J0 F1500\n",
        "G64 P0.02\nG1 X20 F1500\nG3 X40 Y0 I10 J0\nG1 Y-15 A10\n",
    ],
    ids=["line", "arc", "line-arc-corner"],
)
def test_same_duration_and_bounded_differences_at_every_rate(m, text):
    from postproc.machine import posemap
    from postproc.pipeline import map_block

    home = posemap.home_position(m)
    durations = []
    for rate in (250, 4000):
        planner, _, pos, _ = sample(m, text, start=home, rate_hz=rate)
        durations.append((planner.duration, planner.dt))
        lengths = map_block(m, pos)[1]
        v = np.abs(np.diff(lengths, axis=1)) / planner.dt
        a = np.abs(np.diff(lengths, 2, axis=1)) / planner.dt**2
        assert v.max() <= m.spec.legs.max_speed_mm_s
        assert a.max() <= m.spec.legs.max_accel_mm_s2
    (d1, dt1), (d2, _dt2) = durations
    assert abs(d1 - d2) <= dt1


def test_buffering_does_not_change_the_path(m, monkeypatch):
    rng = np.random.default_rng(5)
    lines = ["G64 P0.02 G1 F900"]
    for _ in range(300):
        x, y = rng.uniform(-30, 30, 2)
        lines.append(f"G1 X{x:.3f} Y{y:.3f} F{rng.integers(300, 2500)}")
    text = "\n".join(lines) + "\n"
    ref, t_ref, p_ref, l_ref = sample(m, text)
    monkeypatch.setattr(Planner, "BUFFER", 7)
    monkeypatch.setattr(Planner, "CHUNK", 13)
    small, t, p, line = sample(m, text)
    assert small.duration == pytest.approx(ref.duration, rel=1e-9)
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_allclose(p, p_ref, atol=1e-6)
    # a sample that lands on a line boundary may fall either side of it by rounding
    change = np.flatnonzero(np.diff(l_ref)) + 1
    off = np.flatnonzero(line != l_ref)
    near = np.abs(off[:, None] - change[None, :]).min(axis=1) if len(off) else off
    assert np.all(near <= 1)


def test_dwell_holds_and_stops_stop(m):
    planner, _t, pos, line = sample(m, "G1 X10 F600\nG4 P0.5\nG1 X20\nM0\nG1 X30\n")
    held = line == 2
    assert held.sum() == pytest.approx(0.5 / planner.dt, abs=1)
    assert np.all(pos[held, 0] == 10.0)
    k = int(np.flatnonzero(np.isclose(pos[:, 0], 20.0, atol=1e-12))[0])
    a = m.spec.motion.max_accel_mm_s2
    assert abs(pos[k + 1, 0] - pos[k, 0]) <= 0.5 * a * planner.dt**2 + 1e-12  # from rest at M0


def test_inverse_time_and_rotary_interpolation(m):
    planner, _t, pos, _line = sample(m, "G93 G1 X10 A20 F6\n")  # 1/6 min = 10 s
    assert planner.duration == pytest.approx(10.0, rel=1e-3)
    moving = (pos[:, 0] > 0) & (pos[:, 0] < 10)
    np.testing.assert_allclose(pos[moving, 3], 2.0 * pos[moving, 0], atol=1e-9)


def test_rapids_and_feed_caps(m):
    planner, *_ = sample(m, "G1 X1 F100\n", rate_hz=1000)
    assert planner.dt == 1e-3
    fast, _, pos, _ = sample(m, "G0 X300\n")
    v = m.spec.motion.rapid_mm_min / 60
    a = m.spec.motion.max_accel_mm_s2 * PLAN_MARGIN
    assert fast.duration == pytest.approx(300 / v + v / a, rel=1e-3)
    assert np.diff(pos[:, 0]).max() / fast.dt <= v * (1 + 1e-9)


def test_pieces_left_to_the_axes_cannot_drive_a_leg_past_its_limits(m):
    """Where the planner skips the legs (translation only, a slow enough feed), the lemma it
    relies on holds at points all along those pieces: |q'| ≤ |p'|, Σ|∂q/∂xyz| ≤ √3 and the
    speed-only part of q'' within |p'|²/q_min; so the legs' speed stays under the feed and
    their acceleration under √3·a + v²/q_min, which the pieces' feeds keep under half
    the legs' limit."""
    from postproc.machine import posemap
    from postproc.machine.kernels import leg_rates
    from postproc.motion.path import path_blocks, point
    from postproc.motion.trajectory import Limits, _legs_follow

    start = tuple(posemap.home_position(m))
    lim = Limits.of(m)
    text = "G64 P0.02\nG1 X5 Y2 Z48 F1500\nG2 X10 Y-3 I5 J0\nG1 X-20 Z52\nG0 X20 Y20\n"
    text += "G1 A5 F600\nM2\n"
    (pc, _), *_ = [b for b in path_blocks(parse_text(text, position=start), lim, start, m) if b[0]]
    follow = _legs_follow(m, lim, pc)
    assert follow.any() and not follow.all()  # the A move's pieces get the legs evaluated
    rotary = np.any(pc.d[:, 3:], axis=1) | np.any(pc.coef[:, 1:, 3:], axis=(1, 2))
    assert rotary.any() and not (follow & rotary).any()  # none that turns a, b or c
    P, dP, ddP, q1, q2 = (np.empty(6) for _ in range(5))
    J = np.empty((6, 6))
    work = np.full((9, 4), np.nan)
    args = (m.base_joints, m.plate_joints, m.tool_tip, m.home_rotation, work)
    checked = 0
    for i in np.flatnonzero(follow):
        for s in np.linspace(pc.s0[i], pc.s1[i], 9):
            point(pc.kind, pc.length, pc.p0, pc.d, pc.arc, pc.coef, i, s, P, dP, ddP)
            leg_rates(P, dP, ddP, *args, q1, q2, J)
            v = np.linalg.norm(dP[:3])
            assert np.all(np.abs(q1) <= v * (1 + 1e-12))
            assert np.all(np.abs(J[:, :3]).sum(axis=1) <= math.sqrt(3) + 1e-12)
            assert np.all(np.abs(q2 - J @ ddP) <= v**2 / m.min_length + 1e-12)
            checked += 1
    assert checked > 20


def test_line_blend_gain_is_the_measured_deviation_per_trim(m):
    """The tabulated gain of a line-line blend against the deviation measured on the
    blend itself, on random corners in all six axes (rotary ones weighted): the same
    within the table's margin, never below, whatever the trim."""
    from postproc.motion.path import GAIN_MARGIN, MoveRows, PathBuilder, line_blend_gain
    from postproc.motion.trajectory import Limits

    lim = Limits.of(m)
    builder = PathBuilder(lim, {}, {tuple(m.tool_tip): 0})
    w = builder.weight
    rng = np.random.default_rng(11)
    for _ in range(300):
        a, b, c = (rng.normal(0, 5, 6) for _ in range(3))
        rows = MoveRows(tuple(a))
        for end in (b, c):
            rows.kind.append(0)
            rows.end.extend(end.tolist())
            rows.line.append(1)
            rows.speed.append(10.0)
            rows.path.append(0)
            rows.hold.append(0.0)
            rows.tip.append(0)
        mv = builder._moves(rows)
        t1, t2 = (b - a) * w, (c - b) * w
        cos = t1 @ t2 / np.linalg.norm(t1) / np.linalg.norm(t2)
        if cos <= -0.9995:
            continue
        d = rng.uniform(0.01, 0.5) * min(mv["length"])
        dev, _ = builder._blend_deviation(mv, np.array([0]), np.array([d]), 2)
        bound = line_blend_gain(np.array([cos]))[0] * d
        assert dev[0] * (1 - 1e-9) <= bound <= dev[0] * (1 + 2 * GAIN_MARGIN) + 1e-15
