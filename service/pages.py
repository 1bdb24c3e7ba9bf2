"""The web page: ``GET /`` and its files under ``/ui/``, same origin as the API.

The page is plain HTML, CSS and JavaScript in ``service/web/`` (no build step, no
third-party code). Its Content-Security-Policy allows nothing but this server, so
a page that tried to load or send anything elsewhere would be stopped by the
browser itself.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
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


_SPEC, _TITLE = "/openapi.json", "hexapod-post API"
_FAVICON = "/ui/vendor/swagger-ui/favicon-32x32.png"


@router.get("/docs")
async def swagger_ui() -> HTMLResponse:
    """Swagger UI from the packaged copy (web/vendor), not a CDN: it works offline."""
    return get_swagger_ui_html(
        openapi_url=_SPEC,
        title=_TITLE,
        swagger_js_url="/ui/vendor/swagger-ui/swagger-ui-bundle.js",
        swagger_css_url="/ui/vendor/swagger-ui/swagger-ui.css",
        swagger_favicon_url=_FAVICON,
    )


@router.get("/redoc")
async def redoc() -> HTMLResponse:
    """ReDoc from the packaged copy, without web fonts from elsewhere."""
    return get_redoc_html(
        openapi_url=_SPEC,
        title=_TITLE,
        redoc_js_url="/ui/vendor/redoc/redoc.standalone.js",
        redoc_favicon_url=_FAVICON,
        with_google_fonts=False,
    )


def mount(app) -> None:
    """Serve the page at /, its files at /ui, and the API documentation at /docs and
    /redoc (the app is created with FastAPI's own documentation routes off)."""
    app.include_router(router)
    app.mount("/ui", _Files(directory=WEB), name="ui")
