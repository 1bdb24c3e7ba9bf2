"""The durable job store (SQLAlchemy 2): SQLite by default, PostgreSQL by URL.

Jobs move ``queued → running → succeeded | limits_violated | failed``, or to
``cancelled``. A worker claims a job atomically (``FOR UPDATE SKIP LOCKED`` on
PostgreSQL, a conditional UPDATE everywhere), keeps a lease alive with
heartbeats, and a job whose lease expires goes back to the queue, so a crashed
server never loses an accepted job. Results are files beside the store, moved
into place before the job is marked done.

Every commit waits for the disk except a heartbeat's: a beat lost in a power cut
costs nothing (the next one, or the lease, settles it), while a flush per beat,
twice a second per job, can hold a beat back past a short lease on a busy disk.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    Integer,
    String,
    Text,
    bindparam,
    create_engine,
    event,
    func,
    insert,
    select,
    text,
    update,
)
from sqlalchemy import inspect as inspect_db
from sqlalchemy.engine import Engine
from sqlalchemy.exc import OperationalError, ProgrammingError
from sqlalchemy.orm import (
    DeclarativeBase,
    Mapped,
    Session,
    defer,
    mapped_column,
    sessionmaker,
)

from .schemas import JobStatus


def now() -> datetime:
    """The current time, UTC, stored naive (SQLite keeps no zone; all times are UTC)."""
    return datetime.now(UTC).replace(tzinfo=None)


class Base(DeclarativeBase):
    pass


class JobRow(Base):
    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    status: Mapped[str] = mapped_column(String(20), index=True)
    machine: Mapped[str] = mapped_column(String(200))
    program_name: Mapped[str] = mapped_column(String(255))
    program_size: Mapped[int] = mapped_column(Integer)
    program_lines: Mapped[int] = mapped_column(Integer)
    options: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(), index=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime())
    finished_at: Mapped[datetime | None] = mapped_column(DateTime())
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime())
    worker: Mapped[str | None] = mapped_column(String(64))
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    cancel: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[dict | None] = mapped_column(JSON)
    report: Mapped[dict | None] = mapped_column(JSON)
    summary: Mapped[dict | None] = mapped_column(JSON)
    """The report's headline (:func:`summary_of`), what a list of jobs shows."""


_OLDEST = (
    select(JobRow.id)
    .where(JobRow.status == "queued")
    .order_by(JobRow.created_at)
    .limit(1)
    .with_for_update(skip_locked=True)
)
"""The oldest queued job's id (locked on PostgreSQL; a job another claim holds is
skipped)."""

_TAKE = (
    update(JobRow)
    .where(JobRow.status == "queued")
    .values(
        status="running",
        worker=bindparam("by"),
        started_at=bindparam("at"),
        heartbeat_at=bindparam("at"),
        attempts=JobRow.attempts + 1,
        progress=0.0,
    )
    .execution_options(synchronize_session=False)
)
"""A claim's update (of a job still queued), built once: a claim runs per job in the
server's dispatcher thread, beside the requests, and building its statements took
more of the process than the database did."""

_CLAIM = _TAKE.where(JobRow.id == _OLDEST.scalar_subquery()).returning(JobRow)
_CLAIM_ONE = _TAKE.where(JobRow.id == bindparam("job"))


class MachineRow(Base):
    __tablename__ = "machines"

    name: Mapped[str] = mapped_column(String(200), primary_key=True)
    toml: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime())


