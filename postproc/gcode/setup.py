"""The interpreter's state, as LinuxCNC's ``setup`` holds it: one object per run.

Modes, the current point, the offsets, the tool, the units, cutter compensation's
and the curves' state, the parameters and the control flow, and where the run reads.
Every stage (:mod:`.words`, :mod:`.checks`, :mod:`.execute`, :mod:`.offsets`,
:mod:`.motion` and the helpers it chooses between) takes this object and the block,
changes it, and emits canonical moves through it; none imports another's driver.

State is held as LinuxCNC holds it: the current point in program coordinates and
program units; offsets in mm. Every emitted position is in machine coordinates of
the part: mm (X, Y, Z) and deg (A, B, C), the program point with the work offsets,
the G92/G52 offset and the coordinate system's rotation applied, and without the tool
length offset, which travels as ``tool_offset`` events (see :mod:`postproc.canon`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..canon import BLEND, Event, Move, PathControl, Position
from .block import Block
from .budget import CHECK_UNITS, budget_hint
from .control import Flow
from .errors import CappedWarnings, GCodeError, GCodeWarning
from .inifile import IniSettings
from .parameters import Parameters
from .tools import Tool, ToolTable

COORDINATE_SYSTEMS = (540, 550, 560, 570, 580, 590, 591, 592, 593)
"""G54 ... G59.3, by index (parameter 5220 is the index plus one)."""
CURVE_TOLERANCE = 0.01
"""mm: how close a curve's arcs stay to it when neither G64 P nor the caller says."""
_BYPASS = frozenset(("message", "debug"))
"""Events LinuxCNC issues at once even while a move is held (MESSAGE is not queued)."""


@dataclass
class Held:
    """A compensated move held back: a straight move (``center`` None) with its
    programmed direction, or an arc with its centre, turn and original sweep; all in
    program coordinates."""

    rapid: bool
    end: list[float]
    direction: tuple[float, float]
    line: int
    path: object
    feed: float | None = None
    time: float | None = None
    center: tuple[float, float] | None = None
    turn: int = 0
    sweep: float = 0.0
    start: tuple[float, float, float] | None = None
    rate: float = 0.0  # G93: the programmed move's speed (program units/s), kept when moved


@dataclass
class Cutter:
    """Cutter radius compensation's state, and the moves it holds back."""

    side: str | None = None  # "left", "right", or None when off
    radius: float = 0.0  # program units
    first: bool = True  # the entry move is still to come
    prog: list[float] | None = None  # the programmed point, while on
    queue: list[Held | Move] = field(default_factory=list)
    endpoint: tuple[float, float] | None = None
    arc_not_allowed: bool = False  # the move just after G40 must be straight
    rate: float = 0.0

    @property
    def code(self) -> int:
        """400, 410 or 420: LinuxCNC's #<_ccomp>."""
        return {None: 400, "left": 410, "right": 420}[self.side]

    def programmed(self) -> list[float] | None:
        """The programmed point moves are measured from, while it differs from the
        tool's (after the entry move)."""
        return self.prog if self.side is not None and not self.first else None


@dataclass
class CurveState:
    """The curves' state: the NURBS being collected, G5's last control point mirrored,
    and the tolerance where no G64 P says (mm)."""

    points: list[tuple[float, float, float]] = field(default_factory=list)
    order: int = 3
    last: tuple[float, float] = (0.0, 0.0)
    tolerance: float = CURVE_TOLERANCE


