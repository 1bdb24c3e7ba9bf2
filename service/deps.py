"""Request dependencies shared by the routers: settings, the store, the API key, a job.

The app keeps its ``Settings`` and ``Store`` on ``app.state``; routers reach them
through these functions with ``Depends``, never through globals.
"""

from __future__ import annotations

import hmac
import re
from pathlib import Path
from typing import Annotated

from fastapi import Depends, Request
from fastapi import Path as PathParam
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from .checking import Checker
from .intake import Intake
from .problems import Problem
from .runner import result_dir
from .settings import Settings
from .store import JobRow, Store
from .workspaces import Workspaces

JOB_ID = Annotated[str, PathParam(description="job id (32 hex digits)")]
_JOB_ID = re.compile(r"[0-9a-f]{32}")


async def settings_of(request: Request) -> Settings:
    """The service's settings (``async``: FastAPI runs a plain ``def`` dependency in
    its thread pool, a hop per request that a concurrent burst queues behind)."""
    return request.app.state.settings


async def store_of(request: Request) -> Store:
    """The job store (open while the app runs)."""
    return request.app.state.store


async def checker_of(request: Request) -> Checker:
    """Where a submitted program is checked (a warmed process pool)."""
    return request.app.state.checker


async def intake_of(request: Request) -> Intake:
    """Where a handler commits a new job's row (batched with the others arriving)."""
    return request.app.state.intake


async def workspaces_of(request: Request) -> Workspaces:
    """The machines' workspace maps, kept and computed in the background."""
    return request.app.state.workspaces


SETTINGS = Annotated[Settings, Depends(settings_of)]
STORE = Annotated[Store, Depends(store_of)]
INTAKE = Annotated[Intake, Depends(intake_of)]
CHECKER = Annotated[Checker, Depends(checker_of)]


API_KEY = APIKeyHeader(name="X-Api-Key", auto_error=False, description="the server's API key")
BEARER = HTTPBearer(auto_error=False, description="the server's API key as a bearer token")


async def authorized(
    request: Request,
    key_header: Annotated[str | None, Depends(API_KEY)],
    bearer: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)],
) -> None:
    """401 unless the request carries the server's API key (when it has one), as
    ``X-Api-Key`` or ``Authorization: Bearer``."""
    key = (await settings_of(request)).api_key
    if key is None:
        return
    given = key_header if key_header is not None else (bearer.credentials if bearer else None)
    if given is None or not hmac.compare_digest(given.encode(), key.encode()):
        raise Problem(401, "missing or wrong API key (X-Api-Key or Authorization: Bearer)")


async def job_row(job_id: JOB_ID, store: STORE) -> JobRow:
    """The job named in the path, or 404."""
    row = await run_in_threadpool(store.get, job_id) if _JOB_ID.fullmatch(job_id) else None
    if row is None:
        raise Problem(404, f"no job {job_id}")
    return row


ROW = Annotated[JobRow, Depends(job_row)]


def result_file(settings: Settings, row: JobRow, what: str) -> Path:
    """A finished job's stored result file (409 when it has none)."""
    if row.status not in ("succeeded", "limits_violated"):
        raise Problem(409, f"job {row.id} is {row.status}: it has no results")
    path = result_dir(settings, row.id, row.attempts) / what
    if not path.exists():
        raise Problem(409, f"job {row.id} has no {what}")
    return path
