"""What the bed can machine: the part points it can bring to the tool, at an orientation.

Coordinates are the part's machine coordinates (the plate frame, mm): what a
program uses with no work offset, so that on ``paper`` the home position is
X0 Y0 Z50. The orientation is the plate's pose angles roll, pitch, yaw (deg),
home's by default. A point is in the machinable volume when every limit the
checks hold is met with the plate carrying it to the tool tip: both stroke ends,
both joint cones, the clearance between legs and the condition number
(:mod:`.margins`). The method and its checks are in docs/workspace.md.
"""

from __future__ import annotations

from ..runtime.lazy import lazy_names

TOLERANCE = 0.05
"""mm: every boundary point reported is within this of the boundary."""
CELLS = 100
"""Grid steps along the workspace's longest side."""
TILT_STEPS = 10
"""Tilts sampled by the dexterous curve."""

__all__ = [
    "CELLS",
    "TILT_STEPS",
    "TOLERANCE",
    "Evaluator",
    "Limits",
    "Orientations",
    "Workspace",
    "workspace",
]

_LAZY = {
    "Workspace": "volume",
    "workspace": "volume",
    "Evaluator": "margins",
    "Limits": "margins",
    "Orientations": "margins",
}
"""Names loaded at their first use: the defaults above serve a command's options
without loading the compiled kernels."""


__getattr__ = lazy_names(__name__, _LAZY)
