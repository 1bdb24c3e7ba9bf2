"""The path stage (G-code → canonical moves → path pieces) in a worker process.

Reading the program and building its blended path is half of a job's work and
needs nothing back from the timing stage, so with two cores it runs beside the
planner: the worker reads the :class:`~postproc.program.Program` itself and sends
each buffer's pieces through a pipe. A send waits until the planner takes the
block, so the worker stays about one buffer ahead and memory stays bounded. An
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
    """Worker process: the path blocks of the program, each sent with the warnings so far."""
    keep_freed_memory()
    warnings: list[str] = []
    try:
        for pieces, final in path_blocks(
            program.placed_moves(start, lambda w: warnings.append(str(w))), limits, start
        ):
            conn.send(("block", pieces, final, warnings[:]))
            warnings.clear()
    except (BrokenPipeError, EOFError):  # the planner stopped reading: nobody to tell
        pass
    except Exception as exc:  # report in the planner's process, never hang it
        try:
            conn.send(("error", exc))
        except (BrokenPipeError, EOFError):
            pass
        except Exception:  # an exception that does not pickle: its text still tells
            conn.send(("error", RuntimeError(f"path worker failed: {exc!r}")))
    finally:
        conn.close()
