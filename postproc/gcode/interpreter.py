"""The interpreter: program lines in, canonical moves out, in LinuxCNC's order.

This is the driver only. It reads the program a chunk of lines at a time and sends
each line its way: plain motion lines take the fast lane (:mod:`.moves`), lexed a
chunk at a time in one compiled pass (:mod:`.lexer`); lines a loop runs again take
their shortcut (:mod:`.plans`); every other line goes the full way, LinuxCNC's
``read`` → ``check`` → ``execute``: the reader (:mod:`.reader`) normalises it, the
parser (:mod:`.parser`) turns its code into words, assignments and an O-word
statement (cached by text, so a loop body is parsed once), O-words go to the
control flow (:mod:`.owords`, :mod:`.control`), and a block's words are evaluated
(:mod:`.words`), checked as a whole (:mod:`.checks`) and executed in LinuxCNC's fixed
order (:mod:`.execute`). The state of the run is one object (:mod:`.setup`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

from ..canon import Move
from . import compensation, owords, words
from .budget import FREE_MOVES, FULL_COST, JUMP_COST, MAX_WORK, MOVE_COST
from .control import Jump
from .errors import GCodeError, GCodeWarning
from .execute import execute
from .expressions import DIGITS, ExprError
from .inifile import IniSettings
from .lexer import reader
from .moves import NOTHING, fast_lane
from .parser import Statement, parse
from .plans import Plan, plan_of
from .reader import MAX_LINE, Line, Reader
from .setup import Setup
from .source import Mark, Source, StreamSource
from .tools import ToolTable

LEX_CHUNK = 1024
"""Lines read and lexed at a time."""
CHUNKS_KEPT = 256
"""Chunks read after a jump kept for the next pass (each at most LEX_CHUNK / 2 lines)."""
JUMP_CHUNK = 8
"""Lines read after a jump (doubling back to LEX_CHUNK): a loop's body is short, and
reading and lexing a whole chunk on every pass cost a third of a loop's time."""
PARSED_KEPT = 8192
"""Parsed statements kept by text (a loop body is parsed once)."""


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
        self.warnings: list[GCodeWarning] = []
        self.st = Setup(
            source,
            strict=strict,
            warn=warn if warn is not None else self.warnings.append,
            parameters=parameters,
            position=position,
            tools=tools,
            subroutine_path=subroutine_path,
            max_blocks=max_blocks,
            curve_tolerance=curve_tolerance,
            ini=ini,
            check=check,
        )
        self.reader = Reader(source, block_delete)
        self.save = save
        self._percent: bool | None = None  # True once a first-line '%' opened the program
        self._read: dict[bytes, Line | bool] = {}  # lines read before (loops read them again)
        self._chunks: dict[tuple, tuple] = {}  # chunks read after jumps, lexed, and the end
        self._plans: dict[bytes, Plan | None] = {}  # shortcuts for lines run again, by text
        self._parsed: dict[str, Statement] = {}
        self._furthest = 0  # the furthest line of the main program read
        self._owned = False

    def run(self, lines: Source | Iterable[str | bytes], owned: bool = False) -> Iterator[Move]:
        """Canonical moves of the program, lazily: a chunk of lines read at a time.

        ``lines`` is a :class:`~.source.Source` (a file or text, which control flow can
        jump back in) or any iterable of lines (read once, as a stream); with ``owned``
        the run closes it when it ends, as it closes the subroutine files it opens.
        """
        st = self.st
        src = lines if isinstance(lines, Source) else StreamSource(lines, st.source)
        st.main = src
        st.src = src
        st.sources = {src.name: src}
        self._owned = owned
        return self._run()

    def _run(self) -> Iterator[Move]:
        st = self.st
        try:
            yield from self._lines()
        finally:
            st.warn.close(st.source, st.line_no)  # (an error ends a run too)
            for s in st.sources.values():
                if s is not st.main or self._owned:
                    s.close()
        if self.save is not None:
            self.save(st.params.values)

    def _lines(self) -> Iterator[Move]:
        st = self.st
        fast = fast_lane
        lex = reader(st.main.size())
        out = st.out
        cutter = st.cutter
        size = LEX_CHUNK
        chunks = self._chunks
        plans = self._plans
        while True:
            src = st.src
            state = src.state() if size < LEX_CHUNK else None  # reading on after a jump
            key = None if state is None else (src.name, state[0], size)
            seen = None if key is None else chunks.get(key)
            if seen is not None:  # a loop's body again: as read and lexed the first time
                chunk, lexed, after = seen
                src.resume(after)
            else:
                if st.check is not None:  # (a loop's passes are checked by charge)
                    st.check()
                chunk = src.read(size)
                lexed = lex(chunk) if chunk else None
                if key is not None:
                    if len(chunks) >= CHUNKS_KEPT:
                        chunks.clear()
                    chunks[key] = (chunk, lexed, src.state())
            size = min(2 * size, LEX_CHUNK)
            if not chunk:
                if src is not st.main and st.flow.call_level:
                    raise GCodeError(f"file ended {st.flow.open_block()}", src.name, st.line_no)
                yield from compensation.flush(st)  # a compensated move still held back
                self._end_of_file()
                return
            first = src.mark(0).line
            main = src is st.main
            plain_of, g_of, vals_of = lexed
            n = len(chunk)
            flow = st.flow
            start = 0
            while True:  # passes over this chunk: a loop inside it jumps back within it
                # lines of the main program read for the first time are their own move
                # line; lines read again (loops, calls) count against the budget
                fresh = self._furthest + 1 if main else first + n  # the first line new
                fast_ok = st.fast_ok
                jump: Jump | None = None
                line_no = first + start - 1
                lines = range(first + start, first + n)
                rows = zip(lines, plain_of, g_of, vals_of, strict=True) if start == 0 else (
                    zip(lines, plain_of[start:], g_of[start:], vals_of[start:], strict=True)
                )  # fmt: skip
                for line_no, plain, g, v in rows:
                    if line_no < fresh:
                        st.blocks += 1
                        if st.blocks > st.max_blocks:
                            raise st.budget_error(line_no)
                        move_line = line_no if main else flow.frames[-1].origin_line
                    else:
                        move_line = line_no
                    if plain and fast_ok:
                        move = fast(st, g, v, move_line)
                        if move is not None:
                            if move is not NOTHING:
                                yield move
                            continue
                    k = line_no - first
                    st.line_no, st.move_line = line_no, move_line
                    if main and line_no > self._furthest:
                        self._furthest = line_no
                    if not st.started and any(plain_of[:k]):
                        st.started = True  # (a plain line came first: no '%' opener now)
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
                        st.charge(FULL_COST)
                    jump = self._full(chunk[k], k, line_no)
                    fast_ok = st.fast_ok = (
                        flow.skipping is None
                        and cutter.side is None
                        and st.physical is None
                        and not cutter.arc_not_allowed
                        and not st.inverse_time
                        and not st.diameter_mode
                    )
                    if out:
                        if len(out) > FREE_MOVES:
                            st.charge(MOVE_COST * (len(out) - FREE_MOVES))
                        yield from out
                        out.clear()
                    if st.ended:
                        return
                    if jump is not None:
                        break
                if line_no >= first + start:  # where this pass stopped
                    st.line_no = line_no
                    if main and line_no > self._furthest:
                        self._furthest = st.move_line = line_no
                    if not st.started and any(plain_of[: line_no - first + 1]):
                        st.started = True
                if jump is None:
                    break  # on to the next chunk
                if jump.source != src.name or (jump.mark is not None and jump.mark.line <= line_no):
                    st.charge(JUMP_COST)  # a loop's next pass, a call, a return
                to = jump.mark.line - first if jump.mark is not None else -1
                if jump.source == src.name and jump.open is None and 0 <= to < n:
                    st.back_to = (src.name, jump.mark.line)
                    start = to  # the loop's start is in this chunk: no reading again
                    continue
                back = st.line_no - jump.mark.line if jump.mark is not None else 0
                self._go(jump)
                # a loop reads its body and then jumps again: read about that much
                size = min(max(JUMP_CHUNK, back + 2), LEX_CHUNK // 2)
                break

    def _end_of_file(self) -> None:
        """The end of the main program's file without M2/M30."""
        st = self.st
        unfinished = st.flow.open_block()
        if unfinished is not None:
            raise GCodeError(f"file ended {unfinished}", st.main.name, st.line_no)
        if st.strict:
            raise GCodeError(
                "File ended with no percent sign"
                if self._percent
                else "File ended with no percent sign or program end",
                st.source,
                st.line_no,
            )
        if self._percent:
            st.warn(GCodeWarning("file ended with no closing '%'", st.source, st.line_no))
        else:
            st.warn(
                GCodeWarning("file ended with no program end (M2 or M30)", st.source, st.line_no)
            )

    def _go(self, jump: Jump) -> None:
        """Read next where control flow says."""
        st = self.st
        src = st.sources[jump.source]
        st.src = src
        assert jump.mark is not None
        if jump.mark.line <= st.line_no or src is not st.main:
            st.back_to = (src.name, jump.mark.line)
        src.seek(jump.mark)

    def _full(self, text: bytes, k: int, line_no: int) -> Jump | None:
        """One line the full way: read, parsed, its O-word run or its block evaluated,
        checked and executed; where to read next, if not on."""
        st = self.st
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
        st.started = True
        code = read.code
        if st.flow.skipping is not None and not may_be_oword(code):
            return None
        stmt = self._parsed.get(code)
        if stmt is None:
            try:
                stmt = parse(code)
            except ExprError as exc:
                raise GCodeError(exc.message, st.src.name, line_no, read.column(exc.pos)) from None
            if len(self._parsed) >= PARSED_KEPT:
                self._parsed.clear()
            self._parsed[code] = stmt
        if text not in self._plans and read.comment is None:
            if len(self._plans) >= PARSED_KEPT:
                self._plans.clear()
            self._plans[text] = plan_of(st, stmt)
        ow = stmt.oword
        if ow is not None and (ow.kind != "m99" or st.flow.call_level):
            return owords.run(st, stmt, read, k)
        if st.flow.skipping is not None:
            return None
        block, assigns = words.evaluate(st, stmt, read)
        for target, value in assigns:
            st.params.assign(target, value)
        if block.words or block.gcodes or block.mcodes or read.comment is not None:
            execute(st, block)  # (a line of assignments alone does nothing more)
        if st.main_loop:
            st.main_loop = False
            return Jump(st.main.name, Mark(0, 1))
        return None

    def _percent_line(self, raw: str, line_no: int) -> Jump | None:
        """A line starting with '%': alone, it opens the program on the first line or
        closes one opened so; with anything beside it, it is LinuxCNC's bad character."""
        st = self.st
        if raw.strip(" \t") != "%":
            raise self.reader.error("Bad character '%' used", line_no, raw.index("%") + 1)
        if self._percent is None and not st.started:
            self._percent = True
            return None
        if self._percent:
            unfinished = st.flow.open_block()
            if unfinished is not None:
                raise self.reader.error(f"program closed with '%' {unfinished}", line_no)
            st.ended = True
            return None
        raise self.reader.error(
            "'%' is only allowed on the first line and to close a program opened with it",
            line_no,
            raw.index("%") + 1,
        )


def may_be_oword(code: str) -> bool:
    """Whether a line's code may hold an O-word (what skipping lines must still read)."""
    i = 1 if code.startswith("/") else 0
    if code.startswith("n", i):
        i += 1
        while i < len(code) and (code[i] in DIGITS or code[i] == "."):
            i += 1
    return code.startswith(("o", "m98", "m99"), i)
