"""The machinable volume (`hexapod workspace`), against computations of the tests' own."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from postproc.cli.main import main
from postproc.machine import from_dict, load
from postproc.machine import kinematics as kin
from postproc.pipeline import Job, Options
from postproc.workspace import Limits, workspace
from postproc.workspace.dexterous import TILT_TOL, levels, orientations
from postproc.workspace.margins import Evaluator
from postproc.workspace.mesh import enclosed_volume, read_stl

CELLS = 60
TOL = 0.05


@pytest.fixture(scope="module")
def paper():
    return load("paper")


@pytest.fixture(scope="module")
def opened():
    """The paper bed with its joint cones, clearance and condition limit opened wide."""
    spec = load("paper").spec.model_dump(exclude_none=True)
    spec["name"] = "paper-stroke-only"
    spec["base"]["max_joint_angle_deg"] = 90.0
    spec["plate"]["max_joint_angle_deg"] = 90.0
    spec["legs"]["diameter_mm"] = 0.0
    spec["control"]["max_condition"] = 1e12
    return from_dict(spec)


@pytest.fixture(scope="module")
def real(paper):
    return workspace(paper, cells=CELLS, tilt_steps=6)


@pytest.fixture(scope="module")
def stroke_only(opened):
    return workspace(opened, cells=CELLS, dexterous=False)


def _rot(rpy_deg):
    """R = Rz(yaw)·Ry(pitch)·Rx(roll), written out here."""
    r, p, y = np.radians(rpy_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _legs(m, points, R):
    """Leg vectors (n, 6, 3) with part point p at the tool tip: T = tip − R·p, d = T + R·P − B."""
    T = m.tool_tip - points @ R.T
    return T[:, None, :] + (m.plate_joints @ R.T)[None] - m.base_joints[None]


def _lengths(m, points, R):
    return np.linalg.norm(_legs(m, points, R), axis=2)


def _inside_all_limits(m, points, R):
    """Membership by the package's batched kinematics (another code path than the map's)."""
    from postproc.machine.rotation import rpy_from_matrix

    rpy = rpy_from_matrix(R)
    T = m.tool_tip - points @ R.T
    poses = np.hstack([T, np.tile(rpy, (len(points), 1))])
    L = kin.inverse(m, poses)
    ba, pa = kin.joint_angles(m, poses)
    s = m.spec
    return (
        (L.min(axis=1) >= m.min_length)
        & (L.max(axis=1) <= m.max_length)
        & (ba.max(axis=1) <= s.base.max_joint_angle_deg)
        & (pa.max(axis=1) <= s.plate.max_joint_angle_deg)
        & (kin.condition(m, poses) <= s.control.max_condition)
        & (kin.leg_distances(m, poses).min(axis=1) >= s.legs.diameter_mm)
    )


def test_stroke_only_volume_agrees_with_a_dense_grid_of_its_own(opened, stroke_only):
    """Counted on a 2 mm grid (offset at random) with the test's own IK: the stroke, and
    the 90° cones (the widest a machine file takes) as every leg rising from the base
    (at home both joints' axes are the vertical)."""
    m, w = opened, stroke_only
    lo = np.array([w.faces[f"-{a}"].value for a in "xyz"]) - 3
    hi = np.array([w.faces[f"+{a}"].value for a in "xyz"]) + 3
    h = 2.0
    off = np.random.default_rng(7).uniform(0, h, 3)
    axes = [np.arange(lo[k] + off[k], hi[k], h) for k in range(3)]
    R = _rot(m.home[3:])
    count = 0
    for z in axes[2]:
        X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
        d = _legs(m, pts, R)
        L = np.linalg.norm(d, axis=2)
        ok = (L.min(axis=1) >= m.min_length) & (L.max(axis=1) <= m.max_length)
        count += int(np.sum(ok & (d[:, :, 2].min(axis=1) >= 0.0)))
    dense = count * h**3
    assert abs(w.volume - dense) / dense < 0.005, (w.volume, dense)


def test_stroke_only_boundary_points_lie_on_a_stroke_shell(opened, stroke_only):
    m, w = opened, stroke_only
    d = _legs(m, w.boundary.points, _rot(m.home[3:]))
    L = np.linalg.norm(d, axis=2)
    to_shell = np.minimum(np.abs(L - m.min_length), np.abs(L - m.max_length)).min(axis=1)
    level = np.abs(d[:, :, 2]).min(axis=1)  # a leg level with the base: the 90° cones
    assert len(L) > 1000
    assert np.all((to_shell <= TOL) | (level <= TOL))
    assert np.mean(to_shell <= TOL) > 0.5
    assert L.min() >= m.min_length - TOL and L.max() <= m.max_length + TOL


def test_real_boundary_points_are_within_the_tolerance_of_the_boundary(paper, real):
    """Each crossing: inside every limit a tolerance before it along its line, outside one
    a tolerance after it (the package's kinematics deciding)."""
    x = real.boundary
    step = np.zeros_like(x.points)
    step[:, 0] = np.where(x.entering, -1.0, 1.0) * TOL  # outward along the line
    R = _rot(paper.home[3:])
    assert _inside_all_limits(paper, x.points - step, R).all()
    assert not _inside_all_limits(paper, x.points + step, R).any()
    names = {v.split(" leg")[0] for v in real.as_dict()["binding"].values()}
    assert names <= {"stroke", "base joint", "plate joint", "clearance", "condition"}


def test_real_limits_never_grow_and_each_opened_alone_never_shrinks(paper, real, stroke_only):
    assert real.volume <= stroke_only.volume
    base = Limits.of(paper)
    for change in (
        {"base_angle_deg": 90.0},
        {"plate_angle_deg": 90.0},
        {"clearance_mm": 0.0},
        {"max_condition": 1e12},
    ):
        w = workspace(paper, cells=CELLS, limits=replace(base, **change), dexterous=False)
        assert w.volume >= real.volume, change
    tighter = workspace(
        paper, cells=CELLS, limits=replace(base, plate_angle_deg=25.0), dexterous=False
    )
    assert tighter.volume < real.volume  # the plate cone binds on paper's ±x faces


def test_dexterous_curve_shrinks_from_the_map_to_null(paper, real):
    d = real.dexterous
    assert d.tilt_deg[0] == 0.0 and d.volume_mm3[0] == real.volume
    assert np.all(np.diff(d.volume_mm3) <= 0.0)
    assert d.volume_mm3[-1] == 0.0 and d.volume_mm3[-2] > 0.0
    assert d.tilt_deg[-1] == d.null_tilt_deg
    # the last point found is inside at every sampled orientation a tolerance below null
    reached = d.null_tilt_deg - TILT_TOL
    o = orientations(paper, paper.home[3:], levels(reached), 0.0)
    R = o.packed[:, :9].reshape(-1, 3, 3)
    assert all(_inside_all_limits(paper, d.last_point[None], r)[0] for r in R)
    # and at the null tilt no point of the map's grid is
    o = orientations(paper, paper.home[3:], levels(d.null_tilt_deg), 0.0)
    assert not Evaluator(paper, o).inside(real.grid.nodes()).any()


def test_yaw_range_shrinks_the_untilted_volume(paper, real):
    w = workspace(paper, cells=CELLS, yaw_deg=10.0, tilt_steps=2)
    assert w.dexterous.volume_mm3[0] < real.volume
    assert w.dexterous.null_tilt_deg <= real.dexterous.null_tilt_deg + TILT_TOL


def test_largest_box_and_cylinder_lie_inside(paper, real):
    R = _rot(paper.home[3:])
    b = real.box
    corners = np.array(
        [
            [x, y, z]
            for x in (b.low[0], b.high[0])
            for y in (b.low[1], b.high[1])
            for z in (b.low[2], b.high[2])
        ]
    )
    assert _inside_all_limits(paper, corners, R).all()
    assert np.prod(b.size) <= real.volume
    c = real.cylinder
    a = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    rim = np.array(
        [
            [
                c.center[0] + c.radius * np.cos(t),
                c.center[1] + c.radius * np.sin(t),
                c.center[2] + s * c.height / 2,
            ]
            for t in a
            for s in (-1, 1)
        ]
    )
    assert _inside_all_limits(paper, rim, R).all()
    assert math.pi * c.radius**2 * c.height <= real.volume
    # grown to the tolerance: a little larger does not fit everywhere
    wider = rim.copy()
    wider[:, :2] = c.center[:2] + (rim[:, :2] - c.center[:2]) * (c.radius + 4 * TOL) / c.radius
    taller = np.vstack(
        [
            rim,
            c.center + np.array([0, 0, c.height / 2 + 4 * TOL]),
            c.center - np.array([0, 0, c.height / 2 + 4 * TOL]),
        ]
    )
    assert not (
        _inside_all_limits(paper, wider, R).all() and _inside_all_limits(paper, taller, R).all()
    )


def test_faces_reach_the_bounds_of_the_crossings(real):
    pts = real.boundary.points
    for k, a in enumerate("xyz"):
        assert real.faces[f"-{a}"].value <= pts[:, k].min() + TOL
        assert real.faces[f"+{a}"].value >= pts[:, k].max() - TOL


def test_a_fitting_program_lies_inside_and_a_leaving_one_crosses_where_the_post_says(paper, real):
    ev = real.evaluator()
    fits = Job(str(__import__("postproc.cli.post", fromlist=["DEMO"]).DEMO), paper, Options())
    points = np.vstack([f.pos[:, :3] for f in fits.frames()])
    assert fits.report()["fits"]
    assert ev.inside(points).all()
    lo = np.array([real.faces[f"-{a}"].value for a in "xyz"])
    hi = np.array([real.faces[f"+{a}"].value for a in "xyz"])
    assert np.all(points >= lo) and np.all(points <= hi)

    text = "G21 G90\nG1 X0 Y0 Z50 F1200\nG1 Z40\nG1 Z-80\nG1 Z50\nM2\n"  # -z: the stroke
    leaves = Job(text, paper, Options(), text=True)
    frames = list(leaves.frames())
    report = leaves.report()
    assert not report["fits"]
    first = report["violations"][0]
    assert first["quantity"] == "length"
    pos = np.vstack([f.pos[:, :3] for f in frames])
    line = np.concatenate([f.line for f in frames])
    out = np.flatnonzero(~ev.inside(pos))
    assert len(out) and line[out[0]] == first["line"] == 4


def test_mesh_is_closed_and_encloses_the_volume(real, tmp_path):
    vertices, tris = real.mesh()
    from postproc.workspace.mesh import write_stl

    path = tmp_path / "w.stl"
    write_stl(path, vertices, tris, "test")
    corners = read_stl(path).astype(np.float64)
    keys, index = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    t = index.reshape(-1, 3)
    edges = np.sort(np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert len(t) > 1000 and np.all(counts == 2)
    v = enclosed_volume(keys, t)
    assert abs(v - real.volume) / real.volume < 0.01, (v, real.volume)


def test_orientation_moves_the_workspace(paper, real):
    tilted = workspace(paper, np.array([0.0, 8.0, 0.0]), cells=CELLS, dexterous=False)
    assert 0 < tilted.volume < real.volume
    R = _rot([0.0, 8.0, 0.0])
    assert _inside_all_limits(
        paper,
        tilted.boundary.points - np.where(tilted.boundary.entering, -TOL, TOL)[:, None] * [1, 0, 0],
        R,
    ).all()


def test_cli_json_contract_and_negative_orientation(capsys, tmp_path):
    assert (
        main(
            [
                "workspace",
                "--orientation",
                "-3,0,0",
                "--cells",
                "40",
                "--tilt-steps",
                "2",
                "--json",
                "--mesh",
                str(tmp_path / "m.stl"),
                "--plot",
                str(tmp_path / "p.png"),
            ]
        )
        == 0
    )
    r = json.loads(capsys.readouterr().out)
    for key in (
        "machine",
        "orientation_deg",
        "tolerance_mm",
        "volume_mm3",
        "bounds_mm",
        "largest_box_mm",
        "largest_cylinder_mm",
        "binding",
        "dexterous",
        "dexterous_null_tilt_deg",
    ):
        assert key in r
    assert r["orientation_deg"] == [-3.0, 0.0, 0.0] and r["home_mm"] == [0.0, 0.0, 50.0]
    assert set(r["binding"]) == {"-x", "+x", "-y", "+y", "-z", "+z"}
    assert set(r["largest_box_mm"]) == {"center", "size"} and len(r["dexterous"]) == 3
    assert (tmp_path / "m.stl").stat().st_size > 84 and (tmp_path / "p.png").read_bytes()[
        :4
    ] == b"\x89PNG"
    assert main(["workspace", "--orientation", "1,2"]) == 2
    assert "--orientation" in capsys.readouterr().err


def test_placement_starts_from_the_largest_box(paper):
    """`hexapod place` seeds its search with the fixture that centres the program's extent
    in the largest box; a turning program gets no seed."""
    from postproc.placement import Bounds, path_samples, workspace_start

    text = "G21 G90\nG1 X200 Y40 Z-10 F1200\nG1 X260\nG1 Y90 Z20\nM2\n"
    samples, _ = path_samples(Job(text, paper, Options(), text=True))
    start = workspace_start(paper, samples, Bounds.of(paper))
    box = workspace(paper, cells=40, dexterous=False).box
    here = samples.here[:, :3]
    middle = 0.5 * (here.min(axis=0) + here.max(axis=0))
    lo, hi = Bounds.of(paper).low[:3], Bounds.of(paper).high[:3]
    np.testing.assert_allclose(start[:3], np.clip(box.center - middle, lo, hi), atol=1e-9)
    assert start[3] == 0.0
    turning = "G21 G90\nG1 A5 F600\nM2\n"
    samples, _ = path_samples(Job(turning, paper, Options(), text=True))
    assert workspace_start(paper, samples, Bounds.of(paper)) is None


def test_sections_are_merlets_intersection_of_annuli(opened, stroke_only):
    """Merlet's view: at fixed orientation each leg's stroke is a spherical shell about
    C_i = P_i + Rᵀ(t − B_i); a plane z cuts it in an annulus, and a row y in at most two
    x-intervals. Their intersection over the legs, and the 90° cones (every leg rising
    from the base: z ≤ C_i's height), computed here in closed form, is each row's chords."""
    m, w = opened, stroke_only
    C = m.plate_joints + (m.tool_tip - m.base_joints)  # R = I at paper's home
    lo_r, hi_r = m.min_length, m.max_length
    for s in w.slices(np.array([-20.0, 45.0, 120.0, 300.0])):
        z = s["z"]
        for row in s["rows"][:: max(len(s["rows"]) // 15, 1)]:
            y = row["y"]
            keep = [(-np.inf, np.inf)]
            for c in C:
                rest = (y - c[1]) ** 2 + (z - c[2]) ** 2
                if z > c[2] or rest > hi_r**2:
                    keep = []
                    break
                outer = math.sqrt(hi_r**2 - rest)
                if rest >= lo_r**2:
                    mine = [(c[0] - outer, c[0] + outer)]
                else:
                    inner = math.sqrt(lo_r**2 - rest)
                    mine = [(c[0] - outer, c[0] - inner), (c[0] + inner, c[0] + outer)]
                cut = [(max(a, p), min(b, q)) for a, b in keep for p, q in mine]
                keep = [(a, b) for a, b in cut if a < b]
            ends = sorted(v for iv in keep for v in iv)
            assert len(ends) == len(row["x"]), (z, y, ends, row["x"])
            np.testing.assert_allclose(row["x"], ends, atol=TOL)


def test_a_turn_that_leaves_nothing_is_null_from_no_tilt(paper):
    w = workspace(paper, np.array([10.0, -20.0, 30.0]), cells=40, yaw_deg=45.0, tilt_steps=3)
    assert w.volume > 0
    d = w.as_dict()
    assert d["dexterous"] == [{"tilt_deg": 0.0, "volume_mm3": 0.0}]
    assert d["dexterous_null_tilt_deg"] == 0.0
