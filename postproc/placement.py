"""Where to fixture the part: the placement that makes a program fit with the largest margin.

The objective of a fixture f (docs/placement.md) is the least, over the samples
and over every checked limit, of the margin to the limit divided by the limit:
leg length at both ends (over the stroke), base and plate joint angles,
condition number, clearance between legs (over the leg diameter), and leg
speed and acceleration (under the unplaced plan's timing: what the legs would be
asked for at the feeds the program gets where it stands).

The path in program coordinates hardly depends on the fixture: only axes a
program has not named yet carry the start, which is home seen through the
fixture. So the program is planned once, unplaced, and every sample keeps which
axes still carry the start (found by interpreting the program a second time
from a shifted start and comparing). Short programs are searched on every
sample; longer ones on the samples that matter (per group of samples, the
extremes along the axes and the diagonals), with their neighbours for the
speeds. The search is a grid over the bounds, then a compass search from its
best points. The full post at the chosen fixture decides whether it fits; its
worst samples join the kept ones and the search goes on while the full post's
margin is below the search's.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .canon import Move
from .checks.limits import limits_of
from .errors import InputError
from .machine import Machine, posemap
from .machine import kinematics as kin
from .motion.fixture import Fixture
from .motion.trajectory import Planner
from .pipeline import Job, map_block
from .workspace import workspace

LIMITS = (
    "length_retracted",
    "length_extended",
    "base_angle",
    "plate_angle",
    "condition",
    "clearance",
    "speed",
    "accel",
)
"""The limits whose least normalised margin is the objective, as reported."""
ALL_SAMPLES = 4_000
"""Programs with at most this many samples are searched on every sample."""
GROUP = 32
"""Samples per group when a longer program is reduced to the samples that matter."""
KEEP = 4_000
"""Most samples kept (groups are merged pairwise when there would be more)."""
CORE_GROUPS = 15
"""Groups of the core: the kept samples' extremes that the grid, the condition number
and the clearance are evaluated on (at most 20 samples a group)."""
WORST = 64
"""Worst samples of the full post added to the kept ones in each refinement."""
ROUNDS = 4
"""Searches at most: the first and the refinements."""
GRID = (9, 9, 6, 12)
"""Grid points over x, y, z and (with rotation) c, evaluated on the core."""
STARTS = 2
"""Grid points the compass search starts from."""
STEP_MM, STEP_DEG = 0.02, 0.02
"""The compass search stops when its steps are below these."""
TICK = 50
"""Evaluations between calls of the progress callback (a heartbeat while searching)."""
AGREE = 5e-3
"""The full post's least margin may fall this far below the search's (a share of the
limit: 0.75 mm of a 150 mm stroke) before its worst samples are added and the search
goes on; less is not worth another full post."""
SHIFT = 1.0
"""mm the start is moved by to find which axes a program has not named yet."""
WORKSPACE_CELLS = 40
"""Grid steps of the coarse workspace map that gives the search a first guess."""
UNSET = 255
ROW = 21
"""Columns of a kept sample: position (6), carried axes (6), unplaced leg lengths (6)
and the tool tip (3)."""


def _directions() -> NDArray[np.float64]:
    eye = np.eye(6)
    diag = [
        np.array([sx, sy, sz, 0.0, 0.0, 0.0]) / math.sqrt(3.0)
        for sx, sy, sz in itertools.product((1.0, -1.0), repeat=3)
    ]
    return np.vstack([eye, -eye, np.array(diag)])


DIRECTIONS = _directions()
"""Directions in (x, y, z, a, b, c) along which each group's extremes are kept."""


