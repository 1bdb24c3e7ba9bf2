"""The post-processing pipeline: G-code in, checked leg-length streams out, chunk by chunk.

parse (canonical moves) → plan (timed samples) → map (fixed-tool poses) →
kinematics (leg lengths) → check (every sample). :class:`Job` runs it once
and yields :class:`Frame` blocks, so the CLI, the job service and the CAN
streamer all consume the same stream; memory stays bounded whatever the length
of the program. The interpreter and the planner both start at the machine
position of the home pose, so a first move drives only the axes it names.
The planner keeps leg speed and acceleration within their limits by itself;
the checks verify every sample independently.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .canon import Move
from .checks.limits import Checker, Span, Stats
from .errors import Refused
from .gcode import GCodeWarning, ToolTable
from .gcode.budget import MAX_WORK
from .gcode.inifile import IniSettings
from .machine import Machine, posemap
from .machine import kinematics as kin
from .motion.fixture import Fixture
from .motion.path import path_blocks
from .motion.path_worker import remote_path_blocks
from .motion.program import Program, ToolUse
from .motion.trajectory import Planner
from .runtime.processes import keep_freed_memory, worker_context
from .runtime.ring import Ring

TOOLS_KEPT = 1000
"""Tool offsets taken into use that the report lists (it counts them all)."""
FIT_FEED_NOTE = (
    "note: --fit-feed is no longer needed: the planner keeps every leg within its speed "
    "and acceleration limits and the report lists the lines it slowed"
)


class Frame(NamedTuple):
    """A block of consecutive samples with everything the sinks need."""

    t: NDArray[np.float64]
    line: NDArray[np.int64]
    pos: NDArray[np.float64]
    """Machine positions (n, 6): x, y, z mm; a, b, c deg."""
    pose: NDArray[np.float64]
    """Top-plate poses (n, 6): x, y, z mm; roll, pitch, yaw deg."""
    lengths: NDArray[np.float64]
    """Leg lengths (n, 6), joint to joint, mm."""
    tip: NDArray[np.float64]
    """The tool tip (n, 3) each sample is cut with, in the base frame, mm."""


@dataclass
class Options:
    """What a user can set for one job (the CLI and the service map onto these)."""

    rate_hz: float | None = None
    fit_feed: bool = False
    """Kept for old callers: a no-op, noted in the warnings (the planner fits feeds itself)."""
    strict: bool = False
    block_delete: bool = False
    parameters: dict[int, float] | None = None
    workers: int = 1
    """2 uses a second core: the path stage (reading the program, building its blended
    path) runs in one worker process and the checks in another, beside the planner."""
    fixture: Fixture = field(default_factory=Fixture)
    """Where the program's zero sits on the plate (docs/placement.md)."""
    tools: ToolTable | None = None
    """The tool table (None: the machine file's, else none: every tool of length 0)."""
    subroutine_path: tuple[str, ...] = ()
    """Folders ``o<name> call`` looks in after the program's own, before the machine's."""
    max_blocks: int = MAX_WORK
    """Blocks that loops and calls may run (beyond the program's own lines)."""
    var_in: str | None = None
    """The parameter file ``parameters`` came from: what ``var_out`` lists."""
    var_out: str | None = None
    """Where the parameters are written when the program has run to its end."""
    own_folder: bool = True
    """``o<name> call`` looks in the program file's own folder first (a server's folder
    of uploads is not a library: False there)."""
    ini: IniSettings | None = None
    """A LinuxCNC INI file's settings: INI variables and its subroutine path."""


@dataclass
class Result:
    """What the finished job found: spans, extremes, warnings, lines the limits slowed."""

    spans: list[Span] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    slowed: dict[int, float] = field(default_factory=dict)
    """Line → percent of its programmed feed reached, for the (at most 1000) most slowed."""
    slowed_count: int = 0
    tools: list[ToolUse] = field(default_factory=list)
    """The tool offsets taken into use, in program order (the first TOOLS_KEPT)."""
    tool_count: int = 0
    duration: float = 0.0
    samples: int = 0
    stats: Stats | None = None
    limits: dict[str, float] = field(default_factory=dict)

    @property
    def fits(self) -> bool:
        return not self.spans


