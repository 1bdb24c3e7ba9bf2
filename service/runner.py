"""Running jobs: the pipeline in pool processes, fed by a dispatcher that claims jobs.

A :class:`Dispatcher` (one per ``hexapod serve`` or ``hexapod worker``) claims
queued jobs from the store while it has free processes, and re-queues jobs
whose worker stopped reporting (its lease expired). Each job runs in a pool
process (:func:`run_job`): it reports progress as heartbeats, stops when the job
is cancelled, writes its results beside the store (each file moved into place
when complete) and only then marks the job done.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
import uuid
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path

from postproc import machine as machine_mod
from postproc.errors import InputError
from postproc.fixture import Fixture
from postproc.pipeline import Job, Options
from postproc.placement import Bounds, place
from postproc.sinks import LEG_COLUMNS, POSE_COLUMNS, open_sink

from .problems import from_input_error
from .settings import Settings
from .store import Store

log = logging.getLogger("hexapod.service")

HEARTBEAT_S = 0.5


class Cancelled(Exception):
    """The job was cancelled (or taken away) while it ran."""


def resolve_machine(store: Store, name: str) -> machine_mod.Machine:
    """A preset or a registered machine by name."""
    if name in machine_mod.presets():
        return machine_mod.load(name)
    row = store.machine(name)
    if row is None:
        raise InputError(f"unknown machine {name!r}", "machine", field="machine")
    return machine_mod.from_toml(row.toml, f"machine:{name}")


def result_dir(settings: Settings, job_id: str) -> Path:
    return settings.results / job_id


_STORES: dict[str, Store] = {}


def _store(url: str) -> Store:
    """One store (engine) per process and URL."""
    if url not in _STORES:
        _STORES[url] = Store(url)
    return _STORES[url]


def run_job(settings: Settings, job_id: str, worker: str) -> str:
    """Run one claimed job to its end state; returns that state."""
    store = _store(settings.database_url)
    row = store.get(job_id)
    if row is None:
        return "gone"
    out = result_dir(settings, job_id)
    out.mkdir(parents=True, exist_ok=True)
    opts = row.options or {}
    total = max(row.program_lines, 1)
    last = [0.0]

    def progress(line: int) -> None:
        t = time.monotonic()
        if t - last[0] >= HEARTBEAT_S:
            last[0] = t
            if not store.heartbeat(job_id, worker, min(line / total, 0.999)):
                raise Cancelled

    sinks = []
    try:
        m = resolve_machine(store, row.machine)
        options = Options(
            rate_hz=opts.get("rate"),
            fit_feed=bool(opts.get("fit_feed")),
            strict=bool(opts.get("strict")),
            fixture=Fixture.of(opts["fixture"]) if opts.get("fixture") else Fixture(),
        )
        program = settings.programs / f"{job_id}.ngc"
        placement = None
        if opts.get("place"):
            found = place(
                Job(program, m, options, source=row.program_name, progress=progress),
                Bounds.of(m),
            )
            placement = found.as_dict()
            options = replace(options, fixture=found.fixture)
        job = Job(program, m, options, source=row.program_name, progress=progress)
        sinks = [
            (open_sink(out / "legs.npy", LEG_COLUMNS), "lengths"),
            (open_sink(out / "poses.npy", POSE_COLUMNS), "pose"),
        ]
        for frame in job.frames():
            for sink, name in sinks:
                sink.write(frame.t, frame.line, getattr(frame, name))
        for sink, _ in sinks:
            sink.close()
        sinks = []
        report = job.report()
        report["program"] = row.program_name
        if placement is not None:
            report["placement"] = placement
        part = out / "report.json.part"
        part.write_text(json.dumps(report), encoding="utf-8")
        os.replace(part, out / "report.json")
        status = "succeeded" if report["fits"] else "limits_violated"
        store.finish(job_id, worker, status, report=report, progress=1.0)
        return status
    except Cancelled:
        return "cancelled"
    except InputError as exc:
        problem = from_input_error(exc, 400, "Invalid program").body()
        store.finish(job_id, worker, "failed", error=problem)
        return "failed"
    except Exception:
        log.exception("job %s failed", job_id)
        problem = {
            "type": "about:blank",
            "title": "Internal error",
            "status": 500,
            "detail": "the job failed inside the service; the server log has the details",
        }
        store.finish(job_id, worker, "failed", error=problem)
        return "failed"
    finally:
        for sink, _ in sinks:
            sink.abort()


def _child_init() -> None:
    """Pool processes die with their parent (Linux), so a killed server leaves no orphans."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    logging.basicConfig(level=logging.INFO)


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class Dispatcher:
    """Claims queued jobs for a process pool and re-queues abandoned ones."""

    def __init__(self, settings: Settings, store: Store) -> None:
        self.settings = settings
        self.store = store
        self.worker = worker_id()
        self.pool: ProcessPoolExecutor | None = None
        self.inflight: dict[str, Future] = {}
        self.wake = threading.Event()
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="hexapod-dispatcher", daemon=True)
        self.lock = threading.Lock()

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self.stopping.set()
        self.wake.set()
        self.thread.join(timeout=10)
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)

    @property
    def alive(self) -> bool:
        return self.thread.is_alive()

    def _new_pool(self) -> ProcessPoolExecutor:
        import multiprocessing as mp

        return ProcessPoolExecutor(
            max_workers=self.settings.workers,
            mp_context=mp.get_context("spawn"),
            initializer=_child_init,
        )

    def _loop(self) -> None:
        next_reap = 0.0
        while not self.stopping.is_set():
            try:
                if time.monotonic() >= next_reap:
                    self._reap()
                    next_reap = time.monotonic() + max(self.settings.lease_s / 3, 0.2)
                self._fill()
            except Exception:
                log.exception("dispatcher error (retrying)")
            self.wake.wait(0.25)
            self.wake.clear()

    def _fill(self) -> None:
        while len(self.inflight) < self.settings.workers and not self.stopping.is_set():
            row = self.store.claim(self.worker)
            if row is None:
                return
            if self.pool is None:
                self.pool = self._new_pool()
            fut = self.pool.submit(run_job, self.settings, row.id, self.worker)
            with self.lock:
                self.inflight[row.id] = fut
            fut.add_done_callback(lambda f, job_id=row.id: self._done(job_id, f))

    def _done(self, job_id: str, fut: Future) -> None:
        with self.lock:
            self.inflight.pop(job_id, None)
        exc = fut.exception() if not fut.cancelled() else None
        if isinstance(exc, BrokenProcessPool):
            log.error("worker process died running job %s; it will be re-queued", job_id)
            self.pool = None  # a new pool next time; the lease brings the job back
        elif exc is not None:
            log.error("job %s: %r", job_id, exc)
        self.wake.set()

    def _reap(self) -> None:
        """Re-queue jobs whose lease expired, and at once those of dead local workers."""
        self.store.requeue_dead_local(socket.gethostname(), self.settings.max_attempts)
        moved = self.store.requeue_stale(self.settings.lease_s, self.settings.max_attempts)
        if moved:
            log.warning("re-queued abandoned jobs: %s", ", ".join(moved))
