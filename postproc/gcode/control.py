"""O-word control flow: subroutines, loops and conditions, as LinuxCNC runs them.

LinuxCNC has no syntax tree: control flow moves the read position. A false ``if``, a
``while`` whose condition fails, a ``break`` or a subroutine being defined make the
interpreter *skip* lines until the O-word with the same label; a loop's end and a call
*jump back* to a line whose place was recorded when it was first read; a call to a
subroutine not yet seen skips ahead to its definition, in the same file or in a file
of its name. This module is that small machine: :class:`Flow` takes each O-word
statement (its label already scoped, its condition or arguments evaluated only where
LinuxCNC evaluates them) and answers with the place to read next, if any.

Labels of ``sub``, ``endsub``, ``call`` and ``return`` are global; the others are local
to the subroutine they appear in (LinuxCNC scopes them by prefixing the subroutine's
name). Calls nest at most nine deep, LinuxCNC's limit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from .parser import GLOBAL_O
from .source import Mark

_HANDLERS = {
    kind: f"_{kind}"
    for kind in (
        "sub", "fanuc", "endsub", "return", "m99", "do", "repeat", "while", "if", "elseif",
        "else", "endif", "break", "continue", "endwhile", "endrepeat",
    )
}  # fmt: skip
MAX_CALL_LEVEL = 10
"""LinuxCNC's INTERP_SUB_ROUTINE_LEVELS: a call that would reach this level fails."""


class FlowError(Exception):
    """A control-flow rule broken, in LinuxCNC's words."""


@dataclass
class Label:
    """Where an O-word was first read: its kind, source, mark; a repeat's count left."""

    kind: str
    source: str
    mark: Mark
    repeat: int = -1


class Jump(NamedTuple):
    """Read next from ``mark`` of ``source`` (a source key); ``open`` names a subroutine
    file to open first and read from its start, skipping to the definition."""

    source: str
    mark: Mark | None
    open: str | None = None


@dataclass
class Frame:
    """One call level, as LinuxCNC's context holds it: the subroutine and how it was
    called, where to return, the line of the main program its moves are credited to,
    an M98 L count still to run (kept by the caller), its local named parameters, the
    caller's #1-#30 (an O-word call's arguments replace them), and the modes an M70 or
    M73 saved (with whether they come back on return)."""

    name: str
    kind: str  # "o" (O-word call), "m98", or "none" (the main program)
    back: Jump | None = None
    origin_line: int = 0
    loops: int = -1
    locals: dict[str, float] = field(default_factory=dict)
    saved: list[float] = field(default_factory=list)
    context: tuple[dict, bool] | None = None


