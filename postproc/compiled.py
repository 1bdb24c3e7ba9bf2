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

from collections.abc import Callable
from typing import Any

from numba import njit


def compiled(*, cached: bool = True, **options: Any) -> Callable[[Callable], Callable]:
    """Decorator: ``njit(**options)``, with ``cache=True`` when ``cached`` and a cache
    location exists (``cached=False``: a helper called with several signatures)."""

    def wrap(fn: Callable) -> Callable:
        if not cached:
            return njit(**options)(fn)
        try:
            return njit(cache=True, **options)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return njit(**options)(fn)

    return wrap
