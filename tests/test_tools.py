"""The fixed tool has a length: tool tables, G43 and the plate following the real tip.

Hand-derived throughout: on a bed whose tool points along ``axis``, a tool of length L
puts its tip at ``tool.tip_mm + L·axis``, and every pose carries the programmed part
point there: T + R·p = tip.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from importlib import resources

import numpy as np
import pytest

from postproc import machine
from postproc.gcode import GCodeError, read_tool_table, tool_table_of
from postproc.machine import posemap
from postproc.machine.model import tool_frame
from postproc.machine.rotation import matrix_from_rpy
from postproc.motion.fixture import Fixture
from postproc.pipeline import Job, Options
from postproc.placement import Objective, path_samples, report_margins

TABLE = "T1 P1 Z10 D6 ;short\nT2 P2 Z35 D6 ;long\n"
PASS = """T{n} M6
G43 H{n}
G0 X-10 Y-10 Z5
G1 Z0 F300
G1 X10
G1 Y10
G1 X-10
G1 Y-10
G0 Z5
"""
SQUARE = "G21 G90 G17\n" + PASS.format(n=1) + PASS.format(n=2) + "M2\n"
"""The same square cut with T1 and then with T2."""
CUTS = {1: range(6, 10), 2: range(15, 19)}
"""The lines of each tool's square."""


def machine_with(axis=None, **tool) -> machine.Machine:
    data = tomllib.loads(
        (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    )
    if axis is not None:
        data["tool"]["axis"] = axis
    data["tool"].update(tool)
    return machine.from_dict(data, "custom")


def run(m, text, **opts):
    job = Job(text, m, Options(**opts), text=True)
    frames = list(job.frames())
    cat = {f: np.concatenate([getattr(fr, f) for fr in frames]) for f in frames[0]._fields}
    return job, cat


def tips_of(f):
    """T + R·p per sample: the base-frame point the programmed part point was carried to."""
    R = matrix_from_rpy(f["pose"][:, 3:])
    return f["pose"][:, :3] + np.einsum("nij,nj->ni", R, f["pos"][:, :3])


@pytest.mark.parametrize("axis", [None, [0.0, 0.6, -0.8]])
def test_two_tools_cut_the_same_plane_and_the_plate_follows_their_tips(axis):
    m = machine_with(axis)
    direction = np.array(axis if axis is not None else [0.0, 0.0, -1.0])
    job, f = run(m, SQUARE, tools=tool_table_of(TABLE))
    tips = tips_of(f)
    for tool, length in ((1, 10.0), (2, 35.0)):
        on = np.isin(f["line"], list(CUTS[tool]))
        assert on.sum() > 100
        # the same plane Z0 (within the blend tolerance where a corner joins the plunge)
        tol = m.spec.motion.blend_tolerance_mm
        assert np.abs(f["pos"][on, 2]).max() <= tol
        assert np.median(np.abs(f["pos"][on, 2])) == 0.0
        want = np.array(m.spec.tool.tip_mm) + length * direction
        np.testing.assert_allclose(tips[on], np.broadcast_to(want, tips[on].shape), atol=1e-9)
        np.testing.assert_allclose(f["tip"][on], np.broadcast_to(want, (on.sum(), 3)), atol=1e-9)
    # the plate, where each tool cuts the same part point, 25 mm apart along the axis:
    # T2 - T1 = 25·axis - (p2 - p1) for the nearest pairs of samples (R = I on both)
    from scipy.spatial import cKDTree

    one, two = (np.isin(f["line"], list(CUTS[t])) for t in (1, 2))
    gap, j = cKDTree(f["pos"][two, :3]).query(f["pos"][one, :3])
    moved = f["pose"][two, :3][j] - f["pose"][one, :3]
    miss = moved - 25.0 * direction + (f["pos"][two, :3][j] - f["pos"][one, :3])
    assert np.abs(miss).max() < 1e-9 and np.median(gap) < 0.05
    uses = job.report()["tools"]
    assert uses["count"] == 2
    assert [(u["line"], u["tool"], u["offset_mm"]) for u in uses["uses"]] == [
        (3, 1, [0.0, 0.0, 10.0]),
        (12, 2, [0.0, 0.0, 35.0]),
    ]
    np.testing.assert_allclose(
        uses["uses"][1]["tip_mm"], np.array(m.spec.tool.tip_mm) + 35 * direction
    )


def test_without_a_table_every_tool_is_the_gauge_point_and_that_is_said():
    m = machine_with()
    job, f = run(m, SQUARE)
    np.testing.assert_allclose(tips_of(f), np.broadcast_to(m.tool_tip, (len(f["t"]), 3)), atol=1e-9)
    assert any("tool table" in w for w in job.result.warnings)


def test_a_tool_offset_change_stops_and_moves_the_plate_smoothly():
    """The offset changes at rest: the programmed position jumps by the change, the pose
    and the legs do not (their steps stay within a cycle of the limits)."""
    m = machine_with()
    _, f = run(m, SQUARE, tools=tool_table_of(TABLE))
    dt = m.cycle_s
    step = np.abs(np.diff(f["lengths"], axis=0)).max()
    assert step <= m.spec.legs.max_speed_mm_s * dt * 1.001
    # G43 H1 comes before any motion: the first sample already holds the short tool's
    # position for the home pose; G43 H2 moves the position by the 25 mm between them
    np.testing.assert_allclose(f["pos"][0, 2], posemap.home_position(m)[2] - 10.0)
    np.testing.assert_allclose(f["pose"][0], m.home, atol=1e-9)
    jumps = np.flatnonzero(np.abs(np.diff(f["pos"][:, 2])) > 1.0)
    assert len(jumps) == 1
    (j,) = jumps
    # around a stop: the plate's step between the two samples is what rest allows
    assert np.abs(f["pose"][j + 1, :3] - f["pose"][j, :3]).max() < 0.01
    assert f["pos"][j + 1, 2] - f["pos"][j, 2] == pytest.approx(-25.0, abs=0.01)


def test_the_machine_files_table_is_used_and_found_beside_it(tmp_path):
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "bed.tbl").write_text(TABLE)
    text = (resources.files("postproc.machine") / "presets" / "paper.toml").read_text()
    text = text.replace("[tool]\n", '[tool]\ntable = "tools/bed.tbl"\n')
    (tmp_path / "bed.toml").write_text(text)
    m = machine.load(tmp_path / "bed.toml")
    assert m.tool_table == tmp_path.resolve() / "tools" / "bed.tbl"
    _, f = run(m, SQUARE)
    on = np.isin(f["line"], list(CUTS[2]))
    np.testing.assert_allclose(f["tip"][on, 2], m.spec.tool.tip_mm[2] - 35.0)


