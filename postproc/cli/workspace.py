"""``hexapod workspace``: what volume of part the bed can machine, and at what tilt."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ..workspace import CELLS, TILT_STEPS, TOLERANCE

if TYPE_CHECKING:
    import numpy as np

MAX_CELLS = 250
"""The finest grid: memory grows as its cube (some 1.5 GB at 250 on a cube-shaped volume)."""


def register_workspace(sub: argparse._SubParsersAction) -> None:
    """Adds ``hexapod workspace``."""
    p = sub.add_parser(
        "workspace",
        help="the machinable volume: where on the plate the tool can cut, what stock fits, "
        "and the tilt at which no point is reachable in every orientation",
        description="Map the part points (machine coordinates: the plate frame, as a program "
        "uses them with no work offset) that the bed can bring to the tool at one plate "
        "orientation under every checked limit (stroke, joint angles, leg clearance, "
        "condition number): the volume, its bounds and the limit binding on each face, the "
        "largest box and upright cylinder inside, and the dexterous curve (the volume "
        "reachable at every tilt up to θ about any horizontal axis). See docs/workspace.md.",
    )
    p.add_argument("--machine", "-m", default="paper", help="preset or machine file")
    p.add_argument(
        "--orientation",
        metavar="ROLL,PITCH,YAW",
        help="the plate's orientation (deg; default: the home pose's)",
    )
    p.add_argument(
        "--yaw",
        type=float,
        default=0.0,
        metavar="DEG",
        help="the dexterous curve's turn about the vertical: every yaw within ±DEG "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--tilt-steps",
        type=int,
        default=TILT_STEPS,
        metavar="N",
        help="points of the dexterous curve after θ = 0; 0 skips it (default: %(default)s)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=TOLERANCE,
        metavar="MM",
        help="every boundary point within this of the boundary (default: %(default)s)",
    )
    p.add_argument(
        "--cells",
        type=int,
        default=CELLS,
        metavar="N",
        help="grid steps along the workspace's longest side (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="draw sections and the dexterous curve")
    p.add_argument("--mesh", metavar="FILE.stl", help="write the boundary as a binary STL")
    p.set_defaults(func=run_workspace, kernels="workspace")


def orientation_of(text: str | None, option: str = "--orientation") -> np.ndarray | None:
    """ROLL,PITCH,YAW (deg) as an array, or None when not given."""
    import numpy as np

    if text is None:
        return None
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"{option}: {text!r} is not ROLL,PITCH,YAW in degrees", option) from None
    if len(v) != 3 or not np.all(np.isfinite(v)):
        raise InputError(f"{option}: {text!r} is not three finite numbers ROLL,PITCH,YAW", option)
    return v


def run_workspace(args: argparse.Namespace) -> int:
    """Map the workspace; print it, and write the plot and the mesh if asked."""
    from .. import machine as machine_mod
    from ..workspace import workspace
    from ..workspace.mesh import write_stl

    orientation = orientation_of(args.orientation)
    if not (args.tolerance > 0 and math.isfinite(args.tolerance)):
        raise InputError(
            f"--tolerance: {args.tolerance:g} must be a positive number of mm", "--tolerance"
        )
    if not 8 <= args.cells <= MAX_CELLS:
        raise InputError(f"--cells: {args.cells} is outside 8..{MAX_CELLS}", "--cells")
    if not 0 <= args.tilt_steps <= 200:
        raise InputError(f"--tilt-steps: {args.tilt_steps} is outside 0..200", "--tilt-steps")
    if not (0 <= args.yaw <= 180):
        raise InputError(f"--yaw: {args.yaw:g} is outside 0..180 deg", "--yaw")
    m = machine_mod.load(args.machine)
    bar = _Progress() if sys.stderr.isatty() else None
    t0 = time.perf_counter()
    try:
        w = workspace(
            m, orientation, args.tolerance, args.cells, args.yaw, max(args.tilt_steps, 1),
            dexterous=args.tilt_steps > 0, progress=bar.update if bar else None,
        )  # fmt: skip
        written = []
        if args.mesh:
            vertices, tris = w.mesh()
            write_stl(Path(args.mesh), vertices, tris, f"hexapod-post workspace of {m.name}")
            written.append(args.mesh)
        if args.plot:
            from ..output.workspace_figure import draw

            draw(w, Path(args.plot))
            written.append(args.plot)
    finally:
        if bar:
            bar.close()
    report = w.as_dict()
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(summary(report, time.perf_counter() - t0, written))
    return 0


def summary(r: dict[str, Any], seconds: float, written: list[str]) -> str:
    """The report as a few lines for the terminal."""
    o = r["orientation_deg"]
    home = r["home_mm"]
    lines = [
        f"{r['machine']}: plate at roll {o[0]:g} pitch {o[1]:g} yaw {o[2]:g} deg "
        f"(home at X{home[0]:g} Y{home[1]:g} Z{home[2]:g}), tolerance {r['tolerance_mm']:g} mm",
    ]
    if r["volume_mm3"] == 0:
        lines.append("  no point is reachable at this orientation")
        return "\n".join(lines)
    lines.append(f"  volume            {r['volume_mm3'] / 1e6:.3f} L ({r['volume_mm3']:,.0f} mm³)")
    for a in "xyz":
        lo, hi = r["bounds_mm"][a]
        lines.append(
            f"  {a}  {lo:9.3f} .. {hi:8.3f} mm   "
            f"-{a}: {r['binding'][f'-{a}']}, +{a}: {r['binding'][f'+{a}']}"
        )
    b, c = r["largest_box_mm"], r["largest_cylinder_mm"]
    lines.append(
        "  largest box       {:.2f} × {:.2f} × {:.2f} mm, centre ({:.3f}, {:.3f}, {:.3f})".format(
            *b["size"], *b["center"]
        )
    )
    lines.append(
        "  largest cylinder  Ø{:.2f} × {:.2f} mm, centre ({:.3f}, {:.3f}, {:.3f})".format(
            2 * c["radius"], c["height"], *c["center"]
        )
    )
    if r["dexterous"]:
        lines.append(f"  dexterous (every tilt up to θ, yaw within ±{r['yaw_deg']:g} deg):")
        for d in r["dexterous"]:
            lines.append(f"    θ {d['tilt_deg']:7.3f} deg  {d['volume_mm3'] / 1e6:9.4f} L")
        lines.append(f"  null from θ = {r['dexterous_null_tilt_deg']:.2f} deg")
    lines.append(f"  {r['evaluations']:,} limit evaluations in {seconds:.1f} s")
    for path in written:
        lines.append(f"  wrote {path}")
    return "\n".join(lines)


class _Progress:
    """A progress bar on stderr (rich), by stage of the map."""

    def __init__(self) -> None:
        from rich.progress import BarColumn, Progress, TextColumn

        self.bar = Progress(
            TextColumn("workspace: {task.description}"), BarColumn(), transient=True
        )
        self.task = self.bar.add_task("locating", total=1.0)
        self.bar.start()

    def update(self, stage: str, share: float) -> None:
        self.bar.update(self.task, description=stage, completed=share)

    def close(self) -> None:
        self.bar.stop()
