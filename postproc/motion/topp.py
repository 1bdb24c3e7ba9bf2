"""Time-optimal path parameterisation (TOPP) by reachability, on a grid along the path.

The path is cut into intervals [s_i, s_i+1]; the unknowns are x_i = ṡ² at the grid
points and a constant path acceleration u_i = s̈ over each interval, so that
x_i+1 = x_i + 2·Δ_i·u_i (TOPP-RA, Pham & Pham 2018). Every limit is linear in
(x, u): a quantity q(s) along the path has q̇ = q'·ṡ and q̈ = q'·u + q''·x, so
speed limits cap x and acceleration limits read |A·u + B·x| ≤ H. Each interval
carries the acceleration constraints of both its ends (the end one rewritten with
x_i+1 = x_i + 2Δu), so the constant u of the interval satisfies them where the
path's derivatives jump, too.

Two passes: backward, the largest x_i from which the end is still reachable
(the controllable set [0, K_i]); forward, the greatest u at every step that
stays inside it. Both are sequential recurrences; they run compiled. The largest
feasible x of one interval is the upper root of a concave piecewise-linear gap
function (least upper bound on u minus greatest lower bound), found by Newton
steps from the right, which converge in a few exact steps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..runtime.compiled import compiled


@compiled(inline="always")
def _bounds(A, B, H, j0, j1, x, two_d, k_next):  # pragma: no cover - compiled
    """(hi, hi slope, lo, lo slope) of u at x from constraints j0..j1, next-point cap k_next."""
    hi = (k_next - x) / two_d
    s_hi = -1.0 / two_d
    lo = -x / two_d
    s_lo = -1.0 / two_d
    for j in range(j0, j1):
        a = A[j]
        if a == 0.0:
            continue
        b = B[j] / a
        h = H[j] / abs(a)
        up = h - b * x
        dn = -h - b * x
        if up < hi or (up == hi and -b > s_hi):
            hi = up
            s_hi = -b
        if dn > lo or (dn == lo and -b < s_lo):
            lo = dn
            s_lo = -b
    return hi, s_hi, lo, s_lo


@compiled()
def backward(xcap, delta, offs, used, A, B, H, k_end, until):  # pragma: no cover - compiled
    """Controllable caps K (N+1,): the largest x_i from which the path end is reachable.

    With ``until`` (N+1,) non-empty the pass stops at the first point (from the end)
    where K equals it; the return value is then that point's index, with K valid
    from there on (earlier points would repeat ``until``). Otherwise it returns 0.
    """
    n = len(delta)
    K = np.empty(n + 1)
    K[n] = min(k_end, xcap[n])
    for i in range(n - 1, -1, -1):
        if len(until) and abs(K[i + 1] - until[i + 1]) <= 1e-9 * (1.0 + abs(K[i + 1])):
            return i + 1, K
        if delta[i] == 0.0:
            K[i] = min(xcap[i], K[i + 1])
            continue
        x = xcap[i]
        j0, j1 = offs[i], used[i]
        for j in range(j0, j1):
            if A[j] == 0.0 and B[j] != 0.0:
                x = min(x, H[j] / abs(B[j]))
        two_d = 2.0 * delta[i]
        for _ in range(100):
            hi, s_hi, lo, s_lo = _bounds(A, B, H, j0, j1, x, two_d, K[i + 1])
            g = hi - lo
            if g >= -1e-12 * (abs(hi) + abs(lo)):
                break
            slope = s_hi - s_lo
            if slope >= 0.0:
                x = 0.0
                break
            x -= g / slope
            if x <= 0.0:
                x = 0.0
                break
        K[i] = max(x, 0.0)
    return 0, K


@compiled()
def forward(x0, K, delta, offs, used, A, B, H):  # pragma: no cover - compiled
    """x (N+1,): the greatest path acceleration at every step within the caps K."""
    n = len(delta)
    x = np.empty(n + 1)
    x[0] = min(x0, K[0])
    for i in range(n):
        if delta[i] == 0.0:
            x[i + 1] = min(x[i], K[i + 1])
            continue
        two_d = 2.0 * delta[i]
        hi, _, lo, _ = _bounds(A, B, H, offs[i], used[i], x[i], two_d, K[i + 1])
        u = hi if hi >= lo else 0.5 * (hi + lo)
        x[i + 1] = min(max(x[i] + two_d * u, 0.0), K[i + 1])
    return x


def solve(grid, x0: float, final: bool) -> tuple[int, NDArray[np.float64]]:
    """How many leading intervals of ``grid`` are final, and x at every grid point.

    ``grid`` holds ``xcap`` (N+1,), ``delta`` (N,) and the constraints ``A``, ``B``,
    ``H`` of interval i at ``offs[i]`` .. ``used[i]`` − 1. Planned twice, once stopping
    at the end of the grid and once with the end left open: where the controllable
    caps agree, what comes later cannot change the profile, so those intervals can be
    released.
    """
    g = grid
    _, K = backward(g.xcap, g.delta, g.offs, g.used, g.A, g.B, g.H, 0.0, np.empty(0))
    x = forward(x0, K, g.delta, g.offs, g.used, g.A, g.B, g.H)
    n = len(g.delta)
    if final:
        return n, x
    # the open-ended pass only runs back until it meets the closed one
    agree, _ = backward(g.xcap, g.delta, g.offs, g.used, g.A, g.B, g.H, np.inf, K)
    return max(agree - 1, 0), x
