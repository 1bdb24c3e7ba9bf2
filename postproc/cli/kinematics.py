"""``hexapod ik`` and ``hexapod fk``: poses to leg lengths and back, as CSV tables."""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import contextmanager
from typing import TYPE_CHECKING, TextIO

from ..errors import InputError
from ..output.columns import LEG_COLUMNS, POSE_COLUMNS

if TYPE_CHECKING:
    import numpy as np

EXTENSION_COLUMNS = tuple(f"e{i}" for i in range(1, 7))


def _machine_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--machine",
        "-m",
        default="paper",
        help="preset name or machine file (default: %(default)s)",
    )


@contextmanager
def _open_input(path: str | None):
    if path in (None, "-"):
        yield sys.stdin, "<stdin>"
        return
    try:
        f = open(path, encoding="utf-8", newline="")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise InputError(f"cannot open: {exc.strerror}", path) from None
    with f:
        yield f, path


def register_ik(sub: argparse._SubParsersAction) -> None:
    """``hexapod ik``: poses in, leg lengths out."""
    p = sub.add_parser(
        "ik",
        help="inverse kinematics: CSV x,y,z,roll,pitch,yaw -> l1..l6",
        description="Read poses (CSV header x,y,z,roll,pitch,yaw; mm and deg) from FILE or "
        "stdin and write leg lengths l1..l6 (mm, joint to joint).",
    )
    _machine_arg(p)
    p.add_argument("file", nargs="?", metavar="FILE", help="CSV input (default: stdin)")
    p.add_argument(
        "--pose",
        nargs=6,
        type=float,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="one pose instead of a CSV input",
    )
    p.add_argument(
        "--extension",
        action="store_true",
        help="write extensions e1..e6 (length minus retracted length)",
    )
    p.set_defaults(func=_ik)


def _ik(args: argparse.Namespace) -> int:
    import numpy as np

    from .. import machine as machine_mod
    from ..machine import kinematics as kin
    from ..output import csvtable

    m = machine_mod.load(args.machine)
    header = EXTENSION_COLUMNS if args.extension else LEG_COLUMNS
    offset = m.retracted if args.extension else 0.0

    def convert(block: np.ndarray) -> np.ndarray:
        return kin.inverse(m, block) - offset

    if args.pose is not None:
        if args.file:
            raise InputError("give either FILE or --pose, not both", "--pose")
        _check_finite(args.pose, "--pose")
        csvtable.write_table(sys.stdout, header, [convert(np.array([args.pose]))])
        return 0
    with _open_input(args.file) as (f, source):
        _, blocks = csvtable.read_columns(f, [POSE_COLUMNS], source)
        csvtable.write_table(sys.stdout, header, (convert(b) for b in blocks))
    return 0


def _check_finite(values: list[float], option: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise InputError("values must be finite numbers", option)


def register_fk(sub: argparse._SubParsersAction) -> None:
    """``hexapod fk``: leg lengths in, poses out."""
    p = sub.add_parser(
        "fk",
        help="forward kinematics: CSV l1..l6 (or e1..e6) -> x,y,z,roll,pitch,yaw,converged",
        description="Read leg lengths (CSV header l1..l6, or extensions e1..e6) from FILE or "
        "stdin and write poses. Samples that do not converge get NaN and converged=0; "
        "the exit status is then 1.",
    )
    _machine_arg(p)
    p.add_argument("file", nargs="?", metavar="FILE", help="CSV input (default: stdin)")
    p.add_argument(
        "--legs",
        nargs=6,
        type=float,
        metavar=("L1", "L2", "L3", "L4", "L5", "L6"),
        help="one set of leg lengths instead of a CSV input",
    )
    p.add_argument(
        "--extension",
        action="store_true",
        help="--legs values are extensions (length minus retracted length)",
    )
    p.set_defaults(func=_fk)


def _fk(args: argparse.Namespace) -> int:
    import numpy as np

    from .. import machine as machine_mod
    from ..machine import kinematics as kin
    from ..output import csvtable

    m = machine_mod.load(args.machine)
    failed = 0
    total = 0
    first_bad: int | None = None

    def convert(block: np.ndarray, offset: float, out: TextIO) -> None:
        nonlocal failed, total, first_bad
        res = kin.forward(m, block + offset)
        bad = np.flatnonzero(~res.converged)
        if len(bad) and first_bad is None:
            first_bad = total + int(bad[0]) + 1
        failed += len(bad)
        total += len(block)
        text = csvtable.format_rows(res.poses).splitlines()
        flags = res.converged.astype(int).tolist()
        out.write("".join(f"{t},{c}\n" for t, c in zip(text, flags, strict=True)))

    sys.stdout.write(",".join((*POSE_COLUMNS, "converged")) + "\n")
    if args.legs is not None:
        if args.file:
            raise InputError("give either FILE or --legs, not both", "--legs")
        _check_finite(args.legs, "--legs")
        convert(np.array([args.legs]), m.retracted if args.extension else 0.0, sys.stdout)
    else:
        with _open_input(args.file) as (f, source):
            which, blocks = csvtable.read_columns(f, [LEG_COLUMNS, EXTENSION_COLUMNS], source)
            offset = m.retracted if which == 1 else 0.0
            for block in blocks:
                convert(block, offset, sys.stdout)
    if failed:
        print(
            f"hexapod fk: {failed} of {total} samples did not converge "
            f"(first at data row {first_bad}); their poses are NaN",
            file=sys.stderr,
        )
        return 1
    return 0