class Setup:
    """The state of one run (see the module doc); the interpreter's options are
    :class:`~.interpreter.Interpreter`'s."""

    # slots: over 30 attributes would make every attribute read a dict lookup
    __slots__ = (
        "absolute", "arc_absolute", "back_to", "blocks", "check", "cs", "css",
        "current_tool", "curve", "cutter", "cycle", "diameter_mode", "ended", "fast_ok",
        "feed", "flood", "flow", "g5x", "g92", "inverse_time", "line_no", "main",
        "main_loop", "max_blocks", "mist", "motion", "move_line", "next_check", "off",
        "out", "p", "params", "path", "physical", "plane", "retract_r", "rot", "rotation",
        "scale", "selected", "source", "sources", "speed", "spindle", "spindle_tool", "src",
        "started", "strict", "subroutine_path", "tlo", "tools", "unlisted", "warn",
    )  # fmt: skip

    def __init__(
        self,
        source: str,
        *,
        strict: bool,
        warn: Callable[[GCodeWarning], None],
        parameters: Mapping[int, float] | None,
        position: Iterable[float] | None,
        tools: ToolTable | None,
        subroutine_path: Sequence[str | Path],
        max_blocks: int,
        curve_tolerance: float | None,
        ini: IniSettings | None,
        check: Callable[[], None] | None,
    ) -> None:
        self.source = source
        self.strict = strict
        self.warn = CappedWarnings(warn)
        self.flow = Flow()
        try:
            self.params = Parameters(
                parameters,
                self.live,
                self.predefined_names(),
                ini.variables if ini is not None else None,
                ini.source if ini is not None else "",
                self.flow.frames,
            )
        except ValueError as exc:
            raise GCodeError(str(exc), source) from None
        self.tools = tools.copy() if tools is not None else ToolTable(known=False)
        self.subroutine_path = [Path(p) for p in subroutine_path]
        if ini is not None:
            self.subroutine_path += ini.subroutine_path
        self.max_blocks = max_blocks
        self.check = check
        self.next_check = CHECK_UNITS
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
        self.main_loop = False  # an M99 in the main program: it starts again
        self.started = False  # a line with code has been read ('%' may no longer open)
        self.back_to: tuple[str, int] | None = None  # where control flow last jumped back
        self.selected: int | None = None
        self.current_tool = 0
        self.spindle_tool = Tool(0)
        self.tlo = [0.0, 0.0, 0.0]  # mm, LinuxCNC's tool length offset vector
        self.cutter = Cutter()
        self.curve = CurveState()
        if curve_tolerance is not None:
            self.curve.tolerance = curve_tolerance
        self.unlisted: set[int] = set()  # tools warned of as missing from no table
        self.out: list[Move] = []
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
        self.load_system()
        machine = list(position) if position is not None else [0.0] * 6
        self.p = self.from_machine(machine)

    # -- coordinates ----------------------------------------------------------

    def load_system(self) -> None:
        """The active coordinate system's offset and rotation, from its parameters."""
        base = 5221 + 20 * self.cs
        self.g5x = self.params.values[base : base + 6]
        self.rotation = self.params.values[base + 9]
        self.rot = (math.cos(math.radians(self.rotation)), math.sin(math.radians(self.rotation)))
        self.update_offset()

    def update_offset(self) -> None:
        """The offset from program to machine coordinates (work offsets and G92), mm."""
        self.off = [self.g5x[i] + self.g92[i] for i in range(6)]

    def machine(self, p: list[float] | None = None) -> Position:
        """Machine position (mm, deg) of program point ``p`` (default: the current point)."""
        p = self.p if p is None else p
        s = self.scale
        o = self.off
        if self.rotation:
            c, sn = self.rot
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

    def from_machine(self, m: Iterable[float]) -> list[float]:
        """The program point (program units, deg) of machine position ``m``."""
        s = self.scale
        m = list(m)
        out = [(v - self.off[i]) / (s if i < 3 else 1.0) for i, v in enumerate(m)]
        if self.rotation:
            c, sn = self.rot
            x, y = m[0] - self.g5x[0], m[1] - self.g5x[1]
            out[0] = (c * x + sn * y - self.g92[0]) / s
            out[1] = (-sn * x + c * y - self.g92[1]) / s
        return out

    def moved_to(self, target: list[float]) -> None:
        """The current point is now ``target``, and the tool is there."""
        self.physical = None
        self.p = target

    # -- parameters computed from the state -------------------------------------

    def live(self, n: int) -> float:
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

    def predefined_names(self) -> dict[str, Callable[[], float]]:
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
            "_ccomp": lambda: float(self.cutter.code),
            "_metric": flag(lambda: self.scale == 1.0),
            "_imperial": flag(lambda: self.scale != 1.0),
            "_absolute": flag(lambda: self.absolute),
            "_incremental": flag(lambda: not self.absolute),
            "_inverse_time": flag(lambda: self.inverse_time),
            "_units_per_minute": flag(lambda: not self.inverse_time),
            "_units_per_rev": lambda: 0.0,
            "_coord_system": lambda: float(COORDINATE_SYSTEMS[self.cs]),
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

    # -- output and errors ----------------------------------------------------------

    def emit(self, move: Move) -> None:
        """One canonical move out, after the moves cutter compensation holds back (a
        message or debug event goes out at once, as LinuxCNC issues it)."""
        queue = self.cutter.queue
        if queue and not (type(move) is Event and move.name in _BYPASS):
            queue.append(move)
        else:
            self.out.append(move)

    def error(
        self, block: Block, message: str, letter: str | None = None, nth: int = 1
    ) -> GCodeError:
        """A GCodeError at ``block``'s line, at the column of word ``letter`` if given."""
        return GCodeError(message, self.src.name, block.line, block.column(letter, nth))

    def warning(self, block: Block, message: str, column: int | None = None) -> None:
        """A warning at ``block``'s line."""
        self.warn(GCodeWarning(message, self.src.name, block.line, column))

    # -- the work budget ----------------------------------------------------------

    def charge(self, units: int) -> None:
        """Count ``units`` of work against the budget (:mod:`.budget`); over it, the
        run ends with the budget's error."""
        self.blocks += units
        if self.blocks > self.max_blocks:
            raise self.budget_error(self.line_no)
        if self.blocks >= self.next_check:
            self.next_check = self.blocks + CHECK_UNITS
            if self.check is not None:
                self.check()

    def budget_error(self, line: int) -> GCodeError:
        """The budget ran out at ``line``: named at the loop or subroutine last jumped
        back to (the one that keeps the program running), beside the line reached."""
        where, at = self.back_to if self.back_to is not None else (self.src.name, line)
        hint = budget_hint(self.max_blocks)
        if self.back_to is not None:
            hint += f"; the last jump back was to this line (reached line {line})"
        return GCodeError(hint, where, at)

    # -- tools ------------------------------------------------------------------

    def tool(self, block: Block, number: int, letter: str) -> Tool:
        """Tool ``number`` of the table (its word ``letter`` named where it is not)."""
        tool = self.tools.find(number)
        if tool is None:
            raise self.error(block, f"Requested tool {number} not found in the tool table", letter)
        if not self.tools.known and number not in (0, *self.unlisted):
            self.unlisted.add(number)
            self.warning(
                block,
                f"no tool table given: tool {number} is taken with zero length and "
                "diameter (give --tool-table)",
            )
        return tool
