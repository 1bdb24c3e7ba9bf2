"""The interpreter: program lines in, canonical moves out, in LinuxCNC's order.

Reading a line follows LinuxCNC's ``read`` → ``check`` → ``execute``. The reader
(:mod:`.reader`) normalises the line; the parser (:mod:`.parser`) turns its code into
words, parameter assignments and an O-word statement, cached by text so that a loop
body is parsed once; here each word's value is computed (expressions read parameters
as they stand before the line: its own assignments take effect after the whole line
has been read), O-words go to the control-flow machine (:mod:`.control`), and a block
is checked as a whole and then executed in LinuxCNC's fixed order: comment, feed
mode, feed, spindle speed, tool select, M codes (I/O, tool change, spindle, coolant,
overrides), dwell, plane, units, lathe diameter mode, cutter compensation, tool
length offset, coordinate system, path control, distance modes, retract mode,
G10/G28/G30/G52/G92, motion, then stops.

State is held as LinuxCNC holds it: the current point in program coordinates and
program units; offsets in mm. Every emitted position is in machine coordinates of
the part: mm (X, Y, Z) and deg (A, B, C), the program point with the work offsets,
the G92/G52 offset and the coordinate system's rotation applied, and without the tool
length offset, which travels as ``tool_offset`` events (see :mod:`postproc.canon`).

Plain motion lines (``G1 X.. Y.. F..``) take a fast lane: lexed a chunk at a time in
one compiled pass (:mod:`.lexer`) and turned into moves without a block object; any
line the fast lane is unsure of goes the full way, which owns every error.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

from ..canon import BLEND, EXACT_PATH, Arc, Dwell, Event, Feed, Move, PathControl, Position, Rapid
from . import arcs, cycles
from .budget import (
    CHECK_UNITS,
    FREE_MOVES,
    FULL_COST,
    JUMP_COST,
    MAX_BLOCK_MOVES,
    MAX_WORK,
    MOVE_COST,
    block_moves_error,
    budget_hint,
)
from .codes import (
    AXIS_GROUP0,
    CYCLES,
    G_GROUP,
    G_REFUSED,
    M_GROUP,
    MOTION_ARC,
    PLANE_AXES,
    PLANE_NAME,
    PROBES,
    SPLINES,
    UNITS_PER_INCH,
    USER_M,
    g_name,
)
from .compensation import Compensation
from .control import Flow, FlowError, Jump
from .curves import Curves
from .errors import CappedWarnings, GCodeError, GCodeWarning
from .expressions import DIGITS, INT_RANGE, ExprError, integer
from .inifile import IniSettings
from .lexer import COMPILED_BYTES, lex
from .parameters import DEBUG_FLAG, Parameters
from .parser import Assign, Statement, Word, parse
from .plans import Plan, plan_of
from .reader import MAX_LINE, Line, Reader
from .source import FileSource, Mark, Source, StreamSource
from .tools import Tool, ToolTable

AXES = "XYZABC"
_LETTERS = "xyzabc"
_OFFSET_LETTERS = "ijk"
_STOP_EVENTS = {0: "program_stop", 1: "optional_stop", 60: "pallet_change"}
_FAST_WORDS = frozenset("xyzabcf")
LEX_CHUNK = 1024
"""Lines read and lexed at a time."""
CHUNKS_KEPT = 256
"""Chunks read after a jump kept for the next pass (each at most LEX_CHUNK / 2 lines)."""
JUMP_CHUNK = 8
"""Lines read after a jump (doubling back to LEX_CHUNK): a loop's body is short, and
reading and lexing a whole chunk on every pass cost a third of a loop's time."""
PARSED_KEPT = 8192
"""Parsed statements kept by text (a loop body is parsed once)."""
_NOTHING = Move(0, (0.0,) * 6)
"""Fast-lane answer for a line that is fine but makes no move (e.g. ``F300`` alone)."""
MAX_POSITION = 1e100
"""mm and deg: a programmed end point further out is refused (G20 X[10**307] would be
infinite in mm, and the squares of values past 1e154 overflow where lengths are
computed); nearer ones are finite, and the planner refuses what it cannot plan."""
MAX_FILE_NAME = 255
"""Bytes in a file name (Linux's NAME_MAX): a longer subroutine name can have no file."""
_COORDINATE_SYSTEMS = (540, 550, 560, 570, 580, 590, 591, 592, 593)


class Block:
    """One line's words with their values: G codes (×10 integers) and M codes in order,
    the modal group each took, the other words (program units), where each word stands
    (for error columns), the comment and the polar words."""

    __slots__ = ("g_modes", "gcodes", "line", "m_modes", "mcodes", "pos", "read", "words")

    def __init__(self, read: Line) -> None:
        self.read = read
        self.line = read.line
        self.gcodes: list[int] = []
        self.g_modes: dict[int, int] = {}
        self.mcodes: list[int] = []
        self.m_modes: dict[int, int] = {}
        self.words: dict[str, float] = {}
        self.pos: dict[str, list[int]] = {}


