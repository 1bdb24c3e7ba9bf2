"""Jobs: submit a program, follow it, fetch its results, cancel and delete it.

Submissions are stored (program file written and synced, job row committed)
before ``202 Accepted`` goes out, so an accepted job survives a crash; the
dispatcher started with the app runs them (docs/service.md).
"""

from __future__ import annotations

import asyncio
import re
import shutil
import uuid
from collections.abc import AsyncIterator, Sequence
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent
from pydantic import BeforeValidator
from starlette.concurrency import run_in_threadpool

from postproc.errors import InputError
from postproc.output.sinks import LEG_COLUMNS, POSE_COLUMNS

from .. import uploads
from ..checking import EXAMPLE
from ..deps import CHECKER, INTAKE, JOB_ID, ROW, SETTINGS, STORE, authorized, result_file
from ..formats import FORMAT, FORMATS, negotiate, stream_responses, table
from ..problems import Problem
from ..runner import PRESETS, disk_free, machine_text
from ..schemas import (
    TERMINAL,
    JobList,
    JobModel,
    JobOptions,
    JobStatus,
    ProgramInfo,
    Timings,
    problems,
)
from ..settings import Settings
from ..store import JobRow, aware

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"], dependencies=[Depends(authorized)])
EXTENSIONS = (".nc", ".ngc", ".tap", ".gcode")


def _iso_only(v: Any) -> Any:
    """A date-time as ISO 8601 text only (pydantic would also take a number of seconds)."""
    if isinstance(v, str) and re.fullmatch(r"[+-]?\d+(\.\d*)?([eE][+-]?\d+)?", v.strip()):
        raise ValueError("expected an ISO 8601 date-time, e.g. 2026-01-31T12:00:00Z")
    return v


ISO_TIME = Annotated[datetime, BeforeValidator(_iso_only)]


def _field_schemas() -> dict[str, dict[str, Any]]:
    """The submission's text fields, from :class:`JobOptions` (machine first)."""
    out: dict[str, dict[str, Any]] = {
        "machine": {"type": "string", "description": "a preset or registered machine name"}
    }
    for name, sch in JobOptions.model_json_schema()["properties"].items():
        kinds = [s.get("type") for s in sch.get("anyOf", [sch])] if name != "fixture" else []
        kind = next((k for k in kinds if k not in (None, "null")), "string")
        field = {"type": kind, "description": sch.get("description", "")}
        for key in ("exclusiveMinimum", "maximum"):
            for s in sch.get("anyOf", [sch]):
                if key in s:
                    field[key] = s[key]
        out[name] = field
    return out


FIELDS = _field_schemas()
FIELDS["machine"]["example"] = "paper"
LOCATION = {"Location": {"schema": {"type": "string"}, "description": "the job's URL"}}
JOB_LINKS = {
    name: {"operationId": op, "parameters": {"job_id": "$response.body#/id"}}
    for name, op in (
        ("job", "get_job"),
        ("events", "job_events"),
        ("legs", "job_legs"),
        ("poses", "job_poses"),
        ("report", "job_report"),
        ("cancel", "cancel_job"),
        ("delete", "delete_job"),
        ("program", "job_program"),
        ("envelope", "job_envelope"),
        ("frames", "job_frames"),
        ("toolpath", "job_toolpath"),
    )
}


def job_model(row: JobRow, with_report: bool = True) -> JobModel:
    """A job row as the API shows it, with the links to its routes; a list's rows come
    without their reports (a report can be megabytes: the list shows the summary)."""
    created, started, finished = (
        aware(row.created_at),
        aware(row.started_at),
        aware(row.finished_at),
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
        timings=Timings(
            queued_s=(started - created).total_seconds() if started else None,
            run_s=(finished - started).total_seconds() if finished and started else None,
        ),
        attempts=row.attempts,
        error=row.error,
        report=row.report if with_report else None,
        summary=row.summary,
        links={
            "self": base,
            "events": f"{base}/events",
            "legs": f"{base}/legs",
            "poses": f"{base}/poses",
            "report": f"{base}/report",
            "cancel": f"{base}/cancel",
            "program": f"{base}/program",
            "envelope": f"{base}/legs/envelope",
            "frames": f"{base}/frames",
            "toolpath": f"{base}/toolpath",
        },
    )


