"""How a job starts its worker processes: forked when that is safe, spawned otherwise.

A fork copies the already-imported package (numpy, numba's loaded kernels), so a
worker starts at once instead of importing for half a second; but a fork taken
while another thread holds a lock leaves that lock held forever in the child. So
a job forks only from a process running one thread (the command line without a
progress bar, a service pool process), and spawns from anything else.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
from multiprocessing.context import BaseContext


def cores() -> int:
    """The cores this process may run on (its affinity, where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_context() -> BaseContext:
    """The multiprocessing context for a job's next worker process."""
    if threading.active_count() == 1 and "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    return mp.get_context("spawn")


_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_KEEP_BYTES = (256 << 20, 32 << 20)


def keep_freed_memory() -> None:
    """Let glibc keep freed blocks of up to 32 MB for reuse instead of unmapping them.

    A block's numpy temporaries are megabytes each; by default glibc returns such
    blocks to the kernel when they are freed and faults them in again page by page
    for the next block. Measured on 300 k lines with two workers: 645 k page faults
    and 1.2 s of kernel time, against 79 k and 0.4 s with this, peak RSS unchanged.
    Without glibc (another C library) nothing changes.
    """
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(_M_TRIM_THRESHOLD, _KEEP_BYTES[0])
        libc.mallopt(_M_MMAP_THRESHOLD, _KEEP_BYTES[1])
    except (OSError, AttributeError):
        pass