class Job:
    """One program on one machine. Iterate :meth:`frames` once; then read :attr:`result`.

    ``program`` is a path, or the program text with ``text=True``. ``progress``
    is called with the current G-code line and the planned time reached (s) after
    every block; ``check`` while the program is read in this process (between chunks
    of lines and of a loop's work), and raises to stop the job.
    """

    def __init__(
        self,
        program: str | PathLike[str],
        machine: Machine,
        options: Options | None = None,
        *,
        text: bool = False,
        source: str | None = None,
        progress: Callable[[int, float], None] | None = None,
        check: Callable[[], None] | None = None,
    ) -> None:
        self.program = program
        self.check = check
        self.text = text
        self.source = source or ("<text>" if text else str(program))
        self.machine = machine
        self.options = options or Options()
        self.progress = progress
        self.dt = 1.0 / self.options.rate_hz if self.options.rate_hz else machine.cycle_s
        # home as a plate position (where the planner starts) and as the program sees
        # it through the fixture (where the interpreter starts)
        self.start = tuple(float(v) for v in posemap.home_position(machine))
        self.result = Result()
        opts = self.options
        self.reading = Program(
            str(program),
            text,
            self.source,
            strict=opts.strict,
            block_delete=opts.block_delete,
            parameters=opts.parameters,
            fixture=opts.fixture,
            tools=opts.tools,
            subroutine_path=opts.subroutine_path,
            max_blocks=opts.max_blocks,
            var_in=opts.var_in,
            var_out=opts.var_out,
            own_folder=opts.own_folder,
            ini=opts.ini,
        ).on(machine)
        self.program_start = self.reading.position_of(self.start)

    def program_moves(
        self, position: tuple[float, ...], warn: Callable[[GCodeWarning], None] | None = None
    ) -> Iterator[Move]:
        """The program's canonical moves from ``position`` (machine coordinates), unplaced."""
        return self.reading.moves(position, warn, self.check)

    def frames(self) -> Iterator[Frame]:
        """The checked sample stream of the whole program."""
        m = self.machine
        warnings: list[str] = [FIT_FEED_NOTE] if self.options.fit_feed else []
        r = self.result
        r.tools, r.tool_count = [], 0

        def tool(use: ToolUse) -> None:
            r.tool_count += 1
            if len(r.tools) < TOOLS_KEPT:
                r.tools.append(use)

        planner = Planner(m, rate_hz=self.options.rate_hz, start=self.start, source=self.source)
        remote = self.options.workers > 1
        checks: _Checks = _ProcessChecks(m, planner.dt) if remote else _InlineChecks(m, planner.dt)
        keep_freed_memory()
        if remote:  # the path stage in a second process, beside the planner
            path = remote_path_blocks(
                self.reading, planner.limits, self.start, m, warnings.append, tool
            )
        else:
            moves = self.reading.placed_moves(
                self.start, lambda w: warnings.append(str(w)), tool, self.check
            )
            path = path_blocks(moves, planner.limits, self.start, m)
        try:
            for block in planner.timed(path):
                n = len(block.t)
                lengths, pose = checks.take(block.t, block.line, block.pos, block.tip)
                tip = block.tip if block.tip is not None else np.broadcast_to(m.tool_tip, (n, 3))
                yield Frame(block.t, block.line, block.pos, pose.T, lengths.T, tip)
                if self.progress is not None:
                    self.progress(int(block.line[-1]), float(block.t[-1]))
            spans, stats, limits = checks.finish()
        except BaseException:
            checks.close()
            raise
        finally:
            path.close()
        r.spans = spans
        r.stats = stats
        r.limits = limits
        r.warnings = warnings
        r.duration = planner.duration
        r.samples = planner.sample_count
        r.slowed = planner.slowed
        r.slowed_count = planner.slowed_count

    def report(self) -> dict[str, Any]:
        """The JSON summary of the finished job."""
        r = self.result
        if r.stats is None:
            raise RuntimeError("report() before frames() was consumed")
        m = self.machine
        st = r.stats
        lim = r.limits
        legs = []
        for i in range(6):
            legs.append(
                {
                    "leg": i + 1,
                    "length_min": float(st.length_min[i]),
                    "length_max": float(st.length_max[i]),
                    "margin_retracted": float(st.length_min[i] - m.min_length),
                    "margin_extended": float(m.max_length - st.length_max[i]),
                    "speed_max": float(st.speed_max[i]),
                    "speed_margin": float(lim["speed"] - st.speed_max[i]),
                    "accel_max": float(st.accel_max[i]),
                    "accel_margin": float(lim["accel"] - st.accel_max[i]),
                    "jerk_max": float(st.jerk_max[i]),
                    "base_angle_max": float(st.base_angle_max[i]),
                    "base_angle_margin": float(lim["base_angle"] - st.base_angle_max[i]),
                    "plate_angle_max": float(st.plate_angle_max[i]),
                    "plate_angle_margin": float(lim["plate_angle"] - st.plate_angle_max[i]),
                }
            )
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        return {
            "program": self.source,
            "machine": m.name,
            "rate_hz": 1.0 / self.dt,
            "fixture": self.options.fixture.as_list(),
            "fits": r.fits,
            "duration_s": r.duration,
            "samples": r.samples,
            "pose_bounds": {
                n: {"min": float(a), "max": float(b)}
                for n, a, b in zip(names, st.pose_min, st.pose_max, strict=True)
            },
            "legs": legs,
            "limits": {
                "length_min": m.min_length,
                "length_max": m.max_length,
                **lim,
            },
            "condition_max": st.condition_max,
            "condition_bound": st.condition_bound,
            "clearance_min": None if math.isinf(st.clearance_min) else st.clearance_min,
            "clearance_bound": None if math.isinf(st.clearance_bound) else st.clearance_bound,
            "violations": [s.as_dict() for s in r.spans],
            "violation_count": st.violation_count,
            "warnings": r.warnings,
            "tools": {
                "count": r.tool_count,
                "uses": [
                    {
                        "line": u.line,
                        "tool": u.tool,
                        "offset_mm": list(u.offset),
                        "tip_mm": [float(v) for v in m.tip_at(np.array(u.offset))],
                    }
                    for u in r.tools
                ],
            },
            "slowed": {
                "count": r.slowed_count,
                "lines": [
                    {"line": li, "percent_of_programmed": pct} for li, pct in r.slowed.items()
                ],
            },
        }


