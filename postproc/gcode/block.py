"""One line's block: its words with their values, as LinuxCNC's ``block`` holds them.

:mod:`.words` fills it from a parsed line; :mod:`.checks` checks it as a whole; the
executing modules read it. Only data and the questions every stage asks of it.
"""

from __future__ import annotations

from .reader import Line

AXIS_LETTERS = "xyzabc"
"""The axis words, in the order of a position's six values."""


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

    def column(self, letter: str | None, nth: int = 1) -> int | None:
        """The column of the ``nth`` word ``letter`` (None: not there, or no letter)."""
        if letter is None:
            return None
        where = self.pos.get(letter.lower())
        if where and len(where) >= nth:
            return self.read.column(where[nth - 1])
        return None


def has_axes(w: dict[str, float]) -> bool:
    """Whether the words hold an axis word or a polar one."""
    return any(letter in w for letter in "xyzabc@^")


def first_axis(w: dict[str, float]) -> str | None:
    """The first axis word present (where an error about the axes points)."""
    return next((letter for letter in AXIS_LETTERS if letter in w), None)
