"""The post-processing pipeline and ``hexapod post``, end to end."""

import itertools
import json
import math
import subprocess
import tomllib
from importlib import resources

import numpy as np
import pytest

from postproc import machine
from postproc.cli.main import main
from postproc.machine import kinematics as kin
from postproc.machine import posemap
from postproc.machine.rotation import matrix_from_rpy
from postproc.pipeline import Job, Options


def run_job(m, text, **opts):
    job = Job(text, m, Options(**opts), text=True)
    frames = list(job.frames())
    cat = {f: np.concatenate([getattr(fr, f) for fr in frames]) for f in frames[0]._fields}
    return job, cat


def custom_machine(**legs):
    data = tomllib.loads(
        (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    )
    data["legs"].update(legs)
    return machine.from_dict(data, "custom")


def test_pose_mapping_matches_hand_computation(paper):
    _, f = run_job(paper, "G0 X10 Y20 Z30\nG4 P0.1\nG0 A90\nM2\n")
    tip = np.array([0.0, 0.0, 480.0])
    held = f["line"] == 2
    np.testing.assert_allclose(f["pose"][held][0], [-10.0, -20.0, 450.0, 0, 0, 0], atol=1e-9)
    # A = 90°: R = Rx(90°), R·p = (10, -30, 20), T = tip - R·p
    np.testing.assert_allclose(f["pose"][-1], [-10.0, 30.0, 460.0, 90.0, 0.0, 0.0], atol=1e-9)
    # and the legs are the IK of that pose
    np.testing.assert_allclose(f["lengths"][-1], kin.inverse(paper, f["pose"][-1])[0], atol=1e-9)
    # the workpiece point under the tool is the tool tip at every sample
    R = matrix_from_rpy(f["pose"][:, 3:])
    tool_point = f["pose"][:, :3] + np.einsum("nij,nj->ni", R, f["pos"][:, :3])
    np.testing.assert_allclose(tool_point, np.broadcast_to(tip, tool_point.shape), atol=1e-9)


def test_poses_reuse_a_repeated_rotation_exactly(paper):
    """Angles copied from the sample before where the rotation repeats (runs of equal
    A/B/C, as in a 3-axis program) are those computed for each sample alone, bit for
    bit, signed zeros and gimbal lock included."""
    rng = np.random.default_rng(3)
    pos = rng.uniform(-30, 30, (600, 6))
    pos[:, 3:] = np.repeat(rng.uniform(-40, 40, (60, 3)), 10, axis=0)
    pos[100:130, 3:] = 0.0
    pos[110:120, 3:] = -0.0
    pos[200:220, 4] = 90.0  # pitch at gimbal lock
    feats = posemap.features(paper, pos)
    block = posemap.poses(paper, feats)
    alone = np.column_stack([posemap.poses(paper, feats[:, j : j + 1]) for j in range(600)])
    assert block.tobytes() == alone.tobytes()


def test_start_is_the_home_pose(paper):
    np.testing.assert_allclose(posemap.home_position(paper), [0, 0, 50, 0, 0, 0])
    _, f = run_job(paper, "G4 P0.01\nM2\n")
    np.testing.assert_allclose(f["pose"][0], paper.home, atol=1e-12)


def test_mid_arc_stroke_violation_is_flagged_on_the_arc_line(paper):
    prog = "G18 G0 X-60 Y0 Z50\nG3 X60 Z50 I60 K0 F1200\nG0 X0 Z50\nM2\n"
    ends = [[60, 0, 430, 0, 0, 0], [-60, 0, 430, 0, 0, 0]]
    assert np.all(kin.inverse(paper, ends) > paper.min_length)  # both ends are in stroke
    job, f = run_job(paper, prog)
    r = job.report()
    assert not r["fits"]
    strokes = [v for v in r["violations"] if v["quantity"] == "length"]
    assert strokes and {v["line"] for v in strokes} == {2}
    for v in strokes:
        assert v["limit"] == paper.min_length and v["worst"] < paper.min_length
        assert 0 < v["t_start"] <= v["t_end"]
        inside = (f["t"] >= v["t_start"]) & (f["t"] <= v["t_end"])
        assert f["lengths"][inside, v["leg"] - 1].min() == pytest.approx(v["worst"])
    # against the exact arc, densely: plate point p = (60 cos φ, 0, 50 + 60 sin φ), T = tip − p
    phi = np.linspace(0, np.pi, 200_001)
    dense = np.zeros((len(phi), 6))
    dense[:, 0] = -60 * np.cos(phi)
    dense[:, 2] = 480 - (50 + 60 * np.sin(phi))
    exact_min = kin.inverse(paper, dense).min()
    worst = min(v["worst"] for v in strokes)
    assert exact_min - 1e-9 <= worst <= exact_min + 0.05


def test_checker_extremes_match_brute_force(paper):
    prog = "G0 X-30 Y-20 Z40\nG1 A8 B-6 X30 Y25 Z60 F2000\nG3 X-30 Y25 I-30 J0\nG1 C20 A0 B0\nM2\n"
    job, f = run_job(paper, prog)
    r = job.report()
    cond = kin.condition(paper, f["pose"])
    dist = kin.leg_distances(paper, f["pose"]).min(axis=1)
    # exact at every 32nd (condition) and 32nd (clearance) sample; certified bounds over all
    # (the pipeline builds R from A/B/C, the brute force from roll/pitch/yaw: 1e-12 slack)
    tol = 1 + 1e-12
    assert cond[::32].max() <= r["condition_max"] * tol
    assert r["condition_max"] <= cond.max() * tol <= r["condition_bound"] * tol**2
    assert r["condition_max"] == pytest.approx(cond.max(), rel=1e-3)
    assert r["clearance_bound"] <= dist.min() * tol
    assert dist.min() <= r["clearance_min"] * tol <= dist[::32].min() * tol**2
    assert r["clearance_min"] == pytest.approx(dist.min(), rel=1e-3)
    base, plate = kin.joint_angles(paper, f["pose"])
    assert [g["base_angle_max"] for g in r["legs"]] == pytest.approx(base.max(axis=0).tolist())
    assert [g["plate_angle_max"] for g in r["legs"]] == pytest.approx(plate.max(axis=0).tolist())
    for k, name in ((1, "speed_max"), (2, "accel_max"), (3, "jerk_max")):
        diffs = np.abs(np.diff(f["lengths"], k, axis=0)) / job.dt**k
        assert [g[name] for g in r["legs"]] == pytest.approx(diffs.max(axis=0).tolist())


def _jac(m, poses):
    """Homogeneous twist Jacobians, written out here: rows [u, (B − T) × u / L]."""
    R = matrix_from_rpy(poses[:, 3:])
    top = poses[:, None, :3] + np.einsum("nij,kj->nki", R, m.plate_joints)
    u = top - m.base_joints
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    w = np.cross(m.base_joints - poses[:, None, :3], u) / m.characteristic_length
    return np.concatenate([u, w], axis=2)


def test_condition_kernel_matches_lapack_on_poses_far_and_near_singular(paper):
    """The checks' compiled singular values (one-sided Jacobi) against LAPACK's SVD
    through numpy (``kinematics.condition``): random poses over the workspace, and
    yaw stepping up to the singular twist at 90°, where the condition number passes
    1e15; the ratio agrees to rounding times the condition number."""
    from postproc.checks.limits import Checker

    rng = np.random.default_rng(5)
    n = 400
    poses = np.column_stack(
        [
            rng.uniform(-60, 60, (n, 2)),
            rng.uniform(380, 480, n),
            rng.uniform(-25, 25, (n, 2)),
            rng.uniform(-60, 60, n),
        ]
    )
    near = np.tile([0.0, 0.0, 430.0, 0.0, 0.0, 90.0], (7, 1))
    near[:, 5] += [-1, -1e-2, -1e-4, -1e-6, 0, 1e-8, 3]
    poses = np.vstack([poses, near])
    f = np.empty((12, len(poses)))
    f[:9] = matrix_from_rpy(poses[:, 3:]).reshape(-1, 9).T
    f[9:] = poses[:, :3].T
    sv = Checker(paper, 0.004)._singular(f, np.arange(len(poses)))
    want = kin.condition(paper, poses)
    assert want.max() > 1e15 and want.min() < 25
    got = sv[:, 0] / sv[:, 1]
    rel = np.abs(got / want - 1)
    assert np.all(rel[want < 1e12] <= 1e-12 + 1e-15 * want[want < 1e12])
    assert np.all(got[want > 1e15] > 1e13)  # singular to rounding both ways
    np.testing.assert_allclose(sv[:, 0], np.linalg.norm(_jac(paper, poses), ord=2, axis=(1, 2)))


def test_checks_carry_their_state_across_blocks(paper):
    """The same samples checked as one block and cut into uneven blocks, on legs checked
    against half the speed and acceleration they reach: the same spans (cuts fall inside
    violating runs) and leg extremes, since differences reach back into the previous
    block; both runs' condition and clearance figures bracket the exact ones."""
    from postproc.pipeline import _InlineChecks

    prog = "G0 X-30 Y-20 Z40\nG1 A8 B-6 X30 Y25 Z60 F2000\nG1 Z160\nG3 X-30 Y25 I-30 J0\nM2\n"
    _, f = run_job(paper, prog)
    n = len(f["t"])
    speed = np.abs(np.diff(f["lengths"], axis=0)).max(axis=1) / 0.004
    accel = np.abs(np.diff(f["lengths"], 2, axis=0)).max(axis=1) / 0.004**2
    strict = custom_machine(max_speed_mm_s=speed.max() / 2, max_accel_mm_s2=accel.max() / 2)
    fast = np.flatnonzero(speed > speed.max() / 2)
    inside = [int(k) + 1 for k in fast[:: max(1, len(fast) // 6)]]  # samples on a fast run
    runs = []
    for cuts in ([0, n], sorted({0, 1, 2, 5, *inside, n - 3, n})):
        checks = _InlineChecks(strict, 0.004)
        lengths = [
            checks.take(f["t"][a:b], f["line"][a:b], f["pos"][a:b], f["tip"][a:b])[0]
            for a, b in itertools.pairwise(cuts)
        ]
        np.testing.assert_array_equal(np.concatenate(lengths, axis=1).T, f["lengths"])
        runs.append(checks.finish())
    (spans1, st1, _), (spans2, st2, _) = runs
    assert {"speed", "accel", "length"} <= {s.quantity for s in spans1}
    assert [s.as_dict() for s in spans1] == [s.as_dict() for s in spans2]
    for name in ("length_min", "length_max", "speed_max", "accel_max", "jerk_max"):
        np.testing.assert_array_equal(getattr(st1, name), getattr(st2, name))
    cond = kin.condition(paper, f["pose"]).max()
    dist = kin.leg_distances(paper, f["pose"]).min()
    for st in (st1, st2):
        assert st.condition_max <= cond * (1 + 1e-12) <= st.condition_bound * (1 + 2e-12)
        assert st.clearance_bound <= dist * (1 + 1e-12) <= st.clearance_min * (1 + 2e-12)


def test_condition_and_clearance_spans_are_exact(paper):
    prog = "G0 X-30 Y-20 Z40\nG1 A8 B-6 X30 Y25 Z60 F2000\nG3 X-30 Y25 I-30 J0\nM2\n"
    _, f = run_job(paper, prog)
    cond = kin.condition(paper, f["pose"])
    dist = kin.leg_distances(paper, f["pose"]).min(axis=1)
    limit_c = float(np.quantile(cond, 0.7))
    limit_d = float(np.quantile(dist, 0.3))
    data = tomllib.loads(paper.to_toml())
    data["control"]["max_condition"] = limit_c
    data["legs"]["diameter_mm"] = limit_d
    tight = machine.from_dict(data)
    job, g = run_job(tight, prog)
    spans = job.report()["violations"]
    for q, values, over in (
        ("condition", cond, cond > limit_c),
        ("clearance", dist, dist < limit_d),
    ):
        mine = [s for s in spans if s["quantity"] == q]
        flagged = np.zeros(len(values), dtype=bool)
        for s in mine:
            flagged |= (g["t"] >= s["t_start"]) & (g["t"] <= s["t_end"])
            inside = values[(g["t"] >= s["t_start"]) & (g["t"] <= s["t_end"])]
            assert s["worst"] == pytest.approx(inside.max() if q == "condition" else inside.min())
        np.testing.assert_array_equal(flagged, over)


def test_slow_legs_shape_the_feed_and_the_report_names_the_slowed_lines():
    slow = custom_machine(max_speed_mm_s=20.0)
    prog = "G0 X0 Y0 Z50\nG1 Z80 F2400\nG1 X10 F600\nG1 Z50 F2400\nM2\n"
    job, f = run_job(slow, prog)
    r = job.report()
    speed = np.abs(np.diff(f["lengths"], axis=0)) / job.dt
    assert r["fits"] and not r["violations"]
    assert 0.97 * 20.0 < speed.max() <= 20.0  # the legs run at their limit, not far under it
    slowed = {s["line"]: s["percent_of_programmed"] for s in r["slowed"]["lines"]}
    assert set(slowed) == {2, 4} and r["slowed"]["count"] == 2
    for line in (2, 4):  # the percentage is the peak speed the samples show over F2400
        on = f["line"][1:] == line
        peak = (np.linalg.norm(np.diff(f["pos"][:, :3], axis=0), axis=1)[on]).max() / job.dt
        assert slowed[line] == pytest.approx(100 * peak / 40.0, abs=0.5)
    # --fit-feed is a no-op now, with a note
    job2, f2 = run_job(slow, prog, fit_feed=True)
    np.testing.assert_array_equal(f2["lengths"], f["lengths"])
    assert any("--fit-feed is no longer needed" in w for w in job2.report()["warnings"])


def test_the_job_starts_at_home_and_moves_only_the_axes_it_names(paper):
    prog = "G1 X20 F600\nG1 Y10\nG2 X0 Y0 I-10 J-5\nG0 X-5\nM2\n"
    _, f = run_job(paper, prog)
    home = posemap.home_position(paper)
    assert home[2] == 50.0
    np.testing.assert_array_equal(f["pos"][:, 2], home[2])  # Z never named: never moved
    np.testing.assert_array_equal(f["pos"][:, 3:], 0.0)
    np.testing.assert_allclose(f["pose"][0], paper.home, atol=1e-12)  # the bed starts at home
    assert f["pos"][:, 0].max() == pytest.approx(10 + math.hypot(10, 5))  # the arc's rim


def test_parse_starts_at_zero_unless_given_a_machine(tmp_path, capsys):
    prog = tmp_path / "p.ngc"
    prog.write_text("G1 X20 F600\n")
    for extra, z in (([], 0.0), (["--machine", "paper"], 50.0)):
        assert main(["parse", str(prog), *extra]) == 0
        move = json.loads(capsys.readouterr().out.splitlines()[0])
        assert move["end"] == [20.0, 0.0, z, 0.0, 0.0, 0.0]


def test_cli_outputs_round_trip_and_exit_codes(tmp_path, paper):
    prog = tmp_path / "p.ngc"
    prog.write_text("G0 X5 Y5 Z45\nG2 X5 Y5 I-5 J0 F900\nG0 Z50\nM2\n")
    outs = {ext: tmp_path / f"legs{ext}" for ext in (".csv", ".npy", ".npz")}
    for ext, out in outs.items():
        args = ["post", str(prog), "-m", "paper", "-o", str(out)]
        if ext == ".csv":
            args += [
                "--poses",
                str(tmp_path / "poses.csv"),
                "--report",
                str(tmp_path / "r.json"),
                "--plot",
                str(tmp_path / "p.png"),
            ]
        assert main(args) == 0
    rec = np.load(outs[".npy"])
    assert rec.dtype.names == ("t", "line", "l1", "l2", "l3", "l4", "l5", "l6")
    header = outs[".csv"].read_text().splitlines()[0]
    assert header == "t,line,l1,l2,l3,l4,l5,l6"
    csv = np.genfromtxt(outs[".csv"], delimiter=",", names=True)
    for name in rec.dtype.names:
        np.testing.assert_array_equal(csv[name], rec[name])  # shortest repr reads back exactly
    z = np.load(outs[".npz"])
    np.testing.assert_array_equal(z["values"][:, 2], rec["l3"])
    assert list(z["columns"]) == [f"l{i}" for i in range(1, 7)]
    assert (tmp_path / "poses.csv").read_text().startswith("t,line,x,y,z,roll,pitch,yaw\n")
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["fits"] and r["samples"] == len(rec) and r["violations"] == []
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.part"))


def test_cli_exit_1_on_violations_with_outputs_and_2_on_bad_input(tmp_path, capsys):
    prog = tmp_path / "deep.ngc"
    prog.write_text("G0 Z50\nG1 Z160 F600\nM2\n")  # plate 110 mm down: legs retract past 380
    out = tmp_path / "l.npy"
    assert main(["post", str(prog), "-o", str(out), "--report", str(tmp_path / "r.json")]) == 1
    assert out.exists() and json.loads((tmp_path / "r.json").read_text())["violations"]
    assert "violations:" in capsys.readouterr().out
    bad = tmp_path / "bad.ngc"
    bad.write_text("G0 X1\nG1 X2 X3 F100\n")
    assert main(["post", str(bad), "-o", str(tmp_path / "x.npy")]) == 2
    assert capsys.readouterr().err.strip() == f"{bad}:2:7: error: Multiple x words on one line"
    assert not (tmp_path / "x.npy").exists() and not list(tmp_path.glob("*.part"))
    assert main(["post", str(prog), "-o", str(tmp_path / "x.txt")]) == 2
    assert "unknown output type '.txt'" in capsys.readouterr().err


def test_parquet_output(tmp_path):
    pytest.importorskip("pyarrow", reason="parquet output needs pyarrow")
    import pyarrow.parquet as pq

    prog = tmp_path / "p.ngc"
    prog.write_text("G1 X5 F600\nM2\n")
    assert main(["post", str(prog), "-o", str(tmp_path / "l.parquet"), "--rate", "100"]) == 0
    table = pq.read_table(tmp_path / "l.parquet")
    assert table.column_names == ["t", "line", "l1", "l2", "l3", "l4", "l5", "l6"]
    assert math.isclose(table.column("t")[1].as_py(), 0.01)


def test_default_run_is_the_demo():
    proc = subprocess.run(["hexapod", "post"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "pocket.ngc on paper" in proc.stdout and "fits the machine" in proc.stdout


def test_two_processes_give_the_same_report(paper, tmp_path):
    prog = tmp_path / "p.ngc"
    prog.write_text("G0 X-30 Y-20 Z40\nG1 A8 B-6 X30 Y25 Z60 F2000\nG3 X-30 Y25 I-30 J0\nM2\n")
    loose = Job(prog, paper)
    for _ in loose.frames():
        pass
    r = loose.report()
    data = tomllib.loads(paper.to_toml())  # limits inside the path's range: violations of each kind
    data["control"]["max_condition"] = 0.5 * (r["condition_max"] + 20.2)
    data["legs"]["diameter_mm"] = r["clearance_min"] + 0.2
    data["legs"]["stroke_mm"] = max(g["length_max"] for g in r["legs"]) - paper.retracted - 0.5
    tight = machine.from_dict(data)
    reports = []
    for workers in (1, 2):
        job = Job(prog, tight, Options(workers=workers))
        lengths = np.concatenate([f.lengths for f in job.frames()])
        reports.append((job.report(), lengths))
    (one, l1), (two, l2) = reports
    np.testing.assert_array_equal(l1, l2)
    assert {v["quantity"] for v in one["violations"]} >= {"condition", "clearance", "length"}
    assert one == two


def _zigzag(n: int) -> str:
    """n short G1 moves that wander over the bed (several path buffers' worth)."""
    lines = ["G21 G90 G64 P0.01", "G0 X0 Y0 Z48", "M123 (an unknown M-code: a warning)"]
    for i in range(n):
        lines.append(
            f"G1 X{10 * math.sin(i / 40):.4f} Y{(i % 50) * 0.2:.4f} F{900 + 300 * (i % 3)}"
        )
    return "\n".join([*lines, "M2"]) + "\n"


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_the_path_worker_gives_the_same_stream_over_several_buffers(
    paper, tmp_path, monkeypatch, start
):
    """The path stage in its own process (workers=2) against the same stage inline: the
    same samples bit for bit, the same warnings in the same order, the same report;
    with the workers forked (a single-threaded command) and spawned (anything else)."""
    import multiprocessing as mp

    from postproc import pipeline
    from postproc.motion import path_worker
    from postproc.motion.path import BUFFER

    for module in (path_worker, pipeline):
        monkeypatch.setattr(module, "worker_context", lambda: mp.get_context(start))
    prog = tmp_path / "long.ngc"
    prog.write_text(_zigzag(2 * BUFFER + 500))
    out = []
    for workers in (1, 2):
        job = Job(prog, paper, Options(workers=workers))
        frames = list(job.frames())
        out.append((job.report(), np.concatenate([f.lengths for f in frames])))
    (one, l1), (two, l2) = out
    np.testing.assert_array_equal(l1, l2)
    assert one["warnings"] and one["warnings"] == two["warnings"]
    assert one == two


def test_a_gcode_error_in_the_path_worker_names_its_place(paper, tmp_path):
    """An error the worker meets is raised in the planner's process as the same GCodeError,
    file, line and column included, after the samples before it."""
    from postproc.gcode import GCodeError

    prog = tmp_path / "bad.ngc"
    text = _zigzag(5000).replace("M2\n", "G1 X1 Q\nM2\n")
    prog.write_text(text)
    errors = []
    for workers in (1, 2):
        with pytest.raises(GCodeError) as info:
            for _ in Job(prog, paper, Options(workers=workers)).frames():
                pass
        errors.append(info.value)
    inline, remote = errors
    assert str(remote) == str(inline)
    assert (remote.source, remote.line, remote.column) == (str(prog), 5004, inline.column)


def test_input_errors_pickle_with_their_place():
    import pickle

    from postproc.errors import InputError
    from postproc.gcode import GCodeError

    for e in (GCodeError("bad word", "a.ngc", 3, 7), InputError("no", "m.toml", field="legs")):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e) and back.line == e.line


def test_a_stream_left_early_stops_the_path_worker(paper, tmp_path):
    """Closing the stream after its first frame ends the worker process (none is left)."""
    import multiprocessing as mp

    prog = tmp_path / "long.ngc"
    prog.write_text(_zigzag(3 * 4096))
    frames = Job(prog, paper, Options(workers=2)).frames()
    next(frames)
    assert mp.active_children()
    frames.close()
    assert not [p for p in mp.active_children() if p.is_alive()]


def test_ctrl_c_while_a_kernel_loads_exits_130_without_a_traceback(monkeypatch):
    """numba wraps a KeyboardInterrupt met while it loads a kernel in a SystemError."""
    from postproc.cli import post as cli_post

    def interrupted(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher returned a result with an exception set") from exc

    monkeypatch.setattr(cli_post, "run_post", interrupted)
    assert main(["post"]) == 130

    def broken(args):
        raise SystemError("a real one")

    monkeypatch.setattr(cli_post, "run_post", broken)
    assert main(["post"]) == 3  # an error of ours: exit 3, as every other internal error


def test_ctrl_c_that_lands_in_a_finaliser_still_stops_the_command_quietly():
    """A SIGINT that Python delivers inside a ``__del__`` (llvmlite frees its objects so)
    is not lost to an "Exception ignored" line: the command stops with 130, silent."""
    import sys

    code = (
        "import sys, time\n"
        "from postproc.cli import main as cli_main, post\n"
        "class Freed:\n"
        "    def __del__(self):\n"
        "        raise KeyboardInterrupt  # what a Ctrl-C landing in a finaliser raises\n"
        "def job(args):\n"
        "    Freed()\n"
        "    t = time.monotonic()\n"
        "    while time.monotonic() - t < 30:  # work the interrupt must stop\n"
        "        pass\n"
        "    print('not interrupted')\n"
        "    return 0\n"
        "post.run_post = job\n"
        "sys.exit(cli_main.main(['post']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert (done.returncode, done.stdout, done.stderr) == (130, b"", b"")


def test_ctrl_c_mid_job_stops_every_process_quietly(tmp_path):
    """SIGINT to the command's group (what a terminal's Ctrl-C does) while the three
    processes stream: exit 130, nothing on stderr, no partial output, no process left."""
    import os
    import signal
    import sys
    import time

    prog = tmp_path / "long.ngc"
    prog.write_text(_zigzag(150_000))
    out = tmp_path / "legs.npy"
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from postproc.cli.main import main; sys.exit(main(sys.argv[1:]))\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "post", str(prog), "-o", str(out), "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    part = tmp_path / "legs.npy.part"
    deadline = time.monotonic() + 120
    while not (part.exists() and part.stat().st_size > 0) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the job ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err == b""
    assert not part.exists() and not out.exists()
    deadline = time.monotonic() + 10  # the workers are gone (multiprocessing's resource
    while time.monotonic() < deadline:  # tracker may take a moment after the command)
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail("processes of the job outlived it")


def test_workers_fork_only_from_a_single_thread():
    import sys
    import threading

    from postproc.runtime.processes import worker_context

    code = (
        "from postproc.runtime.processes import worker_context as w; print(w().get_start_method())"
    )
    alone = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert alone.stdout.strip() == "fork", alone.stderr
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert worker_context().get_start_method() == "spawn"
    finally:
        stop.set()
        other.join()
