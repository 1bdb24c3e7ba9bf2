"""The FastAPI application: machines and jobs under /api/v1, health, problem+json errors.

Submissions are stored (program file written and synced, job row committed)
before ``202 Accepted`` goes out, so an accepted job survives a crash; the
dispatcher started with the app runs them. See docs/service.md.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import uuid
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import Depends, FastAPI, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from postproc import __version__, csvtable
from postproc import machine as machine_mod
from postproc.errors import InputError
from postproc.estimate import duration_bound
from postproc.fixture import Fixture
from postproc.gcode import parse_file
from postproc.posemap import home_position
from postproc.sinks import LEG_COLUMNS, POSE_COLUMNS

from . import pages, problems, uploads, views
from .deps import JOB_ID, authorized, job_row
from .guards import Guards
from .problems import Problem
from .runner import CapExceeded, Dispatcher, check_caps, disk_free, resolve_machine, result_dir
from .settings import Settings
from .store import TERMINAL, JobRow, Store, aware

EXTENSIONS = (".nc", ".ngc", ".tap", ".gcode")
FORMATS = {"csv": "text/csv", "ndjson": "application/x-ndjson", "npy": "application/x-npy"}
FORMAT = Annotated[
    Literal["csv", "ndjson", "npy"] | None,
    Query(alias="format", description="overrides Accept: csv, ndjson or npy"),
]


# -- response models (they document the API in OpenAPI) ---------------------------


class ProblemModel(BaseModel):
    """RFC 9457 problem details; G-code errors add ``line`` and ``column``."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str | None = None
    line: int | None = None
    column: int | None = None
    field: str | None = None


class MachineSummary(BaseModel):
    name: str
    source: Literal["preset", "registered"]
    description: str = ""


class MachineList(BaseModel):
    machines: list[MachineSummary]


class MachineDetail(MachineSummary):
    spec: dict[str, Any]
    toml: str


class ProgramInfo(BaseModel):
    name: str
    size: int
    lines: int


class JobOptions(BaseModel):
    rate: float | None = Field(None, gt=0, le=100_000, description="sample rate in Hz")
    fit_feed: bool = False
    strict: bool = False
    fixture: list[float] | None = Field(
        None,
        min_length=3,
        max_length=4,
        description="where the program's zero sits on the plate: x, y, z mm (plate frame) "
        "and optionally c deg about its normal (docs/placement.md)",
    )
    place: bool = Field(
        False, description="search the placement first (hexapod place) and post there"
    )


class Timings(BaseModel):
    queued_s: float | None = None
    run_s: float | None = None


class JobModel(BaseModel):
    id: str
    status: Literal["queued", "running", "succeeded", "limits_violated", "failed", "cancelled"]
    machine: str
    program: ProgramInfo
    options: JobOptions
    progress: float = Field(ge=0, le=1)
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    timings: Timings
    attempts: int
    error: dict[str, Any] | None = None
    report: dict[str, Any] | None = None
    links: dict[str, str]


class JobList(BaseModel):
    items: list[JobModel]
    total: int
    limit: int
    offset: int


PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": ProblemModel, "content": {"application/problem+json": {}}}
    for code in (400, 401, 404, 409, 413, 415, 422)
}


# -- the app ----------------------------------------------------------------------


