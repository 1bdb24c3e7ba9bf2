"""The workspace drawn for ``hexapod workspace --plot``: sections at several heights and
the dexterous curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..workspace import Workspace

SECTIONS = 5
"""Heights drawn, evenly inside the workspace's z range."""


def heights(w: Workspace, count: int = SECTIONS) -> np.ndarray:
    """``count`` heights (mm) evenly inside the workspace's z bounds (none if it is empty)."""
    if not w.faces:
        return np.empty(0)
    lo, hi = w.faces["-z"].value, w.faces["+z"].value
    return lo + (hi - lo) * (np.arange(count) + 0.5) / count


def draw(w: Workspace, path: Path) -> None:
    """Sections (each row's chords as bars, at their height's colour) and the curve, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(14, 9))
    slices = w.slices(heights(w))
    h = w.grid.h if w.grid else 1.0
    o = w.orientation_deg
    fig.suptitle(
        f"{w.machine.name}: the machinable volume at roll {o[0]:g}, pitch {o[1]:g}, "
        f"yaw {o[2]:g} deg (plate frame; each row's chords, rows {h:.2f} mm apart)"
    )
    for ax, s in zip(axes.flat, slices, strict=False):
        for row in s["rows"]:
            x = row["x"]
            for a, b in zip(x[0::2], x[1::2], strict=True):
                ax.add_patch(plt.Rectangle((a, row["y"] - h / 2), b - a, h, color="#2b6cb0", lw=0))
        ax.plot([0], [0], "k+", markersize=10)
        ax.set_xlim(w.faces["-x"].value - h, w.faces["+x"].value + h)
        ax.set_ylim(w.faces["-y"].value - h, w.faces["+y"].value + h)
        ax.set_aspect("equal")
        ax.set_title(f"z = {s['z']:.1f} mm", fontsize=10)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    cx = axes.flat[-1]
    d = w.dexterous
    if d is not None:
        cx.plot(d.tilt_deg, d.volume_mm3 / 1e6, "o-", color="#2b6cb0")
        cx.axvline(
            d.null_tilt_deg,
            color="#c53030",
            linestyle="--",
            label=f"null from {d.null_tilt_deg:.2f}°",
        )
        cx.legend()
    cx.set_xlabel("tilt θ (deg, about any horizontal axis)")
    cx.set_ylabel("dexterous volume (L)")
    cx.set_title(f"reachable at every tilt up to θ, yaw within ±{w.yaw_deg:g}°")
    cx.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
