"""G-code front-end throughput: lines/s of parse_file to canonical moves, and peak memory.

Run: python benchmarks/gcode.py [--lines 200000] [--big 2000000] [--baseline DIR]
Generates a program (85 % G1 XYZF, 15 % G2/G3 with IJ, a continuous toolpath
with 4-decimal coordinates as CAM writes them), times parse_file over it and
prints the peak RSS of a fresh process parsing 200 k and 2 M lines. When
pygcode is importable, it times pygcode on a slice of the same program.

Side by side (each pair started together, one process per core, the median of the
pairs' ratios quoted, so a drifting machine speed cancels): with ``--baseline DIR``
(a checkout of an earlier revision) parse_file here against parse_file there on the
same 300 k plain lines; where LinuxCNC's ``rs274`` is installed, a whole ``parse_file``
process against a whole ``rs274 -g`` process on those lines, and on a loop-heavy
program (a ``while`` of 200 k iterations computing X and Y with SIN/COS and moving to
them).
"""

from __future__ import annotations

import argparse
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def write_program(path: Path, lines: int, seed: int = 1) -> None:
    """A valid program: feeds and arcs that chain end to start."""
    rng = random.Random(seed)
    x = y = 0.0
    z = -1.0
    with path.open("w") as f:
        f.write("G21 G90 G17 G94\nG0 X0 Y0 Z5\nG1 Z-1 F300\n")
        for _ in range(lines - 4):
            if rng.random() < 0.85:
                x = min(max(x + rng.uniform(-2, 2), -60), 60)
                y = min(max(y + rng.uniform(-2, 2), -60), 60)
                z = min(max(z + rng.uniform(-0.1, 0.1), -5), 0)
                f.write(f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f} F{rng.randint(200, 1500)}\n")
            else:
                i, j = rng.uniform(-3, 3), rng.uniform(-3, 3)
                cx, cy = x + i, y + j
                r = math.hypot(i, j)
                ccw = rng.random() < 0.5
                start = math.atan2(-j, -i)
                sweep = rng.uniform(0.2, 2.5) * (1 if ccw else -1)
                x, y = cx + r * math.cos(start + sweep), cy + r * math.sin(start + sweep)
                f.write(f"G{3 if ccw else 2} X{x:.4f} Y{y:.4f} I{i:.4f} J{j:.4f}\n")
        f.write("M2\n")


def time_parse(path: Path) -> tuple[float, int]:
    from postproc.gcode import parse_file

    t = time.perf_counter()
    moves = 0
    for _ in parse_file(path):
        moves += 1
    return time.perf_counter() - t, moves