def create_app(settings: Settings, start_workers: bool = True) -> FastAPI:
    """The service for ``settings``; ``start_workers=False`` serves the API only."""
    settings.prepare()
    state: dict[str, Any] = {}

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store(settings.database_url)
        state["store"] = store
        app.state.store = store
        dispatcher = Dispatcher(settings, store) if start_workers else None
        state["dispatcher"] = dispatcher
        if dispatcher:
            dispatcher.start()
        yield
        if dispatcher:
            dispatcher.stop()
        store.dispose()

    app = FastAPI(
        title="hexapod-post",
        version=__version__,
        summary="G-code to hexapod leg-length streams, as jobs.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    problems.install(app)
    app.add_middleware(Guards, loopback_only=settings.loopback_only)

    def store() -> Store:
        return state["store"]

    def wake() -> None:
        if state.get("dispatcher"):
            state["dispatcher"].wake.set()

    api = [Depends(authorized)]

    @app.get("/healthz", tags=["health"], summary="Liveness")
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.get("/readyz", tags=["health"], summary="Readiness: the store answers, workers run")
    async def readyz() -> JSONResponse:
        try:
            await run_in_threadpool(store().list, None, None, None, 1, 0)
        except Exception as exc:  # the store is down
            raise Problem(503, f"job store unavailable: {type(exc).__name__}") from None
        d = state.get("dispatcher")
        if d is not None and not d.alive:
            raise Problem(503, "job dispatcher stopped")
        return JSONResponse({"status": "ready"})

    # -- machines -------------------------------------------------------------

    @app.get("/api/v1/machines", tags=["machines"], dependencies=api, response_model=MachineList)
    async def list_machines() -> MachineList:
        out = [
            MachineSummary(
                name=n, source="preset", description=machine_mod.load(n).spec.description
            )
            for n in machine_mod.presets()
        ]
        for row in await run_in_threadpool(store().machines):
            spec = machine_mod.from_toml(row.toml).spec
            out.append(
                MachineSummary(name=row.name, source="registered", description=spec.description)
            )
        return MachineList(machines=out)

    @app.get(
        "/api/v1/machines/{name}",
        tags=["machines"],
        dependencies=api,
        response_model=MachineDetail,
        responses=PROBLEMS,
    )
    async def get_machine(name: str) -> MachineDetail:
        source = "preset" if name in machine_mod.presets() else "registered"
        try:
            m = await run_in_threadpool(resolve_machine, store(), name)
        except InputError:
            raise Problem(404, f"no machine {name!r}") from None
        return _machine_detail(name, source, m)

    @app.post(
        "/api/v1/machines",
        tags=["machines"],
        dependencies=api,
        status_code=201,
        response_model=MachineDetail,
        responses=PROBLEMS,
        openapi_extra={
            "requestBody": {
                "content": {
                    "application/toml": {"schema": {"type": "string"}},
                    "text/plain": {"schema": {"type": "string"}},
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "properties": {"machine": {"type": "string", "format": "binary"}},
                            "required": ["machine"],
                        }
                    },
                },
                "required": True,
            }
        },
    )
    async def register_machine(request: Request) -> JSONResponse:
        """Register a machine file (TOML); it is validated, 422 names the field."""
        ctype = _content_type(request)
        if ctype == "multipart/form-data":
            form = await request.form()
            upload = form.get("machine")
            if upload is None or isinstance(upload, str):
                raise Problem(422, "machine: a machine file is required", field="machine")
            raw = await upload.read(settings.max_upload + 1)
        elif ctype in ("application/toml", "text/plain", "text/x-toml", "application/x-toml"):
            raw = await uploads.read_body(request.stream(), settings.max_upload)
        else:
            raise Problem(415, "send the machine file as application/toml, text/plain or multipart")
        if len(raw) > settings.max_upload:
            raise Problem(413, f"machine file over {settings.max_upload} bytes")
        try:
            text = raw.decode("utf-8")
            m = machine_mod.from_toml(text, "machine file")
        except UnicodeDecodeError:
            raise Problem(422, "machine file is not UTF-8 text") from None
        except InputError as exc:
            raise problems.from_input_error(exc, 422, "Invalid machine file") from None
        name = m.name
        if name in machine_mod.presets() or not re.fullmatch(r"[A-Za-z0-9._-]{1,100}", name):
            raise Problem(
                409 if name in machine_mod.presets() else 422,
                f"machine name {name!r} is a preset or not a plain name (letters, digits, . _ -)",
                field="name",
            )
        if not await run_in_threadpool(store().add_machine, name, m.to_toml()):
            raise Problem(409, f"a machine named {name!r} is already registered", field="name")
        return JSONResponse(
            _machine_detail(name, "registered", m).model_dump(mode="json"),
            status_code=201,
            headers={"Location": f"/api/v1/machines/{name}"},
        )

    # -- jobs --------------------------------------------------------------------

    @app.post(
        "/api/v1/jobs",
        tags=["jobs"],
        dependencies=api,
        status_code=202,
        response_model=JobModel,
        responses=PROBLEMS,
        openapi_extra={
            "parameters": [
                {
                    "name": n,
                    "in": "query",
                    "required": False,
                    "schema": sch,
                    "description": "with a text/plain body",
                }
                for n, sch in (
                    ("machine", {"type": "string"}),
                    ("rate", {"type": "number", "exclusiveMinimum": 0}),
                    ("fit_feed", {"type": "boolean"}),
                    ("strict", {"type": "boolean"}),
                    ("fixture", {"type": "string", "description": "X,Y,Z[,C]"}),
                    ("place", {"type": "boolean"}),
                    ("name", {"type": "string"}),
                )
            ],
            "requestBody": {
                "content": {
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "properties": {
                                "program": {"type": "string", "format": "binary"},
                                "machine": {"type": "string"},
                                "rate": {"type": "number", "exclusiveMinimum": 0},
                                "fit_feed": {"type": "boolean"},
                                "strict": {"type": "boolean"},
                                "fixture": {"type": "string", "description": "X,Y,Z[,C]"},
                                "place": {"type": "boolean"},
                            },
                            "required": ["program", "machine"],
                        }
                    },
                    "text/plain": {"schema": {"type": "string"}},
                },
                "required": True,
            },
        },
    )
    async def submit(request: Request) -> JSONResponse:
        """Submit a G-code program (.nc .ngc .tap .gcode) for a machine; 202 with the job."""
        declared = request.headers.get("content-length")
        if declared and declared.isdigit() and int(declared) > settings.max_upload + (1 << 16):
            raise Problem(413, f"program over the {settings.max_upload}-byte limit")
        free = await run_in_threadpool(disk_free, settings)
        if free < settings.min_free_bytes:
            raise Problem(
                507,
                f"the disk has {free:,} bytes free, under the {settings.min_free_bytes:,} the "
                "service keeps: no new jobs until space is freed",
            )
        ctype = _content_type(request)
        job_id = uuid.uuid4().hex
        tmp = settings.programs / f".{job_id}.upload"
        try:
            if ctype == "multipart/form-data":
                fields, name = await uploads.receive_multipart(
                    request.headers["content-type"],
                    request.stream(),
                    tmp,
                    settings.max_upload,
                    "program",
                )
            elif ctype == "text/plain":
                fields = {}
                for k, v in request.query_params.multi_items():
                    if k in fields:
                        raise Problem(422, f"{k}: given more than once", field=k)
                    fields[k] = v
                name = fields.pop("name", None) or "program.ngc"
                await uploads.stream_to(request.stream(), tmp, settings.max_upload)
            else:
                raise Problem(
                    415,
                    "send the program as multipart/form-data (field 'program') "
                    "or as a text/plain body",
                )
            _check_name(name)
            options, machine = _options(fields)
            try:
                m = await run_in_threadpool(resolve_machine, store(), machine)
            except InputError as exc:
                raise Problem(422, f"machine: {exc.message}", field="machine") from None
            lines, size = await run_in_threadpool(_validate, tmp, name, settings, options, m)
            path = settings.programs / f"{job_id}.ngc"
            os.replace(tmp, path)
            _fsync_dir(settings.programs)
        finally:
            tmp.unlink(missing_ok=True)
        row = await run_in_threadpool(
            store().create_job,
            id=job_id,
            machine=machine,
            program_name=name,
            program_size=size,
            program_lines=lines,
            options=options.model_dump(),
        )
        wake()
        return JSONResponse(
            _job(row).model_dump(mode="json"),
            status_code=202,
            headers={"Location": f"/api/v1/jobs/{row.id}"},
        )

    @app.get(
        "/api/v1/jobs", tags=["jobs"], dependencies=api, response_model=JobList, responses=PROBLEMS
    )
    async def list_jobs(
        status: Annotated[
            Literal["queued", "running", "succeeded", "limits_violated", "failed", "cancelled"]
            | None,
            Query(description="only jobs in this state"),
        ] = None,
        since: Annotated[
            datetime | None, Query(description="created at or after (ISO 8601)")
        ] = None,
        before: Annotated[datetime | None, Query(description="created before (ISO 8601)")] = None,
        limit: Annotated[int, Query(ge=1, le=500)] = 50,
        offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
    ) -> JobList:
        rows, total = await run_in_threadpool(
            store().list, status, _naive(since), _naive(before), limit, offset
        )
        return JobList(items=[_job(r) for r in rows], total=total, limit=limit, offset=offset)

    async def _get(job_id: str) -> JobRow:
        return await job_row(job_id, store())

    @app.get(
        "/api/v1/jobs/{job_id}",
        tags=["jobs"],
        dependencies=api,
        response_model=JobModel,
        responses=PROBLEMS,
    )
    async def get_job(job_id: JOB_ID) -> JobModel:
        return _job(await _get(job_id))

    @app.get(
        "/api/v1/jobs/{job_id}/events",
        tags=["jobs"],
        dependencies=api,
        response_class=EventSourceResponse,
        responses=PROBLEMS,
    )
    async def job_events(
        job_id: JOB_ID, row: Annotated[JobRow, Depends(job_row)]
    ) -> AsyncIterator[ServerSentEvent]:
        """Progress as server-sent events: ``status`` on every change, ``progress`` while
        running, and a last event named after the end state (``deleted`` if the job is
        deleted while watched). An unknown job is 404 before the stream starts."""
        seen: tuple | None = None
        while True:
            key = (row.status, round(row.progress, 3))
            if key != seen:
                seen = key
                data = {"id": row.id, "status": row.status, "progress": row.progress}
                name = (
                    row.status
                    if row.status in TERMINAL
                    else ("progress" if row.status == "running" else "status")
                )
                yield ServerSentEvent(data=data, event=name)
            if row.status in TERMINAL:
                return
            await asyncio.sleep(0.2)
            now = await run_in_threadpool(store().get, job_id)
            if now is None:
                yield ServerSentEvent(
                    data={"id": job_id, "status": "deleted", "progress": row.progress},
                    event="deleted",
                )
                return
            row = now

    def _results(row: JobRow, what: str) -> Path:
        if row.status not in ("succeeded", "limits_violated"):
            raise Problem(409, f"job {row.id} is {row.status}: it has no results")
        path = result_dir(settings, row.id, row.attempts) / what
        if not path.exists():
            raise Problem(409, f"job {row.id} has no {what}")
        return path

    def _stream(request: Request, job_id: str, fmt: str | None, what: str, columns: Sequence[str]):
        async def go():
            row = await _get(job_id)
            path = _results(row, what)
            kind = _negotiate(fmt, request.headers.get("accept", ""))
            if kind == "npy":
                return FileResponse(path, media_type=FORMATS["npy"], filename=f"{job_id}-{what}")
            return StreamingResponse(_table(path, columns, kind), media_type=FORMATS[kind])

        return go()

    @app.get("/api/v1/jobs/{job_id}/legs", tags=["jobs"], dependencies=api, responses=PROBLEMS)
    async def job_legs(request: Request, job_id: JOB_ID, fmt: FORMAT = None) -> Response:
        """The leg-length stream ``t, line, l1..l6`` as CSV, NDJSON or NPY."""
        return await _stream(request, job_id, fmt, "legs.npy", LEG_COLUMNS)

    @app.get("/api/v1/jobs/{job_id}/poses", tags=["jobs"], dependencies=api, responses=PROBLEMS)
    async def job_poses(request: Request, job_id: JOB_ID, fmt: FORMAT = None) -> Response:
        """The pose stream ``t, line, x, y, z, roll, pitch, yaw`` as CSV, NDJSON or NPY."""
        return await _stream(request, job_id, fmt, "poses.npy", POSE_COLUMNS)

    @app.get("/api/v1/jobs/{job_id}/report", tags=["jobs"], dependencies=api, responses=PROBLEMS)
    async def job_report(job_id: JOB_ID) -> dict[str, Any]:
        """The job's report (as `hexapod post --report` writes it)."""
        row = await _get(job_id)
        if row.report is None:
            raise Problem(409, f"job {row.id} is {row.status}: it has no report")
        return row.report

    @app.post(
        "/api/v1/jobs/{job_id}/cancel",
        tags=["jobs"],
        dependencies=api,
        status_code=202,
        response_model=JobModel,
        responses={200: {"model": JobModel, "description": "already cancelled"}, **PROBLEMS},
    )
    async def cancel_job(job_id: JOB_ID) -> JSONResponse:
        """Cancel a queued or running job (202 while it stops); a cancelled job answers
        200, so a retried cancel is harmless; a job that ended otherwise 409."""
        row = await _get(job_id)
        if row.status == "cancelled":
            return JSONResponse(_job(row).model_dump(mode="json"), status_code=200)
        if row.status in TERMINAL:
            raise Problem(409, f"job {row.id} already ended: {row.status}")
        after = await run_in_threadpool(store().cancel, job_id)
        if after != "cancelled":  # it ended between the two reads
            raise Problem(409, f"job {row.id} already ended: {after}")
        row = await _get(job_id)
        return JSONResponse(_job(row).model_dump(mode="json"), status_code=202)

    @app.delete(
        "/api/v1/jobs/{job_id}",
        tags=["jobs"],
        dependencies=api,
        status_code=204,
        responses=PROBLEMS,
    )
    async def delete_job(job_id: JOB_ID) -> Response:
        """Delete an ended job and its files (204); a queued or running one is 409: cancel
        it first (POST /jobs/{id}/cancel)."""
        row = await _get(job_id)
        if row.status in ("queued", "running"):
            raise Problem(409, f"job {row.id} is {row.status}: cancel it first, then delete it")
        await run_in_threadpool(store().delete, job_id)
        await run_in_threadpool(_remove_files, settings, job_id)
        return Response(status_code=204)

    app.include_router(views.router)
    pages.mount(app)
    return app


