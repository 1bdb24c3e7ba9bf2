"""How durably each of a store's job updates commits, read from the connection itself."""

from __future__ import annotations

from sqlalchemy import event

LEVEL_QUERY = {"sqlite": "PRAGMA synchronous", "postgresql": "SHOW synchronous_commit"}


def commit_levels(store, job_id: str, worker: str) -> dict[str, str]:
    """Claim the store's one queued job, beat and finish it, noting the sync level in
    force on the connection as each UPDATE runs: {"claim"|"heartbeat"|"finish": level}."""
    seen: dict[str, str] = {}

    def note(conn, _cursor, statement, _params, _context, _many) -> None:
        if not statement.startswith("UPDATE jobs SET"):
            return
        fields = statement.removeprefix("UPDATE jobs SET ").split(" WHERE")[0]
        kind = "heartbeat" if fields.startswith("heartbeat_at") else (
            "claim" if "started_at" in fields else "finish")  # fmt: skip
        raw = conn.connection.dbapi_connection.cursor()
        raw.execute(LEVEL_QUERY[conn.dialect.name])
        seen[kind] = str(raw.fetchone()[0]).lower()
        raw.close()

    engines = {store.engine, store.beat_engine}
    for engine in engines:
        event.listen(engine, "before_cursor_execute", note)
    try:
        row = store.claim(worker)
        assert row is not None and row.id == job_id
        assert store.heartbeat(job_id, worker, row.attempts, 0.5)
        assert store.finish(job_id, worker, row.attempts, "succeeded")
    finally:
        for engine in engines:
            event.remove(engine, "before_cursor_execute", note)
    return seen
