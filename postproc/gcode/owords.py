"""O-word statements run: control flow (:mod:`.control`) given its values, and the
call frames' parameters and saved modes; subroutine files looked up by name.

LinuxCNC evaluates an O-word's condition or arguments only where it acts on them;
a call's arguments become #1-#30 of its frame, and a return restores the caller's
(and, after an M73, the modes it saved).
"""

from __future__ import annotations

from pathlib import Path

from . import words
from .block import Block
from .control import FlowError, Jump
from .errors import GCodeError
from .execute import restore_modes
from .expressions import ExprError, integer
from .parser import Statement
from .reader import Line
from .setup import Setup
from .source import FileSource, Mark

MAX_FILE_NAME = 255
"""Bytes in a file name (Linux's NAME_MAX): a longer subroutine name can have no file."""


def run(st: Setup, stmt: Statement, read: Line, k: int) -> Jump | None:
    ow = stmt.oword
    assert ow is not None
    flow = st.flow
    kind = ow.kind
    if kind == "m98":
        if flow.skipping is not None or flow.defining:
            return None
        block, _ = words.evaluate(st, stmt, read)
        if "p" not in block.words:
            raise words.read_error(st, read, "Found 'm98' code with no P-word", ow.pos)
        try:  # (L, an integer word, was read as one with the block)
            label = str(integer(block.words["p"], None))
        except ExprError as exc:
            raise st.error(block, exc.message, "p") from None
        if "e" in block.words:
            raise st.error(block, "E word with no G70, G76, M66, M67 or M68 to use it", "E")
    elif kind == "m99":
        label = flow.frames[-1].name
    elif isinstance(ow.label, str):
        label = ow.label
    else:
        try:
            label = str(integer(words.value(st, ow.label, read), None))
        except ExprError as exc:
            raise words.read_error(st, read, exc.message, ow.pos + 1) from None
    name = flow.scoped(kind, label)
    here = (st.src.name, st.src.mark(k))
    after = Jump(here[0], st.src.after(k))
    if kind in ("sub", "fanuc") and flow.defining:
        raise words.read_error(st, read, "Nested subroutine definition", ow.pos)
    if flow.ignores(kind, name):
        return None
    value = None
    st.params.lenient = flow.defining
    try:
        if kind in ("endsub", "return"):
            if ow.value is not None:
                flow.return_value = words.value(st, ow.value, read)
                flow.value_returned = True
            else:
                flow.return_value = 0.0
                flow.value_returned = False
        elif ow.value is not None:
            value = words.value(st, ow.value, read)
    finally:
        st.params.lenient = False
    try:
        if kind == "call":
            args = [words.value(st, a, read) for a in ow.args]
            frame, jump = flow.call(name, "o", here, after, st.move_line)
            st.params.enter(frame, args)
        elif kind == "m98":
            count = int(block.words.get("l", 1))
            if "l" in block.words and count == 0:
                return None
            if "l" in block.words and flow.m98_repeats(count):
                after = Jump(here[0], here[1])
            frame, jump = flow.call(name, "m98", here, after, st.move_line)
            st.params.enter(frame, None)
        else:
            frame = flow.frames[-1]
            jump = flow.step(kind, name, value, here, after)
            if flow.frames[-1] is not frame:  # the call returned
                st.params.leave(frame)
                if frame.context is not None and frame.context[1]:  # an M73 in it
                    restore_modes(st, Block(read), frame.context[0])
            st.params.lenient = flow.defining
            return jump
    except FlowError as exc:
        raise words.read_error(st, read, str(exc), ow.pos) from None
    if jump.open is not None:
        return _subroutine_file(st, jump.open)
    return jump


def _subroutine_file(st: Setup, name: str) -> Jump | None:
    """Where a call of a subroutine not yet defined goes: the start of its file,
    when there is one; else None, and the rest of this file is searched."""
    found = _find_subroutine(st, name)
    if found is None:
        return None
    path, key = found  # named by its file name: messages never show a folder
    if st.sources.get(key) is st.main:
        key = f"{key} (subroutine file)"  # the program itself has that name
    if key not in st.sources:
        st.sources[key] = FileSource(path, key)
    return Jump(key, Mark(0, 1))


def _find_subroutine(st: Setup, name: str) -> tuple[Path, str] | None:
    """``name.ngc`` in the program's own folder, then along the subroutine path: the
    file and the name messages give it. A name is a file name, never a path: one
    with a separator or ``..``, or whose file (through any link) lies outside its
    folder, is looked up nowhere, so it answers as a missing one does."""
    file = f"{name}.ngc"
    if len(file.encode("utf-8", "surrogateescape")) > MAX_FILE_NAME:
        raise GCodeError(
            f"subroutine name o<{name}> is too long: a subroutine file's name "
            f"(the name and .ngc) is at most {MAX_FILE_NAME} bytes",
            st.src.name,
            st.line_no,
        )
    if "/" in name or "\\" in name or "\0" in name or name in (".", ".."):
        return None
    folders = [st.main.folder] if st.main.folder is not None else []
    for folder in [*folders, *st.subroutine_path]:
        try:
            home = Path(folder).resolve()
            candidate = (home / file).resolve()
            found = candidate.parent == home and candidate.is_file()
        except OSError:  # (an unreadable folder, a loop of links)
            found = False
        if found:
            return candidate, file
    return None
