"""Shared-memory rings: blocks of numpy arrays handed one way between two processes.

A ring is one shared-memory segment cut into slots of a fixed layout (named
arrays of up to ``rows`` rows each) and a semaphore counting the free slots. The
writer fills the slots in turn, waiting while all are taken, and names each
filled slot to the reader in a small message of its own (through a pipe, with
whatever else the block carries); the reader copies the block out and frees its
slot at once. So a block crosses in two memory copies, with nothing pickled, and
at most ``slots`` blocks are in flight. The process that creates the ring owns
the segment and unlinks it; the other attaches to it by name when the ring is
unpickled in it (a spawned worker) or uses it as inherited (a forked one).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Layout = Mapping[str, tuple[tuple[int | None, ...], type]]
"""Field name → (shape, dtype). The shape is that of one row (``(6,)``: blocks of
shape (rows, 6)), or names the rows axis with None (``(12, None)``: blocks of shape
(12, rows), component-major, as the kinematics kernels lay out their arrays)."""


@dataclass(frozen=True)
class _Field:
    name: str
    shape: tuple[int | None, ...]
    """With None at the rows axis."""
    dtype: np.dtype
    offset: int
    """Bytes from the start of a slot."""

    @property
    def axis(self) -> int:
        return self.shape.index(None)

    def of(self, n: int) -> tuple[int, ...]:
        """The shape of a block of n rows."""
        return tuple(n if d is None else d for d in self.shape)


class Ring:
    """Slots of named arrays in shared memory; see the module docstring.

    ``context`` is the multiprocessing context the peer process is started with.
    """

    def __init__(self, context, layout: Layout, rows: int, slots: int) -> None:
        from multiprocessing import shared_memory

        self.rows = rows
        self.slots = slots
        self._fields: list[_Field] = []
        size = 0
        for name, (shape, dtype) in layout.items():
            dt = np.dtype(dtype)
            full = tuple(shape) if None in shape else (None, *shape)
            size = -(-size // 64) * 64  # each field on a cache line
            self._fields.append(_Field(name, full, dt, size))
            size += int(np.prod(self._fields[-1].of(rows), dtype=np.int64)) * dt.itemsize
        self.slot_bytes = -(-size // 64) * 64
        self._shm = shared_memory.SharedMemory(create=True, size=max(1, slots * self.slot_bytes))
        self._owner = os.getpid()
        self.free = context.Semaphore(slots)
        self._next = 0

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_shm"] = self._shm.name
        return state

    def __setstate__(self, state: dict) -> None:
        from multiprocessing import shared_memory

        self.__dict__.update(state)
        self._shm = shared_memory.SharedMemory(name=state["_shm"])

    def _views(self, slot: int, n: int) -> dict[str, NDArray]:
        base = slot * self.slot_bytes
        views = {}
        for f in self._fields:
            whole = np.ndarray(f.of(self.rows), f.dtype, self._shm.buf, base + f.offset)
            views[f.name] = whole[(slice(None),) * f.axis + (slice(0, n),)]
        return views

    def put(self, arrays: Mapping[str, NDArray], waiting: Callable[[], None]) -> tuple[int, int]:
        """Copy a block (every field, each with the same number of rows) into the next
        slot, once it is free; (slot, rows) to send the reader. ``waiting`` is called
        every second while no slot is free: it raises to give up (the peer is gone)."""
        first = self._fields[0]
        n = arrays[first.name].shape[first.axis]
        if n > self.rows:
            raise ValueError(f"a block of {n} rows does not fit a ring slot of {self.rows}")
        for f in self._fields:
            a = arrays[f.name]
            if a.shape != f.of(n) or a.dtype != f.dtype:
                raise ValueError(
                    f"ring field {f.name}: {a.dtype} {a.shape}, not {f.dtype} {f.of(n)}"
                )
        while not self.free.acquire(timeout=1.0):
            waiting()
        slot = self._next
        self._next = (slot + 1) % self.slots
        for name, view in self._views(slot, n).items():
            view[...] = arrays[name]
        return slot, n

    def take(self, slot: int, n: int) -> dict[str, NDArray]:
        """A copy of the block in ``slot`` (``n`` rows), each field contiguous; the slot
        is free again."""
        out = {name: v.copy() for name, v in self._views(slot, n).items()}
        self.free.release()
        return out

    def close(self) -> None:
        """Detach; the owner (the creating process, not a fork of it) also removes the
        segment."""
        if self._shm is None:
            return
        self._shm.close()
        if self._owner == os.getpid():
            self._shm.unlink()
        self._shm = None
