"""LinuxCNC's example and test programs run through rs274 and through postproc.gcode, and
compared.

The programs are read where they are, never copied into this repository: LinuxCNC's
``nc_files/`` and ``tests/interp/`` as ``../shared/corpus/`` beside the checkout holds
them (``linuxcnc-nc_files``, ``linuxcnc-tests-interp-all``), and the example programs
Debian's ``linuxcnc-uspace`` installs (its ``ncfiles`` folder) for those the shared copy
lacks. Each program is named as in LinuxCNC's tree (``nc_files/...``, ``tests/interp/...``).

Each program runs from its own folder, as LinuxCNC's tests run them: with the folder's
``test.tbl`` as the tool table (LinuxCNC's sample table otherwise) and its ``test.ini``
(its SUBROUTINE_PATH and INI variables read by both). rs274's tool tables and parameter files are in
inches, its machine units; ours get the same tools in mm. Our side runs strict (unknown
M-codes and a missing program end refused, as LinuxCNC refuses them).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from postproc.gcode import GCodeError, Tool, ToolTable, parse_file, read_tool_table
from postproc.gcode.inifile import IniSettings, read_ini
from postproc.gcode.reader import Reader

from . import gcode_compare as compare
from . import rs274_oracle as oracle

SHARED = Path(__file__).resolve().parents[2] / "shared" / "corpus"
ROOTS = {
    "nc_files": (SHARED / "linuxcnc-nc_files", Path("/usr/share/linuxcnc/ncfiles")),
    "tests/interp": (SHARED / "linuxcnc-tests-interp-all",),
}
"""Where each of LinuxCNC's folders is read from, the first place first."""
ABSENT = (
    f"LinuxCNC's programs are not here: neither {SHARED} nor Debian's linuxcnc-uspace "
    "(/usr/share/linuxcnc/ncfiles) is present"
)
RS274_TIMEOUT = 10.0
"""s: every program rs274 finishes takes under one; two of LinuxCNC's bug reports
(do-while-break, oword-bug315) loop forever in the 2.9 rs274."""
TOLERANCE = 2e-3
"""mm: rs274 prints four decimals of its program units (0.0001 in = 2.54 µm)."""

DESIGN = re.compile(
    r"lathe cycles|lathe threading|G95 \(feed per revolution\)|G18 compensation is for "
    r"lathes|U/V/W planes|axis [UVW] is not supported"
)
"""What this machine refuses by design: lathe work, feed per revolution, U/V/W axes."""

KNOWN = {
    "nc_files/skeleton.ngc": "the standalone rs274 reads the position back from its simulated "
    "machine after a tool change, which knows no tool offsets, and so drops the G43 of the "
    "M6 line; LinuxCNC's task keeps it, as this interpreter does",
    "nc_files/smartprobe.ngc": "the standalone rs274 pretends a 0.254 mm probe back-off "
    "after G38.x, which no move makes; here the bed stays at the probe move's end",
    "nc_files/x-trim.ngc": "the same probe back-off (touchoff.ngc probes)",
    "tests/interp/g84/g18/g98/g18-g98-g84.ngc": "LinuxCNC 2.9 feeds G84 outside G17 to a "
    "point with the plane's axes swapped (its own G81 positions right); here a tap runs "
    "along the plane's normal like every other cycle",
    "tests/interp/g84/g18/g99/g18-g99-g84.ngc": "as g18-g98-g84",
    "tests/interp/g84/g19/g98/g19-g98-g84.ngc": "as g18-g98-g84",
    "tests/interp/g84/g19/g99/g19-g99-g84.ngc": "as g18-g98-g84",
    "tests/interp/m98m99/12-M99-endless-main-program/test.ngc": "M99 in the main program: "
    "the standalone rs274 stops there, LinuxCNC's task loops back (the program says so); "
    "this interpreter loops, as the task does, within its work budget",
    "tests/interp/unit-conversion/test.ngc": "length parameters hold machine units: inches "
    "in the standalone rs274, mm here (the program prints them)",
}
"""Programs rs274 reads that this interpreter reads differently, and why."""


@dataclass
class Outcome:
    """How one program compared: ``kind`` is agree, refused-alike, design, known or
    mismatch; ``detail`` says more."""

    program: str
    kind: str
    detail: str = ""
    rs274_reads: bool = False


def programs() -> dict[str, Path]:
    """Every program of the corpus, by its name in LinuxCNC's tree."""
    found: dict[str, Path] = {}
    for prefix, folders in ROOTS.items():
        for folder in folders:
            if not folder.is_dir():
                continue
            for p in folder.rglob("*"):
                if p.suffix in (".ngc", ".nc") and p.is_file():
                    found.setdefault(f"{prefix}/{p.relative_to(folder)}", p)
    return dict(sorted(found.items()))


