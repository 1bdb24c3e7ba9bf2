"""What a first run waits for, said on stderr: numba compiling the kernels, one by one.

A fresh install has no compiled code yet, so the first command that plans a job
compiles its kernels (seconds) before the job's first figure; a warm run loads them
from the cache in milliseconds and says nothing. numba announces each compilation
(its ``numba:compile`` event, never fired for a load from the cache), and the
reporter here turns those of the cached kernels into a progress line: a bar redrawn
in place on a terminal, a line per kernel elsewhere (logs, CI). Where helper
processes compile ahead of the command (``precompile``), each draws the same bar,
counting the kernels the cache holds by now, whoever compiled them.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, TextIO

from numba.core import event

from .compiled import KERNELS, index_path, uncompiled

BANNER = "preparing the compiled planner (first run after install)"
WIDTH = 24


class _Reporter(event.Listener):
    """Counts the cached kernels compiled in this process and draws the progress."""

    def __init__(self, stream: TextIO | None) -> None:
        self._stream = stream
        self.pid = os.getpid()
        self.total = 0
        self.done = 0
        self.started: dict[int, float] = {}
        self.open_line = False
        self.planned: list[Any] = []  # the uncached kernels helpers compile too
        self.extra = 0  # kernels compiled here that were not planned

    def expect(self, kernels: list[Any], processes: int) -> None:
        """Say the banner for ``kernels``, compiled by ``processes`` processes, and
        count the progress over them from the cache from now on."""
        self.planned = kernels
        self.total = len(kernels)
        side = f", {processes} processes side by side" if processes > 1 else ""
        self._say(f"{BANNER}: compiling {self.total} kernels, once{side}\n")

    def _count(self, just: Any = None) -> int:
        """Kernels done: planned ones the cache now holds (or ``just`` compiled here, which
        numba saves after announcing it), and the others compiled here."""
        if not self.planned:
            return self.done
        return sum(k is just or index_path(k).exists() for k in self.planned) + self.extra

    def on_start(self, ev: Any) -> None:
        kernel = ev.data["dispatcher"]
        if not any(kernel is k for k in KERNELS):
            return
        if self.total == 0:  # the first: how many this run may still have to compile
            self.total = max(len(uncompiled()), 1)
            self._say(f"{BANNER}: compiling up to {self.total} kernels, once\n")
        self.started[id(kernel)] = time.perf_counter()

    def on_end(self, ev: Any) -> None:
        kernel = ev.data["dispatcher"]
        began = self.started.pop(id(kernel), None)
        if began is None:
            return
        self.done += 1
        if self.planned and not any(kernel is k for k in self.planned):
            self.extra += 1
            self.total += 1
        done = self._count(kernel)
        self.total = max(self.total, done)
        module = (kernel.py_func.__module__ or "").rsplit(".", 1)[-1]
        name = f"{module}.{kernel.py_func.__name__}" if module else kernel.py_func.__name__
        took = time.perf_counter() - began
        if os.getpid() != self.pid and not self.planned:  # a job's worker process
            self._say(f"  compiled {name} ({took:.1f} s, in a worker process)\n")
        elif self._tty():
            filled = WIDTH * done // self.total
            bar = "#" * filled + "." * (WIDTH - filled)
            self._say(f"\r  [{bar}] {done}/{self.total} {name} ({took:.1f} s)\033[K")
            self.open_line = done < self.total
            if not self.open_line:
                self._say("\n")
        else:
            self._say(f"  compiled {done}/{self.total}: {name} ({took:.1f} s)\n")

    @property
    def stream(self) -> TextIO:
        """The stream given, else stderr as it is now (installed once per process, the
        reporter outlives the command that installed it: a later one run in the same
        process, or a library call, may have another)."""
        return self._stream or sys.stderr

    def _tty(self) -> bool:
        try:
            return self.stream.isatty()
        except (OSError, ValueError):  # closed
            return False

    def _say(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # stderr closed (a reader went away): say nothing
            pass

    def close(self) -> None:
        """End a bar left open (a run that needed fewer kernels than it might have)."""
        if self.open_line or (self.planned and self._tty() and self._count() < self.total):
            self._say("\n")
        self.open_line = False
        self.planned = []


_reporter: _Reporter | None = None


def report_compiling(stream: TextIO | None = None) -> None:
    """Say on ``stream`` (default: stderr, whichever it is at the time) each kernel this
    process compiles; installed once per process."""
    global _reporter
    if _reporter is None:
        _reporter = _Reporter(stream)
        event.register("numba:compile", _reporter)


def expect_compiling(kernels: list[Any], processes: int) -> None:
    """Announce a first run's compiling of ``kernels`` by ``processes`` processes (the
    command and its helpers) and count its progress over them."""
    if _reporter is not None and kernels:
        _reporter.expect(kernels, processes)


def done_compiling() -> None:
    """Close the progress line, if one is open (at the end of a command)."""
    if _reporter is not None:
        _reporter.close()
