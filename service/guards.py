"""Requests from elsewhere: cross-origin writes refused, and a keyless loopback server
answering only loopback ``Host`` names (so a web page elsewhere cannot rebind a name to
127.0.0.1 and read it).

A browser sends ``Origin`` with every cross-origin request and with same-origin
writes; a request whose method changes state (POST, PUT, PATCH, DELETE) and whose
``Origin`` is not the server's own (the request's ``Host``) gets a 403 problem.
Requests without ``Origin`` (curl, scripts, the CLI) are not browsers' and pass.
The web page at ``/`` is same-origin, so it passes.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from starlette.requests import Request
from starlette.types import ASGIApp, Receive, Scope, Send

from .problems import Problem, respond
from .settings import LOCAL_HOSTS

WRITES = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def _hostname(netloc: str) -> str:
    """The host of ``host[:port]`` (brackets of an IPv6 literal removed), lower-case."""
    return (urlsplit("//" + netloc).hostname or "").lower()


def _netloc(scheme: str, netloc: str) -> str:
    """``host:port`` with the scheme's default port made explicit, lower-case."""
    parts = urlsplit(f"{scheme}://{netloc}")
    port = parts.port or (443 if scheme == "https" else 80)
    host = parts.hostname or ""
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


class Guards:
    """ASGI middleware: the two rules above (``loopback_only`` for the keyless loopback
    server)."""

    def __init__(self, app: ASGIApp, loopback_only: bool) -> None:
        self.app = app
        self.loopback_only = loopback_only

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        problem = self.check(request)
        if problem is not None:
            await respond(problem, request)(scope, receive, send)
            return
        await self.app(scope, receive, send)

    def check(self, request: Request) -> Problem | None:
        host = request.headers.get("host", "")
        if self.loopback_only and _hostname(host) not in LOCAL_HOSTS:
            return Problem(
                403,
                f"Host {host!r} is not a loopback name: a server without an API key answers "
                "only 127.0.0.1, localhost and ::1",
            )
        origin = request.headers.get("origin")
        if request.method in WRITES and origin is not None:
            o = urlsplit(origin)
            own = _netloc(request.url.scheme, host)
            if origin == "null" or not o.scheme or _netloc(o.scheme, o.netloc) != own:
                return Problem(
                    403,
                    f"cross-origin {request.method} from {origin!r} refused: only pages "
                    "served by this server may change its state",
                )
        return None
