"""Canned cycles, expanded into canonical moves as LinuxCNC expands them.

G73 (chip break), G81 (drill), G82 (drill, dwell), G83 (peck), G85 (bore, feed out),
G89 (bore, dwell, feed out), G86 (bore, spindle stop, rapid out) and the tapping cycles
G84 (right hand) and G74 (left hand), in any of the three planes.

G98 retracts to the initial level (the height when the series of cycle blocks began)
or R, whichever is higher; G99 to R. Moves across the plane are made at the higher of
the current height and the clear plane, rising straight up first when below it
(LinuxCNC 2.9 folds that rise into a diagonal rapid; this interpreter never moves
across the plane below it).

Tapping feeds in and out at F, which must be the thread's pitch times S for the tap to
cut its thread: the spindle has to reverse at the bottom and follow the feed, which is
the spindle drive's business. The cycle says so in a warning, and passes the spindle's
reversals through as events.
"""

from __future__ import annotations

import math

from ..canon import EXACT_PATH, Dwell, Event, Feed, Move, Rapid
from .block import Block
from .budget import MAX_BLOCK_MOVES, block_moves_error
from .codes import PECK_CLEARANCE, PLANE_AXES, g_name
from .setup import Setup

_PLANE = {170: "xy", 180: "xz", 190: "yz"}


