"""Motion the legs can follow: the planner against toppra, and random programs at random rates."""

import tomllib
from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from postproc import canon, machine
from postproc.gcode import parse_text
from postproc.machine import posemap
from postproc.motion.trajectory import Planner
from postproc.pipeline import Job, Options, map_block


def variant(legs=None, motion=None):
    data = tomllib.loads(
        (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    )
    data["legs"].update(legs or {})
    data["motion"].update(motion or {})
    return machine.from_dict(data, "variant")


def test_leg_bound_circle_with_a_tilt_takes_toppras_time():
    """A full circle turning A by 15° on slow legs: only the legs bind, and the duration is
    within 2 % of toppra's on the same path (leg lengths along it) and the same limits."""
    ta = pytest.importorskip("toppra")
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    v_leg, a_leg = 8.0, 40.0
    free = {"max_accel_mm_s2": 1e5, "max_accel_deg_s2": 1e5, "rapid_deg_min": 1e6}
    m = variant({"max_speed_mm_s": v_leg, "max_accel_mm_s2": a_leg}, free)
    start = np.array([20.0, 0, 50, 0, 0, 0])
    planner = Planner(m, start=start)
    prog = "G17 G3 X20 Y0 I-20 J0 A15 F3000\n"
    pos = np.concatenate([b.pos for b in planner.samples(parse_text(prog, position=start))])
    lengths = map_block(m, pos)[1].T
    assert np.abs(np.diff(lengths, axis=0)).max() / planner.dt <= v_leg
    assert np.abs(np.diff(lengths, 2, axis=0)).max() / planner.dt**2 <= a_leg

    th = np.linspace(0, 2 * np.pi, 2001)
    helix = np.column_stack([20 * np.cos(th), 20 * np.sin(th), np.full_like(th, 50.0)])
    path_pts = np.column_stack([helix, 15 * th / (2 * np.pi), 0 * th, 0 * th])
    ss = 20 * th
    path = ta.SplineInterpolator(ss, map_block(m, path_pts)[1].T)
    limits = [
        constraint.JointVelocityConstraint(np.array([[-v_leg, v_leg]] * 6)),
        constraint.JointAccelerationConstraint(np.array([[-a_leg, a_leg]] * 6)),
    ]
    grid = np.linspace(0, ss[-1], 1001)
    ref = algo.TOPPRA(limits, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    duration = ref.compute_trajectory(0, 0).duration
    assert planner.duration == pytest.approx(duration, rel=0.02)
    # the legs bind: at the programmed 50 mm/s the circle would take 2.5 s
    assert planner.duration > 2 * (2 * np.pi * 20) / 50


SLOW = variant({"max_speed_mm_s": 15.0, "max_accel_mm_s2": 150.0})


@st.composite
def programs(draw):
    """Short programs of lines, arcs and rotary moves under G61 or G64 P, on some axes."""
    tol = draw(st.sampled_from([None, 0.005, 0.02, 0.2]))
    use_z, use_a = draw(st.booleans()), draw(st.booleans())
    lines = ["G61" if tol is None else f"G64 P{tol}", "G90 G17"]
    coord = st.floats(-15, 15, allow_nan=False).map(lambda v: round(v, 3))
    x, y = 0.0, 0.0
    for _ in range(draw(st.integers(2, 6))):
        kind = draw(st.sampled_from(["G1", "G1", "G2", "G3", "G0"]))
        if kind in ("G2", "G3"):  # an end on the circle through here about (x + i, y + j)
            i, j = draw(coord), draw(coord)
            if np.hypot(i, j) < 1.0:
                i += 3.0
            phi = draw(st.floats(0, 2 * np.pi))
            r = np.hypot(i, j)
            nx, ny = x + i + r * np.cos(phi), y + j + r * np.sin(phi)
            words = f"{kind} X{nx:.4f} Y{ny:.4f} I{i:.3f} J{j:.3f}"
            nx, ny = float(f"{nx:.4f}"), float(f"{ny:.4f}")
        else:
            nx, ny = draw(coord), draw(coord)
            words = f"{kind} X{nx} Y{ny}"
        if use_z and draw(st.booleans()):
            words += f" Z{draw(st.floats(-5, 5)):.3f}"
        if use_a and draw(st.booleans()):
            words += f" A{draw(st.floats(-10, 10)):.3f}"
        if kind != "G0":
            words += f" F{draw(st.integers(100, 3000))}"
        lines.append(words)
        x, y = nx, ny
    return "\n".join(lines) + "\nM2\n", tol or 0.0, use_z, use_a


def programmed_moves(text, start):
    """(line, dense xyz points) of every programmed move; arcs at 0.1° (chords within 1e-5)."""
    out = []
    here = np.asarray(start, dtype=float)
    for mv in parse_text(text, position=start):
        if not isinstance(mv, (canon.Feed, canon.Rapid)):
            continue
        end = np.asarray(mv.end, dtype=float)
        if isinstance(mv, canon.Arc):
            c = np.asarray(mv.center[:2])
            a0 = np.arctan2(here[1] - c[1], here[0] - c[0])
            a1 = np.arctan2(end[1] - c[1], end[0] - c[0])
            ccw = mv.direction == "ccw"
            sweep = (a1 - a0) % (2 * np.pi) if ccw else -((a0 - a1) % (2 * np.pi))
            if abs(sweep) < 1e-12:
                sweep = 2 * np.pi if ccw else -2 * np.pi
            f = np.linspace(0, 1, max(int(abs(np.degrees(sweep)) / 0.1), 2))
            r = np.hypot(*(here[:2] - c)) + f * (
                np.hypot(*(end[:2] - c)) - np.hypot(*(here[:2] - c))
            )
            ang = a0 + f * sweep
            z = here[2] + f * (end[2] - here[2])
            pts = np.column_stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang), z])
        else:
            pts = np.vstack([here[:3], end[:3]])
        out.append((mv.line, pts))
        here = end
    return out


