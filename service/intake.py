"""Accepted jobs' rows, committed in batches: the submissions of a burst share one
transaction (one wait for the disk) instead of queueing for the write lock one by one.

One thread owns the inserts. A submission hands its row over and awaits it; the
thread takes every row waiting when it wakes and commits them together, so a lone
submission waits no longer than before and a burst of 100 takes a few commits.
"""

from __future__ import annotations

import asyncio
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from .store import JobRow, Store

BATCH = 256
"""Rows a commit takes at most."""


class Intake:
    """The thread that commits new job rows for the request handlers."""

    def __init__(self, store: Store, committed: Callable[[], None] | None = None) -> None:
        """``committed`` is called after each commit (it wakes this server's dispatcher)."""
        self.store = store
        self.committed = committed
        self._queue: queue.SimpleQueue[tuple[dict[str, Any], Future] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="hexapod-intake", daemon=True)
        self._thread.start()

    async def add(self, **fields: Any) -> JobRow:
        """Commit a new queued job (``Store.create_job``'s fields); the row once it is."""
        fut: Future[JobRow] = Future()
        self._queue.put((fields, fut))
        return await asyncio.wrap_future(fut)

    def close(self) -> None:
        """Commit what is waiting, then stop."""
        self._queue.put(None)
        self._thread.join()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            batch = [item]
            stop = False
            while len(batch) < BATCH:
                try:
                    nxt = self._queue.get_nowait()
                except queue.Empty:
                    break
                if nxt is None:
                    stop = True
                    break
                batch.append(nxt)
            self._commit(batch)
            if stop:
                return

    def _commit(self, batch: list[tuple[dict[str, Any], Future]]) -> None:
        try:
            rows = self.store.create_jobs([fields for fields, _ in batch])
        except Exception:
            # the store refused the batch: each row alone, so one failure fails only its own
            for fields, fut in batch:
                try:
                    row = self.store.create_job(**fields)
                except Exception as exc:  # handed to that submission's handler
                    fut.set_exception(exc)
                    continue
                if self.committed is not None:
                    self.committed()
                fut.set_result(row)
            return
        if self.committed is not None:
            self.committed()
        for (_, fut), row in zip(batch, rows, strict=True):
            fut.set_result(row)
