"""Run LinuxCNC's standalone interpreter ``rs274`` and read back its canonical calls.

rs274 prints positions in program coordinates and program units, four decimals;
this turns them into the part's machine coordinates in mm (applying the G92 offset,
the coordinate system's XY rotation and the G5x offset it announces), so they compare
directly with postproc.canon moves, which exclude the tool length offset: that one is
read from USE_TOOL_LENGTH_OFFSET and compared as a ``tool_offset`` entry.

The standalone rs274 keeps its machine units in inches: lengths in its parameter file
and tool table are inches. :func:`var_file_text` and :func:`tool_table_text` write
them from millimetres, so that the same numbers mean the same thing to both.

Only one rs274 may run at a time (its tool data lives in shared memory).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

RS274 = shutil.which("rs274")
SKIP_REASON = (
    "LinuxCNC's rs274 is not installed (Debian package linuxcnc-uspace); "
    "the oracle cross-check runs where it is"
)
INCH = 25.4

_VAR_NUMBERS = (
    list(range(5161, 5170))
    + list(range(5181, 5190))
    + list(range(5210, 5221))
    + [5201 + 20 * n + i for n in range(1, 10) for i in range(10)]
)
LENGTHS = frozenset(
    [*range(5161, 5164), *range(5181, 5184), *range(5211, 5214)]
    + [5201 + 20 * n + i for n in range(1, 10) for i in range(3)]
)
"""Length parameters (mm for us, inches in rs274's file)."""
_CALL = re.compile(r"^\s*\d+\s+N\S*\s+([A-Z0-9_]+)\((.*)\)\s*$")

SAMPLE_TOOLS = {
    1: {"z": 0.511 * INCH, "d": 0.125 * INCH},
    2: {"z": 0.1 * INCH, "d": 0.0625 * INCH},
    3: {"z": 1.273 * INCH, "d": 0.201 * INCH},
    99999: {"z": 0.1 * INCH},
}
"""The table rs274 reads when given none (LinuxCNC's sample configurations' tool.tbl),
in mm: the oracle always hands rs274 a table, this one unless told otherwise."""


def sample_tool_table():
    """SAMPLE_TOOLS as our interpreter's tool table."""
    from postproc.gcode.tools import Tool, ToolTable

    table = ToolTable(source="<sample tools>")
    for number, words in SAMPLE_TOOLS.items():
        table.put(Tool(number, number, (0.0, 0.0, words["z"], 0.0, 0.0, 0.0), words.get("d", 0.0)))
    return table


def var_file_text(params: dict[int, float] | None = None) -> str:
    """A complete LinuxCNC parameter file for rs274 (it refuses partial ones), lengths
    given in mm converted to its inches."""
    params = params or {}
    values = {n: 0.0 for n in _VAR_NUMBERS}
    values[5220] = 1.0
    values.update(params)
    return "".join(
        f"{n}\t{values[n] / INCH if n in LENGTHS else values[n]:.9f}\n" for n in sorted(values)
    )


def tool_table_text(tools: dict[int, dict[str, float]]) -> str:
    """A tool table for rs274 from tools given in mm: {number: {"z": 10, "d": 6, ...}}."""
    lines = []
    for number, words in sorted(tools.items()):
        fields = [f"T{number}", f"P{number}"]
        for letter, value in words.items():
            v = value / INCH if letter.lower() in "xyzd" else value
            fields.append(f"{letter.upper()}{v:.9f}")
        lines.append(" ".join(fields))
    return "\n".join(lines) + "\n"


@dataclass
class Result:
    """What rs274 made of a program: its motions and, if it refused it, why and where
    (the text of the refused line, as rs274 prints it)."""

    motions: list[tuple] = field(default_factory=list)
    error: str | None = None
    error_line: str | None = None
    timed_out: bool = False


def run(program: str, params: dict[int, float] | None = None) -> tuple[list[tuple], str | None]:
    """(motions, error) for a program given as text (see :func:`run_program`)."""
    result = run_program(program, params)
    return result.motions, result.error


def run_program(
    program: str | Path,
    params: dict[int, float] | None = None,
    tools: str | None = None,
    var_text: str | None = None,
    ini: Path | None = None,
    cwd: Path | None = None,
    timeout: float = 60,
) -> Result:
    """Run rs274 on a program (text, or a file path run from its own folder, so that
    its subroutine files are found), with a parameter file, a tool table's text and an
    INI file; its motions as (kind, end, extra) in machine mm (see :func:`read`)."""
    with tempfile.TemporaryDirectory() as tmp:
        if isinstance(program, Path):
            prog, where = program.resolve(), cwd or program.resolve().parent
        else:
            prog, where = Path(tmp, "p.ngc"), cwd or Path(tmp)
            prog.write_text(program)
        var = Path(tmp, "p.var")
        var.write_text(var_text if var_text is not None else var_file_text(params))
        cmd = [RS274, "-v", str(var)]
        tbl = Path(tmp, "p.tbl")
        tbl.write_text(tools if tools is not None else tool_table_text(SAMPLE_TOOLS))
        cmd += ["-t", str(tbl)]
        if ini is not None:
            cmd += ["-i", str(ini)]
        cmd += ["-g", str(prog)]
        try:
            proc = subprocess.run(
                cmd,
                capture_output=True,
                text=True,
                errors="replace",
                timeout=timeout,
                stdin=subprocess.DEVNULL,
                cwd=where,
            )
        except subprocess.TimeoutExpired:
            return Result(timed_out=True)
    errors = [ln for ln in proc.stderr.splitlines() if ln.strip() and ln != "executing"]
    result = Result(read(proc.stdout))
    if errors:
        result.error = errors[0]
        result.error_line = errors[1] if len(errors) > 1 else None
    return result


def read(text: str) -> list[tuple]:
    """The motions of rs274's output: rapid, feed (extra: feed mm/min), arc (extra:
    (plane, centre a, centre b, rotation)), dwell (extra: seconds), probe, curve (a
    NURBS, whose points rs274 does not print), message (extra: text), tool_offset
    (extra: (x, y, z) mm)."""
    unit = 1.0
    g5x = [0.0] * 6
    g92 = [0.0] * 6
    rot = 0.0
    feed = 0.0
    plane = "XY"
    out: list[tuple] = []
    for line in text.splitlines():
        m = _CALL.match(line)
        if not m:
            continue
        name, args = m.group(1), m.group(2)
        if name == "MESSAGE":
            out.append(("message", None, args[1:-1]))  # rs274 quotes it: MESSAGE("text")
            continue
        nums = (
            [float(v) for v in re.findall(r"-?\d+\.\d+|-?\d+", args)] if name != "COMMENT" else []
        )

        def machine(p, g5x=g5x, g92=g92, rot=rot, unit=unit):
            q = [(p[k] + g92[k]) * (unit if k < 3 else 1.0) for k in range(6)]
            if rot:
                c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
                q[0], q[1] = c * q[0] - s * q[1], s * q[0] + c * q[1]
            return tuple(q[k] + g5x[k] * (unit if k < 3 else 1.0) for k in range(6))

        if name == "USE_LENGTH_UNITS":
            unit = INCH if "INCHES" in args else 1.0
        elif name == "SET_G5X_OFFSET":
            g5x = nums[1:7]
        elif name == "SET_G92_OFFSET":
            g92 = nums[:6]
        elif name == "SET_XY_ROTATION":
            rot = nums[0]
        elif name == "USE_TOOL_LENGTH_OFFSET":
            out.append(("tool_offset", None, tuple(v * unit for v in nums[:3])))
        elif name == "SET_FEED_RATE":
            feed = nums[0] * unit
        elif name == "SELECT_PLANE":
            plane = {"XY": "XY", "XZ": "ZX", "YZ": "YZ"}.get(args.split("_")[-1], "?")
        elif name == "STRAIGHT_TRAVERSE":
            out.append(("rapid", machine(nums[:6]), None))
        elif name == "STRAIGHT_FEED" or name == "STRAIGHT_PROBE":
            out.append(("feed", machine(nums[:6]), feed))
        elif name == "DWELL":
            out.append(("dwell", None, nums[0]))
        elif name == "NURBS_FEED":
            out.append(("curve", None, None))
        elif name == "ARC_FEED":
            e1, e2, c1, c2, turn, axis_end, a, b, c = nums[:9]
            idx = {"XY": (0, 1, 2), "ZX": (2, 0, 1), "YZ": (1, 2, 0)}[plane]
            p = [0.0] * 6
            p[idx[0]], p[idx[1]], p[idx[2]], p[3], p[4], p[5] = e1, e2, axis_end, a, b, c
            cen = [0.0] * 6
            cen[idx[0]], cen[idx[1]] = c1, c2
            cm = machine(cen)
            out.append(("arc", machine(p), (plane, cm[idx[0]], cm[idx[1]], int(turn))))
    return out
