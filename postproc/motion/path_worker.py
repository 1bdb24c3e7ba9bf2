"""The path stage (G-code → canonical moves → path pieces) in a worker process.

Reading the program and building its blended path is half of a job's work and
needs nothing back from the timing stage, so with two cores it runs beside the
planner: the worker reads the :class:`~postproc.program.Program` itself and puts
each buffer's pieces in a shared-memory ring (:mod:`postproc.ring`), naming the
slot, with the interpreter's warnings and the tool offsets taken into use, in a
message through a pipe. The worker
runs at most ``AHEAD`` blocks ahead of the planner, so memory stays bounded. An
error in the worker (a G-code error with its file, line and column) is raised
again in the planner's process, at the point of the stream where it happened.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

from ..machine import Machine
from ..runtime.processes import keep_freed_memory, worker_context
from ..runtime.ring import Ring
from .path import BLOCK_PIECES, PIECE_ROWS, Pieces, path_blocks
from .program import Program, ToolUse

AHEAD = 3
"""Blocks the path worker may have built and the planner not yet taken (the ring's
slots): the planner's demand comes in bursts (a block's plan, then its samples), and
a worker that can run ahead smooths them out (with a single block in flight each
side waited about a second per 300 k lines)."""


def remote_path_blocks(
    program: Program,
    limits,
    start: tuple[float, ...],
    machine: Machine,
    warn: Callable[[str], None],
    tool: Callable[[ToolUse], None],
) -> Iterator[tuple[Pieces | None, bool]]:
    """What :func:`postproc.path.path_blocks` yields for the program's placed moves from
    the plate position ``start`` on ``machine``, computed in a worker process; ``warn``
    receives the interpreter's warnings (as text) and ``tool`` the tool offsets taken
    into use, in program order."""
    ctx = worker_context()
    ring = Ring(ctx, PIECE_ROWS, BLOCK_PIECES, AHEAD)
    recv_end, send_end = ctx.Pipe(duplex=False)
    args = (send_end, ring, program, limits, start, machine)
    proc = ctx.Process(target=_serve, args=args, daemon=True)
    try:
        proc.start()
        send_end.close()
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
            slot, n, final, warnings, tools = payload
            pieces = None if slot is None else Pieces(**ring.take(slot, n))
            for w in warnings:
                warn(w)
            for t in tools:
                tool(t)
            yield pieces, final
            if final:
                break
    finally:
        recv_end.close()
        if proc.is_alive():
            proc.kill()
        if proc.pid is not None:
            proc.join()
        ring.close()


def _serve(
    conn, ring: Ring, program: Program, limits, start: tuple[float, ...], machine: Machine
) -> None:
    """Worker process: the path blocks of the program into the ring, each named in a
    message with the warnings so far; an error is sent instead, to be raised there."""
    keep_freed_memory()
    parent = os.getppid()

    def waiting() -> None:  # every second while the ring is full
        if os.getppid() != parent:
            raise BrokenPipeError("the planner's process is gone")

    warnings: list[str] = []
    tools: list[ToolUse] = []
    try:
        try:
            for pieces, final in path_blocks(
                program.placed_moves(start, lambda w: warnings.append(str(w)), tools.append),
                limits,
                start,
                machine,
            ):
                slot, n = (None, 0) if pieces is None else ring.put(pieces.arrays(), waiting)
                conn.send(("block", slot, n, final, warnings[:], tools[:]))
                warnings.clear()
                tools.clear()
        except KeyboardInterrupt:  # Ctrl-C reaches the whole group: the planner decides
            pass
        except Exception as exc:  # report in the planner's process, never hang it
            _report(conn, exc)
    except OSError:  # the planner stopped reading: there is nobody left to tell
        pass
    finally:
        conn.close()
        ring.close()


def _report(conn, exc: Exception) -> None:
    """Send the error, or its text if the exception does not pickle."""
    try:
        conn.send(("error", exc))
    except OSError:
        raise
    except Exception:
        conn.send(("error", RuntimeError(f"path worker failed: {exc!r}")))
