"""The path stage (G-code → canonical moves → path pieces) in a worker process.

Reading the program and building its blended path is half of a job's work and
needs nothing back from the timing stage, so with two cores it runs beside the
planner: the worker reads the :class:`~postproc.program.Program` itself and sends
each buffer's pieces through a pipe. The worker runs at most ``AHEAD`` blocks
ahead of the planner, so memory stays bounded. An
error in the worker (a G-code error with its file, line and column) is raised
again in the planner's process, at the point of the stream where it happened.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from .path import Pieces, path_blocks
from .processes import keep_freed_memory, worker_context
from .program import Program


def remote_path_blocks(
    program: Program, limits, start: tuple[float, ...], warn: Callable[[str], None]
) -> Iterator[tuple[Pieces | None, bool]]:
    """What :func:`postproc.path.path_blocks` yields for the program's placed moves from
    the plate position ``start``, computed in a worker process; ``warn`` receives the
    interpreter's warnings (as text) in program order."""
    ctx = worker_context()
    recv_end, send_end = ctx.Pipe(duplex=False)
    _widen(send_end)
    proc = ctx.Process(target=_serve, args=(send_end, program, limits, start), daemon=True)
    proc.start()
    send_end.close()
    try:
        while True:
            try:
                kind, *payload = recv_end.recv()
            except EOFError:
                proc.join()
                raise RuntimeError(
                    f"path worker exited (status {proc.exitcode}) before the end of the path"
                ) from None
            if kind == "error":
                raise payload[0]
            pieces, final, warnings = payload
            for w in warnings:
                warn(w)
            yield pieces, final
            if final:
                break
    finally:
        recv_end.close()
        if proc.is_alive():
            proc.kill()
        proc.join()


def _serve(conn, program: Program, limits, start: tuple[float, ...]) -> None:
    """Worker process: the path blocks of the program, each sent with the warnings so far.

    A sender thread writes to the pipe while the next block is built, up to
    ``AHEAD`` blocks behind it: the planner's demand comes in bursts (a block's
    plan, then its samples), and a worker that can run ahead smooths them out
    (with a single block in flight each side waited about a second per 300 k lines).
    """
    keep_freed_memory()
    outbox = _Sender(conn)
    warnings: list[str] = []
    try:
        for pieces, final in path_blocks(
            program.placed_moves(start, lambda w: warnings.append(str(w))), limits, start
        ):
            outbox.put(("block", pieces, final, warnings[:]))
            warnings.clear()
    except KeyboardInterrupt:  # Ctrl-C reaches the whole group: the planner's process decides
        pass
    except Exception as exc:  # report in the planner's process, never hang it
        try:
            outbox.put(("error", exc))
        except Exception:  # an exception that does not pickle: its text still tells
            outbox.put(("error", RuntimeError(f"path worker failed: {exc!r}")))
    finally:
        outbox.close()


AHEAD = 3
"""Blocks the path worker may have built and not yet handed over."""


class _Sender:
    """Pickles in the caller's thread, writes to the pipe in its own (the GIL is released
    while it writes); after a broken pipe (the planner stopped reading) it drops all."""

    def __init__(self, conn) -> None:
        import queue
        import threading

        self.conn = conn
        self.queue: queue.Queue[memoryview | None] = queue.Queue(maxsize=AHEAD - 1)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def put(self, item: tuple) -> None:
        from multiprocessing.reduction import ForkingPickler

        self.queue.put(ForkingPickler.dumps(item))  # a view of its own buffer: no copy

    def _run(self) -> None:
        broken = False
        while (data := self.queue.get()) is not None:
            if not broken:
                try:
                    self.conn.send_bytes(data)
                except OSError:  # BrokenPipeError included: nobody is reading any more
                    broken = True

    def close(self) -> None:
        self.queue.put(None)
        self.thread.join()
        self.conn.close()


def _widen(conn) -> None:
    """A pipe of up to 1 MB instead of 64 kB, where the kernel allows it: a block of
    pieces (megabytes) then crosses in a few writes instead of dozens of wake-ups."""
    import fcntl

    try:
        with open("/proc/sys/fs/pipe-max-size") as f:
            size = min(int(f.read()), 1 << 20)
        fcntl.fcntl(conn.fileno(), fcntl.F_SETPIPE_SZ, size)
    except (OSError, ValueError, AttributeError):
        pass
