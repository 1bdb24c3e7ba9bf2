"""Compiled kernels: numba's ``njit``, with its on-disk cache wherever one can be kept.

The planner's recurrences run over the path grid one point after another, which
numpy cannot vectorise; numba compiles them. The compiled code is cached beside
the package (or under ``NUMBA_CACHE_DIR``); where neither is writable (a
read-only install) each process compiles once instead of failing at import.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit


def compiled(**options: Any) -> Callable[[Callable], Callable]:
    """Decorator: ``njit(**options)`` with ``cache=True`` when a cache location exists."""

    def wrap(fn: Callable) -> Callable:
        try:
            return njit(cache=True, **options)(fn)
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            return njit(**options)(fn)

    return wrap
