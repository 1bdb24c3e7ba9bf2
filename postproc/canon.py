"""Canonical moves: the seam between the G-code language and motion.

Everything downstream of the interpreter (planner, checks, sinks) sees only
these objects and never G-code. Every move carries the 1-based ``line`` of the
program it came from and ``end``, the position after it: ``x, y, z`` in mm and
``a, b, c`` in deg, in machine coordinates (program coordinates plus the work
offset plus the G92/G52 offset; the tool length offset is not applied, the tool
being fixed on a hexapod bed).

Kinds: ``rapid`` (machine rapid rate), ``feed`` (straight line at ``feed``
mm/min, or taking ``time`` s under inverse-time feed), ``arc`` (circle or helix:
``center``, ``plane``, ``direction``, ``turns``), ``dwell`` (``seconds``) and
``event`` (everything that is not motion: spindle, coolant, tool, messages,
stops, program end; ``name`` and ``value``).
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

Position = tuple[float, float, float, float, float, float]

PLANES = ("XY", "ZX", "YZ")
"""Arc planes: G17 XY (normal +Z), G18 ZX (normal +Y), G19 YZ (normal +X)."""


class PathControl(NamedTuple):
    """The path-control mode a move was programmed under (G61, G61.1, G64).

    ``mode`` is ``"G61"`` (exact path), ``"G61.1"`` (exact stop) or ``"G64"``
    (blending); ``tolerance`` is G64's P (mm) and ``naive_tolerance`` its Q (mm),
    None when not given.
    """

    mode: str
    tolerance: float | None = None
    naive_tolerance: float | None = None

    @property
    def exact(self) -> bool:
        """True when the path must stop exactly at the end of the move (G61, G61.1)."""
        return self.mode != "G64"


EXACT_PATH = PathControl("G61")
BLEND = PathControl("G64")


class Move:
    """Base of all canonical moves: source line and end position."""

    __slots__ = ("end", "line")
    kind: ClassVar[str] = ""

    def __init__(self, line: int, end: Position) -> None:
        self.line = line
        self.end = end

    def as_dict(self) -> dict[str, Any]:
        """The JSON form used by ``hexapod parse`` (one object per move)."""
        return {"line": self.line, "kind": self.kind, "end": list(self.end), "feed": None}

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.as_dict().items() if k != "kind")
        return f"{type(self).__name__}({fields})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.as_dict() == self.as_dict()  # type: ignore[union-attr]

    __hash__ = None  # type: ignore[assignment]


class Rapid(Move):
    """Straight traverse at the machine's rapid rate (G0, and rapids inside cycles)."""

    __slots__ = ("path",)
    kind = "rapid"

    def __init__(self, line: int, end: Position, path: PathControl) -> None:
        self.line = line
        self.end = end
        self.path = path


class Feed(Move):
    """Straight cut at ``feed`` mm/min, or in ``time`` s under inverse time (G93)."""

    __slots__ = ("feed", "path", "time")
    kind = "feed"

    def __init__(
        self, line: int, end: Position, feed: float | None, time: float | None, path: PathControl
    ) -> None:
        self.line = line
        self.end = end
        self.feed = feed
        self.time = time
        self.path = path

    def as_dict(self) -> dict[str, Any]:
        d = super().as_dict()
        d["feed"] = self.feed
        if self.time is not None:
            d["time"] = self.time
        return d


class Arc(Feed):
    """Circular or helical cut from the previous position to ``end``.

    ``center`` is in machine coordinates (mm): the two in-plane coordinates of
    the circle's centre, and for the third (helical) axis its value at the arc's
    start. ``direction`` is ``cw`` or ``ccw`` seen from the positive end of the
    plane's normal. ``turns`` (P, at least 1) counts revolutions: the sweep is the
    angle from start to end (in (0°, 360°], a full circle when they coincide in
    the plane) plus 360° × (turns − 1). The helical axis and A, B, C move
    linearly with the swept angle.
    """

    __slots__ = ("center", "direction", "plane", "turns")
    kind = "arc"

    def __init__(
        self,
        line: int,
        end: Position,
        feed: float | None,
        time: float | None,
        path: PathControl,
        center: tuple[float, float, float],
        plane: str,
        direction: str,
        turns: int,
    ) -> None:
        super().__init__(line, end, feed, time, path)
        self.center = center
        self.plane = plane
        self.direction = direction
        self.turns = turns

    def as_dict(self) -> dict[str, Any]:
        d = super().as_dict()
        d["center"] = list(self.center)
        d["plane"] = self.plane
        d["direction"] = self.direction
        d["turns"] = self.turns
        return d


class Dwell(Move):
    """Hold still for ``seconds`` (G4, and dwells inside G82/G89)."""

    __slots__ = ("seconds",)
    kind = "dwell"

    def __init__(self, line: int, end: Position, seconds: float) -> None:
        self.line = line
        self.end = end
        self.seconds = seconds

    def as_dict(self) -> dict[str, Any]:
        d = super().as_dict()
        d["seconds"] = self.seconds
        return d


class Event(Move):
    """A non-motion command passed through in program order.

    Names: ``message`` (value: text; MSG), ``debug`` (DEBUG text), ``spindle_speed``
    (rpm), ``spindle`` (``cw``/``ccw``/``off``), ``spindle_mode`` (``rpm``/``css``),
    ``spindle_orient`` (M19 R), ``tool_select`` (T), ``tool_change`` (the tool now in
    the spindle), ``set_tool`` (M61 Q), ``tool_offset`` (the tool length offset now in
    use: ``{"tool": number or None, "offset": [x, y, z]}`` in mm, LinuxCNC's axes, the
    tool along −Z), ``tool_table`` (G10 L1/L10/L11 changed that tool), ``coolant``
    (``mist``/``flood``/``off``), ``override`` (M48-M53 code), ``io`` (M62-M68 code),
    ``program_stop`` (M0), ``optional_stop`` (M1), ``pallet_change`` (M60),
    ``program_end`` (M2 or M30), ``mcode`` (an unknown M-code, value: its number).
    """

    __slots__ = ("name", "value")
    kind = "event"

    def __init__(self, line: int, end: Position, name: str, value: Any = None) -> None:
        self.line = line
        self.end = end
        self.name = name
        self.value = value

    def as_dict(self) -> dict[str, Any]:
        d = super().as_dict()
        d["name"] = self.name
        d["value"] = self.value
        return d

    @property
    def stops_motion(self) -> bool:
        """True for events the planner must come to a full stop at."""
        return self.name in ("program_stop", "optional_stop", "pallet_change", "program_end")
