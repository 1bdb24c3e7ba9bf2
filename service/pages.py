"""The web page: ``GET /`` and its files under ``/ui/``, same origin as the API.

The page is plain HTML, CSS and JavaScript in ``service/web/`` (no build step, no
third-party code). Its Content-Security-Policy allows nothing but this server, so
a page that tried to load or send anything elsewhere would be stopped by the
browser itself.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

WEB = Path(__file__).parent / "web"
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)
HEADERS = {
    "Content-Security-Policy": CSP,
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",
}

router = APIRouter(include_in_schema=False)


@router.get("/")
async def index() -> FileResponse:
    """The page (it asks for the API key itself when the server needs one)."""
    return FileResponse(WEB / "index.html", media_type="text/html; charset=utf-8", headers=HEADERS)


class _Files(StaticFiles):
    """The page's scripts and styles, with the same headers as the page."""

    async def get_response(self, path, scope):
        response = await super().get_response(path, scope)
        response.headers.update(HEADERS)
        return response


def mount(app) -> None:
    """Serve the page at / and its files at /ui."""
    app.include_router(router)
    app.mount("/ui", _Files(directory=WEB), name="ui")