def map_block(
    m: Machine,
    pos: NDArray[np.float64],
    with_poses: bool = True,
    tip: NDArray[np.float64] | None = None,
) -> tuple[NDArray, NDArray, NDArray | None]:
    """Features (12, n), leg lengths (6, n) and poses (6, n) of positions (n, 6) cut with
    tool tips ``tip`` (n, 3; None: ``tool.tip_mm``)."""
    feats = posemap.features(m, pos, tip)
    return feats, kin.leg_lengths(m, feats), posemap.poses(m, feats) if with_poses else None


class _Checks:
    """Where the checks of one pass run (here, or in a worker process)."""

    def take(
        self, t: NDArray, line: NDArray, pos: NDArray, tip: NDArray | None
    ) -> tuple[NDArray, NDArray]:
        """Check a block (or hand it to the worker); its leg lengths and poses (6, n)."""
        raise NotImplementedError

    def finish(self) -> tuple[list[Span], Stats, dict[str, float]]:
        """(spans, stats, limits)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release resources after an error."""


class _InlineChecks(_Checks):
    def __init__(self, m: Machine, dt: float) -> None:
        self.m = m
        self.checker = Checker(m, dt)

    def take(self, t, line, pos, tip):
        feats = posemap.features(self.m, pos, tip)
        pose = posemap.poses(self.m, feats)
        return self.checker.update(t, line, pose, feats), pose

    def take_mapped(self, t, line, pose, feats) -> None:
        """Check a block whose poses (6, n) and features (12, n) are already known."""
        self.checker.update(t, line, pose, feats)

    def finish(self):
        ck = self.checker
        return ck.finish(), ck.stats, ck.limits


