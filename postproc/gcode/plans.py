"""Shortcuts for the lines a loop runs again and again.

A loop's body is read once and then run many times, so its lines are worth a plan:
for a line's text, once parsed, a closure that does what the full way would do for
the common case, without building a block. There are three kinds: parameter
assignments alone; a plain motion line whose numbers are expressions (it ends in the
fast lane); and the O-words of loops and branches in their steady state (a ``while``
or ``if`` whose label is known, an ``endwhile`` jumping back). A plan returns None,
having changed nothing, wherever the full way must decide (an error to report, a
state it does not know: skipping, a definition, a label not yet recorded); else True
for a line done, or the :class:`~.control.Jump` to read next from.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from .codes import FAST_WORDS
from .control import Jump
from .expressions import ExprError
from .moves import NOTHING, fast_lane
from .parameters import READ_ONLY
from .parser import Assign, Statement, Word
from .setup import Setup

Plan = Callable[[], "bool | Jump | None"]
SLOTS = {letter.lower(): k for k, letter in enumerate(FAST_WORDS)}
"""The fast lane's value slots (its ``v``), by word letter."""


def plan_of(st: Setup, stmt: Statement) -> Plan | None:
    """The plan of a parsed line without a comment, or None where it has none."""
    if stmt.oword is not None:
        return _oword(st, stmt) if not stmt.items else None
    items = stmt.items
    if not items:
        return None
    if all(type(item) is Assign for item in items):
        return _assignments(st, items)
    return _motion(st, items)


def _assignments(st: Setup, items: list) -> Plan | None:
    params = st.params
    targets: list[int | str] = []
    for item in items:
        target = item.target
        if isinstance(target, str):
            if target in params.predefined or target.startswith(("_ini[", "_hal[")):
                return None
            targets.append(target)
        elif target.const is not None and target.const == int(target.const):
            n = int(target.const)
            if not 1 <= n < params.size or n in READ_ONLY:
                return None
            targets.append(n)
        else:
            return None
    nodes = [item.node for item in items]
    if len(nodes) == 1 and isinstance(targets[0], str):
        name, fn = targets[0], nodes[0].fn
        if name.startswith("_"):
            store = params.globals

            def one_global() -> bool | None:
                try:
                    store[name] = fn(params)
                except ExprError:
                    return None
                return True

            return one_global

        def one_local() -> bool | None:
            try:
                params.frames[-1].locals[name] = fn(params)
            except ExprError:
                return None
            return True

        return one_local

    def assign() -> bool | None:
        try:  # every value read before any is stored, as LinuxCNC reads a line
            values = [n.const if n.const is not None else n.fn(params) for n in nodes]
        except ExprError:
            return None
        for target, value in zip(targets, values, strict=True):
            params.assign(target, value)
        return True

    return assign


def _motion(st: Setup, items: list) -> Plan | None:
    slots: dict[str, int] = {}
    g = -1
    for item in items:
        if type(item) is not Word or item.letter in slots:
            return None
        if item.letter == "g":
            if item.node.const not in (0.0, 1.0, 2.0, 3.0) or g >= 0:
                return None
            g = int(item.node.const)
            continue
        slot = SLOTS.get(item.letter)
        if slot is None:
            return None
        slots[item.letter] = slot
    words = [(slots[item.letter], item.node) for item in items if item.letter != "g"]
    params = st.params

    def move() -> bool | None:
        if not st.fast_ok:
            return None
        v = [math.nan] * 9
        try:
            for slot, node in words:
                v[slot] = node.const if node.const is not None else node.fn(params)
        except ExprError:
            return None
        if v[8] < 0:  # a negative feed: the full way says so
            return None
        got = fast_lane(st, g, v, st.move_line)
        if got is None:
            return None
        st.started = True
        if got is not NOTHING:
            st.emit(got)
        return True

    return move


def _oword(st: Setup, stmt: Statement) -> Plan | None:
    """while / endwhile / if / else / endif in their steady state (see the module doc):
    the control flow's :meth:`~.control.Flow.rerun`."""
    ow = stmt.oword
    assert ow is not None
    kind, label, node = ow.kind, ow.label, ow.value
    if not isinstance(label, str) or kind not in ("while", "endwhile", "if", "else", "endif"):
        return None
    flow, params = st.flow, st.params
    condition = None
    if node is not None:

        def condition() -> float | None:
            try:
                return node.const if node.const is not None else node.fn(params)
            except ExprError:
                return None

    def rerun() -> bool | Jump | None:
        return flow.rerun(kind, label, (st.src.name, st.line_no), condition)

    return rerun
