"""``hexapod place``: where on the plate to fixture the part so that the program fits."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from .options import add_gcode_arguments, gcode_options_of
from .post import DEMO, workers_for

if TYPE_CHECKING:
    from ..placement import Placement


def register_place(sub: argparse._SubParsersAction) -> None:
    """Adds ``hexapod place``."""
    p = sub.add_parser(
        "place",
        help="find where on the plate to fixture the part so the program fits, with the "
        "largest margin",
        description="Search where the program's zero should sit on the top plate (x, y, z; "
        "with --rotate also a turn c about the plate's normal) for the largest least margin "
        "to every checked limit, each as a share of its limit; then post the program there "
        "in full to verify. Exit 0 when the placement fits, 1 when no placement found "
        "does (the best one is printed with what still violates), 2 on bad input.",
    )
    p.add_argument("program", metavar="PROGRAM", nargs="?", help="default: the demo program")
    p.add_argument("--machine", "-m", default="paper", help="preset or machine file")
    p.add_argument("--rotate", action="store_true", help="search the turn c too (off by default)")
    for axis, unit in (("x", "mm"), ("y", "mm"), ("z", "mm"), ("c", "deg")):
        p.add_argument(
            f"--{axis}-range",
            metavar="LO,HI",
            help=f"bounds of {axis} ({unit}; default: the machine file's [placement], "
            "else docs/placement.md)",
        )
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate (default: the machine's)")
    add_gcode_arguments(p, var_out=False)
    p.add_argument(
        "--jobs", type=int, metavar="N", help="processes for the verifying post (as hexapod post)"
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--var-out",
        metavar="FILE",
        help="write a LinuxCNC parameter file with the fixture as the G54 offset",
    )
    p.add_argument("--report", metavar="FILE.json", help="the verifying post's full report")
    p.set_defaults(func=run_place, kernels="post")


def _range(text: str | None, name: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError("expected LO,HI (two numbers)", name) from None
    if not lo <= hi:
        raise InputError(f"low {lo:g} is above high {hi:g}", name)
    return lo, hi


def run_place(args: argparse.Namespace) -> int:
    """Search, verify, print; exit 0 if the placement fits, 1 if none found does."""
    from .. import machine as machine_mod
    from ..motion.trajectory import RATE_HZ
    from ..pipeline import Job, Options
    from ..placement import Bounds, place

    if args.rate is not None and not (RATE_HZ[0] <= args.rate <= RATE_HZ[1]):
        raise InputError(f"--rate must be {RATE_HZ[0]:g} to {RATE_HZ[1]:g} Hz", "--rate")
    program = Path(args.program) if args.program else DEMO
    m = machine_mod.load(args.machine)
    bounds = Bounds.of(
        m,
        rotate=args.rotate,
        **{k: _range(getattr(args, f"{k}_range"), f"--{k}-range") for k in "xyzc"},
    )
    opts = Options(
        rate_hz=args.rate, workers=workers_for(args.jobs, program), **gcode_options_of(args)
    )
    t0 = time.perf_counter()
    result = place(Job(program, m, opts), bounds)
    seconds = time.perf_counter() - t0
    if args.report:
        Path(args.report).write_text(json.dumps(result.report, indent=2) + "\n", encoding="utf-8")
    if args.var_out:
        write_var_file(args.var_out, result, opts.parameters)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print(summary(str(program), m.name, result, seconds))
    return 0 if result.fits else 1


def summary(program: str, machine: str, r: Placement, seconds: float) -> str:
    """What a machinist reads: the fixture, each margin, what binds, what still violates."""
    f = r.fixture
    where = f"X {f.x:.3f}  Y {f.y:.3f}  Z {f.z:.3f}  C {f.c:.3f}"
    head = "fits" if r.fits else "no placement found fits; the best one"
    lines = [
        f"{program} on {machine}: {head} with the fixture {where}",
        "  (the program's zero on the plate: mm in the plate frame, deg about its normal)",
        f"  least margin {100 * r.margins[r.binding]:.1f} % of its limit, {r.binding} binds; "
        f"stroke margin {r.margin_mm:.2f} mm",
        "  margins: "
        + ", ".join(f"{k} {100 * v:.1f} %" for k, v in r.margins.items() if v != float("inf")),
        f"  where it stands (fixture 0, 0, 0): least margin {100 * r.unplaced:.1f} %",
    ]
    rep = r.report
    lines.append(
        f"  verified by the full post: {rep['duration_s']:.2f} s, {rep['samples']:,} samples; "
        f"{r.evaluations:,} placements tried in {r.rounds} search(es), {seconds:.1f} s"
    )
    if r.fits:
        fixture = ",".join(f"{v:.6g}" for v in f.as_list())
        lines.append(f"  post it there: hexapod post {program} --fixture={fixture}")
    else:
        by: dict[str, list[dict]] = {}
        for v in rep["violations"]:
            by.setdefault(v["quantity"], []).append(v)
        for q, vs in by.items():
            worst = max(vs, key=lambda v: abs(v["worst"] - v["limit"]))
            lines.append(
                f"  still violates {q}: {len(vs)} spans, worst {worst['worst']:.4g} against "
                f"{worst['limit']:.4g} (by {abs(worst['worst'] - worst['limit']):.4g}) at line "
                f"{worst['line']}"
            )
    return "\n".join(lines)


def write_var_file(path: str, r: Placement, parameters: dict[int, float] | None) -> None:
    """A LinuxCNC parameter file: the given parameters, G54 active, its offset the fixture
    (5221-5223 mm, A-W zero, 5230 the XY rotation in deg)."""
    params = dict(parameters or {})
    f = r.fixture
    params.update({5220: 1.0, 5221: f.x, 5222: f.y, 5223: f.z})
    params.update({n: 0.0 for n in range(5224, 5230)})
    params[5230] = f.c
    text = "".join(f"{n}\t{params[n]:.6f}\n" for n in sorted(params))
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror}", path) from None