_SLOTS = 4
"""Blocks in flight between the planner and the check worker (ring slots)."""

SAMPLE_ROWS = {
    "t": ((), np.float64),
    "line": ((), np.int64),
    "feats": ((12, None), np.float64),
    "pose": ((6, None), np.float64),
}
"""The samples as the check worker receives them (a :class:`~postproc.runtime.ring.Ring`
layout): time, line, and the features and poses the planner computed for the frame
anyway (mapping them again there cost more than the copy: 1.3 s against 0.3 s of
CPU per 10 M samples)."""


def _worker(inbox, outbox, ring: Ring, m: Machine, dt: float) -> None:
    """Child process: the checks of the ring slots it is told about; then the results."""
    # any BLAS call in the checks could start threads that spin on the cores the other
    # two processes need (when the condition anchors used LAPACK's SVD: 9.8 s against
    # 7.0 s for 300 k lines)
    threadpool_limits(1)
    keep_freed_memory()
    checks = _InlineChecks(m, dt)
    try:
        while True:
            item = inbox.recv()
            if item is None:
                break
            b = ring.take(*item)
            checks.take_mapped(b["t"], b["line"], b["pose"], b["feats"])
        outbox.send(("ok", checks.finish()))
    except BaseException as exc:  # report, never hang the parent
        import traceback

        outbox.send(("error", f"{exc!r}\n{traceback.format_exc()}"))
    finally:
        outbox.close()
        ring.close()


def checked_job(
    program: str | PathLike[str], machine: Machine, options: Options | None = None
) -> Job:
    """The job, after a full checking pass found no violation (else :class:`Refused`).

    The pass runs the whole pipeline once before anything moves, since a stream cannot
    be taken back; the job returned runs it again, so memory stays bounded.
    """
    check = Job(program, machine, options)
    for _ in check.frames():
        pass
    report = check.report()
    if not report["fits"]:
        v = report["violations"]
        lines = "; ".join(
            f"line {s['line']}: leg {s['leg']} {s['quantity']} {s['worst']:.4g} "
            f"(limit {s['limit']:g})"
            for s in v[:5]
        )
        raise Refused(f"{program}: refused: {len(v)} limit violations ({lines})")
    return Job(program, machine, options)


class _ProcessChecks(_Checks):
    """Every check in a worker process, fed through a shared-memory ring of blocks."""

    def __init__(self, m: Machine, dt: float) -> None:
        self.m = m
        ctx = worker_context()
        self.ring: Ring | None = Ring(ctx, SAMPLE_ROWS, Planner.CHUNK, _SLOTS)
        inbox, self.send_end = ctx.Pipe(duplex=False)
        self.recv_end, outbox = ctx.Pipe(duplex=False)
        args = (inbox, outbox, self.ring, m, dt)
        self.proc = ctx.Process(target=_worker, args=args, daemon=True)
        self.proc.start()
        inbox.close()
        outbox.close()

    def take(self, t, line, pos, tip):
        def waiting() -> None:
            if not self.proc.is_alive():
                self._failed()

        feats, lengths, pose = map_block(self.m, pos, tip=tip)  # what the frame needs
        slot = self.ring.put({"t": t, "line": line, "feats": feats, "pose": pose}, waiting)
        try:
            self.send_end.send(slot)
        except (BrokenPipeError, EOFError, OSError):
            self._failed()
        return lengths, pose

    def _failed(self):
        payload = "the worker exited"
        try:
            if self.recv_end.poll(1.0):
                _, payload = self.recv_end.recv()
        except (EOFError, OSError):
            pass
        raise RuntimeError(f"check worker failed: {payload}")

    def finish(self):
        try:
            self.send_end.send(None)
            status, payload = self.recv_end.recv()
        except (BrokenPipeError, EOFError, OSError):
            self._failed()
        finally:
            self.proc.join()
            self._release()
        if status != "ok":
            raise RuntimeError(f"check worker failed: {payload}")
        return payload

    def _release(self) -> None:
        if self.ring is not None:
            self.ring.close()
            self.ring = None

    def close(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self._release()
