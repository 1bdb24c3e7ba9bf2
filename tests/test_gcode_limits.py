"""Programs come from strangers: loops and recursion end, at their line, in bounded time.

The bounds of time here are generous multiples of what was measured (a 2-line loop
runs its 200 k blocks in about half a second): they catch a hang, not a slow machine.
"""

from __future__ import annotations

import subprocess
import sys
import time
from typing import Any

import pytest

from postproc.gcode import GCodeError, parse_text
from postproc.gcode.budget import FULL_COST, JUMP_COST, MAX_WORK
from postproc.gcode.control import MAX_CALL_LEVEL


def hexapod(
    *args: str, timeout: float = 120.0, **popen: Any
) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``hexapod ARGS`` as its own process (``popen``: more of subprocess.run's
    arguments): its result and wall time."""
    t = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "postproc.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        **popen,
    )
    return out, time.monotonic() - t


@pytest.mark.parametrize(
    ("command", "program", "line"),
    [
        ("parse", "o1 while [1]\no1 endwhile\nM2\n", 1),
        ("parse", "G21 F100\no7 do\nG1 X1\nG1 X0\no7 while [1]\nM2\n", 2),
        ("parse", "G21\n#1 = 0\no2 while [#1 GE 0]\n#1 = [#1 + 1]\no2 endwhile\nM2\n", 3),
        ("post", "G21 F3000\no1 while [1]\nG1 X1\nG1 X0\no1 endwhile\nM2\n", 2),
    ],
)
def test_a_loop_bomb_ends_with_exit_2_at_its_loop(tmp_path, command, program, line):
    path = tmp_path / "bomb.ngc"
    path.write_text(program)
    out, seconds = hexapod(command, str(path), "--max-blocks", "200000")
    assert out.returncode == 2, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{path}:{line}:"), last
    assert "work budget used up: 200,000 units" in last and "--max-blocks" in last
    assert "Traceback" not in out.stderr
    assert seconds < 60


def test_a_recursion_bomb_ends_at_the_call_too_deep(tmp_path):
    path = tmp_path / "recurse.ngc"
    path.write_text("G21\no<r> sub\no<r> call\no<r> endsub\no<r> call\nM2\n")
    out, seconds = hexapod("parse", str(path))
    assert out.returncode == 2
    assert out.stderr.strip().startswith(f"{path}:3:"), out.stderr
    assert "Too many subroutine levels" in out.stderr
    assert seconds < 60


def test_calls_nest_as_deep_as_linuxcnc_allows_and_no_deeper():
    def nested(depth: int) -> str:
        subs = "".join(
            f"o<s{k}> sub\n"
            + (f"o<s{k + 1}> call\n" if k + 1 < depth else "G0 X1\n")
            + f"o<s{k}> endsub\n"
            for k in range(depth)
        )
        return f"G21\n{subs}o<s0> call\nM2\n"

    ok = [m for m in parse_text(nested(MAX_CALL_LEVEL - 1)) if m.kind == "rapid"]
    assert len(ok) == 1
    with pytest.raises(GCodeError) as err:
        list(parse_text(nested(MAX_CALL_LEVEL)))
    assert err.value.message == "Too many subroutine levels"


def test_the_budget_counts_blocks_run_again_and_not_the_program_itself():
    loop = "G21\n#1 = 0\no1 while [#1 LT 10]\n#1 = [#1 + 1]\no1 endwhile\nM2\n"
    # ten passes of the three loop lines after the first reading, and the last test,
    # and the ten jumps back from the endwhile; the lines read again that take the
    # full way (until their plans are made) cost FULL_COST more each
    least = 3 * 10 + 10 * JUMP_COST
    most = least + 3 * 10 * FULL_COST

    def runs(budget: int) -> bool:
        try:
            list(parse_text(loop, max_blocks=budget))
        except GCodeError:
            return False
        return True

    low, high = least - 1, most
    assert not runs(low) and runs(high)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if runs(mid) else (mid, high)
    with pytest.raises(GCodeError) as err:
        list(parse_text(loop, max_blocks=low))
    assert f"work budget used up: {low} units" in err.value.message
    assert (err.value.line, "reached line 5") == (3, err.value.message[-15:-1])
    plain = "G21\n" + "G0 X1\nG0 X2\n" * 1000 + "M2\n"
    assert len(list(parse_text(plain, max_blocks=1))) == 2001  # a long program is no loop
    assert MAX_WORK == 10_000_000
