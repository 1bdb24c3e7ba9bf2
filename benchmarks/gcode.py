"""G-code front-end throughput: lines/s of parse_file to canonical moves, and peak memory.

Run: python benchmarks/gcode.py [--lines 200000] [--big 2000000] [--baseline DIR]
Generates a program (85 % G1 XYZF, 15 % G2/G3 with IJ, a continuous toolpath
with 4-decimal coordinates as CAM writes them), times parse_file over it and
prints the peak RSS of a fresh process parsing 200 k and 2 M lines. When
pygcode is importable, it times pygcode on a slice of the same program.

The same 60 k moves written plainly, with N-numbers and CAM-style, in process; how
long the default work budget takes to end four programs that never end; and,
where ../shared/corpus is beside the checkout, the eight largest real programs that
rs274 reads, ``hexapod parse`` against ``rs274 -g``.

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

STYLES = ("plain", "numbered", "cam")
"""How write_program spells the same moves: ``G1 X.. F..``; the same with N-numbers
(``N10 G1 X..``); as CAM posts write them (N-numbers, ``G01``, motion without a G word
while it stays, ``F1200.``, a comment at the end of some lines)."""


def write_program(path: Path, lines: int, seed: int = 1, style: str = "plain") -> None:
    """A valid program: feeds and arcs that chain end to start, spelled in ``style``."""
    rng = random.Random(seed)
    x = y = 0.0
    z = -1.0
    last = None  # the motion word in force (CAM style leaves it out while it stays)
    with path.open("w") as f:
        f.write("G21 G90 G17 G94\nG0 X0 Y0 Z5\nG1 Z-1 F300\n")
        for k in range(lines - 4):
            if rng.random() < 0.85:
                x = min(max(x + rng.uniform(-2, 2), -60), 60)
                y = min(max(y + rng.uniform(-2, 2), -60), 60)
                z = min(max(z + rng.uniform(-0.1, 0.1), -5), 0)
                g, words = 1, f"X{x:.4f} Y{y:.4f} Z{z:.4f} F{rng.randint(200, 1500)}"
            else:
                i, j = rng.uniform(-3, 3), rng.uniform(-3, 3)
                cx, cy = x + i, y + j
                r = math.hypot(i, j)
                ccw = rng.random() < 0.5
                start = math.atan2(-j, -i)
                sweep = rng.uniform(0.2, 2.5) * (1 if ccw else -1)
                x, y = cx + r * math.cos(start + sweep), cy + r * math.sin(start + sweep)
                g, words = (3 if ccw else 2), f"X{x:.4f} Y{y:.4f} I{i:.4f} J{j:.4f}"
            if style == "plain":
                f.write(f"G{g} {words}\n")
            elif style == "numbered":
                f.write(f"N{10 * (k + 1)} G{g} {words}\n")
            else:
                head = "" if g == last else f"G0{g} "
                if " F" in words:
                    words += "."
                tail = " (finish)" if k % 7 == 0 else ""
                f.write(f"N{10 * (k + 1)} {head}{words}{tail}\n")
            last = g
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
seconds the parse took (the import of postproc.gcode excluded; where the compiled
reader loads at the first chunk of lines, as it does now, that load is inside)."""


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
        a, b, r = paired(ours, then, runs)
        print(
            f"parse_file process, 300k plain lines: {a:.3f} s here, {b:.3f} s at {baseline} "
            f"(wall, imports included): {r:.3f}x"
        )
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


WILD = Path(__file__).resolve().parents[2] / "shared" / "corpus" / "gcode-wild"
"""Real programs from public repositories (../shared/corpus beside the checkout)."""
LARGEST = (
    "SergeyPopovGit__CNC/ARM_KSB/BackFastening_2_OutCut.nc",
    "CauldronDevelopmentLLC__CAMotics/examples/tiger/tiger.nc",
    "winder__Universal-G-Code-Sender/test_files/rotation.ngc",
    "cncjs__cncjs/examples/gcode/tball/tball-pocket.gcode",
    "CauldronDevelopmentLLC__CAMotics/examples/cameo/cameo.nc",
    "jbeuckm__PG328/eagle/vco_pots.bot.etch.nc",
    "pcb2gcode__pcb2gcode/testing/gerbv_example/D1MiniGSR/expected/front.ngc",
    "CauldronDevelopmentLLC__CAMotics/examples/flower_mold/flower_mold.nc",
)
"""The eight largest wild programs that rs274 reads to the end."""