def test_tool_frame_turns_minus_z_to_the_axis():
    for axis in ([0, 0, -1], [0, 0, 1], [1, 0, 0], [0.6, 0.0, -0.8], [0.2, -0.3, 0.9]):
        a = np.array(axis, dtype=float) / np.linalg.norm(axis)
        Q = tool_frame(a)
        np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(Q) == pytest.approx(1.0)
        np.testing.assert_allclose(Q @ [0, 0, -1], a, atol=1e-12)
    m = machine_with([1.0, 0.0, 0.0])
    np.testing.assert_allclose(m.tip_at([0.0, 0.0, 7.0]), m.tool_tip + np.array([7.0, 0.0, 0.0]))


def test_a_machine_file_with_no_tool_direction_is_refused():
    from postproc.errors import InputError

    with pytest.raises(InputError) as err:
        machine_with([0.0, 0.0, 0.0])
    assert err.value.field == "tool.axis"


def test_a_missing_tool_is_an_error_at_its_t_line(tmp_path):
    prog = tmp_path / "square.ngc"
    prog.write_text(SQUARE)
    table = tmp_path / "one.tbl"
    table.write_text("T1 P1 Z10\n")
    out = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "post", str(prog), "--tool-table", str(table)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines()[-1].startswith(f"{prog}:11:")
    assert "Traceback" not in out.stderr
    assert "tool" in out.stderr.lower() and "2" in out.stderr


def test_a_bad_tool_table_names_its_line_and_column(tmp_path):
    table = tmp_path / "bad.tbl"
    table.write_text("T1 P1 Z10\nT2 P2 Zten\n")
    with pytest.raises(GCodeError) as err:
        read_tool_table(table)
    assert (err.value.line, err.value.column) == (2, 8)  # the value of Z


def test_place_and_its_search_use_the_real_tips():
    """The search's margins at the program's own place are the full post's, tool
    lengths and all; and they are not what the same program gives without them."""
    m = machine_with()
    program = SQUARE.replace("Z5", "Z40")  # rapids high above: the long tool matters
    with_tools = Job(program, m, Options(tools=tool_table_of(TABLE)), text=True)
    samples, _ = path_samples(with_tools)
    assert len(samples.here) < 4000  # every sample searched
    searched = Objective(m, samples).margins(Fixture())
    post = Job(program, m, Options(tools=tool_table_of(TABLE)), text=True)
    for _ in post.frames():
        pass
    full = report_margins(post, post.report())
    for k in ("length_retracted", "length_extended"):
        assert searched[k] == pytest.approx(full[k], abs=1e-9)
    bare, _ = path_samples(Job(program, m, Options(), text=True))
    other = Objective(m, bare).margins(Fixture())
    assert abs(other["length_extended"] - searched["length_extended"]) > 0.05
