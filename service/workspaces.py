"""Workspace maps for the service: computed once per machine and parameters, off the loop.

A map takes seconds, so a request never waits for one: the first asks for it and
is told to come back (202 with Retry-After), and the map is computed in the
background, one at a time, and kept (the most recent ``KEEP``). When ``PENDING``
maps are already waiting, a request for another is refused for now (429).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from postproc.machine import Machine
from postproc.output.workspace_figure import heights
from postproc.workspace import workspace
from postproc.workspace.dexterous import levels, orientations
from postproc.workspace.margins import Evaluator

KEEP = 32
"""Maps kept."""
PENDING = 8
"""Maps that may wait to be computed at once."""
CELLS = 80
"""The service's grid: a little coarser than the command's default, for a quicker answer."""


@dataclass(frozen=True)
class Params:
    """What a map depends on, besides the machine."""

    orientation: tuple[float, float, float] | None
    tilt: float
    yaw: float
    tilt_steps: int
    tolerance: float


class Workspaces:
    """The kept maps, and the one thread that computes them."""

    def __init__(self) -> None:
        self._done: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
        self._running: dict[tuple, Future] = {}
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workspace-map")

    def get(self, machine: Machine, params: Params) -> dict[str, Any] | bool | None:
        """The map if kept; None if it is being computed (now or soon); False if too many
        are waiting to take it on."""
        key = (hashlib.sha256(machine.to_toml().encode()).hexdigest(), params)
        with self._lock:
            if key in self._done:
                self._done.move_to_end(key)
                return self._done[key]
            if key in self._running:
                return None
            if len(self._running) >= PENDING:
                return False
            self._running[key] = self._pool.submit(self._compute, key, machine, params)
            return None

    def _compute(self, key: tuple, machine: Machine, params: Params) -> None:
        try:
            result = report(machine, params)
        except Exception as exc:  # kept, so the client sees what broke instead of waiting
            result = {"error": f"{type(exc).__name__}: {exc}"}
        with self._lock:
            self._running.pop(key, None)
            self._done[key] = result
            while len(self._done) > KEEP:
                self._done.popitem(last=False)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def report(machine: Machine, params: Params) -> dict[str, Any]:
    """The workspace report with its sections: at the orientation, or (``tilt`` > 0) of
    the points reachable at every tilt up to it, yaw within ±``yaw``."""
    o = None if params.orientation is None else np.array(params.orientation)
    w = workspace(
        machine, o, params.tolerance, CELLS, params.yaw, max(params.tilt_steps, 1),
        dexterous=params.tilt_steps > 0,
    )  # fmt: skip
    out = w.as_dict()
    ev = None
    if params.tilt > 0 or params.yaw > 0:
        tilts = levels(params.tilt) if params.tilt > 0 else np.zeros(1)
        ev = Evaluator(
            machine, orientations(machine, w.orientation_deg, tilts, params.yaw), w.limits
        )
    out["sections_tilt_deg"] = params.tilt
    out["sections"] = w.slices(heights(w, 7), ev)
    return out
