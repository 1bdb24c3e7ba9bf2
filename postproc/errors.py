"""The errors a command reports as a message, never a traceback: bad input (with where it is
and which rule it breaks), and a program refused because it does not fit the machine."""

from __future__ import annotations


class InputError(Exception):
    """Bad user input: a G-code program, a machine file, a CSV table or an option.

    ``source`` names the input (a path, ``<stdin>``, ``<text>``); ``line`` and
    ``column`` are 1-based and optional; ``field`` names a structured field
    (a TOML key path or a CSV column). ``str()`` gives the compiler-style
    ``SOURCE:LINE:COL: error: MESSAGE`` form every front end prints.
    """

    def __init__(
        self,
        message: str,
        source: str = "<input>",
        line: int | None = None,
        column: int | None = None,
        field: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.source = source
        self.line = line
        self.column = column
        self.field = field

    def __reduce__(self):
        """Pickled whole (a worker process raises it again in the parent), place included."""
        return type(self), (self.message, self.source, self.line, self.column, self.field)

    @property
    def where(self) -> str:
        """``source[:line[:column]]``, the place the error points at."""
        parts = [self.source]
        if self.line is not None:
            parts.append(str(self.line))
            if self.column is not None:
                parts.append(str(self.column))
        return ":".join(parts)

    def __str__(self) -> str:
        field = f"{self.field}: " if self.field else ""
        return f"{self.where}: error: {field}{self.message}"


class Refused(Exception):
    """The program does not fit the machine, so nothing is streamed (the CLI exits 1)."""