class Store:
    """All access to jobs and registered machines goes through here."""

    def __init__(self, url: str) -> None:
        self.url = url
        # a server's connections can drop (PostgreSQL restarted): each is tested as it
        # is taken; a SQLite file's cannot, and the test cost a query per session
        ping = not url.startswith("sqlite")
        self.engine: Engine = create_engine(url, future=True, pool_pre_ping=ping)
        self.beat_engine = self.engine
        if self.engine.dialect.name == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas("FULL"))
            # SQLite syncs per connection: heartbeats get connections of their own
            self.beat_engine = create_engine(url, future=True)
            event.listen(self.beat_engine, "connect", _sqlite_pragmas("NORMAL"))
        Base.metadata.create_all(self.engine)
        _add_missing_columns(self.engine)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self.beat_sessions = sessionmaker(self.beat_engine)

    @contextmanager
    def session(self) -> Iterator[Session]:
        with self.sessions() as s, s.begin():
            yield s

    def dispose(self) -> None:
        self.engine.dispose()
        self.beat_engine.dispose()

    # -- jobs -------------------------------------------------------------------

    def create_job(self, **fields: Any) -> JobRow:
        """A new queued job, committed."""
        return self.create_jobs([fields])[0]

    def create_jobs(self, batch: list[dict[str, Any]]) -> list[JobRow]:
        """New queued jobs, in one transaction: one commit (one wait for the disk)
        however many, for a burst of submissions (see ``service/intake.py``)."""
        values = [
            {
                "id": f.get("id") or uuid.uuid4().hex,
                "status": "queued",
                "created_at": now(),
                "attempts": 0,
                "progress": 0.0,
                "cancel": 0,
                "started_at": None,
                "finished_at": None,
                "heartbeat_at": None,
                "worker": None,
                "error": None,
                "report": None,
                **{k: v for k, v in f.items() if k != "id"},
            }
            for f in batch
        ]
        with self.engine.begin() as c:
            c.execute(insert(JobRow), values)
        return [JobRow(**v) for v in values]

    def get(self, job_id: str) -> JobRow | None:
        with self.sessions() as s:
            return s.get(JobRow, job_id)

    def list(
        self,
        status: JobStatus | None,
        since: datetime | None,
        before: datetime | None,
        limit: int,
        offset: int,
    ) -> tuple[list[JobRow], int]:
        q = select(JobRow)
        if status:
            q = q.where(JobRow.status == status)
        if since:
            q = q.where(JobRow.created_at >= since)
        if before:
            q = q.where(JobRow.created_at < before)
        with self.sessions() as s:
            total = s.scalar(select(func.count()).select_from(q.subquery())) or 0
            rows = s.scalars(
                q.options(defer(JobRow.report))
                .order_by(JobRow.created_at.desc())
                .limit(limit)
                .offset(offset)
            )
            return list(rows), total

    def claim(self, worker: str) -> JobRow | None:
        """Atomically take the oldest queued job for ``worker``: one statement where the
        database returns what it updated, else the oldest job's id, then its update."""
        taken = {"by": worker, "at": now()}
        with self.session() as s:
            if self.engine.dialect.update_returning:
                return s.scalars(_CLAIM, taken).one_or_none()
            job_id = s.scalar(_OLDEST)  # (SQLite before 3.35)
            if job_id is None or s.execute(_CLAIM_ONE, {**taken, "job": job_id}).rowcount != 1:
                return None
            return s.get(JobRow, job_id)

    @staticmethod
    def _held(job_id: str, worker: str, attempt: int):
        """The fencing condition: this worker's current attempt of a running job."""
        return (
            JobRow.id == job_id,
            JobRow.worker == worker,
            JobRow.attempts == attempt,
            JobRow.status == "running",
        )

    def heartbeat(self, job_id: str, worker: str, attempt: int, progress: float) -> bool:
        """Record progress; False when the job was cancelled or taken away (a later
        attempt, or another worker, holds it now). Its commit does not wait for the disk."""
        with self.beat_sessions() as s, s.begin():
            if self.beat_engine.dialect.name == "postgresql":
                s.execute(text("SET LOCAL synchronous_commit TO OFF"))
            res = s.execute(
                update(JobRow)
                .where(*self._held(job_id, worker, attempt))
                .values(heartbeat_at=now(), progress=progress)
            )
            if res.rowcount != 1:
                return False
            return not s.scalar(select(JobRow.cancel).where(JobRow.id == job_id))

    def finish(
        self, job_id: str, worker: str, attempt: int, status: JobStatus, **fields: Any
    ) -> bool:
        """Close a running job this worker's attempt holds (else nothing, and False); a
        report comes with its summary."""
        if fields.get("report") is not None:
            fields["summary"] = summary_of(fields["report"])
        with self.session() as s:
            res = s.execute(
                update(JobRow)
                .where(*self._held(job_id, worker, attempt))
                .values(status=status, finished_at=now(), **fields)
            )
            return res.rowcount == 1

    def cancel(self, job_id: str) -> JobStatus | None:
        """Cancel a queued or running job; its status afterwards (None if unknown)."""
        with self.session() as s:
            row = s.get(JobRow, job_id, with_for_update=True)
            if row is None:
                return None
            if row.status == "queued":
                row.status, row.finished_at = "cancelled", now()
            elif row.status == "running":
                row.cancel = 1
                row.status, row.finished_at = "cancelled", now()
            return row.status

    def delete(self, job_id: str) -> None:
        with self.session() as s:
            row = s.get(JobRow, job_id)
            if row is not None:
                s.delete(row)

    def requeue_stale(self, lease_s: float, max_attempts: int) -> list[str]:
        """Running jobs whose lease expired: back to the queue, or failed after retries."""
        limit = now() - timedelta(seconds=lease_s)
        moved = []
        with self.session() as s:
            rows = s.scalars(
                select(JobRow).where(JobRow.status == "running", JobRow.heartbeat_at < limit)
            )
            for row in rows:
                _requeue(row, max_attempts)
                moved.append(row.id)
        return moved

    def requeue_held(self, worker: str) -> list[str]:
        """Running jobs ``worker`` holds back to the queue at once (it is shutting down)."""
        moved = []
        with self.session() as s:
            rows = s.scalars(
                select(JobRow).where(JobRow.status == "running", JobRow.worker == worker)
            )
            for row in rows:
                _back_to_queue(row)
                moved.append(row.id)
        return moved

    def requeue_dead_local(self, host: str, max_attempts: int) -> list[str]:
        """Running jobs held by a process of this host that no longer exists: re-queue now.

        Worker ids are ``host:pid:random``; another host's jobs are left to their lease.
        """
        moved = []
        with self.session() as s:
            rows = s.scalars(select(JobRow).where(JobRow.status == "running"))
            for row in rows:
                parts = (row.worker or "").split(":")
                if len(parts) != 3 or parts[0] != host or _pid_alive(int(parts[1])):
                    continue
                _requeue(row, max_attempts)
                moved.append(row.id)
        return moved

    # -- machines ---------------------------------------------------------------

    def machines(self) -> list[MachineRow]:
        with self.sessions() as s:
            return list(s.scalars(select(MachineRow).order_by(MachineRow.name)))

    def machine(self, name: str) -> MachineRow | None:
        with self.sessions() as s:
            return s.get(MachineRow, name)

    def add_machine(self, name: str, toml: str) -> bool:
        """Register a machine; False when the name is taken."""
        from sqlalchemy.exc import IntegrityError

        try:
            with self.session() as s:
                s.add(MachineRow(name=name, toml=toml, created_at=now()))
        except IntegrityError:
            return False
        return True


