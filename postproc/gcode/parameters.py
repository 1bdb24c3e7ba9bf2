"""Parameters: LinuxCNC's numbered ``#1``-``#5601``, named ``#<local>`` and ``#<_global>``,
the read-only predefined ones, and the ``.var`` file that persists them.

Numbered parameters are one array, global, zero until set; ``#1``-``#30`` are a
subroutine's arguments (the caller's are saved and restored around each call). The
array is the storage of the machine state that LinuxCNC keeps there: G28/G30 homes
(5161-5169, 5181-5189), the G92 offset and whether it is applied (5210-5219), the
coordinate system in use (5220) and the nine systems' offsets and rotations
(5221-5390), probe results (5061-5070). The tool in the spindle and its offsets
(5400-5413) and the current position (5420-5428) are read-only and computed from the
interpreter on each read, as LinuxCNC refreshes them before each line.

Named parameters are lower case without blanks (the reader saw to that). A name
starting with ``_`` is global; any other is local to the subroutine call (or to the
main program) that assigned it, and vanishes on return. Reading one that does not
exist is an error, except while a subroutine definition is skipped over. Predefined
names (``#<_x>``, ``#<_metric>``, ``#<_value>`` ...) are computed and read-only.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path

from .control import Frame
from .errors import GCodeError
from .expressions import ExprError, not_finite

SIZE = 5602
"""LinuxCNC's RS274NGC_MAX_PARAMETERS: numbered parameters run 1 .. SIZE − 1."""
FIRST_ARGUMENT, ARGUMENTS = 1, 30
"""A subroutine's arguments: #1 .. #30."""

PERSISTENT = [*range(5161, 5170), *range(5181, 5190), *range(5210, 5221)] + [
    n for system in range(9) for n in range(5221 + 20 * system, 5231 + 20 * system)
]
"""LinuxCNC's required parameters: always written to the parameter file."""

READ_ONLY = frozenset([*range(5400, 5414), *range(5420, 5429)])
"""Numbered parameters a program may read but never assign."""

_CONFIGURATION = ("_ini[", "_hal[")
"""Named parameters LinuxCNC reads from its INI file or HAL pins: read-only, and absent
here."""

DEBUG_FLAG = 5599
"""(DEBUG,...) prints only while this is positive (1 at start)."""


class Parameters:
    """The parameters of one run: numbered, named and predefined; the local names are
    those of the control flow's current call frame (``frames``).

    ``live`` computes the read-only numbered parameters and ``predefined`` the
    predefined named ones, both from the interpreter's state, at each read.
    """

    size = SIZE

    def __init__(
        self,
        initial: Mapping[int, float] | None = None,
        live: Callable[[int], float] | None = None,
        predefined: Mapping[str, Callable[[], float]] | None = None,
        ini: Mapping[str, float] | None = None,
        ini_source: str = "",
        frames: list[Frame] | None = None,
    ) -> None:
        self.values = [0.0] * SIZE
        for n, v in (initial or {}).items():
            if not 1 <= n < SIZE:
                raise ValueError(f"parameter number {n} out of range 1..{SIZE - 1}")
            self.values[n] = float(v)
        self.values[DEBUG_FLAG] = 1.0
        self.live = live or (lambda n: 0.0)
        self.predefined = dict(predefined or {})
        self.globals: dict[str, float] = {}
        self.frames = frames if frames is not None else [Frame("", "none")]
        """The control flow's call frames (the last one's locals are in scope)."""
        self.lenient = False
        """True while a subroutine definition is skipped: unknown names read as 0."""
        self.ini = ini
        """``_ini[SECTION]NAME`` → value, from an INI file with INI_VARS on (else None)."""
        self.ini_source = ini_source

    # -- reading (the expression environment) -----------------------------------

    def numbered(self, n: int, col: int | None = None) -> float:
        """``#n``."""
        if not 1 <= n < SIZE:
            raise ExprError("Parameter number out of range", col)
        if n in READ_ONLY:
            return self.live(n)
        v = self.values[n]
        if v - v:  # NaN or infinite: a call's argument or return value, refused on use
            raise not_finite(v, col)
        return v

    def named(self, name: str, col: int | None = None) -> float:
        """``#<name>``."""
        if name.startswith("_"):
            v = self.globals.get(name)
            if v is None:
                compute = self.predefined.get(name)
                if compute is not None:
                    v = compute()
            if v is not None:
                if v - v:  # #<_value> of a NaN or infinite return value
                    raise not_finite(v, col)
                return v
        else:
            v = self.frames[-1].locals.get(name)
            if v is not None:
                return v
        if self.lenient:
            return 0.0
        if self.ini is not None and name.startswith("_ini["):
            v = self.ini.get(_ini_key(name))
            if v is not None:
                if v - v:  # the INI file says nan or inf: no position or time can use it
                    raise ExprError(
                        f"Named INI parameter #<{name}> is {v!r} in INI file "
                        f"'{self.ini_source}', not a finite number",
                        col,
                    )
                return v
            raise ExprError(
                f"Named INI parameter #<{name}> not found in INI file '{self.ini_source}'", col
            )
        if name.startswith(_CONFIGURATION):
            raise ExprError(
                f"Named parameter #<{name}> not defined (INI and HAL parameters come from a "
                "LinuxCNC configuration, which this interpreter does not read)",
                col,
            )
        raise ExprError(f"Named parameter #<{name}> not defined", col)

    def exists(self, name: str) -> bool:
        """``EXISTS[#<name>]``."""
        if name.startswith("_"):
            if self.ini is not None and name.startswith("_ini[") and _ini_key(name) in self.ini:
                return True
            return name in self.globals or name in self.predefined
        return name in self.frames[-1].locals

    # -- writing ------------------------------------------------------------------

    def check_numbered(self, n: int, col: int | None) -> None:
        """Raise unless ``#n = ...`` may be written (checked where the line is read)."""
        if not 1 <= n < SIZE:
            raise ExprError("Parameter number out of range", col)
        if n in READ_ONLY:
            raise ExprError("Parameter is readonly", col)

    def check_named(self, name: str, col: int | None) -> None:
        """Raise unless ``#<name> = ...`` may be written."""
        if name in self.predefined or name.startswith(_CONFIGURATION):
            raise ExprError(f"Cannot assign to read-only parameter #<{name}>", col)

    def assign(self, n: int | str, value: float) -> None:
        """Store one assignment (after the whole line has been read, as LinuxCNC does)."""
        if isinstance(n, int):
            self.values[n] = value
        elif n.startswith("_"):
            self.globals[n] = value
        else:
            self.frames[-1].locals[n] = value

    # -- call frames ---------------------------------------------------------------

    def enter(self, frame: Frame, args: list[float] | None) -> None:
        """A call entered in ``frame``: with ``args`` (an O-word call) #1-#30 become them,
        the caller's saved in the frame (an M98 call passes None and shares the
        caller's)."""
        if args is None:
            return
        first = FIRST_ARGUMENT
        frame.saved = self.values[first : first + ARGUMENTS]
        padded = [*args, *([0.0] * (ARGUMENTS - len(args)))]
        self.values[first : first + ARGUMENTS] = padded

    def leave(self, frame: Frame) -> None:
        """The call of ``frame`` returned: the caller's #1-#30 come back."""
        if frame.saved:
            self.values[FIRST_ARGUMENT : FIRST_ARGUMENT + ARGUMENTS] = frame.saved


