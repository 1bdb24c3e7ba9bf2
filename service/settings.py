"""Service settings: one object built from the command line, handed to every part."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from postproc.output.disk import DISK_RESERVE

LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1"}
HEARTBEAT_S = 0.5
STALE_UPLOAD_S = 3600.0
"""An upload file untouched this long is a crash's leftover."""
"""Seconds between a running job's heartbeats."""


@dataclass(frozen=True)
class Settings:
    """Where data lives and how the service behaves.

    ``db_url`` defaults to SQLite in ``data_dir``; a PostgreSQL URL shares one
    store between several servers and workers. ``lease_s``: a running job whose
    worker has not reported for this long is taken to be orphaned and re-queued.
    """

    data_dir: Path = Path("hexapod-data")
    db_url: str | None = None
    max_upload: int = 64 << 20
    workers: int = field(default_factory=lambda: max(1, os.cpu_count() or 1))
    check_workers: int = field(default_factory=lambda: min(2, max(1, os.cpu_count() or 1)))
    """Processes that check submitted programs (0: the server's own thread pool)."""
    lease_s: float = 15.0
    api_key: str | None = None
    sync_validate_bytes: int = 1 << 20
    """Programs up to this size are interpreted while the request waits (errors 400)."""
    max_attempts: int = 3
    max_duration_s: float | None = None
    """A job planned longer than this fails (None, the default: no cap; the disk decides)."""
    max_samples: int | None = None
    """A job of more samples fails (None, the default: no cap; the disk decides)."""
    min_free_bytes: int = DISK_RESERVE
    """The disk reserve. A job whose results would leave less than this free is refused:
    at submission when its duration's lower bound shows it, else as soon as planning
    does; below it no new job is accepted and a running one stops."""
    loopback_only: bool = False
    """Answer only loopback Host names (a keyless server on a loopback address)."""
    max_blocks: int = 10_000_000
    """Cap on the blocks a job's loops and subroutine calls may run (and its default)."""
    subroutine_path: tuple[Path, ...] = ()
    """Server-side folders ``o<name> call`` looks in (after nothing else: a job's own
    upload folder is never searched, and clients cannot name folders)."""

    @property
    def database_url(self) -> str:
        return self.db_url or f"sqlite:///{(self.data_dir / 'jobs.sqlite').resolve()}"

    @property
    def programs(self) -> Path:
        return self.data_dir / "programs"

    @property
    def results(self) -> Path:
        return self.data_dir / "results"

    def prepare(self) -> None:
        """Create the folders; remove uploads a crash left half-received (untouched for
        STALE_UPLOAD_S: another server on the same folder may be receiving one now)."""
        for d in (self.data_dir, self.programs, self.results):
            d.mkdir(parents=True, exist_ok=True)
        old = time.time() - STALE_UPLOAD_S
        for left in self.programs.glob(".*.upload"):
            try:
                if left.stat().st_mtime < old:
                    left.unlink()
            except OSError:  # gone meanwhile
                pass