# -- helpers ------------------------------------------------------------------------


def _naive(dt: datetime | None) -> datetime | None:
    """UTC without zone, as stored."""
    if dt is None or dt.tzinfo is None:
        return dt
    from datetime import UTC

    return dt.astimezone(UTC).replace(tzinfo=None)


def _job(row: JobRow) -> JobModel:
    created, started, finished = (
        aware(row.created_at),
        aware(row.started_at),
        aware(row.finished_at),
    )
    timings = Timings(
        queued_s=(started - created).total_seconds() if started else None,
        run_s=(finished - started).total_seconds() if finished and started else None,
    )
    base = f"/api/v1/jobs/{row.id}"
    return JobModel(
        id=row.id,
        status=row.status,
        machine=row.machine,
        program=ProgramInfo(name=row.program_name, size=row.program_size, lines=row.program_lines),
        options=JobOptions(**(row.options or {})),
        progress=1.0 if row.status in ("succeeded", "limits_violated") else row.progress,
        created_at=created,
        started_at=started,
        finished_at=finished,
        timings=timings,
        attempts=row.attempts,
        error=row.error,
        report=row.report,
        links={
            "self": base,
            "events": f"{base}/events",
            "legs": f"{base}/legs",
            "poses": f"{base}/poses",
            "report": f"{base}/report",
            "program": f"{base}/program",
            "envelope": f"{base}/legs/envelope",
            "frames": f"{base}/frames",
        },
    )


