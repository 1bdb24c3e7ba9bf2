"""``hexapod warmup``: compile every kernel once, so that no later command waits for it.

Each package contributes what warms its own kernels through the ``hexapod.warmup``
entry-point group (see pyproject.toml), as it contributes its subcommands; they run
side by side, a process each, so a machine with idle cores compiles in parallel.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any


def register_warmup(sub: argparse._SubParsersAction) -> None:
    """Adds ``hexapod warmup``."""
    p = sub.add_parser(
        "warmup",
        help="compile every kernel once (after an install, in a Dockerfile's build step)",
        description="Compile the kernels every command uses and keep them in numba's cache "
        "(beside the package, or in the user's cache folder where the package is read-only), "
        "so the first real job starts at once. A command that finds them missing compiles "
        "them itself, and says so.",
    )
    p.add_argument(
        "--portable",
        action="store_true",
        help="compile for numba's generic CPU, so that the cache loads on any machine of the "
        "same architecture (an image or a package built once): processes that find the "
        "cache marked so compile for that CPU too",
    )
    p.add_argument(
        "--record-kernels",
        action="store_true",
        help="instead, write postproc/runtime/kernels.json: the kernels each command group "
        "compiles, in the order it needs them, from runs on a cold cache (for developers)",
    )
    p.set_defaults(func=run_warmup)


def run_warmup(args: argparse.Namespace) -> int:
    """Run each package's warm-up in its own process; say what each took."""
    if args.record_kernels:
        return record_kernels()
    if args.portable:
        _portable()
    from ..runtime.compiled import uncompiled

    targets = sorted(entry_points(group="hexapod.warmup"), key=lambda e: e.name)
    t0 = time.perf_counter()
    spawn = multiprocessing.get_context("spawn")  # fresh processes: nothing inherited
    with ProcessPoolExecutor(max(1, min(len(targets), os.cpu_count() or 1)), spawn) as pool:
        runs = [(ep.name, pool.submit(_warm, ep.value)) for ep in targets]
        for name, run in runs:
            print(f"warmed {name} in {run.result():.1f} s", file=sys.stderr)
    left = len(uncompiled())
    print(
        f"kernels ready in {time.perf_counter() - t0:.1f} s"
        + (f" ({left} not used by any warm-up)" if left else ""),
        file=sys.stderr,
    )
    return 0


def _portable() -> None:
    """Compile for numba's generic CPU from here on (the warm-up's processes inherit
    it), and mark the cache so: later processes then compile for it too."""
    from ..errors import InputError
    from ..runtime.portable import GENERIC, mark_path

    if os.environ.get("NUMBA_CPU_NAME", GENERIC) != GENERIC:
        raise InputError(
            f"--portable compiles for numba's generic CPU, but NUMBA_CPU_NAME is "
            f"{os.environ['NUMBA_CPU_NAME']!r}",
            "NUMBA_CPU_NAME",
        )
    os.environ["NUMBA_CPU_NAME"] = GENERIC
    mark = mark_path()
    try:
        mark.parent.mkdir(parents=True, exist_ok=True)
        mark.write_text("kernels compiled for numba's generic CPU (hexapod warmup --portable)\n")
    except OSError as exc:
        raise InputError(
            f"cannot mark the cache as portable ({exc.strerror}): set NUMBA_CACHE_DIR to a "
            "folder that can be written",
            str(mark.parent),
        ) from None


GROUPS: dict[str, list[str]] = {
    "post": ["post"],
    "workspace": ["workspace", "-m", "paper", "--cells", "16", "--tilt-steps", "1"],
}
"""The command whose kernels make each group of the compile plan (``post``: the demo)."""


def record_kernels() -> int:
    """Write the compile plan: each group's command run in a fresh process on an empty
    cache, listing the kernels it compiled, in order."""
    import json

    from ..runtime.precompile import PLAN

    listed = {}
    with tempfile.TemporaryDirectory() as tmp:
        for group in GROUPS:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / f"cache-{group}")}
            run = subprocess.run(
                [sys.executable, "-m", "postproc.cli.warmup", group],
                env=env, cwd=tmp, capture_output=True, text=True, check=True,
            )  # fmt: skip
            listed[group] = json.loads(run.stdout)
            print(f"{group}: {len(listed[group])} kernels", file=sys.stderr)
    PLAN.write_text(json.dumps(listed, indent=1) + "\n")
    print(f"wrote {PLAN}", file=sys.stderr)
    return 0


def _warm(target: str) -> float:
    """Import and call ``module:function``; the seconds it took."""
    module, _, name = target.partition(":")
    t = time.perf_counter()
    fn = getattr(__import__(module, fromlist=[name]), name)
    fn()
    return time.perf_counter() - t


def warm_post() -> None:
    """The main job's kernels: the demo program posted, with its worker processes (so
    they compile side by side), every output the post can write."""
    import numpy as np

    from .. import machine as machine_mod
    from ..gcode import lexer_compiled
    from ..machine.kinematics import leg_distances
    from ..machine.rotation import rpy_from_matrix
    from .main import main

    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as null:
        out = Path(tmp)
        with contextlib.redirect_stdout(null):
            main(["post", "--jobs", "2", "-o", str(out / "l.npy"), "--poses", str(out / "p.npy")])
            main(["ik", "--pose", "0", "0", "50", "1", "-2", "3"])
            main(["fk", "--legs", *["450"] * 6])
    lexer_compiled.lex([b"N10 G1 X1 F100 (a long program's lines)\n"])  # past the first
    rpy_from_matrix(np.eye(3))  # what the simulator's and the tests' poses go through
    leg_distances(machine_mod.load("paper"), np.zeros((1, 6)))


def warm_workspace() -> None:
    """The workspace map's kernels: a coarse map of the paper bed, its mesh and curve."""
    from .. import machine as machine_mod
    from ..workspace import workspace

    w = workspace(machine_mod.load("paper"), cells=16, tilt_steps=1)
    w.mesh()


def record(argv: list[str]) -> list[tuple[str, str, float]]:
    """Run ``hexapod ARGV`` here, no helpers, and list the cached kernels it called, each
    with its signature and compile seconds: in the order they finished compiling (on a
    cold cache), then any it loaded (seconds 0)."""
    from numba.core import event

    from ..runtime.compiled import KERNELS
    from .main import HELPERS, main

    began: dict[int, float] = {}
    took: dict[Any, float] = {}

    class Order(event.Listener):
        def on_start(self, ev: Any) -> None:
            began[id(ev.data["dispatcher"])] = time.perf_counter()

        def on_end(self, ev: Any) -> None:
            k = ev.data["dispatcher"]
            took[k] = time.perf_counter() - began.pop(id(k))

    event.register("numba:compile", Order())
    os.environ[HELPERS] = "0"  # one process: the order and seconds of one core
    with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
        if main(argv) not in (0, 1):
            raise SystemExit(f"hexapod {' '.join(argv)} failed")
    ordered = [k for k in took if any(k is c for c in KERNELS)]
    ordered += [k for k in KERNELS if k.signatures and not any(k is o for o in ordered)]
    return [
        (f"{k.py_func.__module__}:{k.py_func.__name__}", repr(sig), round(took.get(k, 0.0), 1))
        for k in ordered
        for sig in k.signatures
    ]


if __name__ == "__main__":  # python -m postproc.cli.warmup GROUP: record one group
    import json

    json.dump(record(GROUPS[sys.argv[1]]), sys.stdout)
