"""The FastAPI application: its parts assembled, the way FastAPI lays out bigger
applications. Routers (``service/routers``: health, machines, jobs, the views the
page draws from) reach the settings, the store and the key check through
``service/deps.py`` and ``Depends``; models at the edge are ``service/schemas.py``;
errors are problem+json (``service/problems.py``); requests from elsewhere are
guarded (``service/guards.py``); the page is ``service/pages.py``. See
docs/service.md.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool

from postproc import __version__

from . import pages, problems
from .checking import Checker
from .guards import Guards
from .intake import Intake
from .routers import health, jobs, machines, views, workspace
from .runner import Dispatcher
from .settings import Settings
from .store import Store
from .workspaces import Workspaces


def create_app(settings: Settings, start_workers: bool = True) -> FastAPI:
    """The service for ``settings``; ``start_workers=False`` serves the API only."""
    settings.prepare()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store(settings.database_url)
        app.state.store = store
        dispatcher = Dispatcher(settings, store) if start_workers else None
        app.state.dispatcher = dispatcher
        app.state.intake = Intake(store, dispatcher.wake.set if dispatcher else None)
        app.state.checker = Checker(settings)
        app.state.workspaces = Workspaces()
        if dispatcher:  # its processes warm beside the checkers'
            await asyncio.gather(app.state.checker.start(), run_in_threadpool(dispatcher.warm))
            dispatcher.start()
        else:
            await app.state.checker.start()
        yield
        app.state.checker.close()
        app.state.workspaces.close()
        app.state.intake.close()
        if dispatcher:
            dispatcher.stop()
        store.dispose()

    app = FastAPI(
        title="hexapod-post",
        version=__version__,
        summary="G-code to hexapod leg-length streams, as jobs.",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    problems.install(app)
    app.add_middleware(Guards, loopback_only=settings.loopback_only)
    for router in (health.router, machines.router, workspace.router, jobs.router, views.router):
        app.include_router(router)
    pages.mount(app)
    _true_openapi(app, keyed=settings.api_key is not None)
    return app


def _true_openapi(app: FastAPI, keyed: bool) -> None:
    """The document as the server answers: a 422 is problem+json (not FastAPI's default
    validation body), and a server without a key asks for none."""
    build = app.openapi

    def openapi() -> dict:
        doc = build()
        for item in doc.get("paths", {}).values():
            for op in item.values():
                bad = op.get("responses", {}).get("422")
                if bad is not None:
                    bad["content"] = {
                        "application/problem+json": {
                            "schema": {"$ref": "#/components/schemas/ProblemModel"}
                        }
                    }
                if not keyed:
                    op.pop("security", None)
        schemas = doc.get("components", {}).get("schemas", {})
        for unused in ("HTTPValidationError", "ValidationError"):
            schemas.pop(unused, None)
        if not keyed:
            doc.get("components", {}).pop("securitySchemes", None)
        return doc

    app.openapi = openapi