def _tools(path: Path) -> tuple[str | None, ToolTable]:
    """(rs274's table text or None for the sample, ours in mm) for a program."""
    tbl = path.parent / "test.tbl"
    if not tbl.exists():
        return None, oracle.sample_tool_table()
    inch = read_tool_table(tbl)
    ours = ToolTable(source=str(tbl))
    for t in inch.tools.values():
        offset = tuple(v * oracle.INCH if k < 3 else v for k, v in enumerate(t.offset))
        ours.put(Tool(t.number, t.pocket, offset, t.diameter * oracle.INCH, t.front_angle,
                      t.back_angle, t.orientation, t.comment))  # fmt: skip
    return tbl.read_text(), ours


def _ini(path: Path) -> tuple[Path | None, IniSettings | None]:
    ini = path.parent / "test.ini"
    return (ini, read_ini(ini)) if ini.exists() else (None, None)


def curve_lines(path: Path) -> frozenset[int]:
    """Lines holding G5, G5.1 or G5.3 (where a curve's moves come out)."""
    reader = Reader(str(path))
    found = set()
    for n, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        try:
            line = reader.read(raw.rstrip("\r\n"), n)
        except GCodeError:
            continue
        if line is not None and re.search(r"g0*5(\.[13])?(?![0-9.])", line.code):
            found.add(n)
    return frozenset(found)


def _line_text(err: GCodeError, folders: list[Path]) -> str | None:
    """The text of the line an error names: in the program, or in a subroutine file
    (named by its file name alone, found in the folders the program searches)."""
    for file in [Path(err.source), *(f / err.source for f in folders)]:
        try:
            return file.read_text(errors="replace").splitlines()[err.line - 1].strip()
        except (OSError, IndexError, TypeError):
            continue
    return None


def run(rel: str, path: Path) -> Outcome:
    """Run one program (``rel``, its name; ``path``, its file) both ways and say how they
    compare."""
    tools_text, tools = _tools(path)
    ini, settings = _ini(path)
    theirs = oracle.run_program(path, tools=tools_text, ini=ini, timeout=RS274_TIMEOUT)
    if theirs.timed_out:
        return Outcome(rel, "rs274-timeout", f"rs274 ran over {RS274_TIMEOUT:g} s")
    if any("Python plugin" in e for e in (theirs.error, theirs.error_line) if e):
        return Outcome(rel, "rs274-python", "the program needs LinuxCNC's Python plugin")
    ours: list[tuple] = []
    error: GCodeError | None = None
    try:
        moves = parse_file(path, tools=tools, ini=settings, strict=True)
        ours = compare.ours(moves, curve_lines=curve_lines(path))
    except GCodeError as exc:
        error = exc
    reads = theirs.error is None
    if reads and error is None:
        diff = compare.first_difference(ours, theirs.motions, TOLERANCE)
        if diff is None:
            return Outcome(rel, "agree", rs274_reads=True)
        return Outcome(rel, "known" if rel in KNOWN else "mismatch", diff, True)
    if error is not None and DESIGN.search(error.message):
        return Outcome(rel, "design", error.message, reads)
    if reads:
        return Outcome(rel, "known" if rel in KNOWN else "mismatch", f"we refuse: {error}", True)
    if error is None:
        return Outcome(rel, "mismatch", f"rs274 refuses ({theirs.error}), we read it")
    folders = [path.parent, *(settings.subroutine_path if settings is not None else ())]
    mine = _line_text(error, folders)
    at_eof = theirs.error_line is None and error.message.lower().startswith(
        ("file ended", "program closed")
    )
    if at_eof or (mine is not None and mine == (theirs.error_line or "").strip()):
        return Outcome(rel, "refused-alike", f"{theirs.error} | {error.message}")
    return Outcome(
        rel,
        "mismatch",
        f"refused at other lines: rs274 {theirs.error_line!r}, we {mine!r} ({error})",
    )


def main() -> None:
    """Print how the corpus compares: ``python -m tests.linuxcnc_corpus``."""
    from collections import Counter

    outcomes = [run(rel, p) for rel, p in programs().items()]
    counts = Counter(o.kind for o in outcomes)
    reads = [o for o in outcomes if o.rs274_reads]
    print(f"{len(outcomes)} programs; rs274 reads {len(reads)} to the end")
    print(f"  of those, every motion agrees: {sum(o.kind == 'agree' for o in reads)}")
    print(f"  refused here by design (lathe work, G95): {sum(o.kind == 'design' for o in reads)}")
    print(f"  known differences: {sum(o.kind == 'known' for o in reads)}")
    print(f"  mismatches: {sum(o.kind == 'mismatch' for o in reads)}")
    print(f"all outcomes: {dict(counts)}")
    for folder in ("nc_files/", "tests/"):
        mine = [o for o in reads if o.program.startswith(folder)]
        total = sum(o.program.startswith(folder) for o in outcomes)
        agree = sum(o.kind == "agree" for o in mine)
        print(f"  {folder}: {total} programs, rs274 reads {len(mine)}, all agree: {agree}")
    for o in outcomes:
        if o.kind in ("mismatch", "known"):
            print(f"  {o.kind}: {o.program}: {o.detail[:160]}")


if __name__ == "__main__":
    main()