def _json(row: JobRow, status: int, **headers: str) -> JSONResponse:
    return JSONResponse(job_model(row).model_dump(mode="json"), status_code=status, headers=headers)


@router.post(
    "",
    operation_id="submit_job",
    status_code=202,
    response_model=JobModel,
    responses={
        202: {"headers": LOCATION, "links": JOB_LINKS},
        **problems(400, 401, 403, 413, 415, 422, 507),
    },
    openapi_extra={
        "parameters": [
            {
                "name": n,
                "in": "query",
                "required": False,
                "schema": s,
                "description": f"with a text/plain body: {s.get('description', '')}",
            }
            for n, s in {**FIELDS, "name": {"type": "string", "description": "file name"}}.items()
        ],
        "requestBody": {
            "content": {
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "properties": {
                            "program": {"type": "string", "format": "binary"},
                            **FIELDS,
                        },
                        "required": ["program", "machine"],
                    }
                },
                "text/plain": {"schema": {"type": "string"}, "example": EXAMPLE},
            },
            "required": True,
        },
    },
)
async def submit(
    request: Request,
    settings: SETTINGS,
    store: STORE,
    checker: CHECKER,
    intake: INTAKE,
) -> JSONResponse:
    """Submit a G-code program (.nc .ngc .tap .gcode) for a machine; 202 with the job."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > settings.max_upload + (1 << 16):
        raise Problem(413, f"program over the {settings.max_upload}-byte limit")
    free = disk_free(settings)  # one statvfs: not worth a hop to the thread pool
    if free < settings.min_free_bytes:
        raise Problem(
            507,
            f"the disk has {free:,} bytes free, under the {settings.min_free_bytes:,} the "
            "service keeps: no new jobs until space is freed",
        )
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    job_id = uuid.uuid4().hex
    tmp = settings.programs / f".{job_id}.upload"
    try:
        if ctype == "multipart/form-data":
            fields, name = await uploads.receive_multipart(
                request.headers["content-type"], request.stream(), tmp, settings.max_upload,
                "program",
            )  # fmt: skip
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
                "send the program as multipart/form-data (field 'program') or as a text/plain body",
            )
        _check_name(name)
        options, machine = JobOptions.from_fields(fields)
        if options.max_blocks is not None and options.max_blocks > settings.max_blocks:
            raise Problem(
                422,
                f"max_blocks: at most the server's cap, {settings.max_blocks:,}",
                field="max_blocks",
            )
        toml = None  # a preset's: it needs no trip to the store
        if machine not in PRESETS:
            try:
                toml = await run_in_threadpool(machine_text, store, machine)
            except InputError as exc:
                raise Problem(422, f"machine: {exc.message}", field="machine") from None
        lines, size = await checker.accept(
            tmp, settings.programs / f"{job_id}.ngc", name, options, machine, toml,
            request.is_disconnected,
        )  # fmt: skip
    finally:
        tmp.unlink(missing_ok=True)
    row = await intake.add(
        id=job_id,
        machine=machine,
        program_name=name,
        program_size=size,
        program_lines=lines,
        options=options.model_dump(),
    )
    return _json(row, 202, Location=f"/api/v1/jobs/{row.id}")


@router.get("", operation_id="list_jobs", response_model=JobList, responses=problems(401, 422))
async def list_jobs(
    store: STORE,
    status: Annotated[JobStatus | None, Query(description="only jobs in this state")] = None,
    since: Annotated[
        ISO_TIME | None, Query(description="created at or after (ISO 8601 date-time)")
    ] = None,
    before: Annotated[
        ISO_TIME | None, Query(description="created before (ISO 8601 date-time)")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> JobList:
    """Jobs, newest first."""
    rows, total = await run_in_threadpool(
        store.list, status, _naive(since), _naive(before), limit, offset
    )
    items = [job_model(r, with_report=False) for r in rows]
    return JobList(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/{job_id}", operation_id="get_job", response_model=JobModel, responses=problems(401, 404)
)
async def get_job(row: ROW) -> JobModel:
    """The job: status, progress, timings, the error or the report."""
    return job_model(row)


@router.get(
    "/{job_id}/events",
    operation_id="job_events",
    response_class=EventSourceResponse,
    responses=problems(401, 404),
)
async def job_events(job_id: JOB_ID, row: ROW, store: STORE) -> AsyncIterator[ServerSentEvent]:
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
        now = await run_in_threadpool(store.get, job_id)
        if now is None:
            yield ServerSentEvent(
                data={"id": job_id, "status": "deleted", "progress": row.progress},
                event="deleted",
            )
            return
        row = now


def _stream(request: Request, settings: Settings, row: JobRow, fmt: str | None, what: str,
            columns: Sequence[str]) -> Response:  # fmt: skip
    path = result_file(settings, row, what)
    kind = negotiate(fmt, request.headers.get("accept", ""))
    if kind == "npy":
        return FileResponse(path, media_type=FORMATS["npy"], filename=f"{row.id}-{what}")
    return StreamingResponse(table(path, columns, kind), media_type=FORMATS[kind])


def _results_route(what: str, columns: Sequence[str]) -> None:
    """``GET /jobs/{id}/<what>``: a stored stream in the format asked for."""

    async def route(request: Request, row: ROW, settings: SETTINGS, fmt: FORMAT = None) -> Response:
        return _stream(request, settings, row, fmt, f"{what}.npy", columns)

    route.__doc__ = f"The stream ``t, line, {', '.join(columns)}`` as CSV, NDJSON or NPY."
    router.add_api_route(
        f"/{{job_id}}/{what}",
        route,
        methods=["GET"],
        operation_id=f"job_{what}",
        response_class=Response,
        responses={200: {"content": stream_responses(columns)}, **problems(401, 404, 406, 409)},
    )


_results_route("legs", LEG_COLUMNS)
_results_route("poses", POSE_COLUMNS)


@router.get("/{job_id}/report", operation_id="job_report", responses=problems(401, 404, 409))
async def job_report(row: ROW) -> dict[str, Any]:
    """The job's report (as `hexapod post --report` writes it)."""
    if row.report is None:
        raise Problem(409, f"job {row.id} is {row.status}: it has no report")
    return row.report


