"""Start-up: `hexapod post` (the demo) on a cold kernel cache, then warm, and the warm-up.

Run: python benchmarks/startup.py [--runs 3]
Each cold run gets an empty NUMBA_CACHE_DIR, as a fresh install has; the warm runs
reuse the cache a cold run left. Each round runs the default (helper processes compile
alongside the command), then HEXAPOD_COMPILE_HELPERS=0 (the command alone), then a
warm run, so that all three meet the same load (this machine's speed drifts by a
third within minutes). Prints the seconds of each; the median first run over the
median warm run (the goal: at most 6x), and the median of each first run over its
round's warm run; each later run over the warm median (at most 1.5x); and what
`hexapod warmup` takes on a cold cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(args: list[str], cache: Path, out: Path, helpers: str | None = None) -> float:
    """Seconds of one ``hexapod`` command with ``cache`` as numba's cache folder (and at
    most ``helpers`` compiling alongside it)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    if helpers is not None:
        env["HEXAPOD_COMPILE_HELPERS"] = helpers
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "postproc.cli", *args], env=env, capture_output=True, cwd=out
    )
    took = time.perf_counter() - t
    if done.returncode not in (0, 1):
        raise SystemExit(done.stderr.decode())
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="cold runs of each kind, and warm runs")
    args = ap.parse_args()
    post = ["post", "-o", "legs.npy"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        first, alone, warm = [], [], []
        for k in range(args.runs):  # each round: a first run of each kind, then a warm run
            first.append(timed(post, out / f"cache-{k}", out))
            alone.append(timed(post, out / f"cache-alone-{k}", out, helpers="0"))
            warm.append(timed(post, out / "cache-0", out))
        warmup = timed(["warmup"], out / "cache-warmup", out)
        after = timed(post, out / "cache-warmup", out)
    median = sorted(warm)[len(warm) // 2]
    cold = sorted(first)[len(first) // 2]
    single = sorted(alone)[len(alone) // 2]
    print(f"hexapod-post start-up, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    print(f"hexapod post, first run on a cold cache: {', '.join(f'{t:.2f}' for t in first)} s")
    print(f"  the same with no helpers: {', '.join(f'{t:.2f}' for t in alone)} s")
    print(f"warm runs: {', '.join(f'{t:.2f}' for t in warm)} s (median {median:.2f} s)")
    paired = sorted(f / w for f, w in zip(first, warm, strict=True))[len(warm) // 2]
    print(
        f"first / warm: {cold / median:.1f}x (goal: at most 6x); round by round, median "
        f"{paired:.1f}x"
    )
    print(f"  with no helpers: {single / median:.1f}x")
    print(f"later runs / warm: at most {max(warm) / median:.2f}x (goal: at most 1.5x)")
    print(f"hexapod warmup on a cold cache: {warmup:.2f} s; the post after it: {after:.2f} s")


if __name__ == "__main__":
    main()
