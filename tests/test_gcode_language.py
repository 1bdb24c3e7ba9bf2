"""The language against LinuxCNC's own ``rs274``: a program per feature under
tests/programs/language (parameters and expressions, O-word subroutines and loops,
subroutine files, M98/M99, tools and their offsets, G10, polar words and rotated
coordinate systems, G7, tapping, cutter compensation), each run by both, every
motion compared; and programs rs274 refuses, refused here at the same line.

A program ``NAME.ngc`` runs from its folder with ``NAME.tbl`` as its tool table (mm;
LinuxCNC's sample table if there is none) and ``NAME.ini`` as its INI file if there
is one. Runs where rs274 is installed; skips with the reason elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from postproc.gcode import GCodeError, parse_file, parse_text, read_tool_table
from postproc.gcode.inifile import read_ini

from . import gcode_compare as compare
from . import rs274_oracle as oracle
from .linuxcnc_corpus import curve_lines

pytestmark = pytest.mark.skipif(oracle.RS274 is None, reason=oracle.SKIP_REASON)

FOLDER = Path(__file__).parent / "programs" / "language"
PROGRAMS = sorted(p.stem for p in FOLDER.glob("*.ngc") if p.stem not in ("beside",))
TOLERANCE = 1e-4
"""mm: rs274 prints four decimals of its program units (mm in these programs)."""


def _inputs(name: str):
    """(rs274's tool table text, our tool table, INI path, our INI settings)."""
    tbl = FOLDER / f"{name}.tbl"
    if tbl.exists():
        ours = read_tool_table(tbl)
        theirs = oracle.tool_table_text(
            {
                t.number: {k: v for k, v in zip("xyz", t.offset[:3], strict=True) if v}
                | ({"d": t.diameter} if t.diameter else {})
                for t in ours.tools.values()
            }
        )
    else:
        ours, theirs = oracle.sample_tool_table(), None
    ini = FOLDER / f"{name}.ini"
    return theirs, ours, (ini if ini.exists() else None), (read_ini(ini) if ini.exists() else None)


@pytest.mark.parametrize("name", PROGRAMS)
def test_matches_linuxcnc(name):
    path = FOLDER / f"{name}.ngc"
    theirs_tbl, tools, ini_path, ini = _inputs(name)
    theirs = oracle.run_program(path, tools=theirs_tbl, ini=ini_path)
    assert theirs.error is None, f"rs274 refused the test program: {theirs.error}"
    assert theirs.motions, "rs274 printed no motion"
    moves = parse_file(path, tools=tools, ini=ini, strict=True)
    ours = compare.ours(moves, curve_lines=curve_lines(path))
    assert compare.first_difference(ours, theirs.motions, TOLERANCE) is None


REFUSED = {
    # (program, the line both refuse at)
    "divide by zero": ("G21\n#1 = 0\nG0 X[1 / #1]\nM2\n", 3),
    "negative root": ("G21\nG0 X[SQRT[-4]]\nM2\n", 2),
    "log of zero": ("G21\n#2 = [LN[0]]\nM2\n", 2),
    "acos out of range": ("G21\nG0 Y[ACOS[2]]\nM2\n", 2),
    "NaN argument read": ("G21\no1 sub\nG0 X#1\no1 endsub\no1 call [0 MOD 0]\nM2\n", 3),
    "NaN returned, read": ("G21\no1 sub\no1 endsub [0 MOD 0]\no1 call\nG0 X#<_value>\nM2\n", 5),
    "NaN in a bracket": ("G21\no1 if [[0 MOD 0] + 1]\no1 endif\nM2\n", 2),
    "infinity assigned": ("G21\n#1 = [10 ** 400]\nM2\n", 2),
    "sine of infinity": ("G21\nG0 X[SIN[10 ** 400]]\nM2\n", 2),
    "unknown local": ("G21\nG0 X#<nowhere>\nM2\n", 2),
    "polar radius alone at the origin": ("G21 G90\nG0 @5\nM2\n", 2),
    "G91 polar radius at the origin": ("G21 G91\nG0 @5\nM2\n", 2),
    "G91 polar angle at the origin": ("G21 G91\nG0 ^30\nM2\n", 2),
    "unclosed bracket": ("G21\nG0 X[1 + 2\nM2\n", 2),
    "assign read-only": ("G21\n#5420 = 1\nM2\n", 2),
    "assign predefined": ("G21\n#<_x> = 1\nM2\n", 2),
    "endsub without sub": ("G21\no1 endsub\nM2\n", 2),
    "while never closed": ("G21\no1 while [1 LT 0]\nG0 X1\nM2\n", None),
    "return outside sub": ("G21\no1 return\nM2\n", 2),
    "break outside loop": ("G21\no1 break\nM2\n", 2),
    "nested sub definition": ("G21\no1 sub\no2 sub\no2 endsub\no1 endsub\nM2\n", 3),
    "call depth": ("G21\no1 sub\no1 call\no1 endsub\no1 call\nM2\n", None),
    "missing subroutine file": ("G21\no<not_a_file_anywhere> call\nM2\n", None),
    "g43 unknown tool": ("G21\nG43 H77\nM2\n", 2),
    "polar and x": ("G21\nG0 @1 ^30 X1\nM2\n", 2),
    "g84 spindle reversed": ("G21\nS100 M4\nG84 X1 Y1 Z-2 R1 F100\nM2\n", 3),
    "g10 l20 rotation": ("G21\nG10 L20 P1 X1 R30\nM2\n", 2),
    "gouging corner": (
        "G21 G90 G17 F100\nT1 M6\nG0 X0 Y0\nG42 D1 G1 X10 Y0\nG1 X10 Y10\nG1 X10.5 Y10\n"
        "G1 X10.5 Y0\nG40 G1 X20 Y-10\nM2\n",
        7,
    ),
    "slot narrower than the tool": (
        "G21 G90 G17 F100\nT1 M6\nG0 X0 Y-5\nG41 D1 G1 X0 Y0\nG1 X20 Y0\nG1 X20 Y1\n"
        "G1 X0 Y1\nG40 G1 X-5 Y0\nM2\n",
        7,
    ),
}
"""A line of None: both refuse at the same line, whichever it is (the harness checks)."""


def _refusal_line(program: str) -> tuple[str | None, str | None]:
    """rs274's error and the text of the line it refused (None when it read it all)."""
    theirs = oracle.run_program(program)
    return theirs.error, theirs.error_line


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_refuses_where_linuxcnc_refuses(case):
    program, line = REFUSED[case]
    error, text = _refusal_line(program)
    assert error is not None, "rs274 read the program"
    with pytest.raises(GCodeError) as err:
        list(parse_text(program, tools=oracle.sample_tool_table(), strict=True))
    lines = program.splitlines()
    if line is not None:
        assert err.value.line == line
    if text is not None:  # rs274 names the line it refused by its text
        assert lines[err.value.line - 1].strip().lower() == text.strip().lower()
    else:  # refused at the end of the file
        assert err.value.line >= len(lines) - 1


def test_var_out_persists_the_parameters_as_linuxcnc_does(tmp_path):
    """The parameter file after a run that moves offsets and homes, against the one
    rs274 writes back (its lengths in inches, its machine units)."""
    import shutil
    import subprocess

    from postproc.gcode import read_var_file
    from postproc.motion.program import Program

    program = (
        "G21 G90\nG10 L2 P1 X5 Y6 Z7 R15\nG10 L20 P2 X1\nG0 X2 Y3\nG28.1\nG55 G0 X4\n"
        "G30.1\nG92 X3\n#5199 = 12.5\n#31 = 4\nM2\n"
    )
    start = oracle.var_file_text()  # zeros but 5220 = 1: the same in mm and in inches
    (tmp_path / "p.ngc").write_text(program)
    theirs = tmp_path / "theirs.var"
    theirs.write_text(start)
    tbl = tmp_path / "p.tbl"
    tbl.write_text(oracle.tool_table_text(oracle.SAMPLE_TOOLS))
    subprocess.run(
        [shutil.which("rs274"), "-v", str(theirs), "-t", str(tbl), "-g", str(tmp_path / "p.ngc")],
        capture_output=True,
        check=True,
        cwd=tmp_path,
    )
    given = tmp_path / "given.var"
    given.write_text(start)
    ours = tmp_path / "ours.var"
    ours.write_text("stale\n")
    run = Program(str(tmp_path / "p.ngc"), False, "p.ngc", var_in=str(given), var_out=str(ours))
    list(run.moves((0.0,) * 6))
    assert (tmp_path / "ours.var.bak").read_text() == "stale\n"
    mine, rs = read_var_file(ours), read_var_file(theirs)
    assert sorted(mine) == sorted(rs)
    changed = 0
    for n, v in rs.items():
        want = v * oracle.INCH if n in oracle.LENGTHS else v
        assert mine[n] == pytest.approx(want, abs=1e-4), n
        changed += want != 0.0
    assert changed >= 8  # offsets, homes, rotation and the coordinate system all moved
