"""Data shaped for viewing a job: its program text, a bounded leg envelope, replay frames.

The web page draws from these so that a job of millions of samples never reaches
the browser: the envelope is at most ``MAX_POINTS`` buckets (the min and max of
every leg's extension over each), and the frames are at most ``MAX_FRAMES``
evenly spaced samples with the plate joints already placed in the base frame
(the kinematics stay in :mod:`postproc.machine.kinematics`; the page never re-derives
them). Both read the stored ``.npy`` results memory-mapped, a block at a time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Query
from fastapi.responses import FileResponse
from numpy.typing import NDArray
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from postproc import machine as machine_mod
from postproc.errors import InputError
from postproc.machine import kinematics, rotation
from postproc.output.sinks import LEG_COLUMNS, POSE_COLUMNS

from ..deps import ROW, SETTINGS, STORE, authorized, result_file
from ..problems import Problem
from ..runner import resolve_machine
from ..schemas import problems
from ..settings import Settings
from ..store import JobRow, Store

MAX_POINTS = 5000
"""Most buckets an envelope has (a plot a few thousand pixels wide needs no more)."""
MAX_FRAMES = 5000
"""Most replay frames one request returns."""
BLOCK = 1 << 16
"""Rows read from a stored stream at a time."""
DIGITS = 4
"""Decimals (mm) the viewing data is rounded to: 0.1 µm."""

router = APIRouter(prefix="/api/v1", dependencies=[Depends(authorized)])
PROBLEMS = problems(401, 404, 409, 422)


class Envelope(BaseModel):
    """Min and max of each leg's extension (length − retracted, mm) over time buckets."""

    samples: int = Field(description="samples in the requested time range")
    total: int = Field(description="samples in the whole job")
    t_start: list[float] = Field(description="each bucket's first sample time (s)")
    t_end: list[float] = Field(description="each bucket's last sample time (s)")
    min: list[list[float]] = Field(description="per bucket, legs 1..6: the least extension")
    max: list[list[float]] = Field(description="per bucket, legs 1..6: the greatest extension")
    retracted_mm: float
    stroke_mm: float


class Frames(BaseModel):
    """Evenly spaced samples of a job for replay: pose, legs and where the plate joints are."""

    total: int
    index: list[int] = Field(description="sample numbers in the job's streams")
    t: list[float]
    line: list[int]
    pose: list[list[float]] = Field(description="x, y, z mm; roll, pitch, yaw deg")
    lengths: list[list[float]] = Field(description="legs 1..6, joint to joint, mm")
    margin_mm: list[list[float]] = Field(
        description="legs 1..6: distance to the nearer stroke end (negative: outside it)"
    )
    plate_joints: list[list[list[float]]] = Field(
        description="per frame, joints 1..6: x, y, z in the base frame, mm"
    )


class Geometry(BaseModel):
    """What a drawing of the machine needs, in the base frame unless said (mm, deg)."""

    base_joints: list[list[float]]
    plate_joints: list[list[float]] = Field(description="in the top-plate frame")
    home_pose: list[float]
    home_plate_joints: list[list[float]] = Field(description="at the home pose")
    home_lengths: list[float]
    tool_tip: list[float]
    length_min: float
    length_max: float
    retracted_mm: float
    stroke_mm: float


