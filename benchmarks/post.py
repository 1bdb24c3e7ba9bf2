"""End-to-end throughput of `hexapod post` on a generated 3-axis program.

Run: python benchmarks/post.py [--lines 1000000] [--small 100000]
Generates a smooth toolpath of short G1/G2/G3 moves (CAM-like: 0.3-0.7 mm, the
heading turning a little at each move, mixed feeds, G64 P0.01), runs
`hexapod post PROGRAM -o legs.npy` in a fresh process, and prints lines/s,
samples/s and peak RSS for a small and a large program (peak RSS should not grow
with length), beside the time `postproc.gcode.parse_file` alone takes on the same
file. Then the planner's time per sample beside toppra's on the same path (the
leg lengths along the first moves of the program, at the same rate and limits).
"""

from __future__ import annotations

import argparse
import math
import random
import subprocess
import sys
import tempfile
from pathlib import Path


def write_program(path: Path, lines: int, seed: int = 2) -> dict[str, float]:
    """A valid program in the paper bed's workspace; returns its mean move length and feed."""
    rng = random.Random(seed)
    x, y, z = 0.0, 0.0, 48.0
    heading = 0.0
    total_len = 0.0
    total_feed = 0.0
    moves = 0
    with path.open("w") as f:
        f.write("G21 G90 G17 G94 G64 P0.01\nG0 X0 Y0 Z52\nG1 Z48 F300\n")
        for _ in range(lines - 4):
            feed = rng.choice((600, 900, 1200, 1500, 1800))
            if abs(x) > 35 or abs(y) > 35:  # steer back towards the middle
                heading = math.atan2(-y, -x) + rng.uniform(-0.3, 0.3)
            if rng.random() < 0.85:
                step = rng.uniform(0.3, 0.7)
                heading += rng.uniform(-0.25, 0.25)
                x += step * math.cos(heading)
                y += step * math.sin(heading)
                z = min(max(z + rng.uniform(-0.02, 0.02), 45.0), 50.0)
                f.write(f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f} F{feed}\n")
                total_len += step
            else:
                radius = rng.uniform(2.0, 8.0)
                ccw = rng.random() < 0.5
                side = heading + (math.pi / 2 if ccw else -math.pi / 2)
                cx, cy = x + radius * math.cos(side), y + radius * math.sin(side)
                sweep = rng.uniform(0.3, 0.7) / radius
                start = math.atan2(y - cy, x - cx)
                end = start + (sweep if ccw else -sweep)
                nx, ny = cx + radius * math.cos(end), cy + radius * math.sin(end)
                f.write(
                    f"G{3 if ccw else 2} X{nx:.4f} Y{ny:.4f} I{cx - x:.4f} J{cy - y:.4f} F{feed}\n"
                )
                heading += sweep if ccw else -sweep
                x, y = nx, ny
                total_len += radius * sweep
            total_feed += feed
            moves += 1
        f.write("M2\n")
    return {"mean_move_mm": total_len / moves, "mean_feed_mm_min": total_feed / moves}


def run_post(program: Path, out: Path) -> dict[str, float]:
    code = (
        "import resource, sys, time\n"
        "from postproc.cli.main import main\n"
        "t = time.perf_counter()\n"
        "rc = main(['post', sys.argv[1], '-o', sys.argv[2], '--report', sys.argv[2] + '.json'])\n"
        "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, rc)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(program), str(out)], capture_output=True, text=True
    )
    last = proc.stdout.strip().splitlines()[-1].split()
    import json

    report = json.loads(Path(str(out) + ".json").read_text())
    return {
        "seconds": float(last[0]),
        "rss_mb": int(last[1]) / 1024,
        "rc": int(last[2]),
        "samples": report["samples"],
        "duration_s": report["duration_s"],
    }