def _check_name(name: str) -> None:
    """File names are only ever labels (never paths); the extension must be G-code."""
    if len(name) > 255 or any(c in name for c in "\0\r\n"):
        raise Problem(422, "program name: too long or has control characters", field="program")
    if not name.lower().endswith(EXTENSIONS):
        raise Problem(415, f"program {name!r}: expected one of {', '.join(EXTENSIONS)}")


_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off", ""}


def _options(fields: dict[str, str]) -> tuple[JobOptions, str]:
    """Job options from form fields or query parameters, each one validated by name."""
    known = {"machine", "rate", "fit_feed", "strict", "fixture", "place"}
    for k in fields:
        if k not in known:
            raise Problem(422, f"{k}: unknown option (known: {', '.join(sorted(known))})", field=k)
    machine = fields.get("machine", "").strip()
    if not machine:
        raise Problem(
            422, "machine: required (a preset or registered machine name)", field="machine"
        )
    out: dict[str, Any] = {}
    if fields.get("rate", "").strip():
        try:
            rate = float(fields["rate"])
        except ValueError:
            raise Problem(422, f"rate: {fields['rate']!r} is not a number", field="rate") from None
        if not (0 < rate <= 100_000) or rate != rate:
            raise Problem(
                422, "rate: must be a positive number of Hz (at most 100000)", field="rate"
            )
        out["rate"] = rate
    if fields.get("fixture", "").strip():
        try:
            out["fixture"] = Fixture.parse(fields["fixture"], "fixture").as_list()
        except InputError as exc:
            raise Problem(422, f"fixture: {exc.message}", field="fixture") from None
    for flag in ("fit_feed", "strict", "place"):
        v = fields.get(flag, "").strip().lower()
        if v in _TRUE:
            out[flag] = True
        elif v not in _FALSE:
            raise Problem(422, f"{flag}: {fields[flag]!r} is not a boolean", field=flag)
    return JobOptions(**out), machine