@router.post(
    "/{job_id}/cancel",
    operation_id="cancel_job",
    status_code=202,
    response_model=JobModel,
    responses={
        200: {"model": JobModel, "description": "already cancelled"},
        **problems(401, 403, 404, 409),
    },
)
async def cancel_job(row: ROW, store: STORE) -> JSONResponse:
    """Cancel a queued or running job (202 while it stops); a cancelled job answers
    200, so a retried cancel is harmless; a job that ended otherwise 409."""
    if row.status == "cancelled":
        return _json(row, 200)
    if row.status in TERMINAL:
        raise Problem(409, f"job {row.id} already ended: {row.status}")
    after = await run_in_threadpool(store.cancel, row.id)
    if after != "cancelled":  # it ended between the two reads
        raise Problem(409, f"job {row.id} already ended: {after}")
    return _json(await run_in_threadpool(store.get, row.id), 202)


@router.delete(
    "/{job_id}",
    operation_id="delete_job",
    status_code=204,
    response_class=Response,
    responses=problems(401, 403, 404, 409),
)
async def delete_job(row: ROW, store: STORE, settings: SETTINGS) -> Response:
    """Delete an ended job and its files (204); a queued or running one is 409: cancel
    it first (POST /jobs/{id}/cancel)."""
    if row.status in ("queued", "running"):
        raise Problem(409, f"job {row.id} is {row.status}: cancel it first, then delete it")
    await run_in_threadpool(store.delete, row.id)
    await run_in_threadpool(_remove_files, settings, row.id)
    return Response(status_code=204)


# -- helpers ------------------------------------------------------------------------


def _naive(dt: datetime | None) -> datetime | None:
    """UTC without zone, as stored."""
    if dt is None or dt.tzinfo is None:
        return dt
    return dt.astimezone(UTC).replace(tzinfo=None)


def _check_name(name: str) -> None:
    """File names are only ever labels (never paths); the extension must be G-code."""
    if len(name) > 255 or any(c in name for c in "\0\r\n"):
        raise Problem(422, "program name: too long or has control characters", field="program")
    if not name.lower().endswith(EXTENSIONS):
        raise Problem(415, f"program {name!r}: expected one of {', '.join(EXTENSIONS)}")


def _remove_files(settings: Settings, job_id: str) -> None:
    (settings.programs / f"{job_id}.ngc").unlink(missing_ok=True)
    shutil.rmtree(settings.results / job_id, ignore_errors=True)
