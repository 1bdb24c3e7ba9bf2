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
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import njit


def _arraymath_without_blas_probe() -> None:
    """Import numba's array-math module with its probe for scipy's BLAS failing.

    numba imports that module when a process loads its first kernel, and the module
    imports scipy.linalg at once to learn whether np.convolve and np.correlate may call
    BLAS: 0.13-0.28 s of every command's start-up, spent before the job's first worker
    exists, for two functions no kernel here uses (they fall back to a plain loop).
    Kernels that call np.dot or np.linalg still import scipy when they are compiled.
    Nothing changes where scipy.linalg is loaded already.
    """
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    held = sys.modules.get("scipy")
    sys.modules["scipy"] = None  # type: ignore[assignment]  # import scipy... raises
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if held is None:
            del sys.modules["scipy"]
        else:
            sys.modules["scipy"] = held


_arraymath_without_blas_probe()


def compiled(*, cached: bool = True, **options: Any) -> Callable[[Callable], Callable]:
    """Decorator: ``njit(**options)``, with ``cache=True`` when ``cached`` and a cache
    location exists (``cached=False``: a helper called with several signatures)."""

    def wrap(fn: Callable) -> Callable:
        if not cached:
            return njit(**options)(fn)
        try:
            kernel = njit(cache=True, **options)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return njit(**options)(fn)
        if options.get("inline") != "always":  # (inlined helpers compile inside callers)
            KERNELS.append(kernel)
        return kernel

    return wrap


KERNELS: list[Any] = []
"""The cached kernels of every module imported so far (the helpers callers specialise
are compiled inside them)."""


def uncompiled() -> list[Any]:
    """The kernels whose cache holds nothing yet: what a first run compiles."""
    return [k for k in KERNELS if not _index(k).exists()]


def _index(kernel: Any) -> Path:
    """Where numba keeps a kernel's cache index."""
    return Path(kernel._cache._cache_file._index_path)
