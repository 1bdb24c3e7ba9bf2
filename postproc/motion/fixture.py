"""Where the part sits on the plate: a fixture maps machine positions onto the top plate.

The interpreter's machine coordinates (program coordinates plus the program's
own work and G92 offsets) are taken as the part's coordinates. A fixture
``(x, y, z, c)`` puts the part's zero at ``(x, y, z)`` mm in the top-plate frame,
turned by ``c`` deg about the plate's normal, so a machine position ``p`` is the
plate point

    q = Rz(c)·p + (x, y, z),

and A, B, C are unchanged (they still turn the part about the tool tip, about the
base axes; docs/posemap.md). The fixture is applied to canonical moves, between
the interpreter and the planner, so it composes with whatever the program does
with G54–G59.3 and G92. The identity fixture (0, 0, 0, 0) is today's
convention: the machine position is the plate point.

A turn ``c`` presents the part to the tool the same way only while the part is
not tilted (the tool is symmetric about its axis), so a fixture with ``c ≠ 0``
refuses moves that tilt (A or B not 0) and arcs outside the XY plane.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..canon import Arc, Dwell, Event, Feed, Move, Rapid
from ..errors import InputError


@dataclass(frozen=True)
class Fixture:
    """The part's zero on the plate: x, y, z (mm, plate frame) and c (deg, about its normal)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    c: float = 0.0

    @classmethod
    def parse(cls, text: str, where: str = "--fixture") -> Fixture:
        """``X,Y,Z`` or ``X,Y,Z,C`` (mm, deg); an :class:`InputError` naming ``where``."""
        parts = [p.strip() for p in text.split(",")]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise InputError(f"expected X,Y,Z[,C] as numbers, got {text!r}", where) from None
        if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
            raise InputError("expected X,Y,Z[,C]: three or four finite numbers", where)
        return cls(*values)

    @classmethod
    def of(cls, values: Iterable[float]) -> Fixture:
        """From a sequence ``[x, y, z]`` or ``[x, y, z, c]``."""
        return cls(*(float(v) for v in values))

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z, self.c]

    @property
    def identity(self) -> bool:
        return self == Fixture()

    def _rot(self) -> tuple[float, float]:
        c = math.radians(self.c)
        return math.cos(c), math.sin(c)

    def to_plate(self, pos: NDArray[np.float64]) -> NDArray[np.float64]:
        """Machine positions (n, 6) → plate positions (n, 6): x, y, z moved, a, b, c kept."""
        co, si = self._rot()
        out = np.array(pos, dtype=np.float64, copy=True)
        out[:, 0] = co * pos[:, 0] - si * pos[:, 1] + self.x
        out[:, 1] = si * pos[:, 0] + co * pos[:, 1] + self.y
        out[:, 2] = pos[:, 2] + self.z
        return out

    def to_machine(self, plate: NDArray[np.float64]) -> NDArray[np.float64]:
        """Plate positions (n, 6) or (6,) → the machine positions the program sees there."""
        q = np.asarray(plate, dtype=np.float64)
        co, si = self._rot()
        out = q.copy()
        dx, dy = q[..., 0] - self.x, q[..., 1] - self.y
        out[..., 0] = co * dx + si * dy
        out[..., 1] = -si * dx + co * dy
        out[..., 2] = q[..., 2] - self.z
        return out

    def apply(self, moves: Iterable[Move], source: str = "program") -> Iterator[Move]:
        """The moves with every position on the plate (arc centres too)."""
        if self.identity:
            yield from moves
            return
        co, si = self._rot()
        x0, y0, z0 = self.x, self.y, self.z
        turned = self.c != 0.0

        def place(p: tuple) -> tuple:
            return (co * p[0] - si * p[1] + x0, si * p[0] + co * p[1] + y0, p[2] + z0, *p[3:])

        for m in moves:
            cls = type(m)
            if turned and cls is not Event and (m.end[3] != 0.0 or m.end[4] != 0.0):
                raise InputError(
                    "a fixture turned by C cannot carry a tilted part (A or B not 0): "
                    "the tilt axes would change relative to the part",
                    source,
                    m.line,
                )
            end = place(m.end)
            if cls is Feed:
                yield Feed(m.line, end, m.feed, m.time, m.path)
            elif cls is Rapid:
                yield Rapid(m.line, end, m.path)
            elif cls is Arc:
                if turned and m.plane != "XY":
                    raise InputError(
                        f"a fixture turned by C cannot carry an arc in the {m.plane} plane",
                        source,
                        m.line,
                    )
                center = place((*m.center, 0.0, 0.0, 0.0))[:3]
                yield Arc(
                    m.line, end, m.feed, m.time, m.path, center, m.plane, m.direction, m.turns
                )
            elif cls is Dwell:
                yield Dwell(m.line, end, m.seconds)
            elif cls is Event:
                yield Event(m.line, end, m.name, m.value)
            else:  # pragma: no cover - every canonical kind is listed above
                raise TypeError(f"unknown move {m!r}")
