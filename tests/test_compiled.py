"""Compiled kernels keep working where numba cannot keep a cache."""

import numpy as np

from postproc.compiled import compiled


def test_a_function_numba_cannot_cache_still_compiles():
    # a function with no source file (exec'd text) has no cache location: numba's own
    # njit(cache=True) raises on it, as it does for a read-only install
    scope: dict = {}
    exec("def total(a):\n    s = 0.0\n    for v in a:\n        s += v\n    return s\n", scope)
    fn = compiled()(scope["total"])
    assert fn(np.arange(5.0)) == 10.0
    assert fn.__class__.__name__ == "CPUDispatcher"