def _requeue(row: JobRow, max_attempts: int) -> None:
    """An orphaned running job goes back to the queue, or fails after ``max_attempts``."""
    if row.attempts >= max_attempts:
        row.status, row.finished_at = "failed", now()
        row.error = {
            "type": "about:blank",
            "title": "Job abandoned",
            "status": 500,
            "detail": f"the worker running it stopped answering ({row.attempts} attempts)",
        }
    else:
        _back_to_queue(row)


def _back_to_queue(row: JobRow) -> None:
    """A running job queued again, held by no worker (its attempt count stays: the fence)."""
    row.status, row.worker, row.progress = "queued", None, 0.0


def _pid_alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _sqlite_pragmas(synchronous: str) -> Callable[[Any, Any], None]:
    """A connect hook: WAL, ``synchronous`` and a 10 s wait for the write lock.

    FULL for the store's own connections (an accepted job is on disk before the 202
    goes out); NORMAL for heartbeats (a commit survives a crashed process and reaches
    the disk at the next checkpoint).
    """

    def on_connect(conn, _record) -> None:
        cur = conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA synchronous={synchronous}")
        cur.execute("PRAGMA busy_timeout=10000")
        cur.close()

    return on_connect


def aware(dt: datetime | None) -> datetime | None:
    """Timezone-aware UTC datetimes whatever the database returned (SQLite: naive UTC)."""
    if dt is not None and dt.tzinfo is None:
        return dt.replace(tzinfo=UTC)
    return dt


def summary_of(report: dict[str, Any]) -> dict[str, Any]:
    """A report's headline, a few fields whatever the program: whether it fits, how many
    violations and warnings, its duration and samples."""
    return {
        "fits": report.get("fits"),
        "violations": report.get("violation_count", len(report.get("violations") or ())),
        "warnings": len(report.get("warnings") or ()),
        "duration_s": report.get("duration_s"),
        "samples": report.get("samples"),
    }


def _add_missing_columns(engine: Engine) -> None:
    """Columns added since a store was made (``summary``), added to it in place."""
    have = {c["name"] for c in inspect_db(engine).get_columns("jobs")}
    for column in JobRow.__table__.columns:
        if column.name in have:
            continue
        kind = column.type.compile(dialect=engine.dialect)
        try:
            with engine.begin() as c:
                c.execute(text(f"ALTER TABLE jobs ADD COLUMN {column.name} {kind}"))
        except (OperationalError, ProgrammingError):  # another server added it meanwhile
            if column.name not in {c["name"] for c in inspect_db(engine).get_columns("jobs")}:
                raise