def run(st: Setup, block: Block, motion: int) -> None:
    """Expand one block of canned-cycle motion ``motion`` (G73 ... G89)."""
    w = block.words
    if st.inverse_time:
        raise st.error(block, "Cannot use inverse time feed with canned cycles", "G")
    if st.feed <= 0:
        raise st.error(block, "Cannot feed with zero feed rate", "G")
    for letter in "abc":
        if letter in w:
            raise st.error(block, f"Cannot put an {letter} in canned cycle", letter)
    same = st.motion == motion
    cyc = st.cycle
    if "r" in w:
        r_word = w["r"]
    elif same:
        r_word = cyc["r"]
    else:
        raise st.error(block, "R clearance plane unspecified in cycle", "G")
    repeats = 1
    if "l" in w:
        repeats = int(w["l"])
        if repeats == 0:
            raise st.error(block, "Cannot do zero repeats of cycle", "L")
    a, b, n = PLANE_AXES[st.plane]
    name_n = "xyz"[n]
    if name_n in w:
        cc_word = w[name_n]
    elif same:
        cc_word = cyc["cc"]
    else:
        raise st.error(
            block, f"{name_n} value unspecified in {_PLANE[st.plane]} plane canned cycle", "G"
        )
    dwell = q = 0.0
    if motion in (820, 890, 860, 840, 740):
        if "p" in w:
            dwell = w["p"]
        elif same and "p" in cyc:
            dwell = cyc["p"]
        elif motion in (820, 890):
            raise st.error(block, f"Dwell time p word missing with {g_name(motion).lower()}", "G")
    if motion in (730, 830):
        if "q" in w:
            q = w["q"]
        elif same:
            q = cyc["q"]
        else:
            raise st.error(block, f"Q word missing with {g_name(motion).lower()}", "G")
        if q <= 0:
            raise st.error(block, "Negative or zero q value used", "Q")
    if motion in (840, 740, 860):
        _check_spindle(st, block, motion)
    p = list(st.p)
    if "il" not in cyc:
        cyc["il"] = p[n]  # the initial level, latched for the whole series of cycle blocks
    initial = cyc["il"]
    letters = "xyz"
    polar = "@" in w or "^" in w  # G17 only (checked with the block)
    radius_step = theta_step = 0.0
    if st.absolute:
        inc_a = inc_b = 0.0
        r = r_word
        cc = cc_word
        if polar:
            radius = w.get("@", math.hypot(p[1], p[0]))
            theta = math.radians(w["^"]) if "^" in w else math.atan2(p[1], p[0])
            aa, bb = radius * math.cos(theta), radius * math.sin(theta)
        else:
            aa = w.get(letters[a], p[a])
            bb = w.get(letters[b], p[b])
    else:
        inc_a = w.get(letters[a], 0.0)
        inc_b = w.get(letters[b], 0.0)
        radius_step = w.get("@", 0.0)
        theta_step = math.radians(w.get("^", 0.0))
        r = r_word + initial
        cc = r + cc_word
        aa, bb = p[a], p[b]
    if r < cc:
        raise st.error(
            block,
            f"R less than {name_n} in cycle in {_PLANE[st.plane]} plane",
            "R" if "r" in w else "G",
        )
    pecks = math.ceil((r - cc) / q) if q > 0 else 0  # (at most; each 2 or 3 moves)
    count = repeats * (8 + 3 * pecks)  # at most: 3 to get there, 5 at the hole and out
    if count > MAX_BLOCK_MOVES:
        letter = "Q" if pecks * 3 > 8 and "q" in w else "L" if "l" in w else "G"
        raise st.error(block, block_moves_error(count, f"G{motion / 10:g}", bound=True), letter)
    line = st.move_line
    feed = st.feed * st.scale
    here = st.machine
    emit = st.emit

    def go(rapid: bool, ca: float, cb: float, cn: float) -> None:
        p[a], p[b], p[n] = ca, cb, cn
        end = here(p)
        move: Move = (
            Rapid(line, end, EXACT_PATH) if rapid else Feed(line, end, feed, None, EXACT_PATH)
        )
        emit(move)

    def event(name: str, value: object) -> None:
        emit(Event(line, here(p), name, value))

    current = p[n]
    old = initial
    if old < r:  # LinuxCNC rises to R where the tool stands
        go(True, p[a], p[b], r)
        old = current = r
    clear = r if st.retract_r else old
    delta = PECK_CLEARANCE[st.scale != 1.0]
    for k in range(repeats):
        aa += inc_a
        bb += inc_b
        if radius_step or theta_step:
            if aa == 0 and bb == 0:
                raise st.error(
                    block,
                    "Incremental motion with polar coordinates is indeterminate when at the origin",
                    "@" if "@" in w else "^",
                )
            radius = math.hypot(bb, aa) + radius_step
            theta = math.atan2(bb, aa) + theta_step
            aa, bb = radius * math.cos(theta), radius * math.sin(theta)
        if k == 0 and current > r:
            go(True, aa, bb, current)
            go(True, aa, bb, r)
        else:
            if p[n] < clear:  # rise straight up first (LinuxCNC moves there diagonally)
                go(True, p[a], p[b], clear)
            go(True, aa, bb, clear)
            if clear > r:
                go(True, aa, bb, r)
        if motion in (730, 830):
            depth = r - q
            while depth > cc:
                go(False, aa, bb, depth)
                if motion == 830:
                    go(True, aa, bb, clear)
                go(True, aa, bb, depth + delta)
                depth -= q
        go(False, aa, bb, cc)
        if motion in (840, 740):  # the spindle reverses at the bottom and back at the top
            forward, back = ("cw", "ccw") if motion == 840 else ("ccw", "cw")
            event("spindle", back)
            emit(Dwell(line, here(p), dwell))
            go(False, aa, bb, clear)
            event("spindle", forward)
        elif motion == 860:  # bore: dwell, stop the spindle, rapid out, start it again
            emit(Dwell(line, here(p), dwell))
            event("spindle", "off")
            go(True, aa, bb, clear)
            event("spindle", st.spindle)
        else:
            if motion in (820, 890):
                emit(Dwell(line, here(p), dwell))
            if motion == 850:  # G85 bores out at feed to R, then rapids to the clear plane
                go(False, aa, bb, r)
            go(motion != 890, aa, bb, clear)  # G89 feeds all the way out
    st.p = p
    cyc.update(r=r_word, cc=cc_word, p=dwell, q=q)
    if motion in (840, 740):
        st.warning(
            block,
            f"{g_name(motion)} tapping feeds at F = {st.feed:g} (program units/min): the "
            "spindle must follow it at pitch × S and reverse at the bottom; this post "
            "does not synchronise them",
        )


def _check_spindle(st: Setup, block: Block, motion: int) -> None:
    """The spindle must turn, and the right way for the tap (LinuxCNC's rule)."""
    name = g_name(motion)
    if st.spindle == "off":
        raise st.error(block, f"Spindle not turning in {name}", "G")
    if motion == 740 and st.spindle == "cw":
        raise st.error(block, "Spindle turning clockwise in G74", "G")
    if motion == 840 and st.spindle == "ccw":
        raise st.error(block, "Spindle turning counterclockwise in G84", "G")
