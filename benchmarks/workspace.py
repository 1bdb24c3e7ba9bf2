"""The workspace map's speed, against one `hexapod post` of the demo and the IK benchmark.

Run: python benchmarks/workspace.py [--repeat 3]
Prints, each the best of --repeat, in the same run: one `hexapod post` of the demo
program (a command, start-up included), the default map as a command (`hexapod
workspace --tilt-steps 0`) and in-process, and the dexterous curve with 10 tilt
steps in-process; their ratios (goals: map ≤ 20× the post, curve ≤ 10× the map);
and the limit evaluations per second reached (a point at one orientation: six legs'
lengths, both joint cones, 15 leg gaps and the condition number), beside the
IK-only poses per second of benchmarks/ik.py.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--repeat", type=int, default=3)
args = parser.parse_args()

from postproc import machine  # noqa: E402
from postproc.workspace import dexterous, workspace  # noqa: E402

HERE = Path(__file__).resolve().parent


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def command(*argv: str) -> None:
    subprocess.run(["hexapod", *argv], check=True, capture_output=True)


m = machine.load("paper")
workspace(m, cells=16, tilt_steps=1)  # compiled before anything is timed
with tempfile.TemporaryDirectory() as tmp:
    command("post", "-o", f"{tmp}/l.npy")
    t_post = best(lambda: command("post", "-o", f"{tmp}/l.npy"), args.repeat)
t_cmd = best(lambda: command("workspace", "--tilt-steps", "0", "--json"), args.repeat)
maps = []
t_map = best(lambda: maps.append(workspace(m, dexterous=False)), args.repeat)
w = maps[-1]
curves = []
t_curve = best(
    lambda: curves.append(
        dexterous.curve(m, w.orientation_deg, 0.0, w.grid, w.inside, 10, w.tolerance)
    ),
    args.repeat,
)
d = curves[-1]
print(f"hexapod post (demo)     : {t_post:7.2f} s")
print(f"hexapod workspace       : {t_cmd:7.2f} s  ({t_cmd / t_post:.1f}x the post; goal <= 20x)")
print(
    f"map in-process          : {t_map:7.2f} s  ({w.evaluations:,} evaluations, "
    f"{w.evaluations / t_map / 1e6:.2f} M/s; volume {w.volume / 1e6:.3f} L)"
)
print(
    f"dexterous curve, 10 steps: {t_curve:6.2f} s  ({t_curve / t_map:.1f}x the map; goal <= 10x; "
    f"{d.evaluations / t_curve / 1e6:.2f} M evaluations/s; null at {d.null_tilt_deg:.2f} deg)"
)
ik = subprocess.run(
    [sys.executable, str(HERE / "ik.py"), "--n", "1000000", "--repeat", "2"],
    check=True, capture_output=True, text=True,
).stdout  # fmt: skip
print(
    "benchmarks/ik.py        :",
    next(line for line in ik.splitlines() if line.startswith("inverse")),
)
