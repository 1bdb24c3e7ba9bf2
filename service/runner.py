"""Running jobs: the pipeline in pool processes, fed by a dispatcher that claims jobs.

A :class:`Dispatcher` (one per ``hexapod serve`` or ``hexapod worker``) claims
queued jobs from the store while it has free processes, and re-queues jobs
whose worker stopped reporting (its lease expired). Each job runs in a pool
process (:func:`run_job`): it reports progress as heartbeats, stops when the job
is cancelled, writes its results beside the store (each file moved into place
when complete) and only then marks the job done.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import shutil
import socket
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import Any

from postproc import machine as machine_mod
from postproc.errors import InputError
from postproc.gcode import tool_table_of
from postproc.motion.estimate import DurationBound, duration_bound
from postproc.motion.fixture import Fixture
from postproc.output.sinks import LEG_COLUMNS, POSE_COLUMNS, npy_row_bytes, open_sink
from postproc.pipeline import Job, Options
from postproc.placement import Bounds, place

from .problems import from_input_error
from .settings import HEARTBEAT_S, Settings
from .store import Store

log = logging.getLogger("hexapod.service")


JOB_NICENESS = 5
"""How far below the server job processes run (CFS gives a nice-5 task about a third
of a nice-0 one's share of a contended core)."""


class Cancelled(Exception):
    """The job was cancelled (or taken away) while it ran."""


PRESETS = frozenset(machine_mod.presets())


@functools.lru_cache(maxsize=64)
def machine_of(name: str, toml: str | None) -> machine_mod.Machine:
    """A machine parsed once per text: a preset (``toml`` None) or a registered file.
    Machines are immutable, and the kinematics caches key on the object, so every
    request for the same machine file shares one."""
    if toml is None:
        return machine_mod.load(name)
    return machine_mod.from_toml(toml, f"machine:{name}")


def machine_text(store: Store, name: str) -> str | None:
    """A machine's file text as :func:`machine_of` takes it: None for a preset, else the
    registered file's (read from the store each time, so one registered again is seen
    at once)."""
    if name in PRESETS:
        return None
    row = store.machine(name)
    if row is None:
        raise InputError(f"unknown machine {name!r}", "machine", field="machine")
    return row.toml


def resolve_machine(store: Store, name: str) -> machine_mod.Machine:
    """A preset or a registered machine by name (parsed only when its text changed)."""
    return machine_of(name, machine_text(store, name))


def options_of(settings: Settings, opts: dict) -> Options:
    """The pipeline's options of a job's stored options, within the server's caps: its
    tool table, the server's subroutine folders only (never the upload folder)."""
    table = opts.get("tool_table")
    return Options(
        rate_hz=opts.get("rate"),
        fit_feed=bool(opts.get("fit_feed")),
        strict=bool(opts.get("strict")),
        fixture=Fixture.of(opts["fixture"]) if opts.get("fixture") else Fixture(),
        tools=None if table is None else tool_table_of(table, "tool_table"),
        subroutine_path=tuple(map(str, settings.subroutine_path)),
        max_blocks=min(opts.get("max_blocks") or settings.max_blocks, settings.max_blocks),
        own_folder=False,
    )


def result_dir(settings: Settings, job_id: str, attempt: int) -> Path:
    """Where attempt ``attempt`` of a job writes (each attempt its own folder, so a
    stale attempt can never overwrite or delete the files of the current one)."""
    return settings.results / job_id / str(attempt)


_STORES: dict[str, Store] = {}


def _store(url: str) -> Store:
    """One store (engine) per process and URL."""
    if url not in _STORES:
        _STORES[url] = Store(url)
    return _STORES[url]


class _Heartbeat(threading.Thread):
    """Reports the job alive every HEARTBEAT_S from its own thread, whatever the pipeline
    is doing; notes when the job was cancelled or taken away (``lost``)."""

    def __init__(self, store: Store, job_id: str, worker: str, attempt: int) -> None:
        super().__init__(name=f"heartbeat-{job_id}", daemon=True)
        self.store, self.job_id, self.worker, self.attempt = store, job_id, worker, attempt
        self.progress = 0.0
        self.lost = threading.Event()
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(HEARTBEAT_S):
            try:
                alive = self.store.heartbeat(self.job_id, self.worker, self.attempt, self.progress)
            except Exception:  # the store is briefly unreachable: try again next beat
                log.warning("heartbeat of job %s failed; retrying", self.job_id, exc_info=True)
                continue
            if not alive:
                self.lost.set()
                return

    def check(self) -> None:
        """Raise :class:`Cancelled` once the job was cancelled or taken away: the reading
        of its program calls it as it goes, so a cancelled job stops within a beat."""
        if self.lost.is_set():
            raise Cancelled


RESULTS = (("legs.npy", LEG_COLUMNS, "lengths"), ("poses.npy", POSE_COLUMNS, "pose"))
"""The sample files a job writes: name, columns, the frame's field."""
SAMPLE_BYTES = sum(npy_row_bytes(columns) for _, columns, _ in RESULTS)
"""Bytes each planned sample takes on disk, over all of a job's sample files."""


class CapExceeded(Exception):
    """The job went over a cap (duration, samples) or the disk reserve while it ran."""

    def __init__(self, detail: str, title: str, status: int = 422) -> None:
        super().__init__(detail)
        self.status = status
        self.problem = {"type": "about:blank", "title": title, "status": status, "detail": detail}


def check_caps(settings: Settings, bound: DurationBound, cycle: float, free: int) -> None:
    """Raise :class:`CapExceeded` if the duration's lower bound is already over a cap, or
    its samples (one each ``cycle`` s, a job's ``dt``) would not fit the ``free`` bytes
    beyond the disk reserve."""
    if settings.max_duration_s is not None and bound.total > settings.max_duration_s:
        raise CapExceeded(
            f"the program runs at least {bound.total:.0f} s, over the "
            f"{settings.max_duration_s:g} s cap on a job's duration",
            "Job over its duration cap",
        )
    samples = bound.total / cycle
    if settings.max_samples is not None and samples > settings.max_samples:
        raise CapExceeded(
            f"the program needs at least {samples:,.0f} samples, over the "
            f"{settings.max_samples:,} cap on a job's samples",
            "Job over its sample cap",
        )
    check_room(settings, samples * SAMPLE_BYTES, free, "the program")


def check_room(settings: Settings, need: float, free: int, what: str) -> None:
    """Raise :class:`CapExceeded` (507) if ``need`` bytes would eat into the disk reserve."""
    room = free - settings.min_free_bytes
    if need > room:
        raise CapExceeded(
            f"{what} needs at least {need:,.0f} bytes of results ({SAMPLE_BYTES} bytes a "
            f"sample), and the disk has {max(room, 0):,} bytes free beyond the "
            f"{settings.min_free_bytes:,} the service keeps",
            "Results would not fit the disk",
            507,
        )


def _check_running_caps(settings: Settings, t: float, samples: int, line: int) -> None:
    """Raise :class:`CapExceeded` once planning has gone past the duration or sample cap."""
    over_t = settings.max_duration_s is not None and t > settings.max_duration_s
    over_n = settings.max_samples is not None and samples > settings.max_samples
    if over_t or over_n:
        cap = f"{settings.max_duration_s:g} s" if over_t else f"{settings.max_samples:,} samples"
        raise CapExceeded(f"planned past the {cap} cap at line {line}", "Job over its caps")


def probe_caps(
    settings: Settings,
    program: Path,
    m: machine_mod.Machine,
    options: Options,
    source: str,
    check: Callable[[], None] | None = None,
) -> tuple[Job, DurationBound]:
    """The program interpreted (a G-code error is an :class:`InputError`) and its
    duration's lower bound held against the caps and the disk (:class:`CapExceeded`):
    what a submission checks while the request waits, and a job again before it plans
    (``check`` raises :class:`Cancelled` when the job was cancelled meanwhile)."""
    probe = Job(program, m, options, source=source, check=check)
    bound = duration_bound(m, probe.program_moves(probe.program_start), probe.program_start)
    check_caps(settings, bound, probe.dt, disk_free(settings))
    return probe, bound


def disk_free(settings: Settings) -> int:
    """Bytes free where the results go."""
    return shutil.disk_usage(settings.data_dir).free


def run_job(settings: Settings, job_id: str, worker: str, attempt: int) -> str:
    """Run one claimed attempt of a job to its end state; returns that state.

    Every write goes to this attempt's own folder, and the end state is recorded
    only while this attempt still holds the job (the store's fence), so a job whose
    lease expired and that runs again elsewhere never has two writers or two ends.
    """
    store = _store(settings.database_url)
    row = store.get(job_id)
    if row is None:
        return "gone"
    out = result_dir(settings, job_id, attempt)
    out.mkdir(parents=True, exist_ok=True)
    opts = row.options or {}
    beat = _Heartbeat(store, job_id, worker, attempt)
    beat.start()
    sinks = []
    try:
        m = resolve_machine(store, row.machine)
        options = options_of(settings, opts)
        program = settings.programs / f"{job_id}.ngc"
        probe, bound = probe_caps(settings, program, m, options, row.program_name, beat.check)

        at = {"line": -1, "since": 0.0}  # the line last reported and the time it first was

        def progress(line: int, t: float) -> None:
            """Planned time over planned time plus the bound of what is left: the lines
            after this one and what this one's bound has not yet used."""
            if beat.lost.is_set():
                raise Cancelled
            if line != at["line"]:
                at["line"], at["since"] = line, t
            rest = bound.remaining(line) + max(bound.of_line(line) - (t - at["since"]), 0.0)
            beat.progress = min(t / (t + rest), 0.999) if t + rest > 0 else 0.0

        placement = None
        if opts.get("place"):
            found = place(
                Job(program, m, options, source=row.program_name, progress=progress),
                Bounds.of(m),
            )
            placement = found.as_dict()
            options = replace(options, fixture=found.fixture)
        job = Job(program, m, options, source=row.program_name, progress=progress, check=beat.check)
        sinks = [(open_sink(out / name, columns), field) for name, columns, field in RESULTS]
        samples = 0
        for frame in job.frames():
            samples += len(frame.t)
            line = int(frame.line[-1])
            _check_running_caps(settings, frame.t[-1], samples, line)
            free = disk_free(settings)
            if free < settings.min_free_bytes:
                raise CapExceeded(
                    f"the disk has less than the {settings.min_free_bytes:,} bytes the "
                    "service keeps free; the job stopped and its partial results were removed",
                    "Disk reserve reached",
                    507,
                )
            rest = bound.remaining(line) / probe.dt * SAMPLE_BYTES  # at least this much more
            check_room(settings, rest, free, f"the rest of the program after line {line}")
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
        if not store.finish(job_id, worker, attempt, status, report=report, progress=1.0):
            raise Cancelled  # cancelled, or taken away, in the meantime: not ours to end
        for other in settings.results.joinpath(job_id).iterdir():  # earlier attempts' leftovers
            if other.name != str(attempt):
                shutil.rmtree(other, ignore_errors=True)
        return status
    except Cancelled:
        shutil.rmtree(out, ignore_errors=True)
        return "cancelled"
    except CapExceeded as exc:
        shutil.rmtree(out, ignore_errors=True)
        store.finish(job_id, worker, attempt, "failed", error=exc.problem)
        return "failed"
    except InputError as exc:
        problem = from_input_error(exc, 400, "Invalid program").body()
        problem["file"] = row.program_name
        shutil.rmtree(out, ignore_errors=True)
        store.finish(job_id, worker, attempt, "failed", error=problem)
        return "failed"
    except Exception:
        log.exception("job %s failed", job_id)
        problem = {
            "type": "about:blank",
            "title": "Internal error",
            "status": 500,
            "detail": "the job failed inside the service; the server log has the details",
        }
        shutil.rmtree(out, ignore_errors=True)
        store.finish(job_id, worker, attempt, "failed", error=problem)
        return "failed"
    finally:
        beat.done.set()
        for sink, _ in sinks:
            sink.abort()


def child_init(nice: bool = True) -> None:
    """Set up a pool process: it exits when its parent does (:func:`exit_with_parent`),
    so a killed server leaves no orphans; one BLAS thread, since the pool already runs
    one task per core; a crash (a signal, not an exception) leaves every thread's stack
    in the server log; and a job process (``nice``) runs below the server, so a burst of
    submissions and the API stay answered while jobs fill the cores."""
    import faulthandler

    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    faulthandler.enable()
    exit_with_parent()
    if nice:
        with contextlib.suppress(OSError):
            os.nice(JOB_NICENESS)
    logging.basicConfig(level=logging.INFO)


def exit_with_parent() -> None:
    """Exit this process as soon as the process that started it has ended, however it
    ended (SIGKILL included), from a watching thread.

    Not ``PR_SET_PDEATHSIG``: Linux sends that signal when the *thread* that forked the
    child ends, and pools are started from the server's short-lived worker threads, so
    their processes were killed while the server ran on.
    """
    import select

    parent = os.getppid()
    try:
        fd = os.pidfd_open(parent)
    except (AttributeError, OSError):  # not Linux 5.3+: look every half second
        fd = None
    if os.getppid() != parent:  # it ended before the watch began
        os._exit(1)

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])  # a pidfd turns readable when its process ends
        else:
            while os.getppid() == parent:
                time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _job_process_init(warmed: Any) -> None:
    """A job process: set up as :func:`child_init` says, the job's kernels loaded (or
    compiled, on a cold cache, shared with the other processes), then warm."""
    from postproc.runtime import precompile

    child_init()
    precompile.load("post")
    warmed.put(os.getpid())


