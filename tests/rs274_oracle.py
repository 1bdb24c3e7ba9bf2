"""Run LinuxCNC's standalone interpreter ``rs274`` and read back its canonical calls.

rs274 prints positions in program coordinates and program units, four decimals;
this turns them into machine coordinates in mm (adding back the G5x, G92 and
tool length offsets it announces), so they compare directly with postproc.canon
moves, which exclude the tool length offset.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

RS274 = shutil.which("rs274")
SKIP_REASON = (
    "LinuxCNC's rs274 is not installed (Debian package linuxcnc-uspace); "
    "the oracle cross-check runs where it is"
)

_VAR_NUMBERS = (
    list(range(5161, 5170))
    + list(range(5181, 5190))
    + list(range(5210, 5221))
    + [5201 + 20 * n + i for n in range(1, 10) for i in range(10)]
)
_CALL = re.compile(r"^\s*\d+\s+N\S*\s+([A-Z0-9_]+)\((.*)\)\s*$")


def var_file_text(params: dict[int, float] | None = None) -> str:
    """A complete LinuxCNC parameter file (rs274 refuses partial ones)."""
    params = params or {}
    values = {n: 0.0 for n in _VAR_NUMBERS}
    values[5220] = 1.0
    values.update(params)
    return "".join(f"{n}\t{values[n]:.6f}\n" for n in sorted(values))


def run(program: str, params: dict[int, float] | None = None) -> tuple[list[tuple], str | None]:
    """(motions, error) for a program: motions as (kind, end, extra) in machine mm.

    kinds: rapid, feed (extra: feed mm/min), arc (extra: (plane, centre a, centre
    b, rotation)), dwell (extra: seconds), message (extra: text).
    """
    with tempfile.TemporaryDirectory() as tmp:
        prog = Path(tmp, "p.ngc")
        prog.write_text(program)
        var = Path(tmp, "p.var")
        var.write_text(var_file_text(params))
        proc = subprocess.run(
            [RS274, "-v", str(var), "-g", str(prog)],
            capture_output=True,
            text=True,
            timeout=60,
            stdin=subprocess.DEVNULL,
        )
    errors = [ln for ln in proc.stderr.splitlines() if ln.strip() and ln != "executing"]
    return _read(proc.stdout), (errors[0] if errors else None)


def _read(text: str) -> list[tuple]:
    unit = 1.0
    g5x = [0.0] * 6
    g92 = [0.0] * 6
    tlo = [0.0] * 6
    feed = 0.0
    plane = "XY"
    out: list[tuple] = []
    for line in text.splitlines():
        m = _CALL.match(line)
        if not m:
            continue
        name, args = m.group(1), m.group(2)
        if name == "MESSAGE":
            out.append(("message", None, args.strip('"')))
            continue
        nums = (
            [float(v) for v in re.findall(r"-?\d+\.\d+|-?\d+", args)] if name != "COMMENT" else []
        )

        def machine(p, g5x=g5x, g92=g92, tlo=tlo, unit=unit):
            return tuple(
                (p[k] + g5x[k] + g92[k] + tlo[k]) * (unit if k < 3 else 1.0) for k in range(6)
            )

        if name == "USE_LENGTH_UNITS":
            unit = 25.4 if "INCHES" in args else 1.0
        elif name == "SET_G5X_OFFSET":
            g5x = nums[1:7]
        elif name == "SET_G92_OFFSET":
            g92 = nums[:6]
        elif name == "USE_TOOL_LENGTH_OFFSET":
            tlo = nums[:6]
        elif name == "SET_FEED_RATE":
            feed = nums[0] * unit
        elif name == "SELECT_PLANE":
            plane = {"XY": "XY", "XZ": "ZX", "YZ": "YZ"}.get(args.split("_")[-1], "?")
        elif name == "STRAIGHT_TRAVERSE":
            out.append(("rapid", machine(nums[:6]), None))
        elif name == "STRAIGHT_FEED":
            out.append(("feed", machine(nums[:6]), feed))
        elif name == "DWELL":
            out.append(("dwell", None, nums[0]))
        elif name == "ARC_FEED":
            e1, e2, c1, c2, rot, axis_end, a, b, c = nums[:9]
            idx = {"XY": (0, 1, 2), "ZX": (2, 0, 1), "YZ": (1, 2, 0)}[plane]
            p = [0.0] * 6
            p[idx[0]], p[idx[1]], p[idx[2]], p[3], p[4], p[5] = e1, e2, axis_end, a, b, c
            cen = [0.0] * 6
            cen[idx[0]], cen[idx[1]] = c1, c2
            cm = machine(cen)
            out.append(("arc", machine(p), (plane, cm[idx[0]], cm[idx[1]], int(rot))))
    return out
