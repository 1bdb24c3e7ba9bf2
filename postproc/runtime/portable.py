"""A portable kernel cache: compiled for numba's generic CPU, so that an image or a
package built on one machine starts warm on another.

numba keys each cached kernel to the CPU it was compiled for (its name and features),
so a cache built on the build machine is compiled again on every other CPU. Built
with ``NUMBA_CPU_NAME=generic`` (``hexapod warmup --portable``), it is keyed to
numba's generic CPU instead, and loads wherever a process runs with that setting
too: the warm-up leaves a mark in the cache folder, and a process that finds the
mark there (and no ``NUMBA_CPU_NAME`` of its own) sets ``NUMBA_CPU_NAME=generic``
before numba loads; the worker processes it starts inherit it. Generic code runs the
same arithmetic without the newest vector instructions.

numba also keys a kernel to its source file's modification time and size, so the
installed files must keep those of the build (an image does; files copied anew do
not, and then each kernel compiles once, as without a cache).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

MARK = "hexapod-portable-cache"
"""The file ``hexapod warmup --portable`` leaves in the cache folder it built."""
GENERIC = "generic"


def mark_path() -> Path:
    """Where the mark is: numba's cache folder when ``NUMBA_CACHE_DIR`` names one, else
    the package's own ``__pycache__`` (numba caches beside each module there)."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if folder:
        return Path(folder) / MARK
    return Path(__file__).resolve().parents[1] / "__pycache__" / MARK


def choose_cpu() -> None:
    """Compile for numba's generic CPU where a portable cache was built, unless the
    process says otherwise (its own ``NUMBA_CPU_NAME``) or numba has read its
    settings already."""
    if "NUMBA_CPU_NAME" in os.environ or "numba" in sys.modules:
        return
    if mark_path().is_file():
        os.environ["NUMBA_CPU_NAME"] = GENERIC