@dataclass
class Flow:
    """The state LinuxCNC's interpreter keeps for control flow, and its transitions."""

    labels: dict[str, Label] = field(default_factory=dict)
    frames: list[Frame] = field(default_factory=lambda: [Frame("", "none")])
    skipping: str | None = None
    skipping_to_sub: str | None = None
    skip_start: int = 0
    defining: bool = False
    sub_name: str | None = None
    executed_if: bool = False
    doing_break: bool = False
    doing_continue: bool = False
    return_value: float = 0.0
    value_returned: bool = False

    @property
    def call_level(self) -> int:
        """0 in the main program, 1 in a subroutine it called, and so on."""
        return len(self.frames) - 1

    def skip_to(self, name: str, line: int) -> None:
        """Skip the lines up to label ``name``'s next O-word, from ``line`` on."""
        self.skipping = name
        self.skip_start = line

    def scoped(self, kind: str, label: str) -> str:
        """The full name of a label: global ones as written, local ones prefixed with the
        subroutine they are in (or being defined), as LinuxCNC names them."""
        if kind in GLOBAL_O:
            return label
        if self.call_level:
            owner = self.frames[-1].name
        elif self.defining:
            owner = self.sub_name or ""
        else:
            owner = ""
        return f"{owner}#{label}"

    # -- what to evaluate -----------------------------------------------------------

    def ignores(self, kind: str, name: str) -> bool:
        """True when the statement is read but neither evaluated nor acted on: while
        skipping to another label, and (but for the statements that end a definition)
        while a subroutine is being defined."""
        if kind in ("endsub", "return", "m99"):
            return self.skipping is not None and self.skipping != name
        if kind in ("sub", "fanuc"):
            return False
        if self.defining:
            return True
        if kind in ("call", "m98"):
            return self.skipping is not None
        return self.skipping is not None and self.skipping != name

    # -- the transitions ------------------------------------------------------------

    def step(
        self, kind: str, name: str, value: float | None, here: tuple[str, Mark], after: Jump
    ) -> Jump | None:
        """Act on one O-word statement ``kind`` with label ``name`` read at ``here``
        (``after``: the place of the next line); returns where to read next, if not
        on. ``value`` is the condition (while, repeat, if, elseif), or None."""
        if kind in ("sub", "fanuc") and self.defining:
            raise FlowError("Nested subroutine definition")
        if self.skipping is not None and self.skipping != name:
            return None
        if self.skipping_to_sub is not None and kind not in ("sub", "fanuc"):
            return None
        return getattr(self, _HANDLERS[kind])(name, value, here, after)

    def _sub(self, name, value, here, after) -> Jump | None:
        if self.frames[-1].kind == "m98":
            raise FlowError("'O.... sub' subroutine must be called with 'O.... call'")
        if self.skipping is not None:
            self._record(name, "sub", here)
            self.skipping = None
        self.skipping_to_sub = None
        if self.call_level:
            return None
        self._record(name, "sub", here)
        self.skip_to(name, here[1].line)
        self.defining = True
        self.sub_name = name
        return None

    def _fanuc(self, name, value, here, after) -> Jump | None:
        frame = self.frames[-1]
        if frame.kind == "o":
            raise FlowError("Fanuc 'O....' subroutine must be called with 'M98'")
        if self.skipping is not None:
            self._record(name, "fanuc", here)
            self.skipping = None
        self.skipping_to_sub = None
        return None

    def _endsub(self, name, value, here, after) -> Jump | None:
        return self._return_from(name, "endsub")

    def _return(self, name, value, here, after) -> Jump | None:
        return self._return_from(name, "return")

    def _m99(self, name, value, here, after) -> Jump | None:
        return self._return_from(name, "m99")

    def _return_from(self, name: str, kind: str) -> Jump | None:
        if self.call_level == 0 and self.sub_name is None:
            raise FlowError(f"not in a subroutine definition: 'o{name} {kind}'")
        frame = self.frames[-1]
        if frame.kind == "m98" and kind != "m99":
            raise FlowError("Fanuc 'O....' subroutine definition must end with 'M99'")
        if frame.kind == "o" and kind == "m99":
            raise FlowError(
                "'O.... endsub' or 'O.... return' must follow 'O.... sub' subroutine definition"
            )
        if self.skipping is not None and kind == "endsub":
            self.skipping = None
        if self.call_level:
            self.frames.pop()
            self.sub_name = self.frames[-1].name or None
            return frame.back
        if kind == "endsub":
            if not self.defining:
                raise FlowError("Not in subroutine definition")
            self.skipping = None
            self.defining = False
            self.sub_name = None
        return None

    def call(
        self, name: str, kind: str, here: tuple[str, Mark], after: Jump, line: int
    ) -> tuple[Frame, Jump]:
        """Enter a call of ``name`` (``kind``: "o" or "m98") made at ``here``: its new
        frame, and where its body starts (``open`` set when a file must be looked
        for). Nothing changes when the call is refused."""
        if self.call_level + 1 >= MAX_CALL_LEVEL:
            raise FlowError("Too many subroutine levels")
        self.skipping = None
        frame = Frame(name, kind, after, line)
        self.frames.append(frame)
        label = self.labels.get(name)
        if label is not None:
            return frame, Jump(label.source, label.mark)
        self.skip_to(name, here[1].line)
        self.skipping_to_sub = name
        return frame, Jump(here[0], None, open=name)

    def rerun(
        self,
        kind: str,
        label: str,
        here: tuple[str, int],
        condition: Callable[[], float | None] | None,
    ) -> bool | Jump | None:
        """A ``while``, ``endwhile``, ``if``, ``else`` or ``endif`` read again at ``here``
        (source, line) in the steady state: its label known and recorded there, nothing
        being defined, nothing skipped. True when done, the Jump to read next, or None
        where :meth:`step` must decide (and nothing changed). ``condition`` gives a
        while's or if's value (None: it cannot be computed here)."""
        if self.defining:
            return None
        if kind in ("while", "if"):
            name = self.scoped(kind, label)
            found = self._known(name, kind)
            if found is None or found.mark.line != here[1] or found.source != here[0]:
                return None
            value = condition() if condition is not None else None
            if value is None:
                return None
            if kind == "if":
                self.executed_if = bool(value)
            if not value:
                self.skip_to(name, here[1])
            return True
        if kind == "endwhile":
            found = self._known(self.scoped(kind, label), "while")
            return None if found is None else Jump(found.source, found.mark)
        name = self.scoped(kind, label)
        if self._known(name, "if") is None:
            return None
        if kind == "endif":
            self.executed_if = True
        elif self.executed_if:  # else
            self.skip_to(name, here[1])
        return True

    def _known(self, name: str, kind: str) -> Label | None:
        """Label ``name`` if it is recorded as a ``kind``."""
        found = self.labels.get(name)
        return found if found is not None and found.kind == kind else None

    def m98_repeats(self, count: int) -> bool:
        """Count one run of an ``M98 P.. L count`` (the count kept by the caller, as
        LinuxCNC keeps it); True when more runs remain after this one, so that the call
        returns to the M98 line itself."""
        caller = self.frames[-1]
        if caller.loops == -1:
            caller.loops = count
        caller.loops -= 1
        if caller.loops > 0:
            return True
        caller.loops = -1
        return False

    def _do(self, name, value, here, after) -> Jump | None:
        self.skipping = None
        if name not in self.labels:
            self._record(name, "do", here)
        return None

    def _opener(self, name: str, kind: str, here: tuple[str, Mark]) -> Label:
        """The label of a repeat or while (recorded the first time it is read); a label
        of the same name read elsewhere is LinuxCNC's duplicate-label error (a while
        may close a do)."""
        label = self.labels.get(name)
        if label is None:
            return self._record(name, kind, here)
        if here[1].line != label.mark.line and not (kind == "while" and label.kind == "do"):
            raise FlowError(
                f"duplicate O-word label: 'o{_shown(name)} {kind}' - defined in line "
                f"{label.mark.line}"
            )
        return label

    def _repeat(self, name, value, here, after) -> Jump | None:
        label = self._opener(name, "repeat", here)
        self.skipping = None
        if label.repeat == -1:
            label.repeat = round_to_int(value or 0.0)
        if label.repeat > 0:
            label.repeat -= 1
        else:
            self.skip_to(name, here[1].line)
            label.repeat = -1
        return None

    def _while(self, name, value, here, after) -> Jump | None:
        label = self._opener(name, "while", here)
        self.skipping = None
        if label.kind == "while":
            if not value:
                self.skip_to(name, here[1].line)
            return None
        if value and not self.doing_break:
            return Jump(label.source, label.mark)
        self.doing_break = False
        return None

    def _if(self, name, value, here, after) -> Jump | None:
        label = self.labels.get(name)
        if label is not None and here[1].line != label.mark.line:
            raise FlowError(
                f"duplicate O-word label - already defined in line {label.mark.line}: "
                f"'o{_shown(name)} if'"
            )
        if label is None:
            self._record(name, "if", here)
        if value:
            self.skipping = None
            self.executed_if = True
        else:
            self.skip_to(name, here[1].line)
            self.executed_if = False
        return None

    def _matching(self, name: str, kind: str, wanted: tuple[str, ...]) -> Label:
        label = self.labels.get(name)
        if label is None:
            raise FlowError(f"undefined O-word label: 'o{_shown(name)} {kind}'")
        if label.kind not in wanted:
            raise FlowError(
                f"no matching '{wanted[0]}' label: 'o{_shown(name)} {kind}' (found "
                f"'{label.kind}' in line {label.mark.line})"
            )
        return label

    def _elseif(self, name, value, here, after) -> Jump | None:
        self._matching(name, "elseif", ("if",))
        if self.skipping is not None and self.skipping != name:
            return None
        if self.executed_if:
            self.skip_to(name, here[1].line)
            return None
        if value:
            self.skipping = None
            self.executed_if = True
        return None

    def _else(self, name, value, here, after) -> Jump | None:
        self._matching(name, "else", ("if",))
        if self.executed_if:
            self.skip_to(name, here[1].line)
            return None
        if self.skipping == name:
            self.executed_if = True
            self.skipping = None
        return None

    def _endif(self, name, value, here, after) -> Jump | None:
        self._matching(name, "endif", ("if",))
        self.skipping = None
        self.executed_if = True
        return None

    def _break(self, name, value, here, after) -> Jump | None:
        self._matching(name, "break", ("while", "do"))
        self.skip_to(name, here[1].line)
        self.doing_break = True
        return None

    def _continue(self, name, value, here, after) -> Jump | None:
        self._matching(name, "continue", ("while", "do"))
        if self.skipping == name:
            return None
        self.skip_to(name, here[1].line)
        self.doing_continue = True
        return None

    def _endwhile(self, name, value, here, after) -> Jump | None:
        return self._loop_end(name, "endwhile", "while")

    def _endrepeat(self, name, value, here, after) -> Jump | None:
        return self._loop_end(name, "endrepeat", "repeat")

    def _loop_end(self, name: str, kind: str, opener: str) -> Jump | None:
        label = self._matching(name, kind, (opener,))
        if self.skipping == name:
            self.skipping = None
            if not self.doing_continue:
                return None
            self.doing_continue = False
        return Jump(label.source, label.mark)

    def _record(self, name: str, kind: str, here: tuple[str, Mark]) -> Label:
        if kind in ("sub", "fanuc") and name in self.labels:
            old = self.labels[name]
            if old.mark.line == here[1].line and old.source == here[0]:
                raise FlowError(f"sub: o|{name}| found in illegal location")
            raise FlowError(f"redefining sub: o|{name}| already defined in file:{old.source}")
        label = Label(kind, here[0], here[1])
        self.labels[name] = label
        return label

    def open_block(self) -> str | None:
        """What an end of file leaves unfinished, in words (None when nothing is)."""
        if self.skipping_to_sub is not None:
            return f"seeking o-word: o<{self.skipping_to_sub}> from line: {self.skip_start}"
        if self.defining:
            return f"inside the definition of o<{self.sub_name}> (no endsub)"
        if self.skipping is not None:
            return f"skipping to o{_shown(self.skipping)} from line {self.skip_start}"
        if self.call_level:
            return f"inside a call of o<{self.frames[-1].name}> (no endsub or return)"
        return None


def _shown(name: str) -> str:
    """A scoped label as a program writes it (``100``, ``<name>``)."""
    bare = name.rsplit("#", 1)[-1]
    return bare if bare and all(c in "0123456789-" for c in bare) else f"<{bare}>"


def round_to_int(v: float) -> int:
    """LinuxCNC's round_to_int: the nearest integer, halves to even; a NaN, an infinity or
    a value beyond C's int becomes INT_MIN, as the x86-64 conversion makes it."""
    if v - v or not -(2.0**31) <= v < 2.0**31:
        return -(2**31)
    n = round(v)
    return n if n < 2**31 else -(2**31)