def _ini_key(name: str) -> str:
    """``_ini[vars]x`` as INI parameters are looked up: ``_ini[VARS]X``."""
    return "_ini[" + name[5:].upper()


def read_var_file(path: str | os.PathLike[str]) -> dict[int, float]:
    """LinuxCNC numbered parameters from a ``.var`` file, as LinuxCNC reads one.

    Each line holding two numbers, ``NUMBER VALUE``, sets that parameter; other lines
    are passed over, as LinuxCNC passes them over. Numbers must rise from line to line
    and lie in 1..5601 (``Parameter file out of order``, ``Parameter number out of
    range``, at the line).
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GCodeError(f"cannot read parameter file: {exc}", source) from None
    params: dict[int, float] = {}
    last = 0
    for line_no, line in enumerate(text.splitlines(), 1):
        pair = _pair(line)
        if pair is None:
            continue
        number, value = pair
        if not 1 <= number < SIZE:
            raise GCodeError("Parameter number out of range", source, line_no, 1)
        if number <= last:
            raise GCodeError("Parameter file out of order", source, line_no, 1)
        last = number
        params[number] = value
    return params


def _pair(line: str) -> tuple[int, float] | None:
    """``NUMBER VALUE`` at the start of a line (C's ``sscanf("%d %lf")``), or None."""
    fields = line.split()
    if len(fields) < 2:
        return None
    try:
        number = int(fields[0])
        value = float(fields[1])
    except ValueError:
        return None
    return (number, value) if math.isfinite(value) else None


def write_var_file(
    path: str | os.PathLike[str], values: list[float], template: str | os.PathLike[str] | None
) -> None:
    """Write the parameters as LinuxCNC persists them: every parameter the ``template``
    file listed and every required one, ascending, ``NUMBER<tab>VALUE`` with six
    decimals; the file is replaced at once (written beside it and renamed), the one it
    replaces kept as ``FILE.bak``, as LinuxCNC keeps it."""
    listed: set[int] = set()
    if template is not None and Path(template).exists():
        listed = set(read_var_file(template))
    numbers = sorted(listed | set(PERSISTENT))
    out = Path(path)
    if out.is_dir():  # (replacing it would move a whole folder aside)
        raise GCodeError("cannot write parameter file: it is a folder", str(path))
    tmp = out.with_name(out.name + ".new")
    try:
        with tmp.open("w", encoding="utf-8") as f:
            for n in numbers:
                f.write(f"{n}\t{values[n]:.6f}\n")
        if out.exists():
            os.replace(out, out.with_name(out.name + ".bak"))
        os.replace(tmp, out)
    except OSError as exc:
        raise GCodeError(f"cannot write parameter file: {exc.strerror}", str(path)) from None
