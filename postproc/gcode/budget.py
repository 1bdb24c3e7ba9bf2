"""The work a run may do beyond one pass over its lines, and what one block may make.

A program's length bounds the work of reading it once. What it makes beyond that is
charged here in units, so that a two-line program cannot pin a process or exhaust
its memory:

- each line read again (the body of a loop, a subroutine, a main program restarted
  by M99): 1 unit, and ``FULL_COST`` more when it takes the full way (a comment, an
  M-code, a cycle: anything but a plain move or a simple assignment or test);
- each jump back (a loop's next pass, a call, a return, a restart): ``JUMP_COST``;
- each move a block makes beyond its first ``FREE_MOVES`` (a canned cycle's pecks and
  repeats, a curve's pieces, a multi-turn arc's turns beyond the first):
  ``MOVE_COST``.

The weights follow what each costs to run, so that the default budget ends any
program within seconds to tens of seconds (benchmarks/gcode.py measures the bombs).
One block may also make at most ``MAX_BLOCK_MOVES`` moves: that is checked before a
move of it is made, so a block's memory stays bounded however its words multiply.
"""

from __future__ import annotations

MAX_WORK = 10_000_000
"""Default budget: units of work beyond one pass (``max_blocks``)."""
FULL_COST = 4
"""Units more a line read again costs when it takes the full way (several times the
cost of the others)."""
JUMP_COST = 10
"""Units a jump back costs: it reads and lexes the lines it lands on again."""
MOVE_COST = 4
"""Units a move beyond a block's first ``FREE_MOVES`` costs: making it and handing it on
cost several times a line read again."""
FREE_MOVES = 8
"""Moves a block makes free of charge: a tool change's events, one canned-cycle hole."""
CHECK_UNITS = 1 << 16
"""Work between two calls of a run's ``check`` (well under a second of it)."""
MAX_BLOCK_MOVES = 100_000
"""The most moves (or arc turns) one block may make, checked before any is made."""


def block_moves_error(count: float, what: str, unit: str = "moves", bound: bool = False) -> str:
    """The message for a block that would make ``count`` moves (or turns), over the cap
    (``bound``: ``count`` is an upper bound, as a cycle's is before it runs)."""
    return (
        f"{what} makes {'up to ' if bound else ''}{count:,.0f} {unit} in one block, over "
        f"the {MAX_BLOCK_MOVES:,} one block may make (split it over several blocks)"
    )


def budget_hint(limit: int) -> str:
    """The end of the budget's error: what ran out and how to raise it."""
    return (
        f"work budget used up: {limit:,} units (lines run again in loops and calls, "
        "jumps back, and the moves a block makes beyond its first "
        f"{FREE_MOVES}); a loop that never ends? The budget is max_blocks: "
        "--max-blocks on the command line, a job's max_blocks field up to the server's cap"
    )
