"""``hexapod post``: the main job, a G-code program in, checked leg-length streams out."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from ..output.columns import LEG_COLUMNS, POSE_COLUMNS
from .options import add_fixture_argument, add_gcode_arguments, fixture_of, gcode_options_of

if TYPE_CHECKING:
    from ..output.sinks import Sink

DEMO = Path(__file__).parents[1] / "demo" / "pocket.ngc"


def register_post(sub: argparse._SubParsersAction) -> None:
    """Adds ``hexapod post``."""
    p = sub.add_parser(
        "post",
        help="post-process a G-code program into checked leg-length streams",
        description="Interpret PROGRAM, plan it at the machine's cycle, map every sample to a "
        "top-plate pose (the tool is fixed), compute the six leg lengths and check every "
        "sample against the machine. Exit 0 when it fits, 1 when limits are violated "
        "(outputs are still written), 2 on bad input.",
    )
    p.add_argument(
        "program",
        metavar="PROGRAM",
        nargs="?",
        help="G-code file (.nc .ngc .tap .gcode); default: the built-in demo program",
    )
    p.add_argument(
        "--machine", "-m", default="paper", help="preset or machine file (default: paper)"
    )
    p.add_argument("-o", "--output", metavar="FILE", help="leg streams: .csv .npy .npz .parquet")
    p.add_argument("--poses", metavar="FILE", help="pose stream t,line,x,y,z,roll,pitch,yaw")
    p.add_argument("--report", metavar="FILE.json", help="JSON summary with every violation")
    p.add_argument("--plot", metavar="FILE.png", help="leg extensions against time")
    p.add_argument(
        "--rate", type=float, metavar="HZ", help="sample rate (default: the machine's cycle)"
    )
    p.add_argument(
        "--fit-feed",
        action="store_true",
        help="no longer needed (the planner keeps the legs within their limits); kept as a no-op",
    )
    add_gcode_arguments(p)
    add_fixture_argument(p)
    p.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="processes: 2 reads the program and checks the samples in worker processes "
        "beside the planner (default: 2 for programs over 256 kB on a machine with two cores "
        "or more, else 1)",
    )
    p.set_defaults(func=run_post, kernels="post")


def run_post(args: argparse.Namespace) -> int:
    """Run the job, write what was asked, print a summary; the exit status says if it fits."""
    from .. import machine as machine_mod
    from ..motion.trajectory import RATE_HZ
    from ..output.disk import check_disk
    from ..output.plot import Envelope, plot_extensions
    from ..output.sinks import open_sink
    from ..pipeline import Job, Options

    if args.rate is not None and not (RATE_HZ[0] <= args.rate <= RATE_HZ[1]):
        raise InputError(f"--rate must be {RATE_HZ[0]:g} to {RATE_HZ[1]:g} Hz", "--rate")
    program = Path(args.program) if args.program else DEMO
    m = machine_mod.load(args.machine)
    opts = Options(
        rate_hz=args.rate,
        fit_feed=args.fit_feed,
        workers=workers_for(args.jobs, program),
        fixture=fixture_of(args),
        **gcode_options_of(args),
    )
    for out in (args.report, args.plot):
        if out and not Path(out).resolve().parent.is_dir():
            raise InputError("output folder does not exist", out)
    progress = _Progress(program) if sys.stderr.isatty() else None
    job = Job(program, m, opts, progress=progress.update if progress else None)
    sinks: list[tuple[Sink, str]] = []
    envelope = Envelope() if args.plot else None
    try:
        if args.output:
            sinks.append((open_sink(args.output, LEG_COLUMNS), "lengths"))
        if args.poses:
            sinks.append((open_sink(args.poses, POSE_COLUMNS), "pose"))
        for frame in job.frames():
            check_disk([sink for sink, _ in sinks])
            for sink, field in sinks:
                sink.write(frame.t, frame.line, getattr(frame, field))
            if envelope is not None:
                envelope.add(frame.t, frame.lengths)
    except BaseException:
        for sink, _ in sinks:
            sink.abort()
        raise
    finally:
        if progress:
            progress.close()
    for sink, _ in sinks:
        sink.close()
    report = job.report()
    if args.report:
        _write_json(args.report, report)
    if envelope is not None:
        verdict = "fits" if report["fits"] else f"{report['violation_count']:,} violations"
        plot_extensions(
            args.plot,
            envelope,
            m.retracted,
            m.stroke,
            job.result.spans,
            f"{program.name} on {m.name}: {verdict}",
        )
    print(_summary(report, [a for a in (args.output, args.poses) if a]))
    return 0 if report["fits"] else 1


BIG_PROGRAM = 256 << 10
"""Bytes of G-code above which two processes beat one (measured on two cores: even at
185 kB, 5 k CAM lines, 0.90x the wall time; at 74 kB the same)."""


def workers_for(jobs: int | None, program: Path) -> int:
    """Process count: as asked, or 2 for big programs when there is a second core."""
    if jobs is not None:
        if jobs < 1:
            raise InputError("--jobs must be at least 1", "--jobs")
        return min(jobs, 2)
    try:
        big = program.stat().st_size > BIG_PROGRAM
    except OSError:
        big = False
    return 2 if big and (os.cpu_count() or 1) >= 2 else 1


def _write_json(path: str, data: dict) -> None:
    part = Path(path + ".part")
    part.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(part, path)


def _summary(r: dict, written: list[str]) -> str:
    legs = r["legs"]
    lim = r["limits"]
    lines = [
        f"{r['program']} on {r['machine']}: {r['duration_s']:.2f} s, "
        f"{r['samples']:,} samples at {r['rate_hz']:g} Hz",
        f"  legs {min(g['length_min'] for g in legs):.3f} .. "
        f"{max(g['length_max'] for g in legs):.3f} mm "
        f"(stroke {lim['length_min']:g}..{lim['length_max']:g}), "
        f"speed <= {max(g['speed_max'] for g in legs):.1f} mm/s (limit {lim['speed']:g}), "
        f"accel <= {max(g['accel_max'] for g in legs):.0f} mm/s² (limit {lim['accel']:g})",
        f"  condition <= {r['condition_max']:.2f} (limit {lim['condition']:g}), "
        f"clearance >= {r['clearance_min']:.1f} mm (legs {lim['clearance']:g} mm)",
    ]
    slowed = r["slowed"]
    if slowed["count"]:
        worst = min(s["percent_of_programmed"] for s in slowed["lines"])
        lines.append(
            f"  limits slowed {slowed['count']:,} lines below their feed "
            f"(down to {worst:.0f} % of programmed; see --report)"
        )
    if r["fits"]:
        lines.append("  fits the machine")
    else:
        v = r["violations"]
        lines.append(f"  {r['violation_count']:,} violations:")
        for s in v[:10]:
            who = (
                f"legs {s['pair'][0]}-{s['pair'][1]}"
                if "pair" in s
                else (f"leg {s['leg']}" if s["leg"] else "platform")
            )
            lines.append(
                f"    line {s['line']}: {who} {s['quantity']} {s['worst']:.4g} "
                f"(limit {s['limit']:g}) at t {s['t_start']:.3f}..{s['t_end']:.3f} s"
            )
        if r["violation_count"] > 10:
            lines.append(f"    ... and {r['violation_count'] - 10:,} more (see --report)")
    for path in written:
        lines.append(f"  wrote {path}")
    for w in r["warnings"]:
        lines.append(f"  {w}")
    return "\n".join(lines)


class _Progress:
    """A progress bar on stderr (rich), by G-code line of the program."""

    def __init__(self, program: Path) -> None:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        try:
            with program.open("rb") as f:
                total = sum(buf.count(b"\n") for buf in iter(lambda: f.read(1 << 20), b""))
        except OSError:
            total = 0
        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("line {task.completed:,.0f}/{task.total:,.0f}"),
            TimeRemainingColumn(),
            transient=True,
        )
        self.task = self.bar.add_task(program.name, total=max(total, 1))
        self.bar.start()

    def update(self, line: int, t: float) -> None:
        """After a block: the program line reached (the bar counts lines, not time)."""
        self.bar.update(self.task, completed=line)

    def close(self) -> None:
        self.bar.stop()