def peak_rss_mb(path: Path) -> float:
    """Peak RSS of a fresh interpreter that parses ``path`` to the end."""
    code = (
        "import resource, sys\n"
        "from postproc.gcode import parse_file\n"
        "for _ in parse_file(sys.argv[1]): pass\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    return int(out.stdout.strip()) / 1024.0


def time_pygcode(path: Path, limit: int) -> float | None:
    try:
        from pygcode import Line, Machine
    except ImportError:
        return None
    machine = Machine()
    with path.open() as f:
        lines = [next(f) for _ in range(limit)]
    t = time.perf_counter()
    for text in lines:
        machine.process_block(Line(text).block)
    return limit / (time.perf_counter() - t)


LOOP = """G21 G90 G17 F1000
#<i> = 0
o100 while [#<i> LT {n}]
  #<x> = [50 * COS[#<i> * 0.01]]
  #<y> = [50 * SIN[#<i> * 0.01]]
  G1 X#<x> Y#<y>
  #<i> = [#<i> + 1]
o100 endwhile
M2
"""
PARSE = (
    "import sys, time\n"
    "sys.path.insert(0, sys.argv[2])\n"
    "from postproc.gcode import parse_file\n"
    "t = time.perf_counter()\n"
    "for _ in parse_file(sys.argv[1]): pass\n"
    "print(time.perf_counter() - t)\n"
)
"""A fresh process that parses argv[1] with the postproc found in argv[2] and prints the
seconds the parse took (its import excluded)."""


def _median(values: list[float]) -> float:
    v = sorted(values)
    return v[len(v) // 2]


def paired(a: list[str], b: list[str], runs: int, inner: bool = False) -> tuple:
    """(median A s, median B s, median A/B) over runs of A and B started together, one
    per core, so both see the same moment of a machine whose speed drifts; ``inner``
    takes each process's own printed figure, else its wall time."""
    for cmd in (a, b):  # warm: compiled kernels cached, files in the page cache
        subprocess.run(cmd, capture_output=True, check=False)

    def one(cmd: list[str]) -> float:
        t = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t
        return float(out.stdout.strip().splitlines()[-1]) if inner else wall

    ta, tb, ratio = [], [], []
    with ThreadPoolExecutor(2) as pool:
        for _ in range(runs):
            x, y = pool.map(one, (a, b))
            ta.append(x)
            tb.append(y)
            ratio.append(x / y)
    return _median(ta), _median(tb), _median(ratio)


def side_by_side(tmp: str, baseline: str | None, runs: int) -> None:
    """The comparisons with an earlier revision and with rs274 (see the module doc)."""
    import shutil

    here = str(Path(__file__).resolve().parents[1])
    plain = Path(tmp, "plain300k.ngc")
    write_program(plain, 300_000, seed=7)
    ours = [sys.executable, "-c", PARSE, str(plain), here]
    if baseline:
        then = [sys.executable, "-c", PARSE, str(plain), baseline]
        a, b, r = paired(ours, then, runs, inner=True)
        print(f"parse_file 300k plain lines: {a:.3f} s here, {b:.3f} s at {baseline}: {r:.3f}x")
    rs274 = shutil.which("rs274")
    if rs274 is None:
        print("rs274: not installed (apt-get install linuxcnc-uspace to compare)")
        return
    var = Path(tmp, "p.var")
    var.write_text("5220\t1.000000\n")
    tbl = Path(tmp, "p.tbl")
    tbl.write_text("T1 P1\n")
    loop = Path(tmp, "loop.ngc")
    loop.write_text(LOOP.format(n=200_000))
    for name, path in (("300k plain lines", plain), ("while loop, 200k iterations", loop)):
        mine = [sys.executable, "-c", PARSE, str(path), here]
        theirs = [rs274, "-v", str(var), "-t", str(tbl), "-g", str(path)]
        a, b, r = paired(mine, theirs, runs)
        print(f"{name}: parse_file process {a:.2f} s, rs274 -g {b:.2f} s (wall): {r:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=200_000)
    ap.add_argument("--big", type=int, default=2_000_000)
    ap.add_argument("--baseline", metavar="DIR", help="a checkout of an earlier revision")
    ap.add_argument("--runs", type=int, default=5, help="pairs of the side-by-side runs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        small, big = Path(tmp, "small.ngc"), Path(tmp, "big.ngc")
        write_program(small, args.lines)
        write_program(big, args.big)
        best = min(time_parse(small)[0] for _ in range(3))
        _, moves = time_parse(small)
        print(f"hexapod-post G-code benchmark, python {sys.version.split()[0]}, pid {os.getpid()}")
        print(
            f"parse_file {args.lines:,} lines -> {moves:,} moves: {args.lines / best:,.0f} lines/s"
        )
        print(f"peak RSS parsing {args.lines:,} lines: {peak_rss_mb(small):.1f} MB")
        print(f"peak RSS parsing {args.big:,} lines: {peak_rss_mb(big):.1f} MB")
        rate = time_pygcode(small, 20_000)
        if rate is None:
            print("pygcode: not importable (pip install pygcode to compare)")
        else:
            print(f"pygcode Machine.process_block: {rate:,.0f} lines/s (same program, 20k lines)")
        side_by_side(tmp, args.baseline, args.runs)


if __name__ == "__main__":
    main()
