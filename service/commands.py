"""service's subcommands: ``serve``, ``worker`` and ``openapi``."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import tempfile
import threading
from pathlib import Path

from postproc.cli.options import folders_of
from postproc.errors import InputError

from .settings import HEARTBEAT_S, LOCAL_HOSTS, Settings

MIN_LEASE_BEATS = 10
"""A lease must outlast this many heartbeats: on a busy two-core host a job's heartbeat
was measured held back up to 1.8 s while the job started (its kernels compiling)."""

DEFAULT_OPENAPI = Path("openapi") / "openapi.json"
SHUTDOWN_GRACE_S = 2
"""Seconds a request still open at SIGTERM has before it is ended."""


def _store_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        default="hexapod-data",
        metavar="DIR",
        help="programs, results and the SQLite store (default: %(default)s)",
    )
    p.add_argument(
        "--db",
        metavar="URL",
        help="SQLAlchemy URL, e.g. postgresql+psycopg://... (default: SQLite in --data)",
    )
    p.add_argument("--workers", type=int, metavar="N", help="job processes (default: one per core)")
    p.add_argument(
        "--lease",
        type=float,
        default=15.0,
        metavar="S",
        help="seconds without a heartbeat before a running job is re-queued (at least "
        f"{MIN_LEASE_BEATS} heartbeats, {MIN_LEASE_BEATS * HEARTBEAT_S:g} s)",
    )
    d = Settings()
    for flag, kind, default, metavar, what in (
        (
            "--max-duration",
            float,
            d.max_duration_s,
            "S",
            "cap on a job's planned duration, s (default: none; the disk decides)",
        ),
        (
            "--max-samples",
            int,
            d.max_samples,
            "N",
            "cap on a job's samples (default: none; the disk decides)",
        ),
        (
            "--max-blocks",
            int,
            d.max_blocks,
            "N",
            "cap on the blocks a job's loops and subroutine calls run",
        ),
        (
            "--min-free",
            int,
            d.min_free_bytes,
            "BYTES",
            "disk space kept free: below it new jobs are refused and running ones stop",
        ),
    ):
        shown = "" if default is None else " (default: %(default)s)"
        p.add_argument(flag, type=kind, default=default, metavar=metavar, help=what + shown)
    p.add_argument(
        "--subroutine-path",
        metavar="DIR[:DIR]",
        help="server folders o<name> call looks in for name.ngc (LinuxCNC's SUBROUTINE_PATH)",
    )


def _settings(args: argparse.Namespace, api_key: str | None = None) -> Settings:
    kw = {}
    if args.workers is not None:
        if args.workers < 1:
            raise InputError("--workers must be at least 1", "--workers")
        kw["workers"] = args.workers
    if not args.lease >= MIN_LEASE_BEATS * HEARTBEAT_S:
        raise InputError(
            f"--lease must be at least {MIN_LEASE_BEATS * HEARTBEAT_S:g} s "
            f"({MIN_LEASE_BEATS} heartbeats of {HEARTBEAT_S:g} s), or healthy jobs are re-queued",
            "--lease",
        )
    bad_duration = args.max_duration is not None and not args.max_duration > 0
    bad_samples = args.max_samples is not None and args.max_samples < 1
    if bad_duration or bad_samples or args.min_free < 0:
        raise InputError(
            "--max-duration, --max-samples must be positive, --min-free not negative",
            "--max-duration",
        )
    if args.max_blocks < 1:
        raise InputError("--max-blocks must be at least 1", "--max-blocks")
    folders = folders_of(args.subroutine_path)
    return Settings(
        data_dir=Path(args.data),
        db_url=args.db,
        lease_s=args.lease,
        api_key=api_key,
        max_duration_s=args.max_duration,
        max_samples=args.max_samples,
        min_free_bytes=args.min_free,
        max_blocks=args.max_blocks,
        subroutine_path=tuple(d.resolve() for d in folders),
        **kw,
    )


def register_serve(sub: argparse._SubParsersAction) -> None:
    """``hexapod serve``."""
    p = sub.add_parser("serve", help="run the job service (REST API and workers)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    _store_args(p)
    p.add_argument("--api-key", metavar="KEY", help="require this key (or env HEXAPOD_API_KEY)")
    p.add_argument(
        "--no-auth",
        action="store_true",
        help="serve a non-local address without an API key (not advised)",
    )
    p.add_argument("--max-upload", type=int, default=64 << 20, metavar="BYTES")
    p.add_argument(
        "--check-workers",
        type=int,
        metavar="N",
        help="processes checking submitted programs while the request waits (default: one "
        "per core, at most 2; 0: in the server process)",
    )
    p.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    import dataclasses

    import uvicorn

    from .app import create_app

    key = args.api_key or os.environ.get("HEXAPOD_API_KEY") or None
    if args.host not in LOCAL_HOSTS and key is None and not args.no_auth:
        raise InputError(
            f"serving on {args.host} needs an API key (--api-key or HEXAPOD_API_KEY), "
            "or --no-auth to run open",
            "--host",
        )
    if args.check_workers is not None and args.check_workers < 0:
        raise InputError("--check-workers must not be negative", "--check-workers")
    settings = dataclasses.replace(
        _settings(args, key),
        max_upload=args.max_upload,
        loopback_only=key is None and args.host in LOCAL_HOSTS,
        **({} if args.check_workers is None else {"check_workers": args.check_workers}),
    )
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    uvicorn.run(
        create_app(settings),
        host=args.host,
        port=args.port,
        log_level="info",
        # on SIGTERM, requests still open (a program being checked, an event stream) get
        # this long; then they are ended, the checks with them, and the server stops
        timeout_graceful_shutdown=SHUTDOWN_GRACE_S,
    )
    return 0


def register_worker(sub: argparse._SubParsersAction) -> None:
    """``hexapod worker``."""
    p = sub.add_parser("worker", help="run jobs from a shared store, without the HTTP API")
    _store_args(p)
    p.set_defaults(func=_worker)


def _worker(args: argparse.Namespace) -> int:
    from .runner import Dispatcher
    from .store import Store

    settings = _settings(args)
    settings.prepare()
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    store = Store(settings.database_url)
    dispatcher = Dispatcher(settings, store)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    dispatcher.start()
    done.wait()
    dispatcher.stop()
    store.dispose()
    return 0


def openapi_document() -> dict:
    """The OpenAPI document of the app as a server with an API key serves it (the key's
    schemes documented), built without starting workers."""
    from .app import create_app

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp), api_key="documented")
        return create_app(settings, start_workers=False).openapi()


def register_openapi(sub: argparse._SubParsersAction) -> None:
    """``hexapod openapi``."""
    p = sub.add_parser("openapi", help="write the service's OpenAPI document")
    p.add_argument(
        "-o",
        "--output",
        default=str(DEFAULT_OPENAPI),
        metavar="FILE",
        help="default: %(default)s (- for stdout)",
    )
    p.set_defaults(func=_openapi)


def _openapi(args: argparse.Namespace) -> int:
    text = json.dumps(openapi_document(), indent=2, sort_keys=True) + "\n"
    if args.output == "-":
        sys.stdout.write(text)
    else:
        out = Path(args.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    return 0
