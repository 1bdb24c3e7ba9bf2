"""The error and warning types of the G-code front end."""

from __future__ import annotations

from ..errors import InputError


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
