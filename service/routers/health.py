"""Liveness and readiness, without a key (for load balancers and service managers)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from ..deps import STORE
from ..problems import Problem
from ..schemas import problems

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="Liveness")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@router.get("/readyz", summary="Readiness: the store answers, workers run", responses=problems(503))
async def readyz(request: Request, store: STORE) -> dict[str, str]:
    try:
        await run_in_threadpool(store.list, None, None, None, 1, 0)
    except Exception as exc:  # the store is down
        raise Problem(503, f"job store unavailable: {type(exc).__name__}") from None
    d = getattr(request.app.state, "dispatcher", None)
    if d is not None and not d.alive:
        raise Problem(503, "job dispatcher stopped")
    return {"status": "ready"}
