"""The planner against hand-derived profiles and its own buffering."""

import math

import numpy as np
import pytest

from postproc import machine
from postproc.gcode import parse_text
from postproc.trajectory import Planner


@pytest.fixture(scope="module")
def m():
    return machine.load("paper")


def sample(m, text, **kw):
    planner = Planner(m, **kw)
    blocks = list(planner.samples(parse_text(text)))
    t = np.concatenate([b.t for b in blocks])
    pos = np.concatenate([b.pos for b in blocks])
    line = np.concatenate([b.line for b in blocks])
    return planner, t, pos, line


def test_straight_feed_ramps_cruises_and_takes_the_right_time(m):
    planner, t, pos, _ = sample(m, "G1 X100 F600\n")
    v, a = 600 / 60, m.spec.motion.max_accel_mm_s2
    expected = 2 * v / a + (100 - v * v / a) / v  # two ramps of v/a s and v²/2a mm, then cruise
    assert planner.duration == pytest.approx(expected, abs=1e-12)
    speed = np.diff(pos[:, 0]) / planner.dt
    ramp = math.ceil(v / a / planner.dt) + 1
    np.testing.assert_allclose(speed[ramp:-ramp], v, atol=1e-9)
    assert speed.max() <= v + 1e-9
    assert np.all(np.abs(np.diff(speed)) / planner.dt <= a + 1e-6)
    assert pos[-1, 0] == 100.0 and t[-1] >= planner.duration
    np.testing.assert_allclose(np.diff(t), planner.dt)


def test_arc_samples_lie_on_the_circle_and_helix(m):
    _, _, pos, line = sample(m, "G0 X10 Y0 Z0\nG3 X-10 Y0 Z-4 I-10 J0 F300\nG2 X10 Y0 R10 P2\n")
    for ln, centre in ((2, (0.0, 0.0)), (3, (0.0, 0.0))):
        on = line == ln
        r = np.hypot(pos[on, 0] - centre[0], pos[on, 1] - centre[1])
        np.testing.assert_allclose(r, 10.0, atol=1e-9)
    on = line == 2
    angle = np.unwrap(np.arctan2(pos[on, 1], pos[on, 0]))
    # helix: Z falls linearly with the swept angle, 4 mm over π
    np.testing.assert_allclose(pos[on, 2], -4.0 * angle / math.pi, atol=1e-9)


def test_exact_stop_halts_at_corners_and_blending_does_not(m):
    def slowest_mid_path_speed(prefix):
        planner, _, pos, _ = sample(m, prefix + "G1 X20 F1200\nG1 Y20\n")
        speed = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1) / planner.dt
        inner = speed[len(speed) // 4 : 3 * len(speed) // 4]
        return inner.min()

    a, dt = m.spec.motion.max_accel_mm_s2, m.cycle_s
    assert slowest_mid_path_speed("G61\n") <= a * dt  # comes to rest at the corner
    # G64: grbl's junction speed for a 90° corner, v² = a δ sin(θ/2) / (1 − sin(θ/2))
    s = math.sqrt(0.5)
    v_corner = math.sqrt(a * 0.05 * s / (1 - s))
    assert slowest_mid_path_speed("G64 P0.05\n") == pytest.approx(v_corner, abs=a * dt)


def test_the_path_passes_through_every_programmed_point(m):
    text = "G1 X5 Y1 F900\nG1 X9 Y-2\nG2 X13 Y-2 I2 J0\nG1 X13 Y4 Z1\nG0 X0 Y0 Z0\n"
    planner = Planner(m)
    points = [(5, 1, 0), (9, -2, 0), (13, -2, 0), (13, 4, 1), (0, 0, 0)]
    _, _t, pos, _ = sample(m, text)
    for p in points:
        d = np.min(np.linalg.norm(pos[:, :3] - np.array(p), axis=1))
        assert d <= 50 * planner.dt  # sampled near every point at up to 50 mm/s
    assert tuple(pos[-1, :3]) == (0.0, 0.0, 0.0)


def test_buffering_does_not_change_the_path(m, monkeypatch):
    rng = np.random.default_rng(5)
    lines = ["G64 P0.02 G1 F900"]
    for _ in range(300):
        x, y = rng.uniform(-30, 30, 2)
        lines.append(f"G1 X{x:.3f} Y{y:.3f} F{rng.integers(300, 2500)}")
    text = "\n".join(lines) + "\n"
    _, t_ref, p_ref, l_ref = sample(m, text)
    monkeypatch.setattr(Planner, "BUFFER", 7)
    monkeypatch.setattr(Planner, "CHUNK", 13)
    _, t, p, line = sample(m, text)
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_array_equal(line, l_ref)
    np.testing.assert_allclose(p, p_ref, atol=1e-9)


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
    assert planner.duration == pytest.approx(10.0)
    moving = (pos[:, 0] > 0) & (pos[:, 0] < 10)
    np.testing.assert_allclose(pos[moving, 3], 2.0 * pos[moving, 0], atol=1e-9)


def test_rates_and_limits(m):
    planner, *_ = sample(m, "G1 X1 F100\n", rate_hz=1000)
    assert planner.dt == 1e-3
    slow, *_ = sample(m, "G0 X300\n")
    v = m.spec.motion.rapid_mm_min / 60
    assert slow.duration == pytest.approx(300 / v + v / m.spec.motion.max_accel_mm_s2)
