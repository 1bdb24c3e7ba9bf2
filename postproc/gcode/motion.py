"""Motion: the one place that chooses how a block moves, as LinuxCNC's
``convert_motion``: a straight move or an arc (through cutter compensation when it
is on), a curve, a probe, or a canned cycle.
"""

from __future__ import annotations

from ..canon import Feed
from . import compensation, curves, cycles
from .block import AXIS_LETTERS, Block, first_axis, has_axes
from .budget import MAX_BLOCK_MOVES, MOVE_COST, block_moves_error
from .codes import AXIS_GROUP0, CYCLES, MOTION_ARC, PLANE_AXES, PLANE_NAME, SPLINES, g_name
from .expressions import INT_RANGE
from .moves import arc as plain_arc
from .moves import straight as plain_straight
from .moves import target_of
from .setup import Setup

_OFFSET_LETTERS = "ijk"


def run(st: Setup, block: Block, motion: int | None, g53: bool) -> None:
    """The block's motion (its own code, else the modal one), each kind where it is made."""
    if motion is None:
        motion = st.motion
        if motion is None:
            raise st.error(
                block,
                "Cannot use axis values without a g code that uses them",
                first_axis(block.words),
            )
    if motion == 800:
        st.motion = None
        st.cycle.clear()
        return
    if motion in CYCLES:
        if st.cutter.side is not None:
            raise st.error(block, "Cannot use canned cycles with cutter compensation on", "G")
        cycles.run(st, block, motion)  # (it reads whether the series goes on first)
        st.motion = motion
        return
    st.motion = motion  # any other motion ends a series of canned cycles
    st.cycle.clear()
    if g53:
        if st.cutter.side is not None:
            raise st.error(block, "Cannot use G53 with cutter radius compensation", "G")
        target = list(st.machine())
        for i, letter in enumerate(AXIS_LETTERS):
            if letter in block.words:
                v = block.words[letter] * (st.scale if i < 3 else 1.0)
                target[i] = v - (st.tlo[i] if i < 3 else 0.0)
        straight(st, block, motion, st.from_machine(target))
    elif motion in (0, 10):
        straight(st, block, motion, target_of(st, block))
    elif motion in MOTION_ARC:
        arc(st, block, motion)
    elif motion in SPLINES:
        curves.motion(st, block, motion)
    else:
        _probe(st, block, motion)


def _probe(st: Setup, block: Block, motion: int) -> None:
    """G38.2-G38.5 offline: nothing trips a probe, so the move runs to its end and
    #5061-#5069 hold that end (program coordinates), #5070 the outcome, as the
    standalone rs274 leaves them."""
    if st.cutter.side is not None:
        raise st.error(block, "Cannot probe with cutter radius compensation on", "G")
    if st.inverse_time:
        raise st.error(block, "Cannot probe in inverse time feed mode", "G")
    if st.feed <= 0:
        raise st.error(block, "Cannot probe with zero feed rate", "G")
    target = target_of(st, block)
    if motion in (382, 384) and target == st.p:
        raise st.error(block, "Start point too close to probe point", "G")
    values = st.params.values
    st.emit(Feed(st.move_line, st.machine(target), st.feed * st.scale, None, st.path))
    st.p = target
    for i in range(6):
        values[5061 + i] = target[i]
    values[5070] = 0.0
    st.warning(
        block,
        f"{g_name(motion)} probing runs offline: the move goes to its end and "
        "#5061-#5070 hold that end; nothing here reads a probe",
    )


def arc(st: Setup, block: Block, motion: int) -> None:
    """A G2 or G3: its words and turns checked, then made (compensated if on)."""
    w = block.words
    a, b, n = PLANE_AXES[st.plane]
    letters = (_OFFSET_LETTERS[a], _OFFSET_LETTERS[b])
    wrong = _OFFSET_LETTERS[n]
    if wrong in w:
        raise st.error(
            block,
            f"{wrong.upper()} word given for arc in {PLANE_NAME[st.plane]} plane",
            wrong,
        )
    if st.rotation and st.plane != 170:
        raise st.error(
            block,
            "arcs in G18 or G19 under a rotated coordinate system (G10 L2 R) are not supported",
            "G",
        )
    has_r = "r" in w
    has_ij = letters[0] in w or letters[1] in w
    if has_r and has_ij:
        raise st.error(block, "Mixed radius-ijk format for arc", "R")
    if not has_r and not has_ij:
        raise st.error(block, "R i j k words all missing for arc", "G")
    turns = 1
    if "p" in w:
        p = w["p"]
        if not 1 <= p <= INT_RANGE[1] or p != int(p):
            raise st.error(block, "P word with G2 or G3 must be a positive integer", "P")
        turns = int(p)
        if turns > MAX_BLOCK_MOVES:
            raise st.error(
                block, block_moves_error(turns, f"G{motion // 10} P{turns}", "turns"), "P"
            )
        st.charge(MOVE_COST * (turns - 1))  # each turn beyond the first as a move
    if st.cutter.arc_not_allowed:
        raise st.error(
            block,
            "The move just after exiting cutter compensation mode must be straight, not an arc",
        )
    if st.cutter.side is not None:
        compensation.arc(st, block, motion, turns)
    else:
        plain_arc(st, block, motion, turns)


def moves_modally(st: Setup, block: Block, group0: int | None) -> bool:
    """Whether a block without a motion code moves in the modal motion (LinuxCNC's
    enhance_block): axis words not taken by a group-0 code or by G43.1 (G43.2's axis
    words move too, where a motion mode is active), or I/J/K alone in arc mode."""
    w = block.words
    if group0 in AXIS_GROUP0:
        return False
    tlo = block.g_modes.get(8)
    if has_axes(w):
        return not (tlo == 431 or (tlo == 432 and st.motion is None))
    return st.motion in MOTION_ARC and any(k in w for k in "ijk")


def resync(st: Setup) -> None:
    """After a tool change LinuxCNC reads the current point back from the machine:
    where the tool is (after G40 the programmed point was taken), in the tool offset
    now in force."""
    assert st.physical is not None
    end, tlo = st.physical
    st.physical = None
    p = st.from_machine(end)
    s = st.scale
    dx, dy = (tlo[0] - st.tlo[0]) / s, (tlo[1] - st.tlo[1]) / s
    if st.rotation:
        c, sn = st.rot
        dx, dy = c * dx + sn * dy, -sn * dx + c * dy
    p[0] += dx
    p[1] += dy
    p[2] += (tlo[2] - st.tlo[2]) / s
    st.p = p


def straight(st: Setup, block: Block, motion: int, target: list[float]) -> None:
    """A G0 or G1 to program point ``target`` (through cutter compensation if on)."""
    if st.cutter.side is not None:
        compensation.straight(st, block, motion, target)
    else:
        plain_straight(st, block, motion, target)
