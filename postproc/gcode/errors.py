"""The error and warning types of the G-code front end."""

from __future__ import annotations

from collections.abc import Callable

from ..errors import InputError

WARNINGS_KEPT = 1000
"""Warnings one run hands on; past them they are counted, and said once at the end."""


class GCodeError(InputError):
    """A G-code program breaks a rule: carries file, line, column and LinuxCNC's words."""


class GCodeWarning(UserWarning):
    """Something a program does that runs but deserves a look (e.g. an unknown M-code)."""

    def __init__(self, message: str, source: str, line: int, column: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.source = source
        self.line = line
        self.column = column

    def __str__(self) -> str:
        where = f"{self.source}:{self.line}" + (f":{self.column}" if self.column else "")
        return f"{where}: warning: {self.message}"


class CappedWarnings:
    """Hands the first ``WARNINGS_KEPT`` warnings on to ``out`` and counts the rest, so
    that a loop of PRINT or LOG comments cannot grow a report without bound."""

    __slots__ = ("count", "out")

    def __init__(self, out: Callable[[GCodeWarning], None]) -> None:
        self.out = out
        self.count = 0

    def __call__(self, warning: GCodeWarning) -> None:
        self.count += 1
        if self.count <= WARNINGS_KEPT:
            self.out(warning)

    def close(self, source: str, line: int) -> None:
        """Say how many were not handed on, if any."""
        left = self.count - WARNINGS_KEPT
        if left > 0:
            self.out(
                GCodeWarning(
                    f"and {left:,} more warnings (PRINT, LOG and the like) after the first "
                    f"{WARNINGS_KEPT:,}, not listed",
                    source,
                    line,
                )
            )
