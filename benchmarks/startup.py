"""Start-up: `hexapod post` (the demo) on a cold kernel cache, then warm, and the warm-up.

Run: python benchmarks/startup.py [--runs 3]
Each cold run gets an empty NUMBA_CACHE_DIR, as a fresh install has; the warm runs
reuse the cache the first cold run left. Prints the seconds of each, the first run
over the median warm run (the goal: at most 6x) and each later run over it (at most
1.5x), and what `hexapod warmup` takes on a cold cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(args: list[str], cache: Path, out: Path) -> float:
    """Seconds of one ``hexapod`` command with ``cache`` as numba's cache folder."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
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
    ap.add_argument("--runs", type=int, default=3, help="warm runs after the cold one")
    args = ap.parse_args()
    post = ["post", "-o", "legs.npy"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cache = out / "cache"
        first = timed(post, cache, out)
        warm = [timed(post, cache, out) for _ in range(args.runs)]
        median = sorted(warm)[len(warm) // 2]
        warmup = timed(["warmup"], out / "cache-warmup", out)
        after = timed(post, out / "cache-warmup", out)
    print(f"hexapod-post start-up, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    print(f"hexapod post, first run on a cold cache: {first:.2f} s")
    print(f"warm runs: {', '.join(f'{t:.2f}' for t in warm)} s (median {median:.2f} s)")
    print(f"first / warm: {first / median:.1f}x (goal: at most 6x)")
    print(f"later runs / warm: at most {max(warm) / median:.2f}x (goal: at most 1.5x)")
    print(f"hexapod warmup on a cold cache: {warmup:.2f} s; the post after it: {after:.2f} s")


if __name__ == "__main__":
    main()
