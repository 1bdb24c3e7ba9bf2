"""Every program bounded: programs of two to five lines that used to exhaust the machine
are refused at their line, or end, within an address-space limit and in bounded time.

Each command runs as its own process under ``RLIMIT_AS`` (1 GiB: the whole post of the
demo runs in it), so that a regression fails here instead of taking the machine. The
time bounds are generous multiples of what was measured: they catch a hang or a
runaway, not a slow machine.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from postproc.canon import Arc
from postproc.cli.main import INTERNAL, main
from postproc.gcode import GCodeError, parse_text, tool_table_of
from postproc.gcode.budget import FREE_MOVES, MAX_BLOCK_MOVES, MOVE_COST
from postproc.gcode.errors import WARNINGS_KEPT
from postproc.gcode.inifile import read_ini
from postproc.motion.estimate import duration_bound
from postproc.motion.trajectory import MAX_RUN_INTERVALS, Planner

from .test_gcode_limits import hexapod as run_hexapod

LIMIT = 1 << 30
"""Bytes of address space each command may take."""


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))


def hexapod(*args: str, timeout: float = 120.0) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``hexapod ARGS`` under the address-space limit: its result and wall time."""
    return run_hexapod(*args, timeout=timeout, preexec_fn=_limited)


def _program(tmp_path: Path, text: str, name: str = "p.ngc") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_limit_leaves_room_for_a_real_post():
    """The limit is no refusal in itself: the demo posts within it (exit 0)."""
    out, _ = hexapod("post")
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize(
    ("program", "line", "letter", "words"),
    [
        # a full circle of ten million turns (16.6 GB in the planner before)
        ("G1 X0 Y0 F100\nG2 X0 Y0 I1 J0 P10000000 F100000\nM2\n", 2, "P", "10,000,000 turns"),
        # a hundred million pecks (7.97 GB in 120 s before)
        ("G83 X0 Y0 Z-10000 R1 Q0.0001 F100\nM2\n", 1, "Q", "moves in one block"),
        # a billion repeats (9.8 GB before)
        ("G81 X0 Y0 Z-1 R1 L1000000000 F100\nM2\n", 1, "L", "moves in one block"),
    ],
)
def test_a_block_that_multiplies_is_refused_at_its_word_before_anything_is_made(
    tmp_path, program, line, letter, words
):
    path = _program(tmp_path, program)
    out, seconds = hexapod("post", str(path))
    assert out.returncode == 2, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    col = program.splitlines()[line - 1].index(letter) + 1
    assert last.startswith(f"{path}:{line}:{col}: error:"), last
    assert words in last and f"{MAX_BLOCK_MOVES:,}" in last
    assert seconds < 20


def test_the_block_cap_counts_exactly_what_a_cycle_makes():
    """The cap is on the moves the cycle really makes: one peck under it reads, and the
    moves of a G83 come out as its pecks say (three a peck, and the hole's own)."""
    pecks = 200  # depth 20 in steps of 0.1: each peck feeds, retracts, comes back
    moves = [m for m in parse_text("G83 X0 Y0 Z-19.9 R0.1 Q0.1 F100\nM2\n") if m.line == 1]
    feeds = [m for m in moves if m.kind == "feed"]
    assert len(feeds) == pecks
    assert len(moves) <= 8 + 3 * pecks


def test_integer_words_past_a_c_int_are_refused_as_rs274_refuses_them():
    for program, letter in (
        ("G81 X0 Y0 Z-1 R1 L[2**31] F100\nM2\n", "L"),
        ("T[2**31] M6\nM2\n", "T"),
        ("G1 X1 F100\nM98 P1 L[2**31]\nM2\n", "L"),
        ("G2 X0 Y0 I1 J0 P[10**18] F100\nM2\n", "P"),
    ):
        with pytest.raises(GCodeError) as err:
            list(parse_text(program))
        line = 2 if program.startswith("G1 X1") else 1
        text = program.splitlines()[line - 1]
        assert (err.value.line, err.value.column) == (line, text.index(letter) + 1), program
    # the largest C int itself is an integer like any other
    events = [m.value for m in parse_text("T[2**31 - 1]\nM2\n") if m.kind == "event"]
    assert events[0] == 2**31 - 1


def test_the_e_of_an_exponent_is_an_e_word_on_an_m98_line_too():
    with pytest.raises(GCodeError) as err:
        list(parse_text("G1 X1 F100\nM98 P1000 L1e12\nM2\n"))
    assert err.value.message == "E word with no G70, G76, M66, M67 or M68 to use it"
    assert (err.value.line, err.value.column) == (2, 13)