def wait_warm(pool: ProcessPoolExecutor, warmed: Any, n: int) -> None:
    """Start ``pool``'s ``n`` processes (n tasks at once start n) and wait until each
    said on ``warmed`` it is warm; raise what broke the pool if one died first (its
    initializer failed, say), instead of waiting for ever."""
    started = [pool.submit(os.getpid) for _ in range(n)]
    told = 0
    while told < n:
        if not warmed.empty():
            warmed.get()
            told += 1
            continue
        for fut in started:
            if fut.done() and fut.exception() is not None:
                raise fut.exception()
        time.sleep(0.02)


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

    def warm(self) -> None:
        """Start the job processes and wait until each has loaded what a job runs (the
        pipeline's modules and compiled kernels): spawned at the first job instead, they
        spent seconds of both cores importing beside the burst that brought it."""
        self.pool = self._new_pool()
        wait_warm(self.pool, self._warmed, self.settings.workers)

    def stop(self) -> None:
        """Stop claiming, put this dispatcher's running jobs back in the queue at once
        (the fence keeps their old attempts from writing or ending them), stop the pool."""
        self.stopping.set()
        self.wake.set()
        self.thread.join(timeout=10)
        moved = self.store.requeue_held(self.worker)
        if moved:
            log.info("shutting down: re-queued %s", ", ".join(moved))
        if self.pool is not None:
            processes = list(getattr(self.pool, "_processes", {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for proc in processes:  # their jobs are queued again: do not let them run on
                proc.terminate()

    @property
    def alive(self) -> bool:
        return self.thread.is_alive()

    def _new_pool(self) -> ProcessPoolExecutor:
        """A pool whose processes each load the job path first and say so on ``_warmed``."""
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._warmed = ctx.SimpleQueue()
        return ProcessPoolExecutor(
            max_workers=self.settings.workers,
            mp_context=ctx,
            initializer=_job_process_init,
            initargs=(self._warmed,),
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
            args = (run_job, self.settings, row.id, self.worker, row.attempts)
            try:
                fut = self._pool().submit(*args)
            except BrokenProcessPool:  # its processes died while idle: new ones take it
                log.error("the job processes had stopped; starting new ones for job %s", row.id)
                broken, self.pool = self.pool, None
                if broken is not None:
                    broken.shutdown(wait=False, cancel_futures=True)
                fut = self._pool().submit(*args)
            with self.lock:
                self.inflight[row.id] = fut
            fut.add_done_callback(lambda f, job_id=row.id: self._done(job_id, f))

    def _pool(self) -> ProcessPoolExecutor:
        """The job processes, started again (from this thread) if a broken pool was let go."""
        if self.pool is None:
            self.pool = self._new_pool()
        return self.pool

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