def distance_to_polyline(points, poly, tree, k=4):
    """Least distance (n,) from points (n, 3) to the polyline poly (m, 3): to each segment
    that ends at one of the k vertices nearest the point (tree: a k-d tree of poly). Near
    the path, which is what is measured, the nearest segment is among them."""
    k = min(k, len(poly))
    idx = tree.query(points, k=k)[1].reshape(len(points), k)
    seg = np.clip(np.concatenate([idx - 1, idx], axis=1), 0, len(poly) - 2)
    a, ab = poly[seg], poly[seg + 1] - poly[seg]
    p = points[:, None, :]
    t = np.clip(np.einsum("nsi,nsi->ns", p - a, ab) / np.maximum((ab * ab).sum(2), 1e-300), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=2).min(axis=1)


def deviation(pos, line, moves):
    """Each sample's distance to the programmed path near it: its own move and the two
    beside it (a blend belongs half to each of the moves it joins)."""
    from scipy.spatial import cKDTree

    index = {ln: i for i, (ln, _) in enumerate(moves)}
    trees = [cKDTree(p) for _, p in moves]
    dev = np.zeros(len(pos))
    which = np.array([index.get(int(ln), len(moves) - 1) for ln in line])
    for i in np.unique(which):
        sel = which == i
        near = [k for k in (i - 1, i, i + 1) if 0 <= k < len(moves)]
        dev[sel] = np.min(
            [distance_to_polyline(pos[sel], moves[k][1], trees[k]) for k in near], axis=0
        )
    return dev


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs(), st.sampled_from([250, 1000, 2000, 4000]))
@example(  # once found: a line-arc blend left its tolerance between its checked points
    ("G64 P0.2\nG90 G17\nG1 X-9.25 Y-10.5 F100\nG2 X-3.2500 Y-10.5000 I3.000 J0.000 F100\nM2\n",
     0.2, False, False),
    250,
)  # fmt: skip
@example(  # once found: a leg's acceleration peaked between a blend's grid points
    (
        "G64 P0.2\nG90 G17\nG1 X2.234 Y0.001 Z2.000 A8.023 F236\n"
        "G1 X-7.611 Y2.322 Z-1.193 A1.947 F176\nG1 X0.0 Y0.0 F100\nG1 X-0.0 Y0.681 F198\n"
        "G0 X-15.0 Y0.0 Z-3.802 A0.000\nG0 X0.0 Y0.0 A-8.466\nM2\n",
        0.2,
        True,
        True,
    ),
    4000,
)
@example(  # once found: an arc-line blend peaked where the nearer portion changed
    (
        "G64 P0.2\nG90 G17\nG2 X0.2711 Y2.9753 I0.000 J1.500 F100\n"
        "G2 X-4.6310 Y-5.9773 I-10.626 J0.000 F100\nG0 X0.0 Y0.0\nG1 X0.0 Y0.0 F100\nM2\n",
        0.2,
        False,
        False,
    ),
    1000,
)
def test_random_programs_never_overrun_the_legs(prog, rate):
    text, tol, use_z, use_a = prog
    job = Job(text, SLOW, Options(rate_hz=rate), text=True)
    frames = list(job.frames())
    pos = np.concatenate([f.pos for f in frames])
    line = np.concatenate([f.line for f in frames])
    quantities = {s.quantity for s in job.result.spans}
    assert not quantities & {"speed", "accel"}, job.report()["violations"][:3]
    home = posemap.home_position(SLOW)
    still = [4, 5] + ([] if use_z else [2]) + ([] if use_a else [3])
    for axis in still:
        np.testing.assert_array_equal(pos[:, axis], home[axis])
    dev = deviation(pos[:, :3], line, programmed_moves(text, tuple(home)))
    assert dev.max() <= tol + 2e-5


def test_the_demo_and_a_cam_program_fit_the_legs_at_every_rate(tmp_path):
    """Real programs (the shipped demo: pocket, circle, drilling, a tilted chamfer; and a
    CAM-like run of short G1/G2/G3 moves) on slow legs: never a speed or acceleration
    violation, and the same duration within one cycle, at 250 Hz, 1 kHz and 4 kHz."""
    import importlib.util
    from pathlib import Path

    from postproc.cli.post import DEMO

    # the benchmark's CAM-like generator, loaded by path (benchmarks/ is no package)
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "post.py"
    spec = importlib.util.spec_from_file_location("benchmark_post", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    write_program = bench.write_program

    cam = tmp_path / "cam.ngc"
    write_program(cam, 400)
    for program in (DEMO, cam):
        durations = []
        for rate in (250, 1000, 4000):
            job = Job(program, SLOW, Options(rate_hz=rate))
            for _ in job.frames():
                pass
            quantities = {s.quantity for s in job.result.spans}
            assert not quantities & {"speed", "accel"}, (program, rate)
            durations.append(job.result.duration)
        assert max(durations) - min(durations) <= 1 / 250