def envelope(
    rows: NDArray, columns: tuple[str, ...], i0: int, i1: int, points: int, offset: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """(first, last, min, max) of rows[i0:i1] in at most ``points`` equal-count buckets.

    ``rows`` is a structured array (memory-mapped is fine) read BLOCK rows at a
    time; values are ``rows[c] − offset`` for the columns. With fewer rows than
    points each bucket is one sample. first/last are the buckets' sample indices.
    """
    n = i1 - i0
    k = min(points, n)
    edges = i0 + (np.arange(k + 1) * n) // k
    lo = np.full((k, len(columns)), np.inf)
    hi = np.full((k, len(columns)), -np.inf)
    for c0 in range(i0, i1, BLOCK):
        c1 = min(c0 + BLOCK, i1)
        block = np.column_stack([rows[c][c0:c1] for c in columns]) - offset
        first = int(np.searchsorted(edges, c0, side="right")) - 1
        inner = edges[(edges > c0) & (edges < c1)]
        starts = np.concatenate([[c0], inner]) - c0
        ks = first + np.arange(len(starts))
        lo[ks] = np.minimum(lo[ks], np.minimum.reduceat(block, starts, axis=0))
        hi[ks] = np.maximum(hi[ks], np.maximum.reduceat(block, starts, axis=0))
    return edges[:-1], edges[1:] - 1, lo, hi


def _range(t: NDArray, t0: float | None, t1: float | None) -> tuple[int, int]:
    """Sample indices [i0, i1) with t0 ≤ t ≤ t1 (the whole stream when not given)."""
    if t0 is not None and t1 is not None and t1 <= t0:
        raise Problem(422, "t1: must be greater than t0", field="t1")
    i0 = 0 if t0 is None else int(np.searchsorted(t, t0, side="left"))
    i1 = len(t) if t1 is None else int(np.searchsorted(t, t1, side="right"))
    return i0, i1


def _stream(settings: Settings, row: JobRow, what: str) -> NDArray:
    return np.load(result_file(settings, row, what), mmap_mode="r")


def _machine(store: Store, name: str) -> machine_mod.Machine:
    try:
        return resolve_machine(store, name)
    except InputError:
        raise Problem(404, f"no machine {name!r}") from None


def _evenly(
    legs: NDArray, poses: NDArray, m: machine_mod.Machine, i0: int, i1: int, points: int
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """At most ``points`` evenly spaced samples of [i0, i1), first and last included: their
    indices, poses (k, 6), leg lengths (k, 6) and each leg's margin to the nearer stroke
    end (k, 6)."""
    index = np.unique(
        np.linspace(i0, i1 - 1, min(points, max(i1 - i0, 0))).round().astype(np.int64)
    )
    pose = np.column_stack([poses[c][index] for c in POSE_COLUMNS]).reshape(-1, 6)
    lengths = np.column_stack([legs[c][index] for c in LEG_COLUMNS]).reshape(-1, 6)
    return index, pose, lengths, np.minimum(lengths - m.min_length, m.max_length - lengths)


def _rounded(a: NDArray) -> list:
    return np.round(a, DIGITS).tolist()


POINTS = Annotated[int, Query(ge=1, le=MAX_POINTS, description="most buckets")]
FRAMES = Annotated[int, Query(ge=1, le=MAX_FRAMES, description="most frames")]
T0 = Annotated[float | None, Query(ge=0, le=1e9, description="from this time (s)")]
T1 = Annotated[float | None, Query(ge=0, le=1e9, description="to this time (s)")]


@router.get(
    "/jobs/{job_id}/program",
    operation_id="job_program",
    tags=["jobs"],
    response_class=FileResponse,
    responses={**PROBLEMS, 200: {"content": {"text/plain": {}}}},
)
async def job_program(row: ROW, settings: SETTINGS) -> FileResponse:
    """The submitted program, as text."""
    path: Path = settings.programs / f"{row.id}.ngc"
    if not path.exists():
        raise Problem(404, f"job {row.id} has no stored program")
    return FileResponse(path, media_type="text/plain; charset=utf-8")


@router.get(
    "/jobs/{job_id}/legs/envelope", operation_id="job_envelope", tags=["jobs"], responses=PROBLEMS
)
async def job_envelope(
    row: ROW, settings: SETTINGS, store: STORE, points: POINTS = 1000, t0: T0 = None, t1: T1 = None
) -> Envelope:
    """Leg extensions over [t0, t1] as at most ``points`` min/max buckets, for plots."""
    rows = _stream(settings, row, "legs.npy")
    m = await run_in_threadpool(_machine, store, row.machine)

    def compute() -> Envelope:
        i0, i1 = _range(rows["t"], t0, t1)
        if i1 <= i0:
            first = last = np.empty(0, dtype=np.int64)
            lo = hi = np.empty((0, 6))
        else:
            first, last, lo, hi = envelope(rows, LEG_COLUMNS, i0, i1, points, m.retracted)
        return Envelope(
            samples=i1 - i0,
            total=len(rows),
            t_start=rows["t"][first].tolist(),
            t_end=rows["t"][last].tolist(),
            min=_rounded(lo),
            max=_rounded(hi),
            retracted_mm=m.retracted,
            stroke_mm=m.stroke,
        )

    return await run_in_threadpool(compute)


@router.get("/jobs/{job_id}/frames", operation_id="job_frames", tags=["jobs"], responses=PROBLEMS)
async def job_frames(
    row: ROW, settings: SETTINGS, store: STORE, points: FRAMES = 600, t0: T0 = None, t1: T1 = None
) -> Frames:
    """At most ``points`` evenly spaced samples over [t0, t1], first and last included,
    with their poses, leg lengths and margins, and the plate joints in the base frame."""
    legs = _stream(settings, row, "legs.npy")
    poses = _stream(settings, row, "poses.npy")
    m = await run_in_threadpool(_machine, store, row.machine)

    def compute() -> Frames:
        i0, i1 = _range(legs["t"], t0, t1)
        index, pose, lengths, margin = _evenly(legs, poses, m, i0, i1, points)
        return Frames(
            total=len(legs),
            index=index.tolist(),
            t=legs["t"][index].tolist(),
            line=legs["line"][index].tolist(),
            pose=_rounded(pose),
            lengths=_rounded(lengths),
            margin_mm=_rounded(margin),
            plate_joints=_rounded(kinematics.plate_joints(m, pose)),
        )

    return await run_in_threadpool(compute)


class Toolpath(BaseModel):
    """Evenly spaced samples of a job's path in the part frame (its machine coordinates),
    with each one's least margin, and how far the program turns the plate."""

    total: int
    t: list[float]
    line: list[int]
    position: list[list[float]] = Field(
        description="x, y, z of the part point at the tool (mm, the plate frame; with a "
        "tool length offset, the gauge point's)"
    )
    margin_mm: list[float] = Field(description="the least of the legs' margins to a stroke end")
    tilt_deg: float = Field(description="the largest tilt of the plate from home, any axis")
    yaw_deg: float = Field(description="the largest turn of the plate about the vertical")


@router.get(
    "/jobs/{job_id}/toolpath", operation_id="job_toolpath", tags=["jobs"], responses=PROBLEMS
)
async def job_toolpath(
    row: ROW, settings: SETTINGS, store: STORE, points: FRAMES = 4000
) -> Toolpath:
    """At most ``points`` evenly spaced samples of the path, first and last included: where
    the part is at the tool (T = tip − R·p solved for p), its margin, and the plate's
    largest tilt and turn from home over every sample (the workspace it needs)."""
    legs = _stream(settings, row, "legs.npy")
    poses = _stream(settings, row, "poses.npy")
    m = await run_in_threadpool(_machine, store, row.machine)

    def compute() -> Toolpath:
        n = len(legs)
        index, pose, _, margin = _evenly(legs, poses, m, 0, n, points)
        margin = margin.min(axis=1)
        R = rotation.matrix_from_rpy(pose[:, 3:]).reshape(-1, 3, 3)
        p = np.einsum("nji,nj->ni", R, m.tool_tip - pose[:, :3])
        tilt, turn = 0.0, 0.0
        for a in range(0, n, BLOCK):  # the extremes over every sample, a block at a time
            block = np.column_stack([poses[c][a : a + BLOCK] for c in POSE_COLUMNS[3:]])
            Rb = rotation.matrix_from_rpy(block).reshape(-1, 3, 3) @ m.home_rotation.T
            tilt = max(tilt, float(np.degrees(np.arccos(np.clip(Rb[:, 2, 2], -1, 1))).max()))
            turn = max(turn, float(np.abs(np.degrees(np.arctan2(Rb[:, 1, 0], Rb[:, 0, 0]))).max()))
        return Toolpath(
            total=n,
            t=legs["t"][index].tolist(),
            line=legs["line"][index].tolist(),
            position=_rounded(p),
            margin_mm=_rounded(margin),
            tilt_deg=round(tilt, 6),
            yaw_deg=round(turn, 6),
        )

    return await run_in_threadpool(compute)


@router.get("/machines/{name}/geometry", tags=["machines"], responses=PROBLEMS)
async def machine_geometry(name: str, store: STORE) -> Geometry:
    """Joints, home pose, tool tip and stroke of a machine, to draw it."""
    m = await run_in_threadpool(_machine, store, name)
    home = m.home[None, :]
    return Geometry(
        base_joints=m.base_joints.tolist(),
        plate_joints=m.plate_joints.tolist(),
        home_pose=m.home.tolist(),
        home_plate_joints=kinematics.plate_joints(m, home)[0].tolist(),
        home_lengths=kinematics.inverse(m, home)[0].tolist(),
        tool_tip=m.tool_tip.tolist(),
        length_min=m.min_length,
        length_max=m.max_length,
        retracted_mm=m.retracted,
        stroke_mm=m.stroke,
    )
