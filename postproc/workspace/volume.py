"""The machinable volume at one orientation (:func:`workspace`), what fits in it and
its dexterous curve: the method of :mod:`postproc.workspace`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..machine import Machine, posemap
from . import CELLS, TILT_STEPS, TOLERANCE, margins
from .dexterous import Dexterous, curve
from .extent import Extreme, extremes
from .grid import Crossings, Grid, chord_volume, crossings, locate
from .margins import Evaluator, Limits, Orientations
from .mesh import mesh
from .stock import Box, Cylinder, largest_box, largest_cylinder


@dataclass
class Workspace:
    """The machinable volume at one orientation, with what fits in it and the dexterous
    curve about it (see :func:`workspace`). ``boundary`` holds the refined crossings of
    the grid's lines in x, each within ``tolerance`` of the boundary."""

    machine: Machine
    orientation_deg: NDArray[np.float64]
    yaw_deg: float
    tolerance: float
    grid: Grid | None
    inside: NDArray[np.bool_] | None
    volume: float
    boundary: Crossings | None
    faces: dict[str, Extreme]
    box: Box
    cylinder: Cylinder
    dexterous: Dexterous | None
    evaluations: int
    limits: Limits

    def evaluator(self) -> Evaluator:
        """Membership at this workspace's orientation, under its limits."""
        return Evaluator(
            self.machine, Orientations.of(self.machine, self.orientation_deg), self.limits
        )

    def slices(
        self, heights: NDArray[np.float64], ev: Evaluator | None = None
    ) -> list[dict[str, Any]]:
        """The workspace's section at each height z (mm): per row y, its chords in x (of
        the set ``ev`` decides, a part of this one: by default this one)."""
        if self.grid is None:
            return [{"z": float(z), "rows": []} for z in heights]
        ev = ev or self.evaluator()
        g = self.grid
        out = []
        for z in heights:
            plane = Grid(
                np.array([g.origin[0], g.origin[1], float(z)]), g.h, (1, g.shape[1], g.shape[2])
            )
            inside = ev.inside(plane.nodes()).reshape(plane.shape)
            x = crossings(ev, plane, inside, 0, self.tolerance)
            order = np.lexsort((x.points[:, 0], x.line))
            rows: dict[int, list[float]] = {}
            for line, px in zip(x.line[order], x.points[order, 0], strict=True):
                rows.setdefault(int(line), []).append(round(float(px), 4))
            ys = plane.axis(1)
            out.append(
                {
                    "z": float(z),
                    "rows": [
                        {"y": round(float(ys[k]), 4), "x": v} for k, v in sorted(rows.items())
                    ],
                }
            )
        self.evaluations += ev.counted
        return out

    def mesh(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The boundary as a closed outward triangle mesh: vertices (v, 3), triangles (t, 3)."""
        if self.grid is None:
            return np.empty((0, 3)), np.empty((0, 3), dtype=np.int64)
        ev = self.evaluator()
        out = mesh(ev, self.grid, self.inside, self.tolerance)
        self.evaluations += ev.counted
        return out

    def as_dict(self) -> dict[str, Any]:
        """The report (``hexapod workspace --json``; the service's workspace resource)."""
        lo = [self.faces[f"-{a}"].value if self.faces else 0.0 for a in "xyz"]
        hi = [self.faces[f"+{a}"].value if self.faces else 0.0 for a in "xyz"]
        d = self.dexterous
        return {
            "machine": self.machine.name,
            "orientation_deg": [float(v) for v in self.orientation_deg],
            "yaw_deg": self.yaw_deg,
            "tolerance_mm": self.tolerance,
            "home_mm": [float(v) for v in posemap.home_position(self.machine)[:3]],
            "grid_mm": self.grid.h if self.grid else None,
            "volume_mm3": self.volume,
            "bounds_mm": {a: [lo[k], hi[k]] for k, a in enumerate("xyz")},
            "largest_box_mm": {"center": _list(self.box.center), "size": _list(self.box.size)},
            "largest_cylinder_mm": {
                "center": _list(self.cylinder.center),
                "radius": self.cylinder.radius,
                "height": self.cylinder.height,
            },
            "binding": {f: margins.name(e.code) for f, e in self.faces.items()},
            "faces": {
                f: {**margins.detail(e.code), "at": _list(e.point)} for f, e in self.faces.items()
            },
            "dexterous": []
            if d is None
            else [
                {"tilt_deg": float(t), "volume_mm3": float(v)}
                for t, v in zip(d.tilt_deg, d.volume_mm3, strict=True)
            ],
            "dexterous_null_tilt_deg": None if d is None else d.null_tilt_deg,
            "dexterous_last_point_mm": None if d is None else _list(d.last_point),
            "evaluations": self.evaluations,
        }


def _list(v: NDArray[np.float64]) -> list[float]:
    return [round(float(x), 6) for x in v]


def workspace(
    machine: Machine,
    orientation_deg: NDArray[np.float64] | None = None,
    tolerance: float = TOLERANCE,
    cells: int = CELLS,
    yaw_deg: float = 0.0,
    tilt_steps: int = TILT_STEPS,
    limits: Limits | None = None,
    dexterous: bool = True,
    progress: Callable[[str, float], None] | None = None,
) -> Workspace:
    """Map the machinable volume of ``machine`` at ``orientation_deg`` (home's if None):
    the volume, its reach and binding limit on each face, the largest box and upright
    cylinder inside, and (``dexterous``) the curve over ``tilt_steps`` tilts."""
    rpy = machine.home[3:].copy() if orientation_deg is None else np.asarray(orientation_deg, float)
    limits = limits or Limits.of(machine)
    ev = Evaluator(machine, Orientations.of(machine, rpy), limits)
    say = progress or (lambda what, share: None)
    say("locating", 0.0)
    found = locate(ev, cells)
    if found is None:
        return Workspace(
            machine, rpy, yaw_deg, tolerance, None, None, 0.0, None, {},
            Box(np.zeros(3), np.zeros(3)), Cylinder(np.zeros(3), 0.0, 0.0), None,
            ev.counted, limits,
        )  # fmt: skip
    grid, inside, code = found
    say("chords", 0.2)
    x = crossings(ev, grid, inside, 0, tolerance, code)
    volume = chord_volume(grid, x)
    say("faces", 0.4)
    faces = extremes(ev, grid, inside, tolerance)
    say("stock", 0.5)
    box = largest_box(ev, grid, inside, tolerance)
    cylinder = largest_cylinder(ev, grid, inside, tolerance)
    dex = None
    if dexterous:
        say("dexterous", 0.6)
        dex = curve(
            machine, rpy, yaw_deg, grid, inside, tilt_steps, tolerance, limits,
            lambda share: say("dexterous", 0.6 + 0.4 * share),
        )  # fmt: skip
    say("done", 1.0)
    total = ev.counted + (dex.evaluations if dex else 0)
    return Workspace(
        machine, rpy, yaw_deg, tolerance, grid, inside, volume, x, faces, box, cylinder, dex,
        total, limits,
    )  # fmt: skip
