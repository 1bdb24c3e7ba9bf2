"""A machine's workspace: the machinable volume, its sections and the dexterous curve."""

from __future__ import annotations

import math
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from postproc.errors import InputError

from ..deps import STORE, authorized, workspaces_of
from ..problems import Problem, respond
from ..runner import resolve_machine
from ..schemas import problems
from ..workspaces import Params, Workspaces

router = APIRouter(prefix="/api/v1/machines", tags=["machines"], dependencies=[Depends(authorized)])
RETRY_S = 2


class Pending(BaseModel):
    """The map is being computed: ask again after ``retry_after_s``."""

    status: str = "computing"
    retry_after_s: int = RETRY_S


class WorkspaceReport(BaseModel):
    """What ``hexapod workspace --json`` prints, and the sections drawn on the page:
    at ``sections_tilt_deg`` > 0 those of the points reachable at every tilt up to it."""

    machine: str
    orientation_deg: list[float]
    yaw_deg: float
    tolerance_mm: float
    home_mm: list[float]
    grid_mm: float | None
    volume_mm3: float
    bounds_mm: dict[str, list[float]]
    largest_box_mm: dict[str, list[float]]
    largest_cylinder_mm: dict[str, Any]
    binding: dict[str, str]
    faces: dict[str, dict[str, Any]]
    dexterous: list[dict[str, float]]
    dexterous_null_tilt_deg: float | None
    dexterous_last_point_mm: list[float] | None
    evaluations: int
    sections_tilt_deg: float
    sections: list[dict[str, Any]]


def _orientation(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) and abs(x) <= 180 for x in v):
        raise Problem(
            422, "orientation: give ROLL,PITCH,YAW in degrees, each within ±180",
            "Invalid query", field="orientation",
        )  # fmt: skip
    return v  # type: ignore[return-value]


@router.get(
    "/{name}/workspace",
    response_model=WorkspaceReport,
    responses={
        202: {"model": Pending, "description": "being computed: ask again after Retry-After"},
        **problems(401, 404, 422, 429, 500),
    },
)
async def machine_workspace(
    request: Request,
    name: str,
    store: STORE,
    workspaces: Annotated[Workspaces, Depends(workspaces_of)],
    orientation: Annotated[
        str | None, Query(description="ROLL,PITCH,YAW of the plate (deg; default: home's)")
    ] = None,
    tilt: Annotated[
        float,
        Query(
            ge=0,
            le=45,
            description="sections of the points reachable at every tilt up to this (deg)",
        ),
    ] = 0.0,
    yaw: Annotated[float, Query(ge=0, le=45, description="and every yaw within ±this (deg)")] = 0.0,
    tilt_steps: Annotated[
        int, Query(ge=0, le=20, description="dexterous curve points; 0: none")
    ] = 10,
    tolerance: Annotated[float, Query(ge=0.01, le=1.0, description="mm")] = 0.05,
) -> Any:
    """The machinable volume at an orientation (computed once per machine and parameters:
    202 with Retry-After until it is ready)."""
    params = Params(_orientation(orientation), tilt, yaw, tilt_steps, tolerance)
    try:
        m = await run_in_threadpool(resolve_machine, store, name)
    except InputError:
        raise Problem(404, f"no machine {name!r}") from None
    got = workspaces.get(m, params)
    if got is False:
        return respond(
            Problem(429, "other workspace maps are waiting to be computed; ask again shortly"),
            request, {"Retry-After": str(RETRY_S)},
        )  # fmt: skip
    if got is None:
        return JSONResponse(Pending().model_dump(), 202, {"Retry-After": str(RETRY_S)})
    if "error" in got:
        raise Problem(500, f"the workspace map failed: {got['error']}")
    return got