def test_g43_h_minus_one_names_the_missing_tool_and_m6_alone_takes_tool_zero():
    with pytest.raises(GCodeError) as err:
        list(parse_text("G43 H[-1]\nM2\n"))
    assert err.value.message == "Requested tool -1 not found in the tool table"
    warned: list = []
    moves = list(parse_text("M6\nM2\n", warn=warned.append))
    assert [m.value for m in moves if m.kind == "event" and m.name == "tool_change"] == [0]
    assert any("M6 with no tool prepared" in w.message for w in warned)


@pytest.mark.parametrize(
    "program",
    [
        "G17 G91 G0 Z10\no1 while [1]\nG81 X1 Y0 Z-1 R1 L10000 F100\no1 endwhile\nM2\n",
        "M99\n",
        "o1 while [1]\no1 endwhile\nM2\n",
        "o1 repeat [1000000]\n(PRINT,hello)\no1 endrepeat\nM2\n",
    ],
    ids=["cycles-in-a-loop", "m99", "while-1", "print-loop"],
)
def test_a_bomb_ends_at_its_line_within_the_default_budget(tmp_path, program):
    """The default budget (no --max-blocks) ends each: 489 s for M99 and forever for
    the G81 loop before."""
    path = _program(tmp_path, program)
    out, seconds = hexapod("parse", str(path), timeout=180)
    assert out.returncode == 2, out.stderr[-500:]
    last = out.stderr.strip().splitlines()[-1]
    assert "work budget used up: 10,000,000 units" in last, last
    assert last.startswith(f"{path}:"), last
    assert seconds < 90


def test_moves_beyond_a_blocks_first_ones_count_against_the_budget():
    """A G81 of L repeats in G91 makes about five moves a hole; past the free ones each
    costs MOVE_COST, so a budget below that refuses the block's line."""
    program = "G17 G91 G0 Z10\nG81 X1 Y0 Z-1 R1 L1000 F100\nM2\n"
    made = [m for m in parse_text(program) if m.line == 2]
    need = MOVE_COST * (len(made) - FREE_MOVES)
    assert len(list(parse_text(program, max_blocks=need))) > 0
    with pytest.raises(GCodeError) as err:
        list(parse_text(program, max_blocks=need - 1))
    assert err.value.line == 2 and "work budget used up" in err.value.message


def test_print_and_log_warnings_are_capped_and_counted():
    warned: list = []
    program = "o1 repeat [5000]\n(PRINT,hello)\no1 endrepeat\nM2\n"
    list(parse_text(program, warn=warned.append))
    assert len(warned) == WARNINGS_KEPT + 1
    assert all(w.message == "PRINT: hello" for w in warned[:-1])
    assert f"and {5000 - WARNINGS_KEPT:,} more warnings" in warned[-1].message
    warned.clear()  # a run that ends in an error says how many it did not list too
    with pytest.raises(GCodeError):
        list(parse_text(program.replace("M2", "QQ"), warn=warned.append))
    assert f"and {5000 - WARNINGS_KEPT:,} more warnings" in warned[-1].message


def test_a_million_prints_leave_a_small_report(tmp_path):
    path = _program(tmp_path, "o1 repeat [200000]\n(PRINT,hello)\no1 endrepeat\nM2\n")
    report = tmp_path / "r.json"
    out, _ = hexapod("post", str(path), "--report", str(report), timeout=180)
    assert out.returncode == 0, out.stderr[-500:]
    assert report.stat().st_size < 1 << 20
    warnings = json.loads(report.read_text())["warnings"]
    assert len(warnings) == WARNINGS_KEPT + 1 and "199,000 more warnings" in warnings[-1]
    assert len(out.stderr.splitlines()) < 2 * WARNINGS_KEPT


def test_a_move_too_long_to_plan_is_refused_at_its_line_and_long_runs_are_split(paper):
    """One move needing more planning intervals than a run may hold is refused at its
    line; moves that each fit but together do not are planned run after run, and
    their duration is what each line alone gives (each starts and ends at rest)."""
    with pytest.raises(Exception) as err:
        for _ in Planner(paper, source="p.ngc").samples(parse_text("G1 X2000000 F6000\n")):
            pass
    assert (err.value.source, err.value.line) == ("p.ngc", 1)
    assert f"{MAX_RUN_INTERVALS:,}" in err.value.message

    def duration(text: str) -> float:
        planner = Planner(paper)
        for _ in planner.samples(parse_text(text)):
            pass
        return planner.duration

    one = duration("G1 X300000 F60000\nG4 P0\n")
    three = duration("G1 X300000 F60000\nG4 P0\nG1 X0\nG4 P0\nG1 X300000\nG4 P0\n")
    assert three == pytest.approx(3 * one, rel=1e-6)


