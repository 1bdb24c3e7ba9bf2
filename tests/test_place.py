"""Fixtures and `hexapod place`: where the part sits on the plate, and finding where it fits."""

import itertools
import json

import numpy as np
import pytest

from postproc.cli.main import main
from postproc.errors import InputError
from postproc.motion.fixture import Fixture
from postproc.pipeline import Job, Options
from postproc.placement import Bounds, Objective, path_samples, place, report_margins

TILT = """G21 G90 G94
G0 X70 Y40 Z50
G1 A20 F600
G1 A-20
G1 A0 B20
G1 B-20
G1 B0
M2
"""
"""Tilts ±20° about A and B at a point 80 mm off centre: the plate joints leave their
cones (plate_angle) where the program stands."""


def run(m, text, fixture=None, **opts):
    job = Job(text, m, Options(fixture=fixture or Fixture(), **opts), text=True)
    frames = list(job.frames())
    cat = {f: np.concatenate([getattr(fr, f) for fr in frames]) for f in frames[0]._fields}
    return job, cat


def cli(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


# -- the fixture itself ------------------------------------------------------------


def test_fixture_parses_and_refuses_bad_text():
    assert Fixture.parse("1,2,3") == Fixture(1, 2, 3, 0)
    assert Fixture.parse(" -1.5, 2 ,3,90") == Fixture(-1.5, 2, 3, 90)
    for bad in ("1,2", "1,2,3,4,5", "a,b,c", "1,2,nan"):
        with pytest.raises(InputError) as e:
            Fixture.parse(bad)
        assert e.value.source == "--fixture"
    f = Fixture(10, -5, 20, 30)
    p = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [-7.0, 0.5, 9.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(f.to_machine(f.to_plate(p)), p, atol=1e-12)
    # by hand: Rz(30°)·(1, 2) + (10, -5), z + 20, rotary axes untouched
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(
        f.to_plate(p)[0], [c - 2 * s + 10, s + 2 * c - 5, 23, 4, 5, 6], atol=1e-12
    )


def test_a_fixture_moves_the_program_and_nothing_it_never_names(paper):
    prog = "G21 G90 G94\nG1 X10 Y5 F600\nG2 X20 Y5 I5 J0\nG1 X12\nM2\n"  # never names Z
    _, base = run(paper, prog)
    job, placed = run(paper, prog, Fixture(-8, 4, 30))
    # named axes: shifted by the fixture; Z (never named) stays at home on every sample
    np.testing.assert_allclose(placed["pos"][-1, :2], base["pos"][-1, :2] + [-8, 4], atol=1e-9)
    assert np.all(placed["pos"][:, 2] == base["pos"][0, 2])
    assert placed["pos"][0].tolist() == base["pos"][0].tolist()  # both start at home
    assert job.report()["fixture"] == [-8.0, 4.0, 30.0, 0.0]


def test_fixture_composes_with_g54_and_g92(paper):
    """A fixture after the program's own offsets equals folding it into its G54 offset."""
    body = "G1 X10 Y0 Z0 F600\nG92 X0 Y0\nG1 X5 Y5\nG3 X0 Y10 I-5 J0\nG92.1\nG1 X0 Y0 Z5\nM2\n"
    ours = "G21 G90 G94\nG10 L2 P1 X4 Y-3 Z2\nG54\n" + body
    folded = "G21 G90 G94\nG10 L2 P1 X1 Y4 Z12\nG54\n" + body  # (4, -3, 2) + (-3, 7, 10)
    _, a = run(paper, ours, Fixture(-3, 7, 10))
    _, b = run(paper, folded)
    np.testing.assert_allclose(a["pose"], b["pose"], atol=1e-9)
    np.testing.assert_allclose(a["lengths"], b["lengths"], atol=1e-9)


def test_a_turned_fixture_equals_the_program_turned_by_hand(paper):
    prog = "G21 G90 G94\nG1 X10 Y0 Z40 F600\nG3 X0 Y10 I-10 J0\nG1 X-5 Y2\nM2\n"
    # turned by 90°: (x, y) -> (-y, x), then moved by (2, 3, 4); I, J turn alike
    turned = "G21 G90 G94\nG1 X2 Y13 Z44 F600\nG3 X-8 Y3 I0 J-10\nG1 X0 Y-2\nM2\n"
    _, a = run(paper, prog, Fixture(2, 3, 4, 90))
    _, b = run(paper, turned)
    np.testing.assert_allclose(a["pose"][1:], b["pose"][1:], atol=1e-7)


def test_a_turned_fixture_refuses_tilts_and_other_planes(paper):
    for prog, what in (("G1 X1 A5 F600\nM2\n", "tilted"), ("G18 G2 X2 Z50 I1 K0 F600\nM2\n", "ZX")):
        with pytest.raises(InputError) as e:
            run(paper, prog, Fixture(0, 0, 0, 15))
        assert what in e.value.message and e.value.line == 1


# -- the search ----------------------------------------------------------------------


def test_the_objective_agrees_with_the_post_where_the_program_stands(paper):
    job = Job(TILT, paper, Options(), text=True)
    samples, _ = path_samples(job)
    ours = Objective(paper, samples).margins(Fixture())
    _, _ = run(paper, TILT)
    post = Job(TILT, paper, Options(), text=True)
    list(post.frames())
    theirs = report_margins(post, post.report())
    for k in ("length_retracted", "length_extended", "base_angle", "plate_angle"):
        assert ours[k] == pytest.approx(theirs[k], abs=1e-6), k
    # the condition number and clearance: exact on the core, every 32nd sample in the post
    for k in ("condition", "clearance"):
        assert ours[k] == pytest.approx(theirs[k], abs=2e-3), k
    assert theirs["plate_angle"] < 0  # it does not fit where it stands


def test_a_tilting_program_off_centre_fits_where_place_puts_it(paper, capsys, tmp_path):
    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    assert cli(capsys, "post", str(prog))[0] == 1
    code, out, _ = cli(capsys, "place", str(prog), "--json")
    assert code == 0
    r = json.loads(out)
    assert set(r) >= {"fits", "fixture", "margin_mm", "margins", "binding"}
    assert r["fits"] is True and r["violations"] == []
    assert (
        r["binding"] == min(r["margins"], key=r["margins"].get) and r["margins"][r["binding"]] > 0
    )
    fixture = ",".join(f"{v:.9g}" for v in r["fixture"])
    report = tmp_path / "r.json"
    code, _, _ = cli(capsys, "post", str(prog), f"--fixture={fixture}", "--report", str(report))
    assert code == 0  # an independent full post agrees
    rep = json.loads(report.read_text())
    least = min(min(x["margin_retracted"], x["margin_extended"]) for x in rep["legs"])
    assert least == pytest.approx(r["margin_mm"], abs=1e-6)
    code, out, _ = cli(capsys, "place", str(prog))
    assert code == 0 and "fits with the fixture" in out and r["binding"] in out
    assert f"hexapod post {prog} --fixture=" in out  # the command to run it there


def test_a_part_larger_than_the_workspace_answers_1_with_its_best_try(paper, capsys, tmp_path):
    prog = tmp_path / "huge.ngc"
    prog.write_text("G21 G90 G94\nG1 X-450 Y0 Z40 F3000\nG1 X450\nM2\n")
    code, out, _ = cli(capsys, "place", str(prog))
    assert code == 1
    assert "no placement found fits" in out and "still violates length" in out
    code, out, _ = cli(capsys, "place", str(prog), "--json")
    r = json.loads(out)
    assert code == 1 and r["fits"] is False and r["violations"]
    assert r["margins"][r["binding"]] < 0


def test_the_placement_is_not_worse_than_a_brute_force_grid(paper):
    """Full posts on a grid over the same bounds: none has a larger least margin of the
    limits the shape sets (the timing's own, speed and acceleration, the planner keeps)."""
    bounds = Bounds(x=(-90.0, -40.0), y=(-60.0, -10.0), z=(0.0, 20.0))
    shape = ("length_retracted", "length_extended", "base_angle", "plate_angle", "condition")
    found = place(Job(TILT, paper, Options(), text=True), bounds)
    assert found.fits
    ours = min(found.margins[k] for k in shape)
    best = -np.inf
    for x, y, z in itertools.product(
        np.linspace(*bounds.x, 6), np.linspace(*bounds.y, 6), np.linspace(*bounds.z, 3)
    ):
        job = Job(TILT, paper, Options(fixture=Fixture(x, y, z)), text=True)
        for _ in job.frames():
            pass
        m = report_margins(job, job.report())
        best = max(best, min(m[k] for k in shape))
    assert ours >= best - 1e-4, (ours, best)
    lo, hi = bounds.low, bounds.high
    assert np.all(np.array(found.fixture.as_list()) >= lo) and np.all(
        np.array(found.fixture.as_list()) <= hi
    )


def test_ranges_from_the_options_and_the_machine_file(paper, capsys, tmp_path):
    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    code, _, err = cli(capsys, "place", str(prog), "--x-range", "5,1")
    assert code == 2 and "--x-range" in err
    code, out, _ = cli(capsys, "place", str(prog), "--json", "--x-range=-40,-30")
    assert -40 <= json.loads(out)["fixture"][0] <= -30
    toml = paper.to_toml() + "\n[placement]\nx_range = [-60.0, -50.0]\ny_range = [-35.0, -30.0]\n"
    mfile = tmp_path / "m.toml"
    mfile.write_text(toml)
    code, out, _ = cli(capsys, "place", str(prog), "--json", "-m", str(mfile))
    fx = json.loads(out)["fixture"]
    assert -60 <= fx[0] <= -50 and -35 <= fx[1] <= -30


def test_var_out_is_the_fixture_as_the_g54_offset(paper, capsys, tmp_path):
    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    var = tmp_path / "place.var"
    code, out, _ = cli(capsys, "place", str(prog), "--json", "--var-out", str(var))
    assert code == 0
    r = json.loads(out)
    params = dict(line.split("\t") for line in var.read_text().splitlines())
    assert float(params["5220"]) == 1.0  # G54 active
    fixture = [float(params[k]) for k in ("5221", "5222", "5223", "5230")]
    np.testing.assert_allclose(fixture, r["fixture"], atol=1e-6)
    # running the program with that parameter file is running it at the fixture
    a_out, b_out = tmp_path / "a.csv", tmp_path / "b.csv"
    assert cli(capsys, "post", str(prog), "--var", str(var), "-o", str(a_out))[0] == 0
    f = ",".join(f"{v:.6f}" for v in fixture)
    assert cli(capsys, "post", str(prog), f"--fixture={f}", "-o", str(b_out))[0] == 0
    a = np.genfromtxt(a_out, delimiter=",", names=True)
    b = np.genfromtxt(b_out, delimiter=",", names=True)
    for c in ("l1", "l2", "l3", "l4", "l5", "l6"):
        np.testing.assert_allclose(a[c], b[c], atol=1e-9)


def test_rotate_searches_the_turn_within_its_range(paper, capsys, tmp_path):
    prog = tmp_path / "flat.ngc"
    prog.write_text("G21 G90 G94\nG1 X60 Y0 Z40 F1500\nG1 X-60\nM2\n")
    code, out, _ = cli(capsys, "place", str(prog), "--json", "--rotate", "--c-range", "0,90")
    r = json.loads(out)
    assert code == 0 and 0 <= r["fixture"][3] <= 90
    code, out, _ = cli(capsys, "place", str(prog), "--json")
    assert json.loads(out)["fixture"][3] == 0  # not turned unless asked


# -- the job service ---------------------------------------------------------------


def test_the_service_places_before_posting_and_takes_a_fixture(tmp_path):
    import time

    import httpx

    from .service_server import Server

    s = Server(tmp_path / "srv", "--workers", "1").start()
    try:

        def submit(**query):
            r = httpx.post(
                f"{s.url}/api/v1/jobs",
                params={"machine": "paper", **query},
                content=TILT.encode(),
                headers={"Content-Type": "text/plain"},
            )
            return r

        bad = submit(fixture="1,2")
        assert bad.status_code == 422 and bad.json()["field"] == "fixture"
        placed = submit(place="true").json()
        fixed = submit(fixture="-70,-31,0").json()
        assert placed["options"]["place"] is True and fixed["options"]["fixture"] == [
            -70,
            -31,
            0,
            0,
        ]
        done = {}
        deadline = time.monotonic() + 120
        while len(done) < 2 and time.monotonic() < deadline:
            for j in (placed, fixed):
                row = httpx.get(f"{s.url}/api/v1/jobs/{j['id']}").json()
                if row["status"] not in ("queued", "running"):
                    done[j["id"]] = row
            time.sleep(0.2)
        p, f = done[placed["id"]], done[fixed["id"]]
        assert p["status"] == "succeeded", p
        rep = p["report"]
        assert rep["placement"]["fits"] and rep["fixture"] == rep["placement"]["fixture"]
        assert f["status"] == "succeeded" and f["report"]["fixture"] == [-70.0, -31.0, 0.0, 0.0]
    finally:
        s.stop()


def test_stream_and_hil_take_the_fixture(paper, tmp_path):
    from postproc.cli.main import build_parser
    from postproc.cli.stream import job_of
    from postproc.errors import Refused
    from postproc.pipeline import checked_job

    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    for command in ("stream", "hil"):
        args = build_parser().parse_args([command, str(prog), "--fixture=-70,-31,0"])
        job = checked_job(str(prog), *job_of(args))  # refused where it stands, fits placed
        assert job.options.fixture == Fixture(-70, -31, 0)
        args = build_parser().parse_args([command, str(prog)])
        with pytest.raises(Refused):
            checked_job(str(prog), *job_of(args))


def test_a_negative_value_reads_with_or_without_equals(paper, capsys, tmp_path):
    """``--fixture -70,0,0`` is ``--fixture=-70,0,0``, byte for byte, as is any option
    whose value starts with a minus (the ranges of place, a pose's numbers)."""
    from postproc.cli.main import build_parser

    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    outs = []
    for words in (["--fixture", "-70,-31,0"], ["--fixture=-70,-31,0"]):
        out = tmp_path / f"{len(words)}.csv"
        code, _, err = cli(capsys, "post", str(prog), *words, "-o", str(out))
        assert code in (0, 1), err
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and len(outs[0]) > 1000
    parse = build_parser().parse_args
    for command in ("post", "stream", "hil"):
        args = parse([command, "--fixture", "-.5,-1,-2", str(prog)])
        assert (args.fixture, args.program) == ("-.5,-1,-2", str(prog))
    args = parse(["place", str(prog), "--x-range", "-50,-10", "--c-range", "-15,15"])
    assert (args.x_range, args.c_range) == ("-50,-10", "-15,15")
    args = parse(["ik", "--pose", "-1", "2", "-3.5", "0", "-.5", "0"])
    assert args.pose == [-1, 2, -3.5, 0, -0.5, 0]
    with pytest.raises(SystemExit):  # a mistyped option is still refused as one
        parse(["post", str(prog), "--offset", "-70,0,0"])


@pytest.mark.parametrize("command", ["parse", "post", "serve"])
def test_a_subroutine_folder_that_is_not_there_is_refused_by_name(command, tmp_path, capsys):
    from postproc.cli.main import main
    from postproc.cli.post import DEMO

    missing = tmp_path / "nowhere"
    (tmp_path / "lib").mkdir()
    given = f"{tmp_path / 'lib'}:{missing}"
    args = [command, "--subroutine-path", given]
    args += ["--data", str(tmp_path / "data")] if command == "serve" else [str(DEMO)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"--subroutine-path: error: no such folder: {missing}" in err