def _validate(
    path: Path, name: str, settings: Settings, options: JobOptions, m: machine_mod.Machine
) -> tuple[int, int]:
    """Cheap checks on every program; small ones are interpreted in full while the
    request waits (400 on a G-code error) and their duration bound held against the
    caps (422). Returns (lines, bytes)."""
    size = path.stat().st_size
    lines = 0
    seen_code = False
    with open(path, "rb") as f:
        for lines, raw in enumerate(f, 1):
            if b"\0" in raw:
                raise Problem(
                    400, "binary data (NUL byte) in the program", "Invalid program", line=lines
                )
            if len(raw.rstrip(b"\r\n")) > 255:
                raise Problem(
                    400,
                    "Command too long (over 255 characters)",
                    "Invalid program",
                    line=lines,
                    column=256,
                )
            if not seen_code and raw.strip().removeprefix(b"\xef\xbb\xbf") not in (b"", b"%"):
                seen_code = True
    if not seen_code:
        raise Problem(400, "empty program: no G-code in it", "Invalid program")
    if size <= settings.sync_validate_bytes:
        start = tuple(float(v) for v in home_position(m))
        try:
            moves = parse_file(path, strict=options.strict, warn=lambda w: None, position=start)
            bound = duration_bound(m, moves, start)
        except InputError as exc:
            p = problems.from_input_error(exc, 400, "Invalid program")
            p.extra["file"] = name
            raise p from None
        try:
            check_caps(settings, m, bound, options.rate)
        except CapExceeded as exc:
            raise Problem(422, exc.problem["detail"], exc.problem["title"]) from None
    return lines, size


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove_files(settings: Settings, job_id: str) -> None:
    (settings.programs / f"{job_id}.ngc").unlink(missing_ok=True)
    shutil.rmtree(settings.results / job_id, ignore_errors=True)


