"""Runtime: the plumbing every stage runs on — compiled kernels, worker processes and the
shared-memory rings between them; it takes nothing of the pipeline.

Importing it settles which CPU numba compiles for (:mod:`.portable`), before any of
its modules loads numba."""

from .portable import choose_cpu

choose_cpu()
