"""Arc centres from G2/G3 words, with LinuxCNC's checks (all in program units).

The two in-plane coordinates are called (a, b): X, Y for G17; Z, X for G18;
Y, Z for G19.
"""

from __future__ import annotations

import math

from .codes import ARC_RELATIVE_TOLERANCE, ARC_TOLERANCE, RADIUS_TOLERANCE

_TINY = 1e-12


class ArcError(ValueError):
    """An arc that cannot be made; the message is LinuxCNC's."""


def center_from_offsets(
    start: tuple[float, float],
    end: tuple[float, float],
    center: tuple[float, float],
    inches: bool,
    names: str,
) -> tuple[float, float]:
    """Check a centre-format arc (centre already absolute in program coordinates).

    Fails as the product's contract says: when the end radius differs from the
    start radius by more than 100 × the tolerance, or by more than the tolerance
    and more than 0.1 % of the radius (tolerance 0.0283 mm, 0.002828 in).
    """
    r1 = math.hypot(center[0] - start[0], center[1] - start[1])
    r2 = math.hypot(center[0] - end[0], center[1] - end[1])
    a, b = names
    where = (
        f"start=({a}{start[0]:.4f},{b}{start[1]:.4f}) center=({a}{center[0]:.4f},"
        f"{b}{center[1]:.4f}) end=({a}{end[0]:.4f},{b}{end[1]:.4f}) r1={r1:.4f} r2={r2:.4f}"
    )
    if r1 < RADIUS_TOLERANCE[inches] or r2 < RADIUS_TOLERANCE[inches]:
        raise ArcError(f"Zero-radius arc: {where}")
    tol = ARC_TOLERANCE[inches]
    abs_err = abs(r1 - r2)
    rel_err = abs_err / max(r1, r2)
    if abs_err > 100 * tol or (abs_err > tol and rel_err > ARC_RELATIVE_TOLERANCE):
        raise ArcError(
            f"Radius to end of arc differs from radius to start: {where} "
            f"abs_err={abs_err:.4g} rel_err={rel_err * 100:.4f}%"
        )
    return center


def center_from_radius(
    start: tuple[float, float],
    end: tuple[float, float],
    radius: float,
    clockwise: bool,
    inches: bool,
) -> tuple[float, float]:
    """Centre of an R-format arc; a negative R asks for the arc over 180°."""
    if end[0] == start[0] and end[1] == start[1]:
        raise ArcError("Current point same as end point of arc")
    abs_radius = abs(radius)
    mid = ((end[0] + start[0]) / 2.0, (end[1] + start[1]) / 2.0)
    half = math.hypot(mid[0] - end[0], mid[1] - end[1])
    if half - abs_radius > RADIUS_TOLERANCE[inches]:
        raise ArcError("Arc radius too small to reach end point")
    if half / abs_radius > 1 - _TINY:
        half = abs_radius
    heading = math.atan2(end[1] - start[1], end[0] - start[0])
    theta = heading - math.pi / 2 if clockwise == (radius > 0) else heading + math.pi / 2
    offset = abs_radius * math.cos(math.asin(half / abs_radius))
    return (mid[0] + offset * math.cos(theta), mid[1] + offset * math.sin(theta))