def run_parse(program: Path) -> float:
    """Seconds parse_file takes over the program, in a fresh process."""
    code = (
        "import sys, time\n"
        "from postproc.gcode import parse_file\n"
        "t = time.perf_counter()\n"
        "for _ in parse_file(sys.argv[1]): pass\n"
        "print(time.perf_counter() - t)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(program)], capture_output=True, text=True
    )
    return float(proc.stdout.split()[-1])


def beside_toppra(program: Path, moves: int = 2000) -> None:
    """The planner and toppra on the same path (leg lengths along the program's first
    moves): seconds per output sample of each, at the machine's rate."""
    import time

    import numpy as np

    try:
        import toppra as ta
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        print("toppra not installed (pip install toppra): no comparison")
        return
    from postproc import machine
    from postproc.gcode import parse_text
    from postproc.machine import posemap
    from postproc.motion.trajectory import Planner
    from postproc.pipeline import map_block

    m = machine.load("paper")
    text = "".join(program.read_text().splitlines(keepends=True)[: moves + 3]) + "M2\n"
    start = posemap.home_position(m)
    list(Planner(m, start=start).samples(parse_text(text, position=start)))  # compile, warm
    t = time.perf_counter()
    planner = Planner(m, start=start)
    pos = np.concatenate([b.pos for b in planner.samples(parse_text(text, position=start))])
    ours = time.perf_counter() - t
    n = len(pos)
    # toppra on the planned path's leg lengths, by path length, with the same leg limits
    pts = np.concatenate([pos[::4], pos[-1:]])  # every 4th sample: a spline toppra can fit
    step = np.linalg.norm(np.diff(pts[:, :3], axis=0), axis=1)
    keep = np.concatenate([[True], step > 1e-6])
    ss = np.concatenate([[0.0], np.cumsum(step)])[keep]
    legs = map_block(m, pts[keep])[2].T
    lim = m.spec.legs
    t = time.perf_counter()
    path = ta.SplineInterpolator(ss, legs)
    cons = [
        constraint.JointVelocityConstraint(
            np.array([[-lim.max_speed_mm_s, lim.max_speed_mm_s]] * 6)
        ),
        constraint.JointAccelerationConstraint(
            np.array([[-lim.max_accel_mm_s2, lim.max_accel_mm_s2]] * 6)
        ),
    ]
    grid = np.linspace(0, ss[-1], max(len(ss) // 4, 100))
    traj = algo.TOPPRA(cons, path, gridpoints=grid).compute_trajectory(0, 0)
    if traj is None:
        print("toppra found no parameterisation of the path: no comparison")
        return
    samples = traj(np.arange(0, traj.duration, planner.dt))
    theirs = time.perf_counter() - t
    print(
        f"{moves} moves, {n:,} samples: planner {ours / n * 1e6:.2f} us/sample "
        f"(blends, legs, feeds, axes), toppra {theirs / len(samples) * 1e6:.2f} us/sample "
        f"(legs only, {len(grid)} grid points, on the planner's path)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--small", type=int, default=100_000)
    args = ap.parse_args()
    print(f"hexapod-post end-to-end benchmark, python {sys.version.split()[0]}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (args.small, args.lines):
            prog = Path(tmp, f"p{n}.ngc")
            info = write_program(prog, n)
            parse = run_parse(prog)
            r = run_post(prog, Path(tmp, f"legs{n}.npy"))
            print(
                f"{n:>9,} lines (mean move {info['mean_move_mm']:.2f} mm at "
                f"{info['mean_feed_mm_min']:.0f} mm/min; {r['duration_s']:.0f} s of motion): "
                f"{r['seconds']:.2f} s, {n / r['seconds']:,.0f} lines/s, "
                f"{r['samples'] / r['seconds']:,.0f} samples/s ({r['samples']:,} samples), "
                f"peak RSS {r['rss_mb']:.0f} MB, exit {r['rc']}; parse_file alone "
                f"{parse:.2f} s: post is {r['seconds'] / parse:.2f}x"
            )
        beside_toppra(Path(tmp, f"p{args.small}.ngc"))


if __name__ == "__main__":
    main()