@dataclass(frozen=True)
class Bounds:
    """The box searched: (low, high) of x, y, z (mm, plate frame) and c (deg)."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]
    c: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def of(
        cls, machine: Machine, rotate: bool = False, **given: tuple[float, float] | None
    ) -> Bounds:
        """The user's ranges (``x=…``), else the machine file's ``[placement]``, else the
        defaults: x and y within the plate's joint radius, z from the plate to twice
        the tool's height above it at home, c a full turn (searched with ``rotate``)."""
        spec = machine.spec.placement
        r = float(np.max(np.linalg.norm(machine.plate_joints[:, :2], axis=1)))
        height = max(float(posemap.home_position(machine)[2]), 1.0)
        default = {"x": (-r, r), "y": (-r, r), "z": (0.0, 2.0 * height), "c": (-180.0, 180.0)}
        out = {}
        for k in "xyzc":
            v = given.get(k) or getattr(spec, f"{k}_range") or default[k]
            if v[0] > v[1]:
                raise InputError(
                    f"--{k}-range: low {v[0]:g} is above high {v[1]:g}", f"--{k}-range"
                )
            out[k] = (float(v[0]), float(v[1]))
        if not rotate:
            out["c"] = (0.0, 0.0)
        return cls(**out)

    @property
    def low(self) -> NDArray[np.float64]:
        return np.array([self.x[0], self.y[0], self.z[0], self.c[0]])

    @property
    def high(self) -> NDArray[np.float64]:
        return np.array([self.x[1], self.y[1], self.z[1], self.c[1]])


@dataclass
class Samples:
    """Planned samples in unplaced program coordinates, each with its neighbours.

    ``prev``, ``here``, ``next`` (n, 6) are consecutive samples ``dt`` apart;
    ``carried`` (n, 6) is 1 on the axes that still carry the start at ``here``;
    ``tip`` (n, 3, 3) holds the tool tip of prev, here and next (base frame, mm).
    """

    prev: NDArray[np.float64]
    here: NDArray[np.float64]
    next: NDArray[np.float64]
    carried: NDArray[np.float64]
    tip: NDArray[np.float64]
    dt: float

    def extend(self, other: Samples) -> Samples:
        return Samples(
            *(
                np.concatenate([getattr(self, k), getattr(other, k)])
                for k in ("prev", "here", "next", "carried", "tip")
            ),
            self.dt,
        )

    @staticmethod
    def of(trip: NDArray[np.float64], dt: float) -> Samples:
        """From triplets (n, 3, ROW): position, carried, lengths, tip per sample."""
        return Samples(
            trip[:, 0, :6], trip[:, 1, :6], trip[:, 2, :6], trip[:, 1, 6:12], trip[:, :, 18:21], dt
        )