def test_the_duration_bound_counts_every_turn_of_an_arc(paper):
    """A full circle of P turns: before, its chord (zero) let any turn count through the
    caps; now its bound is P times the circumference at the feed."""
    feed = 600.0  # mm/min, under the paper bed's fastest feed
    radius, turns = 5.0, 40
    program = f"G1 X0 Y0 F{feed}\nG2 X0 Y0 I{radius} J0 P{turns}\n"
    moves = list(parse_text(program))
    assert isinstance(moves[-1], Arc) and moves[-1].turns == turns
    bound = duration_bound(paper, moves, (0.0,) * 6)
    assert bound.of_line(2) == pytest.approx(turns * 2 * math.pi * radius / (feed / 60))
    # and a half circle of one turn: half the circumference
    half = list(parse_text(f"G1 X0 Y0 F{feed}\nG2 X10 Y0 I5 J0\n"))
    assert duration_bound(paper, half, (0.0,) * 6).of_line(2) == pytest.approx(
        math.pi * 5 / (feed / 60)
    )


def test_non_finite_values_are_refused_at_their_line(tmp_path):
    for value in ("nan", "inf", "1e999"):
        with pytest.raises(GCodeError) as err:
            tool_table_of(f"T1 P1 Z0\nT2 P2 Z{value}\n", "tools.tbl")
        assert (err.value.source, err.value.line, err.value.column) == ("tools.tbl", 2, 8)
    ini = tmp_path / "m.ini"
    ini.write_text("[RS274NGC]\nINI_VARS = 1\n[A]\nB = nan\n")
    with pytest.raises(GCodeError) as err:
        list(parse_text("G1 X1 F100\nG1 X#<_ini[a]b>\nM2\n", ini=read_ini(ini)))
    assert (err.value.line, err.value.column) == (2, 5)
    assert "not a finite number" in err.value.message
    with pytest.raises(GCodeError) as err:
        list(parse_text("G20 G1 X[10**307] F100\nM2\n"))
    assert (err.value.line, err.value.column) == (1, 8)


def test_parse_never_prints_nan_or_infinity(tmp_path):
    for program in ("G20 G1 X[10**307] F100\nM2\n", "G1 X" + "9" * 240 + " F100\nM2\n"):
        path = _program(tmp_path, program)
        out, _ = hexapod("parse", str(path))
        assert out.returncode == 2, out.stdout[-300:]
        for line in out.stdout.splitlines():
            assert all(math.isfinite(v) for v in json.loads(line)["end"])
        assert "NaN" not in out.stdout and "Infinity" not in out.stdout


def test_subroutine_names_stay_in_their_folders(tmp_path):
    """Absolute names, '..', a link out of the folder and a missing name all answer
    alike, at the call, naming no folder; a name too long for a file is its own rule."""
    outside = tmp_path / "secret.ngc"
    outside.write_text("o<secret> sub\nG1 X1\no<secret> endsub\n")
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "link.ngc").symlink_to(outside)
    (subs / "inside.ngc").write_text("o<inside> sub\nG1 X2 F100\no<inside> endsub\n")
    prog = tmp_path / "prog"
    prog.mkdir()

    def call(name: str) -> GCodeError | None:
        path = prog / "p.ngc"
        path.write_text(f"o<{name}> call\nM2\n")
        try:
            list(parse_text(path.read_text(), subroutine_path=[subs]))
        except GCodeError as exc:
            return exc
        return None

    answers = {}
    for name in (str(outside.with_suffix("")), "../secret", "link", "missing", "sub/../link"):
        err = call(name)
        assert err is not None, name
        answers[name] = (err.line, err.message.replace(name, "NAME"))
        assert str(tmp_path) not in answers[name][1]  # (past the name the call gave)
    assert len(set(answers.values())) == 1, answers
    assert call("inside") is None
    long = call("Ⱥ" * 120)  # 240 bytes on the line, 360 once lower-cased
    assert long is not None and "at most 255 bytes" in long.message


