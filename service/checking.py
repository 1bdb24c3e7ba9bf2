"""A submitted program's checks, run while the request waits, in a pool of processes.

Every program gets the cheap checks (a NUL byte, a line over 255 characters, no code
at all); one up to ``Settings.sync_validate_bytes`` is interpreted in full, so a
G-code error is a 400 at once, and its duration's lower bound is held against the
caps. The interpreting runs in ``Settings.check_workers`` processes (spawned and
warmed before the server says it is ready), so a burst of submissions is checked side
by side on the machine's cores instead of one at a time behind the server's GIL; with
``check_workers=0`` it runs in the server's thread pool.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import tempfile
from collections.abc import Awaitable, Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.queues import SimpleQueue
from pathlib import Path

from starlette.concurrency import run_in_threadpool

from postproc.errors import InputError
from postproc.machine import Machine

from .problems import Problem, from_input_error
from .runner import (
    PRESETS,
    CapExceeded,
    child_init,
    machine_of,
    options_of,
    probe_caps,
    wait_warm,
)
from .schemas import JobOptions
from .settings import Settings

EXAMPLE = "G21 G90 G94\nG1 X10 Y5 F600\nG2 X20 Y5 I5 J0\nM2\n"
"""A valid program: the documented example, which also warms each checking process."""


def validate(
    path: Path, name: str, settings: Settings, options: JobOptions, m: Machine
) -> tuple[int, int]:
    """Cheap checks on every program; small ones are interpreted in full (400 on a
    G-code error) and their duration bound held against the caps (422 or 507).
    Returns (lines, bytes)."""
    size = path.stat().st_size
    lines = 0
    seen_code = False
    with open(path, "rb") as f:
        for lines, raw in enumerate(f, 1):
            if b"\0" in raw:
                raise Problem(
                    400, "binary data (NUL byte) in the program", "Invalid program", line=lines
                )
            if len(raw.rstrip(b"\r\n")) > 255:
                raise Problem(
                    400,
                    "Command too long (over 255 characters)",
                    "Invalid program",
                    line=lines,
                    column=256,
                )
            if not seen_code and raw.strip().removeprefix(b"\xef\xbb\xbf") not in (b"", b"%"):
                seen_code = True
    if not seen_code:
        raise Problem(400, "empty program: no G-code in it", "Invalid program")
    if size <= settings.sync_validate_bytes:
        try:
            opts = options_of(settings, options.model_dump())
            probe_caps(settings, path, m, opts, name, check=_while_there(path))
        except InputError as exc:
            p = from_input_error(exc, 400, "Invalid program")
            p.extra["file"] = name
            raise p from None
        except CapExceeded as exc:
            raise Problem(exc.status, exc.problem["detail"], exc.problem["title"]) from None
    return lines, size


def _while_there(path: Path) -> Callable[[], None]:
    """The check a program's reading makes as it goes: the upload is still there (the
    server removes it when its client hangs up, and the check stops)."""

    def check() -> None:
        if not path.exists():
            raise Problem(400, "the client went away: the check of its program stopped")

    return check


def accept(
    tmp: Path, dest: Path, name: str, settings: Settings, options: JobOptions, machine: str,
    toml: str | None,
) -> tuple[int, int]:  # fmt: skip
    """The blocking part of a submission, in one trip: the machine (a preset, or the
    registered file's ``toml``), the program checked, then synced, moved to ``dest``
    and its folder synced. Returns (lines, bytes)."""
    try:
        m = machine_of(machine, toml)
    except InputError as exc:
        raise Problem(422, f"machine: {exc.message}", field="machine") from None
    lines, size = validate(tmp, name, settings, options, m)
    try:
        with open(tmp, "rb") as f:  # on the disk before its name is, and before the 202
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except FileNotFoundError:  # its client hung up just now
        raise Problem(400, "the client went away: its program was not kept") from None
    fsync_dir(dest.parent)
    return lines, size


WATCH_S = 0.25
"""Seconds between two looks at whether a waiting client hung up."""


async def _watch(gone: Callable[[], Awaitable[bool]], upload: Path) -> None:
    """Remove ``upload`` once ``gone`` says its client hung up."""
    while not await gone():
        await asyncio.sleep(WATCH_S)
    upload.unlink(missing_ok=True)


def warm(settings: Settings) -> None:
    """Load what checking loads (each preset machine, the compiled interpreter and
    estimator, from numba's cache), so the first submissions do not wait for it."""
    with tempfile.TemporaryDirectory(prefix="hexapod-warm-") as folder:
        path = Path(folder) / "warm.ngc"
        path.write_text(EXAMPLE, encoding="utf-8")
        for name in sorted(PRESETS):
            with contextlib.suppress(Problem):  # a full disk refuses it: loaded all the same
                validate(path, "warm.ngc", settings, JobOptions(), machine_of(name, None))


def fsync_dir(path: Path) -> None:
    """Sync a folder, so a file just moved into it stays there after a power cut."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _process_init(settings: Settings, warmed: SimpleQueue) -> None:
    child_init(nice=False)
    warm(settings)
    warmed.put(os.getpid())


class Checker:
    """Where submissions are checked: a warmed process pool, or the thread pool."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.pool: ProcessPoolExecutor | None = None

    async def start(self) -> None:
        """Spawn and warm the processes (or warm this one) before the server is ready."""
        n = self.settings.check_workers
        if n == 0:
            await run_in_threadpool(warm, self.settings)
            return
        self.pool = self._new_pool()
        await run_in_threadpool(wait_warm, self.pool, self._warmed, n)

    async def accept(
        self, tmp: Path, dest: Path, name: str, options: JobOptions, machine: str,
        toml: str | None, gone: Callable[[], Awaitable[bool]] | None = None,
    ) -> tuple[int, int]:  # fmt: skip
        """:func:`accept` in a checking process (or the thread pool); while it runs,
        ``gone`` is asked every ``WATCH_S`` whether the client hung up, and if so the
        upload is removed, which stops the check."""
        watcher = None
        if gone is not None:
            watcher = asyncio.create_task(_watch(gone, tmp))
        try:
            return await self._accept(tmp, dest, name, options, machine, toml)
        finally:
            if watcher is not None:
                watcher.cancel()

    async def _accept(
        self, tmp: Path, dest: Path, name: str, options: JobOptions, machine: str,
        toml: str | None,
    ) -> tuple[int, int]:  # fmt: skip
        if self.pool is None:
            return await run_in_threadpool(
                accept, tmp, dest, name, self.settings, options, machine, toml
            )
        args = (tmp, dest, name, self.settings, options, machine, toml)
        try:
            return await self._in_pool(args)
        except BrokenProcessPool:  # a checking process died: once more, in the new pool
            pass
        try:
            return await self._in_pool(args)
        except BrokenProcessPool:
            raise Problem(
                503,
                "a checking process stopped twice while checking this program "
                "(out of memory?); the service started new ones",
            ) from None

    async def _in_pool(self, args: tuple) -> tuple[int, int]:
        """:func:`accept` in the pool; a pool that broke is replaced before this raises."""
        pool = self.pool
        try:
            return await asyncio.wrap_future(pool.submit(accept, *args))
        except BrokenProcessPool:
            if self.pool is pool:  # not yet replaced by another submission
                pool.shutdown(wait=False, cancel_futures=True)
                self.pool = self._new_pool()
            raise

    def _new_pool(self) -> ProcessPoolExecutor:
        """A pool whose processes each say on ``_warmed`` when they are warm."""
        ctx = mp.get_context("spawn")
        self._warmed = ctx.SimpleQueue()
        return ProcessPoolExecutor(
            max_workers=self.settings.check_workers,
            mp_context=ctx,
            initializer=_process_init,
            initargs=(self.settings, self._warmed),
        )

    def close(self) -> None:
        """Stop the processes at once: a check still running is ended, not waited for
        (its request is going away with the server)."""
        if self.pool is not None:
            processes = list(getattr(self.pool, "_processes", {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for proc in processes:
                proc.terminate()
            for proc in processes:
                proc.join(timeout=5)