class _Reducer:
    """Streams sample blocks into triplets: all of them, or at most KEEP that matter."""

    def __init__(self) -> None:
        self.carry: NDArray | None = None  # the last two rows of the previous block
        self.parts: list[NDArray] = []
        self.count = 0
        self.group = GROUP
        self.reduced = False
        self.gid = np.empty(0, dtype=np.int64)

    def add(self, rows: NDArray[np.float64]) -> None:
        """rows (n, ROW): position, carried mask, unplaced leg lengths and tool tip per
        sample."""
        # the first sample is its own predecessor (the bed stands still before it)
        full = np.vstack([rows[:1] if self.carry is None else self.carry, rows])
        self.carry = full[-2:]
        if len(full) < 3:
            return
        self._take(np.stack([full[:-2], full[1:-1], full[2:]], axis=1))  # (m, 3, 12)

    def finish(self) -> None:
        """The last sample, its own successor (the bed stands still after it)."""
        if self.carry is not None and len(self.carry) == 2:
            self._take(np.stack([self.carry[0], self.carry[1], self.carry[1]])[None])

    def _take(self, trip: NDArray[np.float64]) -> None:
        index = self.count + np.arange(len(trip))
        self.count += len(trip)
        if not self.reduced and self.count <= ALL_SAMPLES:
            self.parts.append(trip)
            return
        if not self.reduced:  # too long to keep whole: reduce what is held, and go on so
            held = np.concatenate(self.parts) if self.parts else np.empty((0, 3, ROW))
            self.parts, self.reduced = [], True
            self.keys, self.gid = _extremes(held, np.arange(len(held)) // self.group)
        keys, gid = _extremes(trip, index // self.group)
        self.keys = np.concatenate([self.keys, keys])
        self.gid = np.concatenate([self.gid, gid])
        while len(self.keys) > KEEP:
            self.group *= 2
            self.keys, self.gid = _extremes(self.keys, self.gid // 2)

    def triplets(self) -> NDArray[np.float64]:
        if self.reduced:
            return self.keys
        return np.concatenate(self.parts) if self.parts else np.empty((0, 3, ROW))


def _extremes(trip: NDArray, gid: NDArray) -> tuple[NDArray, NDArray]:
    """Per group, the triplets whose middle sample is extreme along each direction, in
    each leg's unplaced length, and of the fastest and most accelerated motion (of x, y,
    z and of a, b, c)."""
    if len(trip) == 0:
        return trip, gid
    step = trip[:, 1, :6] - trip[:, 0, :6]
    bend = trip[:, 2, :6] - 2 * trip[:, 1, :6] + trip[:, 0, :6]
    rates = np.column_stack([
        np.linalg.norm(step[:, :3], axis=1), np.linalg.norm(step[:, 3:], axis=1),
        np.linalg.norm(bend[:, :3], axis=1), np.linalg.norm(bend[:, 3:], axis=1),
    ])  # fmt: skip
    legs = trip[:, 1, 12:18]
    proj = np.hstack([trip[:, 1, :6] @ DIRECTIONS.T, legs, -legs, rates])
    m = len(gid)
    starts = np.flatnonzero(np.concatenate([[True], gid[1:] != gid[:-1]]))  # gid is sorted
    counts = np.diff(np.append(starts, m))
    top = np.maximum.reduceat(proj, starts, axis=0)
    hit = proj == np.repeat(top, counts, axis=0)
    first = np.minimum.reduceat(np.where(hit, np.arange(m)[:, None], m), starts, axis=0)
    sel = np.unique(first)
    return trip[sel], gid[sel]


class _Carried:
    """How much each sample still carries the start, per axis (x, y, z), 0 to 1.

    :meth:`moves` interprets the program from ``start`` and, beside it, from ``start``
    shifted by SHIFT mm; where a coordinate differs it came from the start (not yet
    named, or moved incrementally from it). On the move that names an axis the share
    falls from 1 to 0 along the move. If only the shifted run fails (say an arc no
    longer on its circle), the comparison stops there.
    """

    def __init__(self, job: Job, start: NDArray[np.float64]) -> None:
        self.job = job
        self.start = tuple(float(v) for v in start)
        self.shifted = tuple(float(v) for v in start + np.array([SHIFT] * 3 + [0.0] * 3))
        self.bits = np.full(1024, UNSET, dtype=np.uint8)
        self.last = 7
        self.filled = 0  # bits[:filled] are final
        self.naming: dict[int, tuple[int, NDArray, NDArray]] = {}
        """line → (bits before it, its start, its end) for the moves that name axes."""

    def moves(self) -> Iterator[Move]:
        """The unplaced moves from ``start``, recording the carried axes on the way."""
        other: Iterator[Move] | None = self.job.program_moves(self.shifted)
        tick = self.job.progress
        here = np.array(self.start)
        for i, ma in enumerate(self.job.program_moves(self.start)):
            if tick is not None and i % 4096 == 0:
                tick(0, 0.0)  # a heartbeat while the unplaced plan is made
            before = self.last
            if other is not None:
                try:
                    mb = next(other)
                    self.last = sum(1 << j for j in range(3) if ma.end[j] != mb.end[j])
                except (InputError, StopIteration):
                    other = None
            end = np.array(ma.end)
            if self.last != before:
                self.naming[ma.line] = (before, here, end)
            here = end
            if ma.line >= len(self.bits):
                grown = np.full(max(2 * len(self.bits), ma.line + 1), UNSET, dtype=np.uint8)
                grown[: len(self.bits)] = self.bits
                self.bits = grown
            self.bits[ma.line] = self.last
            yield ma

    def _fill(self, hi: int) -> None:
        """Lines up to hi without a move of their own take the line before's bits."""
        lo = self.filled
        if hi < lo:
            return
        seg = self.bits[lo : hi + 1]
        idx = np.where(seg != UNSET, np.arange(len(seg)), -1)
        np.maximum.accumulate(idx, out=idx)
        before = self.bits[lo - 1] if lo else 7
        seg[:] = np.where(idx >= 0, seg[np.maximum(idx, 0)], before)
        self.filled = hi + 1

    def share(self, line: NDArray[np.int64], pos: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, 6): the share of the start each sample carries, per axis (lines read)."""
        line = np.minimum(line, len(self.bits) - 1)
        self._fill(int(line.max()) if len(line) else -1)
        out = _bits(self.bits[line])
        for ln, (before, a, b) in self.naming.items():
            on = np.flatnonzero(line == ln)
            if not len(on):
                continue
            seg = b - a
            span = float(seg @ seg)
            lam = np.clip((pos[on] - a) @ seg / span, 0.0, 1.0) if span > 0 else np.ones(len(on))
            was = _bits(np.array([before], dtype=np.uint8))[0]
            out[on] = was * (1.0 - lam[:, None]) + out[on] * lam[:, None]
        return out


def _bits(b: NDArray[np.uint8]) -> NDArray[np.float64]:
    out = np.zeros((len(b), 6))
    for j in range(3):
        out[:, j] = (b >> j) & 1
    return out


def path_samples(job: Job) -> tuple[Samples, _Carried]:
    """Plan the program once, unplaced, and keep its samples (every one, or those that
    matter), with the carried axes of each."""
    m = job.machine
    start = posemap.home_position(m)
    carried = _Carried(job, start)
    planner = Planner(m, rate_hz=job.options.rate_hz, start=start, source=job.source)
    red = _Reducer()
    for block in planner.samples(carried.moves()):
        tip = np.broadcast_to(m.tool_tip, (len(block.t), 3)) if block.tip is None else block.tip
        lengths = map_block(m, block.pos, with_poses=False, tip=block.tip)[1].T
        red.add(np.hstack([block.pos, carried.share(block.line, block.pos), lengths, tip]))
    red.finish()
    return Samples.of(red.triplets(), planner.dt), carried


class Objective:
    """The normalised margins of a fixture over a set of samples (see the module doc).

    Stroke, joint angles, speed and acceleration are evaluated on every sample kept;
    the condition number and the clearance (an SVD and 15 segment distances a
    sample) on the core, the kept samples' extremes. ``coarse`` evaluates
    everything on the core, for the grid.
    """

    def __init__(
        self, machine: Machine, samples: Samples, tick: Callable[[int, float], None] | None = None
    ) -> None:
        self.m = machine
        self.tick = tick
        self.home = posemap.home_position(machine)
        self.limits = limits_of(machine)
        self.evaluations = 0
        self.samples = samples

    @property
    def samples(self) -> Samples:
        return self._samples

    @samples.setter
    def samples(self, s: Samples) -> None:
        self._samples = s
        n = len(s.here)
        rows = np.zeros((n, 3, ROW))
        rows[:, 0, :6], rows[:, 1, :6], rows[:, 2, :6] = s.prev, s.here, s.next
        rows[:, :, 6:12] = s.carried[:, None, :]
        rows[:, :, 18:21] = s.tip
        if n:
            rows[:, 1, 12:18] = map_block(self.m, s.here, False, s.tip[:, 1])[1].T
        core, _ = _extremes(rows, np.arange(n) * CORE_GROUPS // max(n, 1))
        self.core = Samples.of(core, s.dt)

    def positions(self, f: Fixture, s: Samples, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Plate positions of unplaced samples p under f (carried axes follow the start)."""
        moved = f.to_machine(self.home) - self.home
        return f.to_plate(p + s.carried * moved)

    def margins(self, f: Fixture, coarse: bool = False) -> dict[str, float]:
        """The least normalised margin of each limit over the samples (or the core)."""
        self.evaluations += 1
        if self.tick is not None and self.evaluations % TICK == 0:
            self.tick(0, 0.0)
        m = self.m
        s, core = (self.core, self.core) if coarse else (self.samples, self.core)
        n = len(s.here)
        if n == 0:
            return dict.fromkeys(LIMITS, math.inf)
        pos = np.vstack([self.positions(f, s, p) for p in (s.prev, s.here, s.next)])
        _, lengths, poses = map_block(m, pos, tip=np.vstack([s.tip[:, k] for k in range(3)]))
        lp, lh, ln = lengths[:, :n], lengths[:, n : 2 * n], lengths[:, 2 * n :]
        lim = self.limits
        out = {
            "length_retracted": float((lh.min() - m.min_length) / m.stroke),
            "length_extended": float((m.max_length - lh.max()) / m.stroke),
        }
        base, plate = kin.joint_angles(m, poses[:, n : 2 * n].T)
        out["base_angle"] = float((lim["base_angle"] - base.max()) / lim["base_angle"])
        out["plate_angle"] = float((lim["plate_angle"] - plate.max()) / lim["plate_angle"])
        central = poses[:, n : 2 * n].T if coarse else self._poses(f, core)
        out["condition"] = float(
            (lim["condition"] - kin.condition(m, central).max()) / lim["condition"]
        )
        if lim["clearance"] > 0:
            gap = kin.leg_distances(m, central).min()
            out["clearance"] = float((gap - lim["clearance"]) / lim["clearance"])
        else:
            out["clearance"] = math.inf
        v = np.abs(lh - lp).max() / s.dt
        a = np.abs(ln - 2 * lh + lp).max() / s.dt**2
        out["speed"] = float((lim["speed"] - v) / lim["speed"])
        out["accel"] = float((lim["accel"] - a) / lim["accel"])
        return out

    def _poses(self, f: Fixture, s: Samples) -> NDArray[np.float64]:
        return map_block(self.m, self.positions(f, s, s.here), tip=s.tip[:, 1])[2].T

    def __call__(self, v: NDArray[np.float64], coarse: bool = False) -> float:
        return min(self.margins(Fixture.of(v), coarse).values())


def search(
    objective: Objective, bounds: Bounds, start: NDArray | None = None
) -> tuple[NDArray, float]:
    """The fixture (x, y, z, c) with the largest objective found in the bounds: a grid,
    then a compass search from its STARTS best points, from ``start`` if given and
    from the fixture 0, 0, 0, 0 when the bounds hold it."""
    lo, hi = bounds.low, bounds.high
    axes = [
        np.linspace(lo[k], hi[k], n) if hi[k] > lo[k] else np.array([lo[k]])
        for k, n in enumerate(GRID)
    ]
    if hi[3] - lo[3] >= 360.0 and len(axes[3]) > 1:  # a full turn: do not count ±180 twice
        axes[3] = np.linspace(lo[3], hi[3], GRID[3] + 1)[:-1]
    points = np.array(list(itertools.product(*axes)))
    scores = np.array([objective(p, coarse=True) for p in points])
    order = np.argsort(-scores)[:STARTS]
    seeds = [points[i] for i in order]
    if start is not None:
        seeds.append(np.asarray(start, dtype=np.float64))
    if np.all(lo <= 0) and np.all(hi >= 0):
        seeds.append(np.zeros(4))  # where the program stands: never answer worse
    step0 = np.array([(hi[k] - lo[k]) / max(len(axes[k]) - 1, 1) / 2 for k in range(4)])
    best_v, best = None, -math.inf
    for seed in seeds:
        v, score = _compass(objective, np.clip(seed, lo, hi), step0.copy(), lo, hi)
        if score > best:
            best_v, best = v, score
    return best_v, best


def _compass(objective, v, step, lo, hi) -> tuple[NDArray, float]:
    """Compass search: try ± each step, move to the best improvement, else halve."""
    score = objective(v)
    stop = np.array([STEP_MM, STEP_MM, STEP_MM, STEP_DEG])
    active = hi > lo
    while np.any(step[active] >= stop[active]):
        best_v, best = v, score
        for k in np.flatnonzero(active & (step >= stop)):
            for sign in (1.0, -1.0):
                w = v.copy()
                w[k] = np.clip(w[k] + sign * step[k], lo[k], hi[k])
                if w[k] == v[k]:
                    continue
                s = objective(w)
                if s > best:
                    best_v, best = w, s
        if best > score:
            v, score = best_v, best
        else:
            step = step / 2.0
    return v, score


@dataclass
class Placement:
    """What ``place`` found: the fixture, whether the full post fits there, its margins."""

    fixture: Fixture
    fits: bool
    margins: dict[str, float]
    """Normalised margins of each limit, from the full post at the fixture."""
    binding: str
    margin_mm: float
    """The least stroke margin (mm), over both ends of every leg."""
    report: dict
    searched: float
    """The search's objective at the fixture (on the kept samples)."""
    unplaced: float
    """The objective where the program stands (fixture 0, 0, 0)."""
    evaluations: int
    rounds: int

    def as_dict(self) -> dict:
        """The result as ``hexapod place --json`` prints it and a job's report holds it."""
        return {
            "fits": self.fits,
            "fixture": self.fixture.as_list(),
            "margin_mm": self.margin_mm,
            "margins": self.margins,
            "binding": self.binding,
            "unplaced_margin": self.unplaced,
            "searched_margin": self.searched,
            "evaluations": self.evaluations,
            "searches": self.rounds,
            "violations": self.report["violations"],
        }


def report_margins(job: Job, report: dict) -> dict[str, float]:
    """Normalised margins of each limit from a post's report: exact extremes (the
    condition number and clearance exact at every 32nd sample and wherever the limit
    is in reach; the verdict itself is certified on every sample)."""
    m = job.machine
    legs = report["legs"]
    lim = report["limits"]
    out = {
        "length_retracted": min(x["margin_retracted"] for x in legs) / m.stroke,
        "length_extended": min(x["margin_extended"] for x in legs) / m.stroke,
        "base_angle": min(x["base_angle_margin"] for x in legs) / lim["base_angle"],
        "plate_angle": min(x["plate_angle_margin"] for x in legs) / lim["plate_angle"],
        "condition": (lim["condition"] - report["condition_max"]) / lim["condition"],
        "speed": min(x["speed_margin"] for x in legs) / lim["speed"],
        "accel": min(x["accel_margin"] for x in legs) / lim["accel"],
    }
    gap = report["clearance_min"]
    out["clearance"] = (
        (gap - lim["clearance"]) / lim["clearance"]
        if lim["clearance"] > 0 and gap is not None
        else math.inf
    )
    return {k: float(out[k]) for k in LIMITS}


def place(job: Job, bounds: Bounds) -> Placement:
    """Search the fixture of ``job``'s program on its machine, and post it there to verify.

    ``job`` gives the program and the options (its own fixture is ignored); its
    ``progress`` callback, if any, is called with line 0 while the search runs and
    as the verifying post goes after.
    """
    samples, carried = path_samples(job)
    objective = Objective(job.machine, samples, job.progress)
    unplaced = objective(np.zeros(4))
    v, score = search(objective, bounds, start=workspace_start(job.machine, samples, bounds))
    rounds = 1
    while True:
        placed = Job(
            job.program, job.machine, replace(job.options, fixture=Fixture.of(v)),
            text=job.text, source=job.source, progress=job.progress,
        )  # fmt: skip
        worst = _run_collecting_worst(placed, carried)
        report = placed.report()
        margins = report_margins(placed, report)
        shape = [k for k in LIMITS if k not in ("speed", "accel")]  # the timing's own
        searched = objective.margins(Fixture.of(v))
        if (
            min(margins[k] for k in shape) >= min(searched[k] for k in shape) - AGREE
            or rounds >= ROUNDS
            or len(worst.here) == 0
        ):
            break
        objective.samples = objective.samples.extend(worst)  # the post found worse ones
        v, score = search(objective, bounds, start=v)
        rounds += 1
    legs = report["legs"]
    margin_mm = min(min(x["margin_retracted"], x["margin_extended"]) for x in legs)
    return Placement(
        fixture=Fixture.of(v),
        fits=bool(report["fits"]),
        margins=margins,
        binding=min(margins, key=margins.get),
        margin_mm=float(margin_mm),
        report=report,
        searched=float(score),
        unplaced=float(unplaced),
        evaluations=objective.evaluations,
        rounds=rounds,
    )


def workspace_start(machine: Machine, s: Samples, bounds: Bounds) -> NDArray[np.float64] | None:
    """A first guess from the machinable volume: the fixture that puts the middle of the
    program's extent at the centre of the largest box inside the volume (at home's
    orientation, on a coarse map); None when the program turns the plate or no point
    is reachable. The search starts from it beside its own grid's best points."""
    if np.any(s.here[:, 3:] != 0.0):
        return None
    w = workspace(machine, cells=WORKSPACE_CELLS, dexterous=False)
    if w.volume == 0.0:
        return None
    middle = 0.5 * (s.here[:, :3].min(axis=0) + s.here[:, :3].max(axis=0))
    return np.clip(np.append(w.box.center - middle, 0.0), bounds.low, bounds.high)


def _run_collecting_worst(job: Job, carried: _Carried) -> Samples:
    """Run the post; keep, as unplaced samples, the WORST with the least margin of
    stroke or joint angle (normalised), with their neighbours."""
    m = job.machine
    f = job.options.fixture
    home = posemap.home_position(m)
    moved = f.to_machine(home) - home
    lim = limits_of(m)
    keep_margin = np.empty(0)
    keep_trip = np.empty((0, 3, 9))
    keep_line = np.empty(0, dtype=np.int64)
    tail_pos, tail_line = np.empty((0, 9)), np.empty(0, np.int64)
    tail_pose, tail_len = np.empty((0, 6)), np.empty((0, 6))
    for frame in job.frames():
        pos = np.vstack([tail_pos, np.hstack([frame.pos, frame.tip])])  # with each sample's tip
        line = np.concatenate([tail_line, frame.line])
        pose = np.vstack([tail_pose, frame.pose])
        every = np.vstack([tail_len, frame.lengths])  # the post's own leg lengths
        tail_pos, tail_line, tail_pose, tail_len = pos[-2:], line[-2:], pose[-2:], every[-2:]
        if len(pos) < 3:
            continue
        lengths = every[1:-1]
        base, plate = kin.joint_angles(m, pose[1:-1])
        margin = np.minimum.reduce([
            ((lengths - m.min_length) / m.stroke).min(axis=1),
            ((m.max_length - lengths) / m.stroke).min(axis=1),
            ((lim["base_angle"] - base) / lim["base_angle"]).min(axis=1),
            ((lim["plate_angle"] - plate) / lim["plate_angle"]).min(axis=1),
        ])  # fmt: skip
        k = min(WORST, len(margin))
        idx = np.argpartition(margin, k - 1)[:k]
        trip = np.stack([pos[idx], pos[idx + 1], pos[idx + 2]], axis=1)
        keep_margin = np.concatenate([keep_margin, margin[idx]])
        keep_trip = np.concatenate([keep_trip, trip])
        keep_line = np.concatenate([keep_line, line[idx + 1]])
        top = np.argsort(keep_margin, kind="stable")[:WORST]
        keep_margin, keep_trip, keep_line = keep_margin[top], keep_trip[top], keep_line[top]
    placed = f.to_machine(keep_trip[:, :, :6])  # what the program saw: the start moved
    share = carried.share(keep_line, placed[:, 1])  # (the share along a naming move: near)
    unplaced = placed - share[:, None, :] * moved
    tips = keep_trip[:, :, 6:]
    return Samples(unplaced[:, 0], unplaced[:, 1], unplaced[:, 2], share, tips, job.dt)
