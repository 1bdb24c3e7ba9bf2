"""The shared-memory ring that hands path pieces and sample blocks between processes."""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import fields
from multiprocessing import shared_memory

import numpy as np
import pytest

from postproc.machine import posemap
from postproc.motion.path import (
    BLOCK_PIECES,
    KIND_ARC,
    KIND_BLEND,
    KIND_HOLD,
    PIECE_ROWS,
    Pieces,
    path_blocks,
)
from postproc.motion.program import Program
from postproc.motion.trajectory import Limits
from postproc.runtime.ring import Ring

PROGRAM = (
    "G64 P0.05\nG1 X5 Y1 Z48 F900\nG2 X8 Y4 I0 J3\nG1 X9 A5\nG4 P0.2\n"
    "G3 X9 Y8 Z45 I-2 J2\nG1 X2 B-3\nG1 Y1\nM2\n"
)


def _pieces(machine) -> list[Pieces]:
    start = tuple(posemap.home_position(machine))
    moves = Program(PROGRAM, True, "p").placed_moves(start)
    blocks = path_blocks(moves, Limits.of(machine), start, machine)
    return [pc for pc, _ in blocks if pc is not None]


def _put_pieces(ring: Ring, conn, machine) -> None:
    """Child: the program's pieces into the ring, each slot named through the pipe."""
    for pc in _pieces(machine):
        conn.send(ring.put(pc.arrays(), lambda: None))
    conn.send(None)
    conn.close()
    ring.close()


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_pieces_cross_the_ring_whole(paper, method):
    """Pieces built in a child (forked or spawned) come out of the ring equal, field by
    field, to the same pieces built here: lines, arcs, helices, blends, rotary moves and
    holds; the child's close leaves the segment to its owner, here."""
    ctx = mp.get_context(method)
    ring = Ring(ctx, PIECE_ROWS, BLOCK_PIECES, 2)
    recv_end, send_end = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_put_pieces, args=(ring, send_end, paper))
    proc.start()
    send_end.close()
    got = []
    while (item := recv_end.recv()) is not None:
        got.append(Pieces(**ring.take(*item)))
    proc.join()
    want = _pieces(paper)
    assert proc.exitcode == 0 and len(got) == len(want) >= 1
    assert {KIND_ARC, KIND_BLEND, KIND_HOLD} <= set(np.concatenate([p.kind for p in got]).tolist())
    for back, pc in zip(got, want, strict=True):
        for f in fields(Pieces):
            a, b = getattr(back, f.name), getattr(pc, f.name)
            assert a.dtype == b.dtype, f.name
            np.testing.assert_array_equal(a, b, err_msg=f.name)
    name = ring._shm.name
    shared_memory.SharedMemory(name=name).close()  # still there after the child closed
    ring.close()
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=name)


LAYOUT = {
    "t": ((), np.float64),
    "line": ((), np.int64),
    "pos": ((6,), np.float64),
    "feats": ((3, None), np.float64),  # component-major: (3, rows)
}


def _block(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "t": rng.random(n),
        "line": rng.integers(0, 1 << 40, n),
        "pos": rng.random((n, 6)),
        "feats": rng.random((3, n)),
    }


def test_blocks_come_back_in_turn_and_slots_are_reused():
    """More blocks than slots, of varying length, each taken before the next put: every
    one comes back exactly (the slots wrap round, and a short block after a long one
    carries none of the long one's rows)."""
    ring = Ring(mp.get_context("fork"), LAYOUT, 100, 3)
    try:
        for i, n in enumerate([100, 7, 100, 1, 55, 100, 3]):
            blk = _block(n, i)
            slot, rows = ring.put(blk, lambda: None)
            assert (slot, rows) == (i % 3, n)
            back = ring.take(slot, rows)
            for k in LAYOUT:
                np.testing.assert_array_equal(back[k], blk[k], err_msg=k)
                assert back[k].dtype == blk[k].dtype and back[k].flags.c_contiguous
    finally:
        ring.close()


def test_a_block_that_does_not_fit_the_layout_is_refused_before_taking_a_slot():
    """Wrong shape, wrong dtype or too many rows: a ValueError naming the field, and no
    slot used up (all slots are still free afterwards)."""
    ring = Ring(mp.get_context("fork"), LAYOUT, 10, 2)
    try:
        bad_shape = {**_block(4), "pos": np.zeros((4, 5))}
        bad_dtype = {**_block(4), "line": np.zeros(4, np.float64)}
        short_field = {**_block(4), "pos": np.zeros((3, 6))}
        rows_first = {**_block(4), "feats": np.zeros((4, 3))}  # not component-major
        for blk, field in [
            (bad_shape, "pos"),
            (bad_dtype, "line"),
            (short_field, "pos"),
            (rows_first, "feats"),
        ]:
            with pytest.raises(ValueError, match=f"ring field {field}"):
                ring.put(blk, lambda: None)
        with pytest.raises(ValueError, match="11 rows does not fit a ring slot of 10"):
            ring.put(_block(11), lambda: None)
        ring.put(_block(4), lambda: None)
        ring.put(_block(4), lambda: None)  # both slots were still free
    finally:
        ring.close()


def test_a_full_ring_asks_waiting_and_gives_up_when_it_raises():
    """With every slot taken, put calls ``waiting`` about once a second until the slot
    frees or ``waiting`` raises (the peer is gone): then the error comes out of put."""
    ring = Ring(mp.get_context("fork"), LAYOUT, 4, 1)
    calls = []

    def waiting():
        calls.append(1)
        if len(calls) == 2:
            raise BrokenPipeError("peer gone")

    try:
        ring.put(_block(2), lambda: None)
        with pytest.raises(BrokenPipeError, match="peer gone"):
            ring.put(_block(2), waiting)
        assert len(calls) == 2
        ring.take(0, 2)
        ring.put(_block(2), waiting)  # a free slot: no waiting at all
        assert len(calls) == 2
    finally:
        ring.close()


def test_a_block_of_pieces_never_outgrows_a_ring_slot(paper):
    """Programs whose every corner blends, of lengths about the path buffer and its
    multiples, arcs and dwells among the lines: no block has more pieces than a slot
    holds, and the fullest come near it (so the bound is the one that matters)."""
    from postproc.motion.path import BUFFER

    start = tuple(posemap.home_position(paper))
    fullest = 0
    for n in (BUFFER - 1, BUFFER, BUFFER + 1, 2 * BUFFER + 3):
        lines = ["G21 G90 G64 P0.05", "G1 X0 Y0 Z48 F900"]
        for i in range(n):
            x, y = 5 * (i % 2), 0.5 * i % 40
            if i % 97 == 5:
                lines.append(f"G2 X{x:.3f} Y{y:.3f} R20")
            elif i % 501 == 7:
                lines.append("G4 P0.1")
            else:
                lines.append(f"G1 X{x:.3f} Y{y:.3f}")
        text = "\n".join([*lines, "M2"]) + "\n"
        moves = Program(text, True, "zigzag").placed_moves(start)
        for pc, _ in path_blocks(moves, Limits.of(paper), start, paper):
            if pc is not None:
                fullest = max(fullest, len(pc))
    assert BLOCK_PIECES * 0.99 < fullest <= BLOCK_PIECES, fullest