def wild(tmp: str, runs: int) -> None:
    """Each of the largest wild programs: a whole ``hexapod parse`` process against a
    whole ``rs274 -g`` process (started together, median of the pairs), and the
    in-process parse_file time against rs274's whole process."""
    import shutil

    rs274 = shutil.which("rs274")
    if not WILD.is_dir() or rs274 is None:
        why = "no wild corpus at " + str(WILD) if not WILD.is_dir() else "rs274 not installed"
        print(f"wild corpus: skipped ({why})")
        return
    var = Path(tmp, "w.var")
    var.write_text("5220\t1.000000\n")
    tbl = Path(tmp, "w.tbl")
    tbl.write_text("".join(f"T{t} P{t}\n" for t in range(1, 100)))
    hexapod = [sys.executable, "-m", "postproc.cli", "parse"]
    for rel in LARGEST:
        path = WILD / rel
        if not path.exists():
            print(f"{rel}: absent")
            continue
        mine = [*hexapod, str(path)]
        theirs = [rs274, "-v", str(var), "-t", str(tbl), "-g", str(path)]
        a, b, r = paired(mine, theirs, runs)
        inner = min(time_parse(path)[0] for _ in range(3))
        print(
            f"{path.name}: hexapod parse {a:.2f} s, rs274 -g {b:.2f} s: {r:.2f}x; "
            f"parse_file in process {inner:.2f} s: {inner / b:.2f}x rs274"
        )


BOMBS = {
    "while [1]": "o1 while [1]\no1 endwhile\nM2\n",
    "M99 alone": "M99\n",
    "G81 L10000 in a loop": (
        "G17 G91 G0 Z10\no1 while [1]\nG81 X1 Y0 Z-1 R1 L10000 F100\no1 endwhile\nM2\n"
    ),
    "(PRINT) in a loop": "o1 repeat [1000000]\n(PRINT,hello)\no1 endrepeat\nM2\n",
}
"""Programs that never end (or end late): the default budget must end each."""


def bombs() -> None:
    """How long the default work budget takes to end each bomb, in process."""
    from postproc.gcode import GCodeError, parse_text

    for name, text in BOMBS.items():
        t = time.perf_counter()
        try:
            for _ in parse_text(text):
                pass
            verdict = "ran to its end"
        except GCodeError as exc:
            verdict = f"refused at line {exc.line}"
        print(f"bomb {name}: {verdict} after {time.perf_counter() - t:.1f} s")


def styles(tmp: str, lines: int, runs: int = 3) -> None:
    """In process: the same moves spelled plainly, with N-numbers and CAM-style."""
    seconds = {}
    for style in STYLES:
        path = Path(tmp, f"{style}.ngc")
        write_program(path, lines, seed=3, style=style)
        seconds[style] = min(time_parse(path)[0] for _ in range(runs))
    for style in STYLES:
        print(
            f"parse_file {lines // 1000}k {style} lines: {seconds[style]:.3f} s, "
            f"{seconds[style] / seconds['plain']:.2f}x plain"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=200_000)
    ap.add_argument("--big", type=int, default=2_000_000)
    ap.add_argument("--baseline", metavar="DIR", help="a checkout of an earlier revision")
    ap.add_argument("--runs", type=int, default=5, help="pairs of the side-by-side runs")
    ap.add_argument(
        "--only", choices=("styles", "bombs", "side", "wild"), help="print one part alone"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.only is not None:
            part = {
                "styles": lambda: styles(tmp, 60_000),
                "bombs": bombs,
                "side": lambda: side_by_side(tmp, args.baseline, args.runs),
                "wild": lambda: wild(tmp, 3),
            }
            part[args.only]()
            return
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
        styles(tmp, 60_000)
        bombs()
        side_by_side(tmp, args.baseline, args.runs)
        wild(tmp, 3)


if __name__ == "__main__":
    main()