def test_an_error_in_a_subroutine_file_names_that_file_by_its_name(tmp_path):
    (tmp_path / "bad.ngc").write_text("o<bad> sub\nG1 X1 F100\nQQ\no<bad> endsub\n")
    with pytest.raises(GCodeError) as err:
        list(parse_text("o<bad> call\nM2\n", subroutine_path=[tmp_path]))
    assert (err.value.source, err.value.line) == ("bad.ngc", 3)


def test_var_out_refuses_a_folder_and_leaves_it_alone(tmp_path, capsys):
    folder = tmp_path / "vars"
    folder.mkdir()
    program = _program(tmp_path, "G1 X1 F100\nM2\n")
    assert main(["parse", str(program), "--var-out", str(folder)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert folder.is_dir() and not (tmp_path / "vars.bak").exists()


def test_an_internal_error_exits_3_with_a_hint_never_1(monkeypatch, capsys):
    from postproc import pipeline

    def broken(self):
        raise ZeroDivisionError("a bug")
        yield  # (a generator, as frames is)

    monkeypatch.setattr(pipeline.Job, "frames", broken)
    assert main(["post"]) == INTERNAL == 3
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: a bug" in err and "please report it" in err
    assert "(at post.py:" in err and "Traceback" not in err  # where, in our code


def test_sigterm_removes_the_partial_output(tmp_path):
    """A dwell of 10^9 s (8.4 GB in 120 s before, and SIGTERM left the .npy.part)."""
    path = _program(tmp_path, "G4 P[10**9]\nM2\n")
    out = tmp_path / "legs.npy"
    proc = subprocess.Popen(
        [sys.executable, "-m", "postproc.cli", "post", str(path), "-o", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_limited,
    )
    part = out.with_name(out.name + ".part")
    deadline = time.monotonic() + 60
    while not part.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert part.exists()
    proc.terminate()
    assert proc.wait(timeout=30) == 143
    assert not part.exists() and not out.exists()


def test_the_cli_stops_before_the_disk_reserve(tmp_path, monkeypatch, capsys):
    from postproc.output import disk

    monkeypatch.setattr(disk, "DISK_RESERVE", 1 << 62)  # more than any disk has
    out = tmp_path / "legs.csv"
    assert main(["post", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out}: error: the disk has" in err and "kept free" in err
    assert not out.exists() and not out.with_name(out.name + ".part").exists()


def test_violations_past_those_kept_are_counted_not_listed(monkeypatch, paper):
    """A program in and out of the stroke many times: the report lists the first spans
    and counts them all (a list of every one grew without bound)."""
    from postproc.checks import limits
    from postproc.pipeline import Job, Options

    program = "G21 G90\n" + "G0 Z-70\nG0 Z50\n" * 8 + "M2\n"
    counts = {}
    for kept in (1000, 3):
        monkeypatch.setattr(limits, "SPANS_KEPT", kept)
        job = Job(program, paper, Options(), text=True)
        for _ in job.frames():
            pass
        report = job.report()
        counts[kept] = (len(report["violations"]), report["violation_count"])
    listed_all, total = counts[1000]
    assert listed_all == total >= 8  # every dive below the stroke is one span at least
    assert counts[3] == (3, total)


def test_an_upload_named_by_its_name_shows_no_folder_in_any_message(tmp_path):
    """A server reads an upload from its own folder under the name it came with: the
    redefinition message named the server's absolute path before."""
    from postproc.gcode import parse_file

    path = tmp_path / "programs" / "0123abcd.ngc"
    path.parent.mkdir()
    path.write_text("o<a> sub\no<a> endsub\no<a> sub\no<a> endsub\nM2\n")
    with pytest.raises(GCodeError) as err:
        list(parse_file(path, own_folder=False, source="part.ngc"))
    assert err.value.source == "part.ngc" and err.value.line == 3
    assert str(tmp_path) not in str(err.value) and "file:part.ngc" in err.value.message


def test_the_duration_bound_keeps_its_sums_by_line_past_its_first_table(paper):
    """Lines far past the first 1024 (the table grows): each line's bound is its
    length over its feed, and the total their sum."""
    feed = 600.0
    program = "G1 X0 Y0 F600\n" + "".join(f"G1 X{k % 2 * 10}\n" for k in range(1, 3001))
    bound = duration_bound(paper, parse_text(program), (0.0,) * 6)
    assert bound.of_line(2999) == pytest.approx(10 / (feed / 60))
    assert bound.total == pytest.approx(3000 * 10 / (feed / 60))
    assert bound.remaining(2000) == pytest.approx(1001 * 10 / (feed / 60))
