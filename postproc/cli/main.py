"""The ``hexapod`` console command: one parser, subcommands contributed by each package.

Packages register subcommands through the ``hexapod.commands`` entry-point group
(see pyproject.toml), each value a ``register(subparsers)`` callable that adds
its parser and sets ``func``. This module never imports ``service`` or
``hil_sim``; it only finds what is installed.
"""

from __future__ import annotations

import _thread
import argparse
import os
import re
import signal
import sys
import threading
import time
import traceback

# The kernels here multiply many small matrices; BLAS threads only contend with the
# second process of `hexapod post --jobs 2`. Set before numpy loads; a user's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import InputError, Refused

_NEGATIVE = re.compile(r"-\.?\d")
"""A word that starts as a negative number does (``-70,0,0``, ``-.5,1``, ``-1e3``)."""


class Parser(argparse.ArgumentParser):
    """argparse, except that a word starting as a negative number is a value, never an
    option: ``--fixture -70,0,0`` reads as ``--fixture=-70,0,0`` (argparse alone takes
    only a bare negative number so, and no option here is spelled like one)."""

    def _parse_optional(self, arg_string: str):  # type: ignore[override]
        if _NEGATIVE.match(arg_string):
            return None
        return super()._parse_optional(arg_string)


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every installed package's subcommands."""
    parser = Parser(
        prog="hexapod",
        description="G-code to hexapod machining bed post-processor.",
    )
    parser.add_argument("--version", action="version", version=f"hexapod-post {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for ep in sorted(entry_points(group="hexapod.commands"), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; bad input exits 2 with ``FILE:LINE:COL: error: MESSAGE``."""
    args = build_parser().parse_args(argv)
    group = getattr(args, "kernels", None)
    if group is not None:  # a command that plans says so when its kernels compile
        from ..runtime.compiling import report_compiling

        report_compiling()
    hook = sys.unraisablehook
    sys.unraisablehook = _Redeliver(hook)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminated)  # unwinds: partial outputs are removed
    try:
        if group is not None:
            _compile_ahead(group)
        return int(args.func(args) or 0)
    except InputError as exc:
        print(exc, file=sys.stderr)
        return 2
    except Refused as exc:
        print(exc, file=sys.stderr)
        return 1
    except Terminated:
        return 128 + signal.SIGTERM
    except BrokenPipeError:
        sys.stderr.close()  # the reader went away (e.g. `| head`): not an error of ours
        return 0
    except KeyboardInterrupt:
        return 130
    except SystemError as exc:  # Ctrl-C while numba loads a kernel comes wrapped in one
        if isinstance(exc.__cause__ or exc.__context__, KeyboardInterrupt):
            return 130
        return _internal(exc)
    except Exception as exc:
        return _internal(exc)
    finally:
        sys.unraisablehook = hook
        if group is not None:
            from ..runtime import precompile
            from ..runtime.compiling import done_compiling

            precompile.stop()
            done_compiling()


INTERNAL = 3
"""Exit status of an error of ours (0 fits, 1 limits violated, 2 bad input)."""


_OURS = tuple(Path(__file__).resolve().parents[2] / p for p in ("postproc", "service", "hil_sim"))
"""The project's packages: an internal error names its place in them."""


class Terminated(BaseException):
    """SIGTERM arrived: raised where the command stands, so that it unwinds."""


def _terminated(signum: int, frame: object) -> None:
    raise Terminated


def _internal(exc: BaseException) -> int:
    """An error of ours, not of the input: say what and where, and ask for a report."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if any(Path(f.filename).is_relative_to(p) for p in _OURS)]
    where = (ours or frames or [None])[-1]
    at = f" (at {Path(where.filename).name}:{where.lineno} in {where.name})" if where else ""
    print(
        f"hexapod: internal error: {type(exc).__name__}: {exc}{at}\n"
        f"hexapod: this is a bug in hexapod-post {__version__}, not in your input: please "
        "report it with the command and the files it read",
        file=sys.stderr,
    )
    return INTERNAL


HELPERS = "HEXAPOD_COMPILE_HELPERS"
"""Environment: the most helper processes a first run starts (unset: one per core)."""


def _compile_ahead(group: str) -> None:
    """On a first run of a command that plans (its kernel ``group``), start the helpers
    that compile its kernels alongside it, and say what it is waiting for."""
    from ..runtime import precompile
    from ..runtime.compiling import expect_compiling

    most = _helpers_allowed()
    left = precompile.pending(group)
    if left:
        helpers = precompile.helpers_for(left, most)
        expect_compiling(left, 1 + helpers)
        precompile.start(group, helpers)


def _helpers_allowed() -> int | None:
    """``HEXAPOD_COMPILE_HELPERS`` as a count (unset: no limit)."""
    raw = os.environ.get(HELPERS)
    if raw is None:
        return None
    if not raw.strip().isdigit():
        message = f"expected a count of processes, got {raw!r}"
        raise InputError(message, "<environment>", field=HELPERS)
    return int(raw)


class _Redeliver:
    """Takes a Ctrl-C that landed in a finaliser (llvmlite frees its objects in
    ``__del__``), where Python would print "Exception ignored" and drop it, and delivers
    it to the main thread again from a thread of its own, once the main thread has left
    the hook; one that lands in a finaliser (or the hook) again comes back here. At most
    one delivery is pending, so the command never sees two for one Ctrl-C."""

    def __init__(self, hook: Callable[[Any], None]) -> None:
        self.hook = hook
        self.pending = threading.Event()
        self.deliverer: threading.Thread | None = None

    def __call__(self, unraisable: Any) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            self.hook(unraisable)
            return
        if self.deliverer is None:  # started at the first (nothing to deliver before)
            self.deliverer = threading.Thread(target=self._deliver, name="ctrl-c", daemon=True)
            self.deliverer.start()
        while True:
            try:
                self.pending.set()
                return
            except KeyboardInterrupt:  # the pending one landed here: ask for it again
                continue

    def _deliver(self) -> None:
        while True:
            self.pending.wait()
            time.sleep(0.01)  # let the main thread leave the hook (if not, it asks again)
            self.pending.clear()
            _thread.interrupt_main()