def _negotiate(fmt: str | None, accept: str) -> str:
    """The results format: ``?format=``, else the most preferred acceptable ``Accept``
    entry (q-values honoured, q=0 refuses), else CSV; 406 when nothing offered is."""
    if fmt:
        return fmt
    offers = []
    for order, item in enumerate(a for a in accept.split(",") if a.strip()):
        media, *params = (p.strip() for p in item.split(";"))
        q = 1.0
        for p in params:
            if p.lower().startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        offers.append((-q, order, media.lower(), q))
    if not offers:
        return "csv"
    refused = {media for _, _, media, q in offers if q <= 0}
    wild = {"*/*": ("csv", "ndjson", "npy"), "text/*": ("csv",), "application/*": ("ndjson", "npy")}
    for _, _, media, q in sorted(offers):
        if q <= 0:
            break
        for kind, served in FORMATS.items():
            if media == served or (kind == "npy" and media == "application/octet-stream"):
                return kind
        for kind in wild.get(media, ()):
            if FORMATS[kind] not in refused:
                return kind
    raise Problem(406, "results come as text/csv, application/x-ndjson or application/x-npy")


def _machine_detail(name: str, source: str, m: machine_mod.Machine) -> MachineDetail:
    """A machine as the API shows it: its resolved spec and its TOML."""
    return MachineDetail(
        name=name,
        source=source,
        description=m.spec.description,
        spec=m.spec.model_dump(mode="json", exclude_none=True),
        toml=m.to_toml(),
    )


def _content_type(request: Request) -> str:
    """The request's media type, without parameters, lower-case."""
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


def _table(path: Path, columns: Sequence[str], kind: str):
    """Yield a stored .npy stream as CSV or NDJSON text, a block at a time."""
    rec = np.load(path, mmap_mode="r")
    if kind == "csv":
        yield csvtable.stream_header(columns).encode()
    for start in range(0, len(rec), 32768):
        block = rec[start : start + 32768]
        vals = np.column_stack([block[c] for c in columns])
        if kind == "csv":
            yield csvtable.format_stream(block["t"], block["line"], vals).encode()
        else:
            yield "".join(
                json.dumps({"t": a, "line": b, **dict(zip(columns, r, strict=True))}) + "\n"
                for a, b, r in zip(
                    block["t"].tolist(), block["line"].tolist(), vals.tolist(), strict=True
                )
            ).encode()
