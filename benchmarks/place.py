"""`hexapod place` against one `hexapod post` of the same program (goal: at most 5x).

Run: python benchmarks/place.py [--lines 100000]
Times both commands in fresh processes on the demo, on a program that tilts ±20°
off centre (it fits only once placed) and on a generated CAM-like program (the
one benchmarks/post.py uses), and prints the ratio, the placements tried and the
least margin found.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from post import write_program

TILT = "G21 G90 G94\nG0 X70 Y40 Z50\nG1 A20 F600\nG1 A-20\nG1 A0 B20\nG1 B-20\nG1 B0\nM2\n"


def timed(args: list[str]) -> tuple[float, str]:
    t = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "postproc.cli", *args], capture_output=True, text=True
    )
    return time.perf_counter() - t, proc.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=100_000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tilt = Path(tmp, "tilt.ngc")
        tilt.write_text(TILT)
        cam = Path(tmp, "cam.ngc")
        write_program(cam, args.lines)
        demo = Path(__file__).parents[1] / "postproc" / "demo" / "pocket.ngc"
        for name, prog in (("demo", demo), ("tilt", tilt), (f"CAM {args.lines:,} lines", cam)):
            post, _ = timed(["post", str(prog), "-o", str(Path(tmp, "legs.npy"))])
            place, out = timed(["place", str(prog), "--json"])
            r = json.loads(out)
            print(
                f"{name}: post {post:.2f} s, place {place:.2f} s = {place / post:.2f}x; "
                f"{r['evaluations']:,} placements tried; fits {r['fits']}, least margin "
                f"{100 * r['margins'][r['binding']]:.1f} % ({r['binding']}), where it stands "
                f"{100 * r['unplaced_margin']:.1f} %"
            )


if __name__ == "__main__":
    main()
