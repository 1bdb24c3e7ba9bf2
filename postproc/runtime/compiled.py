"""Compiled kernels: numba's ``njit``, with its on-disk cache wherever one can be kept.

The planner's recurrences run over the path grid one point after another, which
numpy cannot vectorise; numba compiles them. The compiled code is cached beside
the package (or under ``NUMBA_CACHE_DIR``); where neither is writable (a
read-only install) each process compiles once instead of failing at import.

numba's cache is not safe when two processes save different overloads of one
function at once (each rewrites the function's index from what it read, so one
entry can end up naming the other's code). So a cached kernel is compiled for one
signature only; a helper that compiled callers specialise (a literal argument, a
second array layout) is not cached itself: each caller's cache holds its code.

Nor does numba stop two processes compiling the same kernel at once: on a cold
cache a job's worker processes, a service's pool, or the processes that compile
ahead of a first run (``precompile``) would each spend the seconds. So a cached
kernel compiles holding a lock file beside its index: the second process waits,
then loads what the first saved.
"""

from __future__ import annotations

import contextlib
import gc
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from numba import njit
from numba.core import sigutils
from numba.core.compiler_lock import global_compiler_lock

try:
    import fcntl
except ImportError:  # not POSIX: compiles are not serialised across processes
    fcntl = None  # type: ignore[assignment]


def compiled(*, cached: bool = True, **options: Any) -> Callable[[Callable], Callable]:
    """Decorator: ``njit(**options)``, with ``cache=True`` when ``cached`` and a cache
    location exists (``cached=False``: a helper called with several signatures).

    Kernels are compiled without numba's C-callable wrapper (``no_cfunc_wrapper``): it
    serves only ``cfunc``-style uses (a kernel's address, a kernel passed as a
    first-class function), which nothing here makes, and interleaved compiles of the
    planner's kernels took 5 % less CPU without it.

    Kernels allocate with ``np.empty`` alone and fill what needs filling in a loop:
    ``np.zeros``, ``np.full`` and ``np.array`` are numba functions of their own, which
    every process compiling a kernel that calls one compiles again (0.1-0.35 s each,
    never cached on disk), and a first run compiles in three processes."""
    options.setdefault("no_cfunc_wrapper", True)

    def wrap(fn: Callable) -> Callable:
        if not cached:
            return njit(**options)(fn)
        try:
            kernel = njit(cache=True, **options)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return njit(**options)(fn)
        if options.get("inline") != "always":  # (inlined helpers compile inside callers)
            KERNELS.append(kernel)
            kernel.compile = _Serialised(kernel, kernel.compile)
        return kernel

    return wrap


class _Serialised:
    """A cached kernel's ``compile``, holding the kernel's lock file across processes.

    numba calls ``compile`` for each signature a call needs that this process has not
    got, both from Python and while compiling a caller; the cache is consulted inside
    it, so the process that waited loads what the other saved. numba's own lock is
    taken first: inside one process it already serialises compiles, and the file lock
    (held per process, see ``holding``) then only arbitrates between processes.
    Callers are compiled before their callees' locks are taken, and calls never go
    round in a circle, so two processes cannot wait for each other.
    """

    def __init__(self, kernel: Any, compile_: Callable[[Any], Any]) -> None:
        self.kernel, self.compile = kernel, compile_

    def __call__(self, sig: Any) -> Any:
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in self.kernel.overloads:
            return self.compile(sig)
        with global_compiler_lock, holding(self.kernel), fewer_collections():
            return self.compile(sig)


COMPILE_GC_THRESHOLD = 200_000
"""The cycle collector's first threshold while numba compiles (Python's default: 700).

numba's compiler makes millions of short-lived objects, nearly all freed by reference
counting, so the collector ran thousands of times in a first run for little: paired
cold runs (helpers off, six pairs) took 7 % less CPU with it at this threshold, the
same as with it off, for 15 MiB more at the peak (off: 90 MiB)."""


@contextlib.contextmanager
def fewer_collections() -> Iterator[None]:
    """Run the cycle collector less often inside the outermost compile (nested ones
    find the threshold raised already and leave it), then restore it."""
    first, *rest = gc.get_threshold()
    if first >= COMPILE_GC_THRESHOLD:
        yield
        return
    gc.set_threshold(COMPILE_GC_THRESHOLD, *rest)
    try:
        yield
    finally:
        gc.set_threshold(first, *rest)


_held: dict[Path, int] = {}
"""The lock files this process holds, with their descriptors (each taken once)."""


@contextlib.contextmanager
def holding(kernel: Any, wait: bool = True) -> Iterator[bool]:
    """Hold ``kernel``'s compile lock; yields False when ``wait`` is False and another
    process holds it, or where no lock can be kept (then nothing is serialised)."""
    path = lock_path(kernel)
    if fcntl is None or path in _held:
        yield True
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:  # a cache folder that cannot be written: nothing to guard
        yield True
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        _held[path] = fd
        try:
            yield True
        finally:
            del _held[path]
    finally:
        os.close(fd)  # (releases the lock)


KERNELS: list[Any] = []
"""The cached kernels of every module imported so far (the helpers callers specialise
are compiled inside them)."""


def uncompiled() -> list[Any]:
    """The kernels whose cache holds nothing yet: what a first run compiles."""
    return [k for k in KERNELS if not index_path(k).exists()]


def index_path(kernel: Any) -> Path:
    """Where numba keeps a kernel's cache index."""
    return Path(kernel._cache._cache_file._index_path)


def lock_path(kernel: Any) -> Path:
    """The lock file a kernel's compiles hold, beside its cache index."""
    return index_path(kernel).with_suffix(".lock")
