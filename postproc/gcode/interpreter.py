"""The modal interpreter: blocks in, canonical moves out, in LinuxCNC's order.

Each block is checked as a whole (modal-group conflicts, words without a code
to use them), then executed in LinuxCNC's fixed order of execution: message,
feed mode, feed, spindle speed, tool select, tool change, spindle, coolant,
overrides, dwell, plane, units, cutter compensation, tool length offset,
coordinate system, path control, distance modes, retract mode, G10/G28/G30/G52/
G92, motion, then stops.

State is held as LinuxCNC holds it: the current point in program coordinates
and program units; offsets in mm. Every emitted position is machine coordinates
in mm (X, Y, Z) and deg (A, B, C).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from itertools import islice

from ..canon import (
    BLEND,
    EXACT_PATH,
    Arc,
    Dwell,
    Event,
    Feed,
    Move,
    PathControl,
    Position,
    Rapid,
)
from . import arcs
from .codes import (
    AXIS_GROUP0,
    CYCLES,
    G_GROUP,
    G_UNSUPPORTED,
    M_GROUP,
    MOTION_ARC,
    PECK_CLEARANCE,
    UNITS_PER_INCH,
    g_name,
)
from .errors import GCodeError, GCodeWarning
from .lexer import lex
from .reader import Block, Reader, word_column

AXES = "XYZABC"
_PLANE_AXES = {170: (0, 1, 2), 180: (2, 0, 1), 190: (1, 2, 0)}
"""(a, b, normal) axis indices of G17 XY, G18 ZX, G19 YZ."""
_PLANE_NAME = {170: "XY", 180: "ZX", 190: "YZ"}
_OFFSET_LETTERS = "IJK"
_STOP_EVENTS = {0: "program_stop", 1: "optional_stop", 60: "pallet_change"}
_FAST_WORDS = frozenset("XYZABCF")
LEX_CHUNK = 1024
"""Lines read and lexed at a time."""
_NOTHING = Move(0, (0.0,) * 6)
"""Fast-lane answer for a line that is fine but makes no move (e.g. ``F300`` alone)."""


class Interpreter:
    """Runs one program. Options:

    ``strict``: unknown M-codes are errors, not warnings. ``warn``: called with
    each :class:`GCodeWarning` (default: collected in ``warnings``).
    ``parameters``: LinuxCNC numbered parameters to start from (5161-5166 G28,
    5181-5186 G30, 5211-5216 G92 applied when 5210 is 1, 5220 coordinate system,
    5221+ G54-G59.3), in mm and deg. ``block_delete``: skip lines starting with ``/`` (LinuxCNC's
    default is off). ``position``: the machine position at program start.
    """

    def __init__(
        self,
        source: str = "<text>",
        *,
        strict: bool = False,
        warn: Callable[[GCodeWarning], None] | None = None,
        parameters: Mapping[int, float] | None = None,
        block_delete: bool = False,
        position: Iterable[float] | None = None,
    ) -> None:
        self.reader = Reader(source, block_delete)
        self.source = source
        self.strict = strict
        self.warnings: list[GCodeWarning] = []
        self.warn = warn if warn is not None else self.warnings.append
        params = dict(parameters or {})
        self.g5x = [
            [float(params.get(5201 + 20 * n + i, 0.0)) for i in range(6)] for n in range(1, 10)
        ]
        self.g92_saved = [float(params.get(5211 + i, 0.0)) for i in range(6)]
        applied = params.get(5210, 1.0 if any(self.g92_saved) else 0.0) == 1.0
        self.g92 = list(self.g92_saved) if applied else [0.0] * 6
        self.g28 = [float(params.get(5161 + i, 0.0)) for i in range(6)]
        self.g30 = [float(params.get(5181 + i, 0.0)) for i in range(6)]
        cs = int(params.get(5220, 1.0))
        if not 1 <= cs <= 9:
            raise GCodeError(f"parameter 5220 (coordinate system) must be 1..9, got {cs}", source)
        self.cs = cs - 1
        self.scale = 1.0  # mm per program unit
        self.absolute = True
        self.arc_absolute = False
        self.plane = 170
        self.motion: int | None = None  # None = G80
        self.inverse_time = False
        self.feed = 0.0  # program units per minute
        self.retract_r = True  # G99 (LinuxCNC's start-up default)
        self.path: PathControl = BLEND
        self.cycle: dict[str, float] = {}
        self.ended = False
        self._started = False
        self._update_offset()
        machine = list(position) if position is not None else [0.0] * 6
        self.p = [(machine[i] - self.off[i]) / (self.scale if i < 3 else 1.0) for i in range(6)]

    # -- coordinates ----------------------------------------------------------

    def _update_offset(self) -> None:
        g5x = self.g5x[self.cs]
        self.off = [g5x[i] + self.g92[i] for i in range(6)]

    def machine(self, p: list[float] | None = None) -> Position:
        """Machine position (mm, deg) of program point ``p`` (default: the current point)."""
        p = self.p if p is None else p
        s = self.scale
        o = self.off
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
        return [(v - self.off[i]) / (s if i < 3 else 1.0) for i, v in enumerate(m)]

    # -- running --------------------------------------------------------------

    def run(self, lines: Iterable[str]) -> Iterator[Move]:
        """Canonical moves of the program text, lazily: a chunk of lines read at a time.

        Plain motion lines take a fast lane (lexed by :mod:`.lexer`, no block
        object); anything else, and anything the fast lane is unsure of, goes
        through the reader and the full block executor, which own every error.
        """
        read = self.reader.read
        execute = self.execute
        fast = self._fast_lane
        percent = None
        line_no = 0
        for chunk in _chunks(lines, LEX_CHUNK):
            for text, plain, g, values in zip(chunk, *lex(chunk), strict=True):
                line_no += 1
                if plain:
                    self._started = True
                    move = fast(g, values, line_no)
                    if move is not None:
                        if move is not _NOTHING:
                            yield move
                        continue
                raw = text.rstrip("\r\n")
                if raw.lstrip().startswith("%"):
                    if percent is None and not self._started:
                        percent = True
                        continue
                    if percent:
                        return
                    raise self.reader.error(
                        "'%' is only allowed on the first line and to close a program opened "
                        "with it",
                        line_no,
                        raw.index("%") + 1,
                    )
                block = read(raw, line_no)
                if block is None:
                    continue
                self._started = True
                yield from execute(block)
                if self.ended:
                    return
        if percent:
            self.warn(GCodeWarning("file ended with no closing '%'", self.source, line_no))
        else:
            self.warn(
                GCodeWarning("file ended with no program end (M2 or M30)", self.source, line_no)
            )

    def _fast_lane(self, g: int, v: list[float], line: int) -> Move | None:
        """The move of a plain motion line, or None to send the line the full way.

        ``g`` is its G word's digit (−1: none), ``v`` its X Y Z A B C I J F (NaN where
        absent). Only the happy path is handled here, and no state changes before the
        move is known to be good, so the full path can redo the line from scratch.
        """
        x, y, z, a, b, c, i, j, f = v
        if self.inverse_time:
            return None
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

    def error(
        self, block: Block, message: str, letter: str | None = None, nth: int = 1
    ) -> GCodeError:
        """A GCodeError at ``block``'s line, at the column of word ``letter`` if given."""
        col = word_column(block.raw, letter, nth) if letter else None
        return GCodeError(message, self.source, block.line, col)

    def _g_error(self, block: Block, code: int, message: str) -> GCodeError:
        nth = block.gcodes.index(code) + 1
        return self.error(block, message, "G", nth)

    def execute(self, block: Block) -> list[Move]:
        """The moves of one block; updates the modal state."""
        g = block.gcodes
        if (
            not block.mcodes
            and block.message is None
            and block.words.keys() <= _FAST_WORDS
            and (not g or (len(g) == 1 and g[0] in (0, 10)))
        ):
            return self._fast(block)
        return self._general(block)

    def _fast(self, block: Block) -> list[Move]:
        """G0/G1 (or modal motion) with axis words and F only: the common CAM line."""
        w = block.words
        if "F" in w:
            self._set_feed(block, w["F"])
        if block.gcodes:
            motion = block.gcodes[0]
        elif len(w) > ("F" in w):
            motion = self.motion
            if motion is None:
                raise self.error(
                    block, "Cannot use axis values without a g code that uses them", _first_axis(w)
                )
            if motion not in (0, 10):
                return self._general(block)
        else:
            return []
        self.motion = motion
        if self.cycle:
            self.cycle.clear()
        return self._straight(block, motion, self._target(w))

    # -- the full block ------------------------------------------------------

    def _general(self, block: Block) -> list[Move]:
        w = block.words
        modes: dict[int, int] = {}
        for nth, code in enumerate(block.gcodes, 1):
            group = G_GROUP.get(code)
            if group is None:
                reason = G_UNSUPPORTED.get(code)
                msg = (
                    f"{g_name(code)}: {reason}"
                    if reason
                    else f"Unknown g code used: {g_name(code)}"
                )
                raise self.error(block, msg, "G", nth)
            if group in modes:
                raise self.error(block, "Two g codes used from same modal group", "G", nth)
            modes[group] = code
        mmodes: dict[int, int] = {}
        unknown_m: list[int] = []
        for nth, m in enumerate(block.mcodes, 1):
            group = M_GROUP.get(m)
            if group is None:
                if self.strict:
                    raise self.error(block, f"Unknown m code used: M{m}", "M", nth)
                unknown_m.append(m)
                continue
            if group in mmodes and not (group == 8 and {mmodes[group], m} == {7, 8}):
                raise self.error(block, "Two m codes used from same modal group", "M", nth)
            mmodes[group] = m
        motion = modes.get(1)
        group0 = modes.get(0)
        self._check(block, modes, motion, group0)

        out: list[Move] = []
        here = self.machine
        if block.message is not None:
            out.append(Event(block.line, here(), "message", block.message))
        if 5 in modes:
            self._feed_mode(modes[5])
        if "F" in w:
            self._set_feed(block, w["F"])
        if "S" in w:
            if w["S"] < 0:
                raise self.error(block, "Negative spindle speed used", "S")
            out.append(Event(block.line, here(), "spindle_speed", w["S"]))
        if "T" in w:
            out.append(Event(block.line, here(), "tool_select", self._int(block, "T")))
        self._m_events(block, mmodes, unknown_m, out)
        if group0 == 40:
            p = w.get("P")
            if p is None or p < 0:
                raise self.error(
                    block,
                    "Dwell time missing with g4"
                    if p is None
                    else "Negative dwell time (P) with G4",
                    "G",
                )
            out.append(Dwell(block.line, here(), p))
        if 2 in modes:
            self.plane = modes[2]
        if 6 in modes:
            self._units(modes[6] == 200)
        if 8 in modes:
            h = self._int(block, "H") if "H" in w else None
            out.append(
                Event(block.line, here(), "tool_length_offset", h if modes[8] == 430 else None)
            )
        if 12 in modes:
            machine = here()
            self.cs = (540, 550, 560, 570, 580, 590, 591, 592, 593).index(modes[12])
            self._update_offset()
            self.p = self._from_machine(machine)
        if 13 in modes:
            self.path = self._path_control(block, modes[13])
        if 3 in modes:
            self.absolute = modes[3] == 900
        if 4 in modes:
            self.arc_absolute = modes[4] == 901
        if 10 in modes:
            self.retract_r = modes[10] == 990
        if group0 is not None and group0 not in (40, 530):
            out.extend(self._group0(block, group0))
        if motion is not None or (group0 not in AXIS_GROUP0 and _has_axes(w)):
            out.extend(self._motion(block, motion, group0 == 530))
        stop = mmodes.get(4)
        if stop is not None:
            if stop in (2, 30):
                out.append(Event(block.line, here(), "program_end", f"M{stop}"))
                self.ended = True
            else:
                out.append(Event(block.line, here(), _STOP_EVENTS[stop], f"M{stop}"))
        return out

    def _check(
        self, block: Block, modes: dict[int, int], motion: int | None, group0: int | None
    ) -> None:
        """LinuxCNC's whole-block checks: words that no code in the block can use."""
        w = block.words
        uses_axes_g0 = group0 in AXIS_GROUP0
        if uses_axes_g0 and motion is not None and motion != 800 and _has_axes(w):
            raise self.error(block, "Cannot use two g codes that both use axis values", "G")
        if group0 == 530:
            if (motion if motion is not None else self.motion) not in (0, 10):
                raise self.error(block, "Must use g0 or g1 with g53", "G")
            if not self.absolute and modes.get(3) != 900:
                raise self.error(block, "Cannot use g53 incremental", "G")
        if motion == 800 and _has_axes(w) and not uses_axes_g0:
            raise self.error(block, "Cannot use axis values with g80", _first_axis(w))
        active = motion if motion is not None else self.motion
        arc = active in MOTION_ARC and not uses_axes_g0
        cycle = active in CYCLES and not uses_axes_g0
        for letter in "IJK":
            if letter in w and not arc:
                raise self.error(block, f"{letter} word with no G2 or G3 to use it", letter)
        if "R" in w and not (arc or cycle):
            raise self.error(block, "R word with no g code that uses it", "R")
        if "P" in w and not (
            arc or group0 in (40, 100) or modes.get(13) == 640 or active in (820, 890)
        ):
            raise self.error(
                block, "P word with no G2, G3, G4, G10, G64, G82 or G89 to use it", "P"
            )
        if "Q" in w and not (active in (730, 830) or modes.get(13) == 640 or 61 in block.mcodes):
            raise self.error(block, "Q word with no G64, G73, G83 or M61 to use it", "Q")
        if "L" in w and not (cycle or group0 == 100):
            raise self.error(block, "L word with no canned cycle or g10 to use it", "L")
        if "H" in w and modes.get(8) != 430:
            raise self.error(block, "H word with no G43 to use it", "H")
        if "D" in w:
            raise self.error(block, "D word with no G41 or G42 to use it", "D")

    def _int(self, block: Block, letter: str) -> int:
        v = block.words[letter]
        if v != int(v):
            raise self.error(block, f"Non-integer value for integer: {letter}{v:g}", letter)
        if v < 0:
            raise self.error(block, f"Negative {letter.lower()} word used", letter)
        return int(v)

    def _m_events(
        self, block: Block, mmodes: dict[int, int], unknown: list[int], out: list[Move]
    ) -> None:
        here = self.machine
        line = block.line
        io = mmodes.get(5)
        if io is not None:
            out.append(Event(line, here(), "io", f"M{io}"))
        change = mmodes.get(6)
        if change == 6:
            out.append(Event(line, here(), "tool_change", None))
        elif change == 61:
            if "Q" not in block.words:
                raise self.error(block, "Q word missing with M61", "M")
            out.append(Event(line, here(), "set_tool", self._int(block, "Q")))
        spindle = mmodes.get(7)
        if spindle is not None:
            out.append(Event(line, here(), "spindle", {3: "cw", 4: "ccw", 5: "off"}[spindle]))
        for m in (7, 8, 9):  # M7 and M8 may share a line: mist, then flood
            if m in block.mcodes:
                out.append(Event(line, here(), "coolant", {7: "mist", 8: "flood", 9: "off"}[m]))
        override = mmodes.get(9)
        if override is not None:
            out.append(Event(line, here(), "override", f"M{override}"))
        for m in unknown:
            self.warn(
                GCodeWarning(
                    f"unknown M-code M{m} passed through as an event",
                    self.source,
                    line,
                    word_column(block.raw, "M", block.mcodes.index(m) + 1),
                )
            )
            out.append(Event(line, here(), "mcode", m))

    def _feed_mode(self, code: int) -> None:
        inverse = code == 930
        if self.inverse_time and not inverse:
            self.feed = 0.0  # LinuxCNC: leaving G93 needs a new F
        self.inverse_time = inverse

    def _set_feed(self, block: Block, value: float) -> None:
        if value < 0:
            raise self.error(block, "Negative f word used", "F")
        self.feed = value

    def _units(self, inches: bool) -> None:
        scale = UNITS_PER_INCH if inches else 1.0
        if scale != self.scale:
            machine = self.machine()
            factor = self.scale / scale
            self.feed *= factor
            self.scale = scale
            self.p = self._from_machine(machine)

    def _path_control(self, block: Block, code: int) -> PathControl:
        if code == 610:
            return EXACT_PATH
        if code == 611:
            return PathControl("G61.1")
        w = block.words
        p = w.get("P")
        q = w.get("Q")
        if (p is not None and p < 0) or (q is not None and q < 0):
            raise self.error(block, "G64 P and Q must not be negative", "G")
        return PathControl(
            "G64", None if p is None else p * self.scale, None if q is None else q * self.scale
        )

    # -- positions -------------------------------------------------------------

    def _target(self, w: dict[str, float]) -> list[float]:
        """Program-coordinate end point of the block's axis words (G90/G91 applied)."""
        p = list(self.p)
        if self.absolute:
            for i, letter in enumerate(AXES):
                if letter in w:
                    p[i] = w[letter]
        else:
            for i, letter in enumerate(AXES):
                if letter in w:
                    p[i] += w[letter]
        return p

    def _straight(self, block: Block, motion: int, target: list[float]) -> list[Move]:
        end = self.machine(target)
        if motion == 0:
            move: Move = Rapid(block.line, end, self.path)
        else:
            move = Feed(block.line, end, *self._rate(block, "g1"), self.path)
        self.p = target
        return [move]

    def _rate(self, block: Block, what: str) -> tuple[float | None, float | None]:
        """(feed mm/min, None) under G94, or (None, move time s) under G93."""
        if self.inverse_time:
            f = block.words.get("F")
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

    def _group0(self, block: Block, code: int) -> list[Move]:
        w = block.words
        if code in (280, 300):
            return self._home(block, self.g28 if code == 280 else self.g30)
        if code in (281, 301):
            (self.g28 if code == 281 else self.g30)[:] = self.machine()
            return []
        if code == 100:
            self._g10(block)
            return []
        machine = self.machine()
        if code == 920:
            if not _has_axes(w):
                raise self.error(block, "All axes missing with g92", "G")
            g5x = self.g5x[self.cs]
            for i, letter in enumerate(AXES):
                if letter in w:
                    self.g92[i] = machine[i] - g5x[i] - w[letter] * (self.scale if i < 3 else 1.0)
            self.g92_saved = list(self.g92)
        elif code == 520:
            for i, letter in enumerate(AXES):
                if letter in w:
                    self.g92[i] = w[letter] * (self.scale if i < 3 else 1.0)
        elif code == 921:
            self.g92 = [0.0] * 6
            self.g92_saved = [0.0] * 6
        elif code == 922:
            self.g92 = [0.0] * 6
        elif code == 923:
            self.g92 = list(self.g92_saved)
        self._update_offset()
        self.p = self._from_machine(machine)
        return []

    def _home(self, block: Block, stored: list[float]) -> list[Move]:
        """G28/G30: rapid to the intermediate point, then to the stored position."""
        w = block.words
        via = self._target(w)
        out: list[Move] = [Rapid(block.line, self.machine(via), self.path)]
        end = list(self.machine(via))
        given = [letter in w for letter in AXES]
        for i in range(6):
            if given[i] or not any(given):
                end[i] = stored[i]
        out.append(Rapid(block.line, tuple(end), self.path))  # type: ignore[arg-type]
        self.p = self._from_machine(end)
        return out

    def _g10(self, block: Block) -> None:
        w = block.words
        if "L" not in w:
            raise self.error(block, "Line with g10 does not have l2, l10, l11 or l20", "G")
        l_word = self._int(block, "L")
        if l_word not in (2, 20):
            raise self.error(
                block, f"G10 L{l_word} (tool table) is not supported: the tool is fixed", "L"
            )
        if "P" not in w:
            raise self.error(block, f"P word missing with G10 L{l_word}", "G")
        p = w["P"]
        if p != int(p):
            raise self.error(block, f"P value not an integer with G10 L{l_word}", "P")
        if not 0 <= p <= 9:
            raise self.error(block, f"P value out of range (0-9) with G10 L{l_word}", "P")
        if "R" in w:
            raise self.error(block, "coordinate system rotation (G10 R) is not supported", "R")
        index = self.cs if p == 0 else int(p) - 1
        machine = self.machine()
        target = self.g5x[index]
        for i, letter in enumerate(AXES):
            if letter in w:
                v = w[letter] * (self.scale if i < 3 else 1.0)
                target[i] = v if l_word == 2 else machine[i] - self.g92[i] - v
        self._update_offset()
        self.p = self._from_machine(machine)

    # -- motion ----------------------------------------------------------------

    def _motion(self, block: Block, motion: int | None, g53: bool) -> list[Move]:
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
            return []
        if g53:
            target = list(self.machine())
            for i, letter in enumerate(AXES):
                if letter in block.words:
                    target[i] = block.words[letter] * (self.scale if i < 3 else 1.0)
            self.motion = motion
            self.cycle.clear()
            return self._straight(block, motion, self._from_machine(target))
        if motion in (0, 10):
            self.motion = motion
            self.cycle.clear()
            return self._straight(block, motion, self._target(block.words))
        if motion in MOTION_ARC:
            self.motion = motion
            self.cycle.clear()
            return [self._arc(block, motion)]
        moves = self._cycle(block, motion)
        self.motion = motion
        return moves

    def _arc(self, block: Block, motion: int) -> Arc:
        w = block.words
        a, b, n = _PLANE_AXES[self.plane]
        letters = (_OFFSET_LETTERS[a], _OFFSET_LETTERS[b])
        wrong = _OFFSET_LETTERS[n]
        if wrong in w:
            raise self.error(
                block, f"{wrong} word given for arc in {_PLANE_NAME[self.plane]} plane", wrong
            )
        has_r = "R" in w
        has_ij = letters[0] in w or letters[1] in w
        if has_r and has_ij:
            raise self.error(block, "Mixed radius-ijk format for arc", "R")
        if not has_r and not has_ij:
            raise self.error(block, "R i j k words all missing for arc", "G")
        turns = 1
        if "P" in w:
            p = w["P"]
            if p != int(p) or p < 1:
                raise self.error(block, "P word with G2 or G3 must be a positive integer", "P")
            turns = int(p)
        feed, time = self._rate(block, "arc")
        target = self._target(w)
        start_ab = (self.p[a], self.p[b])
        end_ab = (target[a], target[b])
        clockwise = motion == 20
        inches = self.scale != 1.0
        try:
            if has_r:
                center = arcs.center_from_radius(start_ab, end_ab, w["R"], clockwise, inches)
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
        c = list(self.p)
        c[a], c[b] = center
        cm = self.machine(c)
        move = Arc(
            block.line,
            self.machine(target),
            feed,
            time,
            self.path,
            (cm[0], cm[1], cm[2]),
            _PLANE_NAME[self.plane],
            "cw" if clockwise else "ccw",
            turns,
        )
        self.p = target
        return move

    def _cycle(self, block: Block, motion: int) -> list[Move]:
        """Canned cycles G73 G81 G82 G83 G85 G89, expanded as LinuxCNC expands them.

        G98 retracts to the initial level (the height when the series of cycle
        blocks began) or R, whichever is higher; G99 to R. Moves across the plane
        are made at the higher of the current height and the clear plane, rising
        straight up first when below it (LinuxCNC 2.9 folds that rise into a
        diagonal rapid; this interpreter never moves across the plane below it).
        """
        w = block.words
        if self.feed <= 0:
            raise self.error(block, "Cannot feed with zero feed rate", "G")
        if self.inverse_time:
            raise self.error(block, "Cannot use inverse time feed with canned cycles", "G")
        for letter in "ABC":
            if letter in w:
                raise self.error(block, f"Cannot put an {letter.lower()} in canned cycle", letter)
        same = self.motion == motion
        cyc = self.cycle
        if "R" in w:
            r_word = w["R"]
        elif same:
            r_word = cyc["r"]
        else:
            raise self.error(block, "R clearance plane unspecified in cycle", "G")
        repeats = 1
        if "L" in w:
            repeats = self._int(block, "L")
            if repeats == 0:
                raise self.error(block, "Cannot do zero repeats of cycle", "L")
        a, b, n = _PLANE_AXES[self.plane]
        name_n = AXES[n]
        if name_n in w:
            cc_word = w[name_n]
        elif same:
            cc_word = cyc["cc"]
        else:
            plane = {170: "xy", 180: "xz", 190: "yz"}[self.plane]
            raise self.error(
                block, f"{name_n.lower()} value unspecified in {plane} plane canned cycle", "G"
            )
        dwell = q = 0.0
        if motion in (820, 890):
            if "P" in w:
                dwell = w["P"]
            elif same:
                dwell = cyc["p"]
            else:
                raise self.error(
                    block, f"Dwell time p word missing with {g_name(motion).lower()}", "G"
                )
        if motion in (730, 830):
            if "Q" in w:
                q = w["Q"]
            elif same:
                q = cyc["q"]
            else:
                raise self.error(block, f"Q word missing with {g_name(motion).lower()}", "G")
            if q <= 0:
                raise self.error(block, "Negative or zero q value used", "Q")
        p = list(self.p)
        if "il" not in cyc:
            cyc["il"] = p[n]  # the initial level, latched for the whole series of cycle blocks
        initial = cyc["il"]
        if self.absolute:
            inc_a = inc_b = 0.0
            r = r_word
            cc = cc_word
            aa = w.get(AXES[a], p[a])
            bb = w.get(AXES[b], p[b])
        else:
            inc_a = w.get(AXES[a], 0.0)
            inc_b = w.get(AXES[b], 0.0)
            r = r_word + initial
            cc = r + cc_word
            aa, bb = p[a], p[b]
        if r < cc:
            plane = {170: "xy", 180: "xz", 190: "yz"}[self.plane]
            raise self.error(
                block,
                f"R less than {name_n.lower()} in cycle in {plane} plane",
                "R" if "R" in w else "G",
            )
        out: list[Move] = []
        line = block.line
        feed = self.feed * self.scale
        here = self.machine

        def go(rapid: bool, ca: float, cb: float, cn: float) -> None:
            p[a], p[b], p[n] = ca, cb, cn
            end = here(p)
            out.append(
                Rapid(line, end, EXACT_PATH) if rapid else Feed(line, end, feed, None, EXACT_PATH)
            )

        clear = r if self.retract_r else max(initial, r)
        level = max(p[n], clear)
        if p[n] < level:  # rise straight up before any move across the plane
            go(True, p[a], p[b], level)
        delta = PECK_CLEARANCE[self.scale != 1.0]
        for _ in range(repeats):
            aa += inc_a
            bb += inc_b
            go(True, aa, bb, level)
            if level != r:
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
            if motion in (820, 890):
                out.append(Dwell(line, here(p), dwell))
            if motion == 850:  # G85 bores out at feed to R, then rapids to the clear plane
                go(False, aa, bb, r)
            go(motion != 890, aa, bb, clear)  # G89 feeds all the way out
            level = clear
        self.p = p
        cyc.update(r=r_word, cc=cc_word, p=dwell, q=q, il=max(initial, r))
        return out


def _has_axes(w: dict[str, float]) -> bool:
    return any(letter in w for letter in AXES)


def _first_axis(w: dict[str, float]) -> str | None:
    return next((letter for letter in AXES if letter in w), None)


def _chunks(lines: Iterable[str], size: int) -> Iterator[list[str]]:
    """The lines in lists of ``size`` (the last one shorter)."""
    it = iter(lines)
    while chunk := list(islice(it, size)):
        yield chunk