class Interpreter:
    """Runs one program. Options:

    ``strict``: unknown M-codes are errors, not warnings. ``warn``: called with
    each :class:`GCodeWarning` (default: collected in ``warnings``).
    ``parameters``: LinuxCNC numbered parameters to start from (see
    :mod:`.parameters`), in mm and deg. ``block_delete``: skip lines starting with
    ``/`` (LinuxCNC's default is off). ``position``: the machine position at program
    start. ``tools``: the tool table (None: every tool exists with zero offsets, and
    using one warns). ``subroutine_path``: folders searched for ``name.ngc`` after the
    program's own. ``max_blocks``: the work budget beyond one pass (:mod:`.budget`).
    ``curve_tolerance`` (mm): how close the arcs of a G5.x curve stay to it where no
    G64 P says (a post passes the machine's blend tolerance). ``save``: called with the
    numbered parameters (indexed by number) when the program has run to its end, to
    persist them as LinuxCNC does on exit. ``ini``: what a LinuxCNC INI file sets (its
    ``#<_ini[...]>`` values and its SUBROUTINE_PATH, after ``subroutine_path``).
    ``check``: called before each chunk of lines is read from the program and every
    ``CHECK_UNITS`` of work; it raises to stop the run (a job cancelled while its
    program is read).
    """

    NOTHING = _NOTHING
    # slots: over 30 attributes would make every attribute read a dict lookup
    __slots__ = (
        "_back_to",
        "_chunks",
        "_furthest",
        "_next_check",
        "_out",
        "_owned",
        "_parsed",
        "_percent",
        "_plans",
        "_read",
        "_rot",
        "_started",
        "_unlisted",
        "absolute",
        "arc_absolute",
        "blocks",
        "check",
        "comp",
        "contexts",
        "cs",
        "css",
        "current_tool",
        "curves",
        "cycle",
        "diameter_mode",
        "ended",
        "fast_ok",
        "feed",
        "flood",
        "flow",
        "g5x",
        "g92",
        "inverse_time",
        "line_no",
        "main",
        "main_loop",
        "max_blocks",
        "mist",
        "motion",
        "move_line",
        "off",
        "p",
        "params",
        "path",
        "physical",
        "plane",
        "reader",
        "retract_r",
        "rotation",
        "save",
        "scale",
        "selected",
        "source",
        "sources",
        "speed",
        "spindle",
        "spindle_tool",
        "src",
        "strict",
        "subroutine_path",
        "tlo",
        "tlo_active",
        "tools",
        "warn",
        "warnings",
    )

    def __init__(
        self,
        source: str = "<text>",
        *,
        strict: bool = False,
        warn: Callable[[GCodeWarning], None] | None = None,
        parameters: Mapping[int, float] | None = None,
        block_delete: bool = False,
        position: Iterable[float] | None = None,
        tools: ToolTable | None = None,
        subroutine_path: Sequence[str | Path] = (),
        max_blocks: int = MAX_WORK,
        curve_tolerance: float | None = None,
        save: Callable[[list[float]], None] | None = None,
        ini: IniSettings | None = None,
        check: Callable[[], None] | None = None,
    ) -> None:
        self.reader = Reader(source, block_delete)
        self.source = source
        self.strict = strict
        self.warnings: list[GCodeWarning] = []
        self.warn = CappedWarnings(warn if warn is not None else self.warnings.append)
        try:
            self.params = Parameters(
                parameters,
                self._live,
                self._predefined(),
                ini.variables if ini is not None else None,
                ini.source if ini is not None else "",
            )
        except ValueError as exc:
            raise GCodeError(str(exc), source) from None
        self.flow = Flow()
        self.tools = tools.copy() if tools is not None else ToolTable(known=False)
        self.subroutine_path = [Path(p) for p in subroutine_path]
        if ini is not None:
            self.subroutine_path += ini.subroutine_path
        self.max_blocks = max_blocks
        self.save = save
        self.check = check
        self._next_check = CHECK_UNITS
        self.blocks = 0
        self.scale = 1.0  # mm per program unit
        self.absolute = True
        self.arc_absolute = False
        self.plane = 170
        self.motion: int | None = None  # None = G80
        self.inverse_time = False
        self.feed = 0.0  # program units per minute
        self.speed = 0.0
        self.spindle = "off"
        self.retract_r = True  # G99 (LinuxCNC's start-up default)
        self.path: PathControl = BLEND
        self.cycle: dict[str, float] = {}
        self.diameter_mode = False
        self.css = False
        self.mist = self.flood = False
        self.ended = False
        self._started = False
        self._percent: bool | None = None  # True once a first-line '%' opened the program
        self._back_to: tuple[str, int] | None = None  # where control flow last jumped back
        self._read: dict[bytes, Line | bool] = {}  # lines read before (loops read them again)
        self._chunks: dict[tuple, tuple] = {}  # chunks read after jumps, lexed, and the end
        self._plans: dict[bytes, Plan | None] = {}  # shortcuts for lines run again, by text
        self.selected: int | None = None
        self.current_tool = 0
        self.spindle_tool = Tool(0)
        self.tlo = [0.0, 0.0, 0.0]  # mm, LinuxCNC's tool length offset vector
        self.tlo_active = False
        self.comp = Compensation(self)
        self.curves = Curves(self)
        if curve_tolerance is not None:
            self.curves.tolerance = curve_tolerance
        self._parsed: dict[str, Statement] = {}
        self._unlisted: set[int] = set()
        self.main_loop = False
        self.contexts: list[tuple[dict, bool] | None] = [None]
        self.physical: tuple[Position, tuple[float, ...]] | None = None
        """Where the tool is, and the tool offset then, while that is not the current
        point (after G40: LinuxCNC's current point is the programmed one)."""
        self.fast_ok = True
        """Whether plain lines may take the fast lane (not skipping, no compensation,
        the current point where the tool is, no inverse time or diameter mode)."""
        self.line_no = 0
        self.move_line = 0
        values = self.params.values
        cs = values[5220] if parameters and 5220 in parameters else 1.0
        if cs != int(cs) or not 1 <= cs <= 9:
            raise GCodeError(f"parameter 5220 (coordinate system) must be 1..9, got {cs:g}", source)
        self.cs = int(cs) - 1
        if parameters is None or 5220 not in parameters:
            values[5220] = 1.0
        saved = values[5211:5217]
        applied = values[5210] == 1.0 if parameters and 5210 in parameters else any(saved)
        values[5210] = 1.0 if applied else 0.0
        self.g92 = list(saved) if applied else [0.0] * 6
        self._load_system()
        machine = list(position) if position is not None else [0.0] * 6
        self.p = self._from_machine(machine)

    # -- coordinates ----------------------------------------------------------

    def _load_system(self) -> None:
        """The active coordinate system's offset and rotation, from its parameters."""
        base = 5221 + 20 * self.cs
        self.g5x = self.params.values[base : base + 6]
        self.rotation = self.params.values[base + 9]
        self._rot = (math.cos(math.radians(self.rotation)), math.sin(math.radians(self.rotation)))
        self._update_offset()

    def _update_offset(self) -> None:
        self.off = [self.g5x[i] + self.g92[i] for i in range(6)]

    def machine(self, p: list[float] | None = None) -> Position:
        """Machine position (mm, deg) of program point ``p`` (default: the current point)."""
        p = self.p if p is None else p
        s = self.scale
        o = self.off
        if self.rotation:
            c, sn = self._rot
            g = self.g92
            x, y = p[0] * s + g[0], p[1] * s + g[1]
            return (
                c * x - sn * y + self.g5x[0],
                sn * x + c * y + self.g5x[1],
                p[2] * s + o[2],
                p[3] + o[3],
                p[4] + o[4],
                p[5] + o[5],
            )
        return (
            p[0] * s + o[0],
            p[1] * s + o[1],
            p[2] * s + o[2],
            p[3] + o[3],
            p[4] + o[4],
            p[5] + o[5],
        )

    def _from_machine(self, m: Iterable[float]) -> list[float]:
        s = self.scale
        m = list(m)
        out = [(v - self.off[i]) / (s if i < 3 else 1.0) for i, v in enumerate(m)]
        if self.rotation:
            c, sn = self._rot
            x, y = m[0] - self.g5x[0], m[1] - self.g5x[1]
            out[0] = (c * x + sn * y - self.g92[0]) / s
            out[1] = (-sn * x + c * y - self.g92[1]) / s
        return out

    # -- parameters the interpreter computes ---------------------------------------

    def _live(self, n: int) -> float:
        """#5400-#5413 (the tool in the spindle) and #5420-#5428 (the current point)."""
        if n >= 5420:
            k = n - 5420
            return self.p[k] if k < 6 else 0.0
        t = self.spindle_tool
        if n == 5400:
            return float(self.current_tool)
        if n <= 5406:
            return t.offset[n - 5401] / (self.scale if n <= 5403 else 1.0)
        if n <= 5409:
            return 0.0
        return (t.diameter / self.scale, t.front_angle, t.back_angle, float(t.orientation))[
            n - 5410
        ]

    def _predefined(self) -> dict[str, Callable[[], float]]:
        """LinuxCNC's predefined read-only named parameters."""

        def flag(f: Callable[[], bool]) -> Callable[[], float]:
            return lambda: 1.0 if f() else 0.0

        def position(k: int) -> Callable[[], float]:
            return lambda: self.p[k]

        def absolute(k: int) -> Callable[[], float]:
            def f() -> float:
                m = self.machine()[k] + (self.tlo[k] if k < 3 else 0.0)
                return m / (self.scale if k < 3 else 1.0)

            return f

        names: dict[str, Callable[[], float]] = {
            "_vmajor": lambda: 2.9,
            "_vminor": lambda: 0.0,
            "_line": lambda: float(self.line_no),
            "_motion_mode": lambda: float(self.motion if self.motion is not None else 800),
            "_plane": lambda: float(self.plane),
            "_ccomp": lambda: float(self.comp.code),
            "_metric": flag(lambda: self.scale == 1.0),
            "_imperial": flag(lambda: self.scale != 1.0),
            "_absolute": flag(lambda: self.absolute),
            "_incremental": flag(lambda: not self.absolute),
            "_inverse_time": flag(lambda: self.inverse_time),
            "_units_per_minute": flag(lambda: not self.inverse_time),
            "_units_per_rev": lambda: 0.0,
            "_coord_system": lambda: float(_COORDINATE_SYSTEMS[self.cs]),
            "_tool_offset": flag(lambda: any(self.tlo)),
            "_retract_r_plane": flag(lambda: self.retract_r),
            "_retract_old_z": flag(lambda: not self.retract_r),
            "_spindle_rpm_mode": flag(lambda: not self.css),
            "_spindle_css_mode": flag(lambda: self.css),
            "_ijk_absolute_mode": flag(lambda: self.arc_absolute),
            "_lathe_diameter_mode": flag(lambda: self.diameter_mode),
            "_lathe_radius_mode": flag(lambda: not self.diameter_mode),
            "_spindle_on": flag(lambda: self.spindle != "off"),
            "_spindle_cw": flag(lambda: self.spindle == "cw"),
            "_mist": flag(lambda: self.mist),
            "_flood": flag(lambda: self.flood),
            "_speed_override": lambda: 1.0,
            "_feed_override": lambda: 1.0,
            "_adaptive_feed": lambda: 0.0,
            "_feed_hold": lambda: 1.0,
            "_feed": lambda: self.feed,
            "_rpm": lambda: abs(self.speed),
            "_current_tool": lambda: float(self.current_tool),
            "_current_pocket": lambda: float(self.spindle_tool.pocket),
            "_selected_tool": lambda: float(self.selected if self.selected is not None else -1),
            "_selected_pocket": lambda: float(
                -1 if self.selected is None else (self.tools.find(self.selected) or Tool(0)).pocket
            ),
            "_value": lambda: self.flow.return_value,
            "_value_returned": flag(lambda: self.flow.value_returned),
            "_task": lambda: 0.0,
            "_call_level": lambda: float(self.flow.call_level),
            "_remap_level": lambda: 0.0,
        }
        for k, letter in enumerate("xyzabc"):
            names[f"_{letter}"] = position(k)
            names[f"_abs_{letter}"] = absolute(k)
        for letter in "uvw":
            names[f"_{letter}"] = lambda: 0.0
        return names

    # -- running --------------------------------------------------------------

    def run(self, lines: Source | Iterable[str | bytes], owned: bool = False) -> Iterator[Move]:
        """Canonical moves of the program, lazily: a chunk of lines read at a time.

        ``lines`` is a :class:`~.source.Source` (a file or text, which control flow can
        jump back in) or any iterable of lines (read once, as a stream); with ``owned``
        the run closes it when it ends, as it closes the subroutine files it opens.
        """
        src = lines if isinstance(lines, Source) else StreamSource(lines, self.source)
        self.main = src
        self.src = src
        self.sources: dict[str, Source] = {self._key(src): src}
        self._furthest = 0
        self._owned = owned
        return self._run()

    def _key(self, src: Source) -> str:
        return src.name

    def _run(self) -> Iterator[Move]:
        try:
            yield from self._lines()
        finally:
            self.warn.close(self.source, self.line_no)  # (an error ends a run too)
            for s in self.sources.values():
                if s is not self.main or self._owned:
                    s.close()
        if self.save is not None:
            self.save(self.params.values)

    def _lines(self) -> Iterator[Move]:
        fast = self._fast_lane
        known = self.main.size()
        large = known is not None and known >= COMPILED_BYTES
        out = self._out = []
        size = LEX_CHUNK
        chunks = self._chunks
        plans = self._plans
        while True:
            src = self.src
            state = src.state() if size < LEX_CHUNK else None  # reading on after a jump
            key = None if state is None else (src.name, state[0], size)
            seen = None if key is None else chunks.get(key)
            if seen is not None:  # a loop's body again: as read and lexed the first time
                chunk, lexed, after = seen
                src.resume(after)
            else:
                if self.check is not None:  # (a loop's passes are checked by charge)
                    self.check()
                chunk = src.read(size)
                lexed = lex(chunk, large) if chunk else None
                if key is not None:
                    if len(chunks) >= CHUNKS_KEPT:
                        chunks.clear()
                    chunks[key] = (chunk, lexed, src.state())
            size = min(2 * size, LEX_CHUNK)
            if not chunk:
                if src is not self.main and self.flow.call_level:
                    raise GCodeError(f"file ended {self.flow.open_block()}", src.name, self.line_no)
                yield from self.comp.flush()  # a compensated move still held back
                self._end_of_file()
                return
            first = src.mark(0).line
            main = src is self.main
            plain_of, g_of, vals_of = lexed
            n = len(chunk)
            flow = self.flow
            start = 0
            while True:  # passes over this chunk: a loop inside it jumps back within it
                # lines of the main program read for the first time are their own move
                # line; lines read again (loops, calls) count against the budget
                fresh = self._furthest + 1 if main else first + n  # the first line new
                fast_ok = self.fast_ok
                jump: Jump | None = None
                line_no = first + start - 1
                lines = range(first + start, first + n)
                rows = zip(lines, plain_of, g_of, vals_of, strict=True) if start == 0 else (
                    zip(lines, plain_of[start:], g_of[start:], vals_of[start:], strict=True)
                )  # fmt: skip
                for line_no, plain, g, v in rows:
                    if line_no < fresh:
                        self.blocks += 1
                        if self.blocks > self.max_blocks:
                            raise self._budget_error(line_no)
                        move_line = line_no if main else flow.frames[-1].origin_line
                    else:
                        move_line = line_no
                    if plain and fast_ok:
                        move = fast(g, v, move_line)
                        if move is not None:
                            if move is not _NOTHING:
                                yield move
                            continue
                    k = line_no - first
                    self.line_no, self.move_line = line_no, move_line
                    if main and line_no > self._furthest:
                        self._furthest = line_no
                    if not self._started and any(plain_of[:k]):
                        self._started = True  # (a plain line came first: no '%' opener now)
                    plan = plans.get(chunk[k])
                    if plan is not None and flow.skipping is None:
                        done = plan()
                        if done is not None:
                            if out:
                                yield from out
                                out.clear()
                            if done is True:
                                continue
                            jump = done
                            break
                    if line_no < fresh:
                        self.charge(FULL_COST)
                    jump = self._full(chunk[k], k, line_no)
                    fast_ok = self.fast_ok = (
                        flow.skipping is None
                        and self.comp.side is None
                        and self.physical is None
                        and not self.comp.arc_not_allowed
                        and not self.inverse_time
                        and not self.diameter_mode
                    )
                    if out:
                        if len(out) > FREE_MOVES:
                            self.charge(MOVE_COST * (len(out) - FREE_MOVES))
                        yield from out
                        out.clear()
                    if self.ended:
                        return
                    if jump is not None:
                        break
                if line_no >= first + start:  # where this pass stopped
                    self.line_no = line_no
                    if main and line_no > self._furthest:
                        self._furthest = self.move_line = line_no
                    if not self._started and any(plain_of[: line_no - first + 1]):
                        self._started = True
                if jump is None:
                    break  # on to the next chunk
                if jump.source != src.name or (jump.mark is not None and jump.mark.line <= line_no):
                    self.charge(JUMP_COST)  # a loop's next pass, a call, a return
                to = jump.mark.line - first if jump.mark is not None else -1
                if jump.source == src.name and jump.open is None and 0 <= to < n:
                    self._back_to = (src.name, jump.mark.line)
                    start = to  # the loop's start is in this chunk: no reading again
                    continue
                back = self.line_no - jump.mark.line if jump.mark is not None else 0
                self._go(jump)
                # a loop reads its body and then jumps again: read about that much
                size = min(max(JUMP_CHUNK, back + 2), LEX_CHUNK // 2)
                break

    def charge(self, units: int) -> None:
        """Count ``units`` of work against the budget (:mod:`.budget`); over it, the
        run ends with the budget's error."""
        self.blocks += units
        if self.blocks > self.max_blocks:
            raise self._budget_error(self.line_no)
        if self.blocks >= self._next_check:
            self._next_check = self.blocks + CHECK_UNITS
            if self.check is not None:
                self.check()

    def _budget_error(self, line: int) -> GCodeError:
        """The budget ran out at ``line``: named at the loop or subroutine last jumped
        back to (the one that keeps the program running), beside the line reached."""
        where, at = self._back_to if self._back_to is not None else (self.src.name, line)
        hint = budget_hint(self.max_blocks)
        if self._back_to is not None:
            hint += f"; the last jump back was to this line (reached line {line})"
        return GCodeError(hint, where, at)

    def _end_of_file(self) -> None:
        """The end of the main program's file without M2/M30."""
        unfinished = self.flow.open_block()
        if unfinished is not None:
            raise GCodeError(f"file ended {unfinished}", self.main.name, self.line_no)
        if self.strict:
            raise GCodeError(
                "File ended with no percent sign"
                if self._percent
                else "File ended with no percent sign or program end",
                self.source,
                self.line_no,
            )
        if self._percent:
            self.warn(GCodeWarning("file ended with no closing '%'", self.source, self.line_no))
        else:
            self.warn(
                GCodeWarning(
                    "file ended with no program end (M2 or M30)", self.source, self.line_no
                )
            )

    def _go(self, jump: Jump) -> None:
        """Read next where control flow says."""
        src = self.sources[jump.source]
        self.src = src
        assert jump.mark is not None
        if jump.mark.line <= self.line_no or src is not self.main:
            self._back_to = (src.name, jump.mark.line)
        src.seek(jump.mark)

    def _find_subroutine(self, name: str) -> tuple[Path, str] | None:
        """``name.ngc`` in the program's own folder, then along the subroutine path: the
        file and the name messages give it. A name is a file name, never a path: one
        with a separator or ``..``, or whose file (through any link) lies outside its
        folder, is looked up nowhere, so it answers as a missing one does."""
        file = f"{name}.ngc"
        if len(file.encode("utf-8", "surrogateescape")) > MAX_FILE_NAME:
            raise GCodeError(
                f"subroutine name o<{name}> is too long: a subroutine file's name "
                f"(the name and .ngc) is at most {MAX_FILE_NAME} bytes",
                self.src.name,
                self.line_no,
            )
        if "/" in name or "\\" in name or "\0" in name or name in (".", ".."):
            return None
        folders = [self.main.folder] if self.main.folder is not None else []
        for folder in [*folders, *self.subroutine_path]:
            try:
                home = Path(folder).resolve()
                candidate = (home / file).resolve()
                found = candidate.parent == home and candidate.is_file()
            except OSError:  # (an unreadable folder, a loop of links)
                found = False
            if found:
                return candidate, file
        return None

    # -- one line the full way ------------------------------------------------------

    def _full(self, text: bytes, k: int, line_no: int) -> Jump | None:
        seen = self._read.get(text)
        if seen is None:
            raw = text.decode("utf-8", "replace").rstrip("\r\n")
            if len(text.rstrip(b"\r\n")) > MAX_LINE:  # counted in bytes, as LinuxCNC counts
                raise self.reader.error(
                    f"Command too long (over {MAX_LINE} characters)", line_no, MAX_LINE + 1
                )
            if raw.lstrip().startswith("%"):
                return self._percent_line(raw, line_no)
            read = self.reader.read(raw, line_no)
            if len(self._read) >= PARSED_KEPT:
                self._read.clear()
            self._read[text] = read if read is not None else False
        elif seen is False:
            return None
        else:
            read = Line(seen.code, seen.comment, seen.raw, line_no)
        if read is None:
            return None
        self._started = True
        code = read.code
        if self.flow.skipping is not None and not _may_be_oword(code):
            return None
        stmt = self._parsed.get(code)
        if stmt is None:
            try:
                stmt = parse(code)
            except ExprError as exc:
                raise GCodeError(
                    exc.message, self.src.name, line_no, read.column(exc.pos)
                ) from None
            if len(self._parsed) >= PARSED_KEPT:
                self._parsed.clear()
            self._parsed[code] = stmt
        if text not in self._plans and read.comment is None:
            if len(self._plans) >= PARSED_KEPT:
                self._plans.clear()
            self._plans[text] = plan_of(self, stmt)
        ow = stmt.oword
        if ow is not None and (ow.kind != "m99" or self.flow.call_level):
            return self._control(stmt, read, k)
        if self.flow.skipping is not None:
            return None
        block, assigns = self._evaluate(stmt, read)
        for target, value in assigns:
            self.params.assign(target, value)
        if block.words or block.gcodes or block.mcodes or read.comment is not None:
            self.execute(block)  # (a line of assignments alone does nothing more)
        if self.main_loop:
            self.main_loop = False
            return Jump(self._key(self.main), Mark(0, 1))
        return None

    def _percent_line(self, raw: str, line_no: int) -> Jump | None:
        """A line starting with '%': alone, it opens the program on the first line or
        closes one opened so; with anything beside it, it is LinuxCNC's bad character."""
        if raw.strip(" \t") != "%":
            raise self.reader.error("Bad character '%' used", line_no, raw.index("%") + 1)
        if self._percent is None and not self._started:
            self._percent = True
            return None
        if self._percent:
            unfinished = self.flow.open_block()
            if unfinished is not None:
                raise self.reader.error(f"program closed with '%' {unfinished}", line_no)
            self.ended = True
            return None
        raise self.reader.error(
            "'%' is only allowed on the first line and to close a program opened with it",
            line_no,
            raw.index("%") + 1,
        )

    def _error(self, read: Line, message: str, pos: int | None) -> GCodeError:
        return GCodeError(message, self.src.name, read.line, read.column(pos))

    def _value(self, node, read: Line) -> float:
        if node.const is not None:
            return node.const
        try:
            return node.fn(self.params)
        except ExprError as exc:
            raise self._error(read, exc.message, exc.pos) from None

    # -- control flow -----------------------------------------------------------------

    def _control(self, stmt: Statement, read: Line, k: int) -> Jump | None:
        ow = stmt.oword
        assert ow is not None
        flow = self.flow
        kind = ow.kind
        if kind == "m98":
            if flow.skipping is not None or flow.defining:
                return None
            block, _ = self._evaluate(stmt, read)
            if "p" not in block.words:
                raise self._error(read, "Found 'm98' code with no P-word", ow.pos)
            try:  # (L, an integer word, was read as one with the block)
                label = str(integer(block.words["p"], None))
            except ExprError as exc:
                raise self.error(block, exc.message, "p") from None
            if "e" in block.words:
                raise self.error(block, "E word with no G70, G76, M66, M67 or M68 to use it", "E")
        elif kind == "m99":
            label = flow.frames[-1].name
        elif isinstance(ow.label, str):
            label = ow.label
        else:
            try:
                label = str(integer(self._value(ow.label, read), None))
            except ExprError as exc:
                raise self._error(read, exc.message, ow.pos + 1) from None
        name = flow.scoped(kind, label)
        here = (self._key(self.src), self.src.mark(k))
        after = Jump(here[0], self.src.after(k))
        if kind in ("sub", "fanuc") and flow.defining:
            raise self._error(read, "Nested subroutine definition", ow.pos)
        if flow.ignores(kind, name):
            return None
        value = None
        self.params.lenient = flow.defining
        try:
            if kind in ("endsub", "return"):
                if ow.value is not None:
                    flow.return_value = self._value(ow.value, read)
                    flow.value_returned = True
                else:
                    flow.return_value = 0.0
                    flow.value_returned = False
            elif ow.value is not None:
                value = self._value(ow.value, read)
        finally:
            self.params.lenient = False
        try:
            if kind == "call":
                args = [self._value(a, read) for a in ow.args]
                self.params.enter(args)
                self.into_call()
                jump = flow.call(name, "o", here, after, self.move_line)
            elif kind == "m98":
                count = int(block.words.get("l", 1))
                if "l" in block.words and count == 0:
                    return None
                if "l" in block.words and flow.m98_repeats(count):
                    after = Jump(here[0], here[1])
                self.params.enter(None)
                self.into_call()
                jump = flow.call(name, "m98", here, after, self.move_line)
            else:
                was = flow.call_level
                jump = flow.step(kind, name, value, here, after)
                if flow.call_level < was:
                    self.params.leave()
                    self.out_of_call(read)
                self.params.lenient = flow.defining
                return jump
        except FlowError as exc:
            raise self._error(read, str(exc), ow.pos) from None
        if jump.open is not None:
            return self._subroutine_file(jump.open)
        return jump

    def _subroutine_file(self, name: str) -> Jump | None:
        """Where a call of a subroutine not yet defined goes: the start of its file,
        when there is one; else None, and the rest of this file is searched."""
        found = self._find_subroutine(name)
        if found is None:
            return None
        path, key = found  # named by its file name: messages never show a folder
        if self.sources.get(key) is self.main:
            key = f"{key} (subroutine file)"  # the program itself has that name
        if key not in self.sources:
            self.sources[key] = FileSource(path, key)
        return Jump(key, Mark(0, 1))

    def out_of_call(self, read: Line) -> None:
        """A subroutine returned: the modes an M73 in it saved come back."""
        context = self.contexts.pop()
        if context is not None and context[1]:
            self._restore(Block(read), context[0])

    def into_call(self) -> None:
        """A subroutine is entered: its frame holds no saved modes yet."""
        self.contexts.append(None)

    _MODES = (
        "plane", "absolute", "arc_absolute", "inverse_time", "feed", "speed", "css",
        "retract_r", "path", "diameter_mode", "spindle", "mist", "flood",
    )  # fmt: skip
    """What M70/M73 save and M72 restores, beside the units and the coordinate system
    (LinuxCNC's modal state but the tool offset and cutter compensation)."""

    def _modes(self) -> dict:
        state = {name: getattr(self, name) for name in self._MODES}
        state["scale"] = self.scale
        state["cs"] = self.cs
        return state

    def _restore(self, block: Block, state: dict) -> None:
        """M72 (or the return from an M73 subroutine): the saved modes back, the units
        first (so that the feed is restored in them), as LinuxCNC restores them."""
        self._units(block, state["scale"] != 1.0)
        if state["cs"] != self.cs:
            self._coordinate_system(block, _COORDINATE_SYSTEMS[state["cs"]])
        line, here = self.move_line, self.machine()
        if state["speed"] != self.speed:
            self.emit(Event(line, here, "spindle_speed", state["speed"]))
        if state["spindle"] != self.spindle:
            self.emit(Event(line, here, "spindle", state["spindle"]))
        if (state["mist"], state["flood"]) != (self.mist, self.flood):
            if state["mist"]:
                self.emit(Event(line, here, "coolant", "mist"))
            if state["flood"]:
                self.emit(Event(line, here, "coolant", "flood"))
            if not (state["mist"] or state["flood"]):
                self.emit(Event(line, here, "coolant", "off"))
        for name in self._MODES:
            setattr(self, name, state[name])

    # -- evaluation -------------------------------------------------------------------

    def _evaluate(self, stmt: Statement, read: Line) -> tuple[Block, list]:
        """The block of a statement: each word's value computed and checked in the order
        the words stand (LinuxCNC reads and checks them left to right), and the
        parameter assignments, to be stored once the whole line has been read."""
        block = Block(read)
        words = block.words
        pos = block.pos
        assigns: list[tuple[int | str, float]] = []
        for item in stmt.items:
            if type(item) is Assign:
                target = item.target
                if isinstance(target, str):
                    try:
                        self.params.check_named(target, item.pos)
                    except ExprError as exc:
                        raise self._error(read, exc.message, exc.pos) from None
                    key: int | str = target
                else:
                    index = self._value(target, read)
                    try:
                        key = integer(index, item.pos + 1)
                        self.params.check_numbered(key, item.pos + 1)
                    except ExprError as exc:
                        raise self._error(read, exc.message, exc.pos) from None
                assigns.append((key, self._value(item.node, read)))
                continue
            assert type(item) is Word
            letter = item.letter
            v = item.node.const
            if v is None:
                v = self._value(item.node, read)
            pos.setdefault(letter, []).append(item.pos)
            if letter == "g":
                self._read_g(block, v, item.pos)
                continue
            if letter == "m":
                self._read_m(block, v, item.pos)
                continue
            if letter in words:
                raise self._error(read, f"Multiple {letter} words on one line", item.pos)
            if letter in "uvw":
                raise self._error(
                    read, f"axis {letter.upper()} is not supported (axes: X Y Z A B C)", item.pos
                )
            if letter == "f" and v < 0:
                raise self._error(read, "Negative f word used", item.pos)
            if letter == "s" and v < 0:
                raise self._error(read, "Negative spindle speed used", item.pos)
            if letter in "thl$":
                v = float(self._integer(read, v, item.pos))
                if letter == "t" and v < 0:
                    raise self._error(read, "Negative tool id used", item.pos)
                if letter == "h" and v < -1:
                    raise self._error(read, "Negative h word used", item.pos)
                if letter == "l" and v < 0:
                    raise self._error(read, "Negative l word used", item.pos)
                if letter == "$" and v not in (0.0, -1.0):
                    raise self._error(
                        read, "Invalid spindle ($) number: this machine has one", item.pos
                    )
            if letter == "x" and self.diameter_mode:
                v /= 2.0
            words[letter] = v
        return block, assigns

    def _integer(self, read: Line, v: float, at: int) -> int:
        try:
            return integer(v, at)
        except ExprError as exc:
            raise self._error(read, exc.message, at) from None

    def _read_g(self, block: Block, v: float, at: int) -> None:
        """LinuxCNC's read_g: G numbers to tenths, known codes, one per modal group."""
        tenths = v * 10.0
        code = math.floor(tenths)
        if tenths - code > 0.999:
            code = math.ceil(tenths)
        elif tenths - code > 0.001:
            raise self._error(block.read, "G-code out of range", at)
        code = int(code)
        if code > 999:
            raise self._error(block.read, "G-code out of range", at)
        if code < 0:
            raise self._error(block.read, "Negative g code used", at)
        group = G_GROUP.get(code)
        if group is None:
            raise self._error(block.read, f"Unknown g code used: {g_name(code)}", at)
        block.gcodes.append(code)
        modes = block.g_modes
        if code == 800 and group in modes:
            return
        if group in modes and modes[group] != 800:
            raise self._error(block.read, "Two g codes used from same modal group", at)
        modes[group] = code

    def _read_m(self, block: Block, v: float, at: int) -> None:
        """LinuxCNC's read_m: integer codes, one per modal group; unknown ones pass as
        events with a warning unless ``strict``."""
        m = self._integer(block.read, v, at)
        if m < 0:
            raise self._error(block.read, "Negative m code used", at)
        if m > 199 and self.strict:
            raise self._error(block.read, f"M-code greater than 199: M{m}", at)
        block.mcodes.append(m)
        group = M_GROUP.get(m)
        if group is None:
            if m == 98:  # a call: the control-flow machine took the line
                return
            if self.strict:
                raise self._error(block.read, f"Unknown m code used: M{m}", at)
            return
        modes = block.m_modes
        if group in modes and not (group == 8 and {modes[group], m} == {7, 8}):
            raise self._error(block.read, "Two m codes used from same modal group", at)
        modes[group] = m

    # -- errors ---------------------------------------------------------------------

    def error(
        self, block: Block, message: str, letter: str | None = None, nth: int = 1
    ) -> GCodeError:
        """A GCodeError at ``block``'s line, at the column of word ``letter`` if given."""
        col = None
        if letter is not None:
            where = block.pos.get(letter.lower())
            if where and len(where) >= nth:
                col = block.read.column(where[nth - 1])
        return GCodeError(message, self.src.name, block.line, col)

    def emit(self, move: Move) -> None:
        """One canonical move out (through cutter compensation's queue when it is on)."""
        self.comp.emit(move)

    def _g_error(self, block: Block, code: int, message: str) -> GCodeError:
        nth = block.gcodes.index(code) + 1
        return self.error(block, message, "G", nth)

    # -- the fast lane ----------------------------------------------------------------

    def _fast_lane(self, g: int, v: list[float], line: int) -> Move | None:
        """The move of a plain motion line, or None to send the line the full way.

        ``g`` is its G word's digit (−1: none), ``v`` its X Y Z A B C I J F (NaN where
        absent). Only the happy path is handled here, and no state changes before the
        move is known to be good, so the full path can redo the line from scratch.
        """
        x, y, z, a, b, c, i, j, f = v
        if x != x and y != y and z != z and a != a and b != b and c != c:  # NaN: absent
            if i == i or j == j or g >= 0:
                return None
            self.feed = f  # the line is F alone
            return _NOTHING
        motion = self.motion if g < 0 else g * 10
        if motion is None or motion > 30:
            return None
        feed = self.feed if f != f else f
        t = list(self.p)
        if self.absolute:  # unrolled: a loop over the six made parse_file 16 % slower
            if x == x:
                t[0] = x
            if y == y:
                t[1] = y
            if z == z:
                t[2] = z
            if a == a:
                t[3] = a
            if b == b:
                t[4] = b
            if c == c:
                t[5] = c
        else:
            for k in range(6):
                if v[k] == v[k]:
                    t[k] += v[k]
        if motion < 20:
            if i == i or j == j:
                return None
            if motion == 0:
                move: Move = Rapid(line, self.machine(t), self.path)
            elif feed <= 0:
                return None
            else:
                move = Feed(line, self.machine(t), feed * self.scale, None, self.path)
        else:
            if self.plane != 170 or (i != i and j != j) or feed <= 0:
                return None
            p = self.p
            ci = i if i == i else 0.0
            cj = j if j == j else 0.0
            center = (ci, cj) if self.arc_absolute else (p[0] + ci, p[1] + cj)
            try:
                arcs.center_from_offsets(
                    (p[0], p[1]), (t[0], t[1]), center, self.scale != 1.0, "XY"
                )
            except arcs.ArcError:
                return None
            cm = self.machine([center[0], center[1], p[2], 0.0, 0.0, 0.0])
            move = Arc(
                line,
                self.machine(t),
                feed * self.scale,
                None,
                self.path,
                (cm[0], cm[1], cm[2]),
                "XY",
                "cw" if motion == 20 else "ccw",
                1,
            )
        self.feed = feed
        self.p = t
        self.motion = motion
        if self.cycle:
            self.cycle.clear()
        return move

    # -- the full block ------------------------------------------------------------

    def execute(self, block: Block) -> None:
        """Check one block as a whole and execute it in LinuxCNC's order."""
        w = block.words
        modes = block.g_modes
        for nth, code in enumerate(block.gcodes, 1):
            reason = G_REFUSED.get(code)
            if reason is not None:
                raise self.error(block, f"{g_name(code)}: {reason}", "G", nth)
        motion = modes.get(1)
        group0 = modes.get(0)
        self._check_block(block, modes, motion, group0)
        line = self.move_line
        here = self.machine
        emit = self.emit
        mmodes = block.m_modes
        self._comment(block)
        if 5 in modes:
            self._feed_mode(modes[5])
        if "f" in w and not self.inverse_time:
            self.feed = w["f"]
        if "s" in w:
            self.speed = w["s"]
            emit(Event(line, here(), "spindle_speed", w["s"]))
        if "t" in w:
            self._select_tool(block)
        self._m_codes(block, mmodes)
        if group0 == 40:
            p = w.get("p")
            if p is None or p < 0:
                raise self.error(
                    block,
                    "Dwell time missing with g4"
                    if p is None
                    else "Negative dwell time (P) with G4",
                    "G",
                )
            emit(Dwell(line, here(), p))
        if 2 in modes:
            if self.comp.side is not None and modes[2] != self.plane:
                raise self.error(
                    block, "Cannot change planes with cutter radius compensation on", "G"
                )
            self.plane = modes[2]
        if 6 in modes:
            self._units(block, modes[6] == 200)
        if 15 in modes:
            self.diameter_mode = modes[15] == 70
        if 14 in modes:
            self._spindle_mode(block, modes[14])
        if 7 in modes:
            self.comp.set_mode(block, modes[7])
        if 8 in modes:
            self._tool_length_offset(block, modes[8])
        if 12 in modes:
            self._coordinate_system(block, modes[12])
        if 13 in modes:
            self.path = self._path_control(block, modes[13])
        if 3 in modes:
            self.absolute = modes[3] == 900
        if 4 in modes:
            self.arc_absolute = modes[4] == 901
        if 10 in modes:
            self.retract_r = modes[10] == 990
        if group0 == 53:
            self.curves.end(block)
        elif group0 is not None and group0 not in (40, 530):
            self._group0(block, group0)
        if 16 in modes:
            self._g92_applied(modes[16])
        if motion is not None or self._moves_modally(block, group0):
            self._motion(block, motion, group0 == 530)
        if mmodes.get(6) is not None and self.physical is not None:
            self._resync()
        stop = mmodes.get(4)
        if stop is not None:
            if stop in (2, 30):
                self.comp.end_program()
                self._program_end()
                emit(Event(line, here(), "program_end", f"M{stop}"))
                self.ended = True
            elif stop == 99:
                self.main_loop = True
            else:
                emit(Event(line, here(), _STOP_EVENTS[stop], f"M{stop}"))

    def _moves_modally(self, block: Block, group0: int | None) -> bool:
        """Whether a block without a motion code moves in the modal motion (LinuxCNC's
        enhance_block): axis words not taken by a group-0 code or by G43.1 (G43.2's axis
        words move too, where a motion mode is active), or I/J/K alone in arc mode."""
        w = block.words
        if group0 in AXIS_GROUP0:
            return False
        tlo = block.g_modes.get(8)
        if _has_axes(w):
            return not (tlo == 431 or (tlo == 432 and self.motion is None))
        return self.motion in MOTION_ARC and any(k in w for k in "ijk")

    def _resync(self) -> None:
        """After a tool change LinuxCNC reads the current point back from the machine:
        where the tool is (after G40 the programmed point was taken), in the tool offset
        now in force."""
        assert self.physical is not None
        end, tlo = self.physical
        self.physical = None
        p = self._from_machine(end)
        s = self.scale
        dx, dy = (tlo[0] - self.tlo[0]) / s, (tlo[1] - self.tlo[1]) / s
        if self.rotation:
            c, sn = self._rot
            dx, dy = c * dx + sn * dy, -sn * dx + c * dy
        p[0] += dx
        p[1] += dy
        p[2] += (tlo[2] - self.tlo[2]) / s
        self.p = p

    def _check_block(
        self, block: Block, modes: dict[int, int], motion: int | None, group0: int | None
    ) -> None:
        """LinuxCNC's whole-block checks: words that no code in the block can use."""
        w = block.words
        m = block.m_modes
        uses_axes_g0 = group0 in AXIS_GROUP0
        polar = "@" in w or "^" in w
        if uses_axes_g0 and motion is not None and motion != 800 and _has_axes(w):
            raise self.error(block, "Cannot use two g codes that both use axis values", "G")
        if group0 == 530:
            if (motion if motion is not None else self.motion) not in (0, 10):
                raise self.error(block, "Must use g0 or g1 with g53", "G")
            if not self.absolute and modes.get(3) != 900:
                raise self.error(block, "Cannot use g53 incremental", "G")
            if polar:
                raise self.error(
                    block, "Cannot use polar coordinates with G53", "@" if "@" in w else "^"
                )
        if motion == 800 and _has_axes(w) and not uses_axes_g0:
            raise self.error(block, "Cannot use axis values with g80", _first_axis(w))
        if polar:
            if self.plane != 170:
                raise self.error(
                    block,
                    "Cannot use polar coordinate except in G17 plane",
                    "@" if "@" in w else "^",
                )
            if "x" in w:
                raise self.error(block, "Cannot specify both polar coordinate and X word", "x")
            if "y" in w:
                raise self.error(block, "Cannot specify both polar coordinate and Y word", "y")
        active = motion if motion is not None else self.motion
        if uses_axes_g0:
            active = None
        arc = active in MOTION_ARC
        cycle = active in CYCLES
        spline = active in SPLINES or modes.get(0) == 53 or active == 52
        tlo = modes.get(8)
        g10 = group0 == 100
        for letter in "ijk":
            if letter in w and not (arc or spline or g10 or (letter == "k" and active == 330)):
                raise self.error(block, f"{letter.upper()} word with no G2 or G3 to use it", letter)
        if "r" in w and not (arc or cycle or g10 or 19 in block.mcodes):
            raise self.error(block, "R word with no g code that uses it", "R")
        if "p" in w and not (
            arc
            or spline
            or group0 in (40, 100)
            or modes.get(13) == 640
            or active in (820, 860, 890, 740, 840)
            or 4 in m
            or 5 in m
            or 19 in block.mcodes
            or 9 in m
            or any(c in USER_M for c in block.mcodes)
            or 98 in block.mcodes
        ):
            raise self.error(
                block, "P word with no G2, G3, G4, G10, G64, G82 or G89 to use it", "P"
            )
        if "q" in w and not (
            active in (730, 830)
            or spline
            or modes.get(13) == 640
            or 61 in block.mcodes
            or 66 in block.mcodes
            or g10
            or any(c in (19, 66, 67, 68) or c in USER_M for c in block.mcodes)
        ):
            raise self.error(block, "Q word with no G64, G73, G83 or M61 to use it", "Q")
        if "l" in w and not (
            cycle
            or g10
            or spline
            or 98 in block.mcodes
            or modes.get(7) in (411, 421)
            or 66 in block.mcodes
        ):
            raise self.error(block, "L word with no canned cycle or g10 to use it", "L")
        if "h" in w and tlo not in (430, 432):
            raise self.error(block, "H word with no G43 to use it", "H")
        if "d" in w and modes.get(7) not in (410, 420, 411, 421) and modes.get(14) != 960:
            raise self.error(block, "D word with no G41, G41.1, G42, G42.1 to use it", "D")
        if "e" in w and not any(c in (66, 67, 68) for c in block.mcodes):
            raise self.error(block, "E word with no G70, G76, M66, M67 or M68 to use it", "E")
        if (
            motion is not None
            and motion not in (0, 10, 20, 30, 52, 800)
            and not _has_axes(w)
            and not uses_axes_g0
        ):
            raise self.error(block, "All axes missing with motion code", "G")
        if polar and motion is None and self.motion is None:
            raise self.error(
                block, "Polar coordinates can only be used for motion", "@" if "@" in w else "^"
            )

    # -- comments, feed, spindle, tools -----------------------------------------------

    def _comment(self, block: Block) -> None:
        text = block.read.comment
        if text is None:
            return
        head = text.lstrip()
        lower = head.lower()
        line = self.move_line
        if lower.startswith("msg,"):
            self.emit(Event(line, self.machine(), "message", head[4:]))
        elif lower.startswith("debug,"):
            if self.params.values[DEBUG_FLAG] > 0.0:
                self.emit(Event(line, self.machine(), "debug", self._expand(head[6:], block)))
        elif lower.startswith("print,"):
            self.warn(
                GCodeWarning(f"PRINT: {self._expand(head[6:], block)}", self.src.name, block.line)
            )
        elif lower.startswith("log,"):
            self.warn(
                GCodeWarning(f"LOG: {self._expand(head[4:], block)}", self.src.name, block.line)
            )
        elif lower.startswith(("logopen,", "logappend,", "logclose", "probeopen", "probeclose")):
            self.warn(
                GCodeWarning(
                    f"({head.split(',')[0].upper()}) does not write files here: LOG lines become "
                    "warnings",
                    self.src.name,
                    block.line,
                )
            )
        elif lower.startswith("abort,"):
            raise GCodeError(self._expand(head[6:], block), self.src.name, block.line)

    def _expand(self, text: str, block: Block) -> str:
        """LinuxCNC's comment parameters: ``#n``, ``#<name>`` (``######`` when unknown),
        printed with ``%f`` unless ``%d``, ``%f`` or ``%.Nf`` came before."""
        out: list[str] = []
        fmt = "{:f}"
        i = 0
        n = len(text)
        while i < n:
            ch = text[i]
            if ch == "%":
                rest = text[i + 1 : i + 4]
                if rest[:1] == "d":
                    fmt, i = "{:.0f}", i + 2
                elif rest[:1] == "f":
                    fmt, i = "{:.4f}", i + 2
                elif rest[:1] == "." and rest[1:2] in DIGITS and rest[2:3] == "f":
                    fmt, i = "{:." + rest[1] + "f}", i + 4
                else:
                    out.append("%")
                    i += 1
                continue
            if ch != "#":
                out.append(ch)
                i += 1
                continue
            i += 1
            value: float | None = None
            if i < n and text[i] in DIGITS:
                j = i
                while j < n and text[j] in DIGITS:
                    j += 1
                number = int(text[i:j])
                i = j
                if 0 < number < self.params.size:
                    value = self.params.numbered(number)
            elif i < n and text[i] == "<":
                j = text.find(">", i)
                if j < 0:
                    raise self.error(block, "Named parameter not terminated")
                name = "".join(text[i + 1 : j].split()).lower()
                i = j + 1
                if self.params.exists(name):
                    value = self.params.named(name)
            else:
                out.append("#")
                continue
            if value is None:
                out.append("######")
            else:
                out.append(fmt.format(0.0 if abs(value) < 1e-4 else value))
        return "".join(out)

    def _spindle_mode(self, block: Block, code: int) -> None:
        """G96 (constant surface speed, S in surface units per minute) and G97 (rpm):
        the spindle's business; the speeds pass through as events."""
        css = code == 960
        if css and not self.css:
            self.warn(
                GCodeWarning(
                    "G96 constant surface speed passes through as an event: the spindle drive "
                    "must vary its speed; the motion here does not depend on it",
                    self.src.name,
                    block.line,
                )
            )
        self.css = css
        self.emit(Event(self.move_line, self.machine(), "spindle_mode", "css" if css else "rpm"))

    def _feed_mode(self, code: int) -> None:
        inverse = code == 930
        if self.inverse_time and not inverse:
            self.feed = 0.0  # LinuxCNC: leaving G93 needs a new F
        self.inverse_time = inverse

    def _tool(self, block: Block, number: int, letter: str) -> Tool:
        tool = self.tools.find(number)
        if tool is None:
            raise self.error(block, f"Requested tool {number} not found in the tool table", letter)
        if not self.tools.known and number not in (0, *self._unlisted):
            self._unlisted.add(number)
            self.warn(
                GCodeWarning(
                    f"no tool table given: tool {number} is taken with zero length and "
                    "diameter (give --tool-table)",
                    self.src.name,
                    block.line,
                )
            )
        return tool

    def _select_tool(self, block: Block) -> None:
        number = int(block.words["t"])
        self._tool(block, number, "T")
        self.selected = number
        self.emit(Event(self.move_line, self.machine(), "tool_select", number))

    def _m_codes(self, block: Block, mmodes: dict[int, int]) -> None:
        here = self.machine
        line = self.move_line
        emit = self.emit
        io = mmodes.get(5)
        if io is not None:
            if io == 66:
                self.params.values[5399] = -1.0 if block.words.get("q", 0) > 0 else 0.0
                self.warn(
                    GCodeWarning(
                        "M66 reads no input here: #5399 is set as if it timed out"
                        if block.words.get("q", 0) > 0
                        else "M66 reads no input here: #5399 is 0",
                        self.src.name,
                        block.line,
                    )
                )
            emit(Event(line, here(), "io", f"M{io}"))
        change = mmodes.get(6)
        if change == 6:
            if self.selected is None:  # LinuxCNC changes to tool 0 (the empty spindle)
                self.selected = 0
                self.warn(
                    GCodeWarning(
                        "M6 with no tool prepared (no T word before it): changing to tool 0",
                        self.src.name,
                        block.line,
                    )
                )
            if self.comp.side is not None:
                raise self.error(
                    block, "Cannot change tools with cutter radius compensation on", "M"
                )
            self.current_tool = self.selected
            self.spindle_tool = self._tool(block, self.selected, "M")
            if self.spindle != "off":
                self.spindle = "off"
                emit(Event(line, here(), "spindle", "off"))
            emit(Event(line, here(), "tool_change", self.current_tool))
        elif change == 61:
            if "q" not in block.words:
                raise self.error(block, "Q word missing with M61", "M")
            q = block.words["q"]
            if q != int(q) or q < 0:
                raise self.error(block, "Invalid tool number (Q) with M61", "Q")
            number = int(q)
            self.spindle_tool = self._tool(block, number, "Q")
            self.current_tool = number
            emit(Event(line, here(), "set_tool", number))
        spindle = mmodes.get(7)
        if spindle in (3, 4, 5):
            self.spindle = {3: "cw", 4: "ccw", 5: "off"}[spindle]
            emit(Event(line, here(), "spindle", self.spindle))
        elif spindle == 19:
            emit(Event(line, here(), "spindle_orient", block.words.get("r", 0.0)))
        elif spindle in (70, 73):
            self.contexts[-1] = (self._modes(), spindle == 73 and self.flow.call_level > 0)
            if spindle == 73 and self.flow.call_level == 0:
                self.warn(
                    GCodeWarning(
                        "M73 at top level: nothing to return to; storing context anyway",
                        self.src.name,
                        block.line,
                    )
                )
        elif spindle == 71:
            self.contexts[-1] = None
        elif spindle == 72:
            context = self.contexts[-1]
            if context is None:
                raise self.error(
                    block, "Cannot restore context from invalid stack frame - missing M70/M73?", "M"
                )
            self._restore(block, context[0])
        for m in (7, 8, 9):  # M7 and M8 may share a line: mist, then flood
            if m in block.mcodes:
                self.mist = m == 7 or (self.mist and m == 8)
                self.flood = m == 8 or (self.flood and m == 7)
                if m == 9:
                    self.mist = self.flood = False
                emit(Event(line, here(), "coolant", {7: "mist", 8: "flood", 9: "off"}[m]))
        override = mmodes.get(9)
        if override is not None:
            emit(Event(line, here(), "override", f"M{override}"))
        for nth, m in enumerate(block.mcodes, 1):
            if m in M_GROUP or m == 98:
                continue
            self.warn(
                GCodeWarning(
                    f"unknown M-code M{m} passed through as an event",
                    self.src.name,
                    block.line,
                    self.error(block, "", "M", nth).column,
                )
            )
            emit(Event(line, here(), "mcode", m))

    def _tool_length_offset(self, block: Block, code: int) -> None:
        """G43 (H, or the tool in the spindle), G43.1 (given), G43.2 (added), G49 (none)."""
        if self.comp.side is not None:
            raise self.error(
                block, "Cannot change tool offset with cutter radius compensation on", "G"
            )
        w = block.words
        s = self.scale
        new = list(self.tlo)
        number: int | None = None  # the tool whose offset is now in use
        if code == 490:
            new = [0.0, 0.0, 0.0]
        elif code == 430:
            tool = self._tool(block, int(w["h"]), "H") if "h" in w else self.spindle_tool
            new = self._offset_of(block, tool)
            number = tool.number
        elif code == 431:
            for k, letter in enumerate("xyz"):
                if letter in w:
                    new[k] = w[letter] * s
            self._no_rotary_offset(block)
        else:  # 432
            axes = any(letter in w for letter in "xyzabc")
            if "h" in w and axes:
                raise self.error(block, "G43.2: Can not have both H and axis words", "H")
            if "h" not in w and not axes:
                raise self.error(block, "G43.2: No axes specified and H word missing", "G")
            if "h" in w:
                add = self._offset_of(block, self._tool(block, int(w["h"]), "H"))
            else:
                self._no_rotary_offset(block)
                add = [w.get(letter, 0.0) * s for letter in "xyz"]
            new = [new[k] + add[k] for k in range(3)]
        old = self.tlo
        dx, dy = (old[0] - new[0]) / s, (old[1] - new[1]) / s
        if self.rotation:
            c, sn = self._rot
            dx, dy = c * dx + sn * dy, -sn * dx + c * dy
        self.p[0] += dx
        self.p[1] += dy
        self.p[2] += (old[2] - new[2]) / s
        self.tlo = new
        value = {"tool": number, "offset": list(new)}
        self.emit(Event(self.move_line, self.machine(), "tool_offset", value))

    def _offset_of(self, block: Block, tool: Tool) -> list[float]:
        if any(tool.offset[3:]):
            raise self.error(
                block,
                f"tool {tool.number} has an A/B/C offset in the table: rotary tool offsets "
                "are not supported",
                "G",
            )
        return list(tool.offset[:3])

    def _no_rotary_offset(self, block: Block) -> None:
        for letter in "abc":
            if letter in block.words:
                raise self.error(block, "rotary tool offsets (A B C) are not supported", letter)

    def _units(self, block: Block, inches: bool) -> None:
        scale = UNITS_PER_INCH if inches else 1.0
        if scale != self.scale:
            if self.comp.side is not None:
                raise self.error(block, "Cannot change units with cutter radius compensation", "G")
            machine = self.machine()
            factor = self.scale / scale
            self.feed *= factor
            self.scale = scale
            self.p = self._from_machine(machine)

    def _coordinate_system(self, block: Block, code: int) -> None:
        if self.comp.side is not None:
            raise self.error(
                block, "Cannot change coordinate systems with cutter radius compensation on", "G"
            )
        machine = self.machine()
        self.cs = _COORDINATE_SYSTEMS.index(code)
        self.params.values[5220] = float(self.cs + 1)
        self._load_system()
        self.p = self._from_machine(machine)

    def _program_end(self) -> None:
        """M2/M30 reset what LinuxCNC resets: G54 (its offsets and rotation), G17, G90,
        G94, G1, spindle and coolant off (the parameters persisted say so)."""
        machine = self.machine()
        self.cs = 0
        self.params.values[5220] = 1.0
        self._load_system()
        self.p = self._from_machine(machine)
        self.plane = 170
        self.absolute = True
        self.inverse_time = False
        self.motion = 10
        self.spindle = "off"
        self.mist = self.flood = False

    def _path_control(self, block: Block, code: int) -> PathControl:
        if code == 610:
            return EXACT_PATH
        if code == 611:
            return PathControl("G61.1")
        w = block.words
        p = w.get("p")
        q = w.get("q")
        if (p is not None and p < 0) or (q is not None and q < 0):
            raise self.error(block, "G64 P and Q must not be negative", "G")
        return PathControl(
            "G64", None if p is None else p * self.scale, None if q is None else q * self.scale
        )

    # -- positions -------------------------------------------------------------

    def target(self, block: Block) -> list[float]:
        """Program-coordinate end point of the block's axis words (G90/G91 and polar
        words applied); with cutter compensation on, from the programmed point."""
        w = block.words
        start = self.comp.programmed() or self.p
        p = list(start)
        if self.absolute:
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    p[i] = w[letter]
            if "@" in w or "^" in w:
                self._polar_absolute(block, p)
        else:
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    p[i] += w[letter]
            if "@" in w or "^" in w:
                self._polar_incremental(block, p)
        if not all(abs(v) <= MAX_POSITION for v in self.machine(p)):  # (NaN fails it too)
            raise self.error(
                block,
                f"the end point is past {MAX_POSITION:g} mm (or deg) from the origin",
                _first_axis(w),
            )
        return p

    def _polar_absolute(self, block: Block, p: list[float]) -> None:
        w = block.words
        if "@" in w and "^" in w:
            r, th = w["@"], math.radians(w["^"])
        elif "@" in w:
            self._off_origin(
                block, p, "@", "Must specify angle in polar coordinate if at the origin"
            )
            r, th = w["@"], math.atan2(p[1], p[0])
        else:
            r, th = math.hypot(p[0], p[1]), math.radians(w["^"])
        p[0], p[1] = r * math.cos(th), r * math.sin(th)

    def _off_origin(self, block: Block, p: list[float], word: str, message: str) -> None:
        """LinuxCNC's refusal of a polar word whose angle the XY origin leaves undefined."""
        if p[0] == 0 and p[1] == 0:
            raise self.error(block, message, word)

    def _polar_incremental(self, block: Block, p: list[float]) -> None:
        w = block.words
        if "@" in w:
            self._off_origin(
                block,
                p,
                "@",
                "Incremental motion with polar coordinates is indeterminate when at the origin",
            )
            th = math.atan2(p[1], p[0])
            r = math.hypot(p[0], p[1]) + w["@"]
            p[0], p[1] = r * math.cos(th), r * math.sin(th)
        if "^" in w:
            self._off_origin(
                block,
                p,
                "^",
                "G91 motion with polar coordinates is indeterminate when at the origin",
            )
            th = math.atan2(p[1], p[0]) + math.radians(w["^"])
            r = math.hypot(p[0], p[1])
            p[0], p[1] = r * math.cos(th), r * math.sin(th)

    def straight(self, block: Block, motion: int, target: list[float]) -> None:
        """A G0 or G1 to program point ``target`` (through cutter compensation if on)."""
        if self.comp.side is not None:
            self.comp.straight(block, motion, target)
            return
        self.comp.arc_not_allowed = False
        self.physical = None
        end = self.machine(target)
        if motion == 0:
            move: Move = Rapid(self.move_line, end, self.path)
        else:
            move = Feed(self.move_line, end, *self.rate(block, "g1"), self.path)
        self.p = target
        self.emit(move)

    def rate(self, block: Block, what: str) -> tuple[float | None, float | None]:
        """(feed mm/min, None) under G94, or (None, move time s) under G93."""
        if self.inverse_time:
            f = block.words.get("f")
            if f is None:
                raise self.error(
                    block,
                    f"F word missing with inverse time {what} move",
                    _first_axis(block.words) or "G",
                )
            if f <= 0:
                raise self.error(block, "Inverse time F must be positive", "F")
            return None, 60.0 / f
        if self.feed <= 0:
            raise self.error(
                block, f"Cannot do {what} with zero feed rate", "G" if block.gcodes else None
            )
        return self.feed * self.scale, None

    # -- group 0 ---------------------------------------------------------------

    def _group0(self, block: Block, code: int) -> None:
        w = block.words
        values = self.params.values
        if code in (280, 300):
            if self.comp.side is not None:
                raise self.error(
                    block, "Cannot use G28 or G30 with cutter radius compensation", "G"
                )
            base = 5161 if code == 280 else 5181
            self._home(block, values[base : base + 6])
            return
        if code in (281, 301):
            if self.comp.side is not None:
                raise self.error(
                    block, "Cannot use G28.1 or G30.1 with cutter radius compensation", "G"
                )
            base = 5161 if code == 281 else 5181
            m = self.machine()
            given = [letter in w for letter in _LETTERS]
            for i in range(6):
                if given[i] or not any(given):
                    values[base + i] = m[i] + (self.tlo[i] if i < 3 else 0.0)
            return
        if code == 100:
            self._g10(block)
            return
        if self.comp.side is not None:
            raise self.error(block, "Cannot change axis offsets with cutter radius comp", "G")
        machine = self.machine()
        if code == 920:
            if not _has_axes(w):
                raise self.error(block, "All axes missing with g92", "G")
            cur = self._system_point(machine)
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    self.g92[i] = cur[i] - w[letter] * (self.scale if i < 3 else 1.0)
            self._store_g92(True)
        elif code == 520:
            if not _has_axes(w):
                raise self.error(block, "All axes missing with g52", "G")
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    self.g92[i] = w[letter] * (self.scale if i < 3 else 1.0)
            self._store_g92(True)
        self._update_offset()
        self.p = self._from_machine(machine)

    def _system_point(self, machine: Position) -> list[float]:
        """A machine position in the active system with no G92 offset, in mm (rotation
        undone): what G92 measures its new offset from."""
        x, y = machine[0] - self.g5x[0], machine[1] - self.g5x[1]
        if self.rotation:
            c, sn = self._rot
            x, y = c * x + sn * y, -sn * x + c * y
        return [x, y, *(machine[i] - self.g5x[i] for i in range(2, 6))]

    def _store_g92(self, applied: bool) -> None:
        values = self.params.values
        values[5210] = 1.0 if applied else 0.0
        values[5211:5217] = list(self.g92)

    def _g92_applied(self, code: int) -> None:
        """G92.1 (clear and zero the parameters), G92.2 (clear), G92.3 (restore)."""
        machine = self.machine()
        values = self.params.values
        if code == 921:
            self.g92 = [0.0] * 6
            self._store_g92(False)
        elif code == 922:
            self.g92 = [0.0] * 6
            values[5210] = 0.0
        else:
            self.g92 = list(values[5211:5217])
            values[5210] = 1.0
        self._update_offset()
        self.p = self._from_machine(machine)

    def _home(self, block: Block, stored: list[float]) -> None:
        """G28/G30: rapid to the intermediate point, then to the stored position."""
        w = block.words
        via = self.target(block)
        self.emit(Rapid(self.move_line, self.machine(via), self.path))
        # LinuxCNC replaces the named axes in program coordinates (rotation and all)
        home = self._from_machine([stored[i] - (self.tlo[i] if i < 3 else 0.0) for i in range(6)])
        end = list(via)
        given = [letter in w for letter in _LETTERS]
        for i in range(6):
            if given[i] or not any(given):
                end[i] = home[i]
        self.emit(Rapid(self.move_line, self.machine(end), self.path))
        self.p = end

    def _g10(self, block: Block) -> None:
        w = block.words
        if "l" not in w:
            raise self.error(block, "Line with g10 does not have l1, l10, l11, l2 or l20", "G")
        l_word = int(w["l"])
        if l_word in (1, 10, 11):
            self._g10_tool(block, l_word)
            return
        if l_word not in (2, 20):
            raise self.error(block, "Line with g10 does not have l1, l10, l11, l2 or l20", "L")
        if "p" not in w:
            raise self.error(block, f"P word missing with G10 L{l_word}", "G")
        p = w["p"]
        if p != int(p):
            raise self.error(block, f"P value not an integer with G10 L{l_word}", "P")
        if not 0 <= p <= 9:
            raise self.error(block, f"P value out of range (0-9) with G10 L{l_word}", "P")
        if "i" in w or "j" in w:
            raise self.error(block, "I J words not allowed with G10 L2", "I" if "i" in w else "J")
        index = self.cs if p == 0 else int(p) - 1
        if self.comp.side is not None and index == self.cs:
            raise self.error(
                block,
                "Cannot change the active coordinate system with cutter radius compensation on",
                "G",
            )
        if "r" in w and l_word == 20:
            raise self.error(block, "R not allowed in G10 L20", "R")
        machine = self.machine()
        values = self.params.values
        base = 5221 + 20 * index
        if "r" in w:
            values[base + 9] = w["r"]
        if l_word == 2:
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    values[base + i] = w[letter] * (self.scale if i < 3 else 1.0)
        else:
            r = values[base + 9]
            c, sn = math.cos(math.radians(r)), math.sin(math.radians(r))
            # the current point of system `index` (its G92 offset kept) must become the words
            here = list(machine)
            want = [
                (w[letter] * (self.scale if i < 3 else 1.0) if letter in w else None)
                for i, letter in enumerate(_LETTERS)
            ]
            cur = self._point_in(index, machine)
            for i in range(6):
                if want[i] is None:
                    want[i] = cur[i]
            # machine = R·(want + g92) + g5x  →  g5x = machine − R·(want + g92)
            gx, gy = want[0] + self.g92[0], want[1] + self.g92[1]
            new_x = here[0] - (c * gx - sn * gy)
            new_y = here[1] - (sn * gx + c * gy)
            if "x" in w or "y" in w:
                values[base] = new_x
                values[base + 1] = new_y
            for i in range(2, 6):
                if _LETTERS[i] in w:
                    values[base + i] = here[i] - want[i] - self.g92[i]
        if index == self.cs:
            self._load_system()
            self.p = self._from_machine(machine)

    def _point_in(self, index: int, machine: Position) -> list[float]:
        """The current point in coordinate system ``index`` (mm, deg; G92 offset kept)."""
        values = self.params.values
        base = 5221 + 20 * index
        r = values[base + 9]
        c, sn = math.cos(math.radians(r)), math.sin(math.radians(r))
        x, y = machine[0] - values[base], machine[1] - values[base + 1]
        out = [c * x + sn * y - self.g92[0], -sn * x + c * y - self.g92[1]]
        out += [machine[i] - values[base + i] - self.g92[i] for i in range(2, 6)]
        return out

    def _g10_tool(self, block: Block, l_word: int) -> None:
        """G10 L1 (set a tool's entry), L10 (so the current point reads the words with that
        tool's offset), L11 (the same, measured in G59.3)."""
        w = block.words
        if "p" not in w:
            raise self.error(block, f"P word missing with G10 L{l_word}", "G")
        number = round(w["p"])
        tool = self._tool(block, number, "P")
        if not any(letter in w for letter in "xyzabcrqij"):
            raise self.error(block, "G10 L1 without offsets has no effect", "G")
        s = self.scale
        offset = list(tool.offset)
        if l_word == 1:
            for i, letter in enumerate(_LETTERS):
                if letter in w:
                    offset[i] = w[letter] * (s if i < 3 else 1.0)
        else:
            index = 8 if l_word == 11 else self.cs
            machine = self.machine()
            here = [machine[i] + (self.tlo[i] if i < 3 else 0.0) for i in range(6)]
            cur = self._point_in(index, here)  # the point without tool offset, in mm
            if l_word == 11 and self.params.values[5210]:
                cur = [cur[i] + self.params.values[5211 + i] for i in range(6)]
            r = math.radians(self.params.values[5221 + 20 * index + 9])
            c, sn = math.cos(r), math.sin(r)

            def rotate(x: float, y: float, sign: float = 1.0) -> tuple[float, float]:
                return c * x - sign * sn * y, sign * sn * x + c * y

            if "x" in w or "y" in w:  # in the system's frame, then back to the machine's
                dx = cur[0] - w["x"] * s if "x" in w else 0.0
                dy = cur[1] - w["y"] * s if "y" in w else 0.0
                keep = rotate(offset[0], offset[1], -1.0)
                kept = rotate(0.0 if "x" in w else keep[0], 0.0 if "y" in w else keep[1])
                moved = rotate(dx, dy)
                offset[0], offset[1] = moved[0] + kept[0], moved[1] + kept[1]
            for i, letter in enumerate(_LETTERS):
                if letter in w and i >= 2:
                    offset[i] = cur[i] - w[letter] * (s if i < 3 else 1.0)
        diameter = 2.0 * w["r"] * s if "r" in w else tool.diameter
        front = w.get("i", tool.front_angle)
        back = w.get("j", tool.back_angle)
        orientation = tool.orientation
        if "q" in w:
            q = w["q"]
            if q != int(q):
                raise self.error(block, "Q number in G10 is not an integer", "Q")
            if q > 9:
                raise self.error(block, "Invalid tool orientation", "Q")
            orientation = int(q)
        new = Tool(
            number, tool.pocket, tuple(offset), diameter, front, back, orientation, tool.comment
        )
        self.tools.put(new)
        if number == self.current_tool:
            self.spindle_tool = new
        self.emit(Event(self.move_line, self.machine(), "tool_table", number))

    # -- motion ----------------------------------------------------------------

    def _motion(self, block: Block, motion: int | None, g53: bool) -> None:
        if motion is None:
            motion = self.motion
            if motion is None:
                raise self.error(
                    block,
                    "Cannot use axis values without a g code that uses them",
                    _first_axis(block.words),
                )
        if motion == 800:
            self.motion = None
            self.cycle.clear()
            return
        if g53:
            if self.comp.side is not None:
                raise self.error(block, "Cannot use G53 with cutter radius compensation", "G")
            target = list(self.machine())
            for i, letter in enumerate(_LETTERS):
                if letter in block.words:
                    v = block.words[letter] * (self.scale if i < 3 else 1.0)
                    target[i] = v - (self.tlo[i] if i < 3 else 0.0)
            self.motion = motion
            self.cycle.clear()
            self.straight(block, motion, self._from_machine(target))
            return
        if motion in (0, 10):
            self.motion = motion
            self.cycle.clear()
            self.straight(block, motion, self.target(block))
            return
        if motion in MOTION_ARC:
            self.motion = motion
            self.cycle.clear()
            self.arc(block, motion)
            return
        if motion in SPLINES:
            self.motion = motion
            self.cycle.clear()
            self.curves.motion(block, motion)
            return
        if motion in PROBES:
            self.motion = motion
            self.cycle.clear()
            self._probe(block, motion)
            return
        if self.comp.side is not None:
            raise self.error(block, "Cannot use canned cycles with cutter compensation on", "G")
        cycles.run(self, block, motion)
        self.motion = motion

    def _probe(self, block: Block, motion: int) -> None:
        """G38.2-G38.5 offline: nothing trips a probe, so the move runs to its end and
        #5061-#5069 hold that end (program coordinates), #5070 the outcome, as the
        standalone rs274 leaves them."""
        if self.comp.side is not None:
            raise self.error(block, "Cannot probe with cutter radius compensation on", "G")
        if self.inverse_time:
            raise self.error(block, "Cannot probe in inverse time feed mode", "G")
        if self.feed <= 0:
            raise self.error(block, "Cannot probe with zero feed rate", "G")
        target = self.target(block)
        if motion in (382, 384) and target == self.p:
            raise self.error(block, "Start point too close to probe point", "G")
        values = self.params.values
        self.emit(
            Feed(self.move_line, self.machine(target), self.feed * self.scale, None, self.path)
        )
        self.p = target
        for i in range(6):
            values[5061 + i] = target[i]
        values[5070] = 0.0
        self.warn(
            GCodeWarning(
                f"{g_name(motion)} probing runs offline: the move goes to its end and "
                "#5061-#5070 hold that end; nothing here reads a probe",
                self.src.name,
                block.line,
            )
        )

    def arc(self, block: Block, motion: int) -> None:
        w = block.words
        a, b, n = PLANE_AXES[self.plane]
        letters = (_OFFSET_LETTERS[a], _OFFSET_LETTERS[b])
        wrong = _OFFSET_LETTERS[n]
        if wrong in w:
            raise self.error(
                block,
                f"{wrong.upper()} word given for arc in {PLANE_NAME[self.plane]} plane",
                wrong,
            )
        if self.rotation and self.plane != 170:
            raise self.error(
                block,
                "arcs in G18 or G19 under a rotated coordinate system (G10 L2 R) are not supported",
                "G",
            )
        has_r = "r" in w
        has_ij = letters[0] in w or letters[1] in w
        if has_r and has_ij:
            raise self.error(block, "Mixed radius-ijk format for arc", "R")
        if not has_r and not has_ij:
            raise self.error(block, "R i j k words all missing for arc", "G")
        turns = 1
        if "p" in w:
            p = w["p"]
            if not 1 <= p <= INT_RANGE[1] or p != int(p):
                raise self.error(block, "P word with G2 or G3 must be a positive integer", "P")
            turns = int(p)
            if turns > MAX_BLOCK_MOVES:
                raise self.error(
                    block, block_moves_error(turns, f"G{motion // 10} P{turns}", "turns"), "P"
                )
            self.charge(MOVE_COST * (turns - 1))  # each turn beyond the first as a move
        if self.comp.arc_not_allowed:
            raise self.error(
                block,
                "The move just after exiting cutter compensation mode must be straight, not an arc",
            )
        if self.comp.side is not None:
            self.comp.arc(block, motion, turns)
            return
        feed, time = self.rate(block, "arc")
        target = self.target(block)
        start_ab = (self.p[a], self.p[b])
        end_ab = (target[a], target[b])
        clockwise = motion == 20
        inches = self.scale != 1.0
        try:
            if has_r:
                center = arcs.center_from_radius(start_ab, end_ab, w["r"], clockwise, inches)
            else:
                i_off, j_off = w.get(letters[0], 0.0), w.get(letters[1], 0.0)
                if self.arc_absolute:
                    center = (i_off, j_off)
                else:
                    center = (start_ab[0] + i_off, start_ab[1] + j_off)
                center = arcs.center_from_offsets(
                    start_ab, end_ab, center, inches, AXES[a] + AXES[b]
                )
        except arcs.ArcError as exc:
            raise self.error(block, str(exc), "R" if has_r else "G") from None
        self.emit_arc(target, center, clockwise, turns, feed, time)

    def emit_arc(
        self,
        target: list[float],
        center: tuple[float, float],
        clockwise: bool,
        turns: int,
        feed: float | None,
        time: float | None,
    ) -> None:
        """The canonical arc from the current point to program point ``target`` about
        ``center`` (in the plane, program coordinates)."""
        a, b, _ = PLANE_AXES[self.plane]
        c = list(self.p)
        c[a], c[b] = center
        cm = self.machine(c)
        self.physical = None
        self.emit(
            Arc(
                self.move_line,
                self.machine(target),
                feed,
                time,
                self.path,
                (cm[0], cm[1], cm[2]),
                PLANE_NAME[self.plane],
                "cw" if clockwise else "ccw",
                turns,
            )
        )
        self.p = target


def _may_be_oword(code: str) -> bool:
    """Whether a line's code may hold an O-word (what skipping lines must still read)."""
    i = 1 if code.startswith("/") else 0
    if code.startswith("n", i):
        i += 1
        while i < len(code) and (code[i] in DIGITS or code[i] == "."):
            i += 1
    return code.startswith(("o", "m98", "m99"), i)


def _has_axes(w: dict[str, float]) -> bool:
    return any(letter in w for letter in "xyzabc@^")


def _first_axis(w: dict[str, float]) -> str | None:
    return next((letter for letter in "xyzabc" if letter in w), None)
