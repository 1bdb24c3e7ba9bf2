"""Leg-extension plots for `hexapod post --plot`: bounded memory whatever the length.

:class:`Envelope` keeps at most ``2 × buckets`` min/max pairs per leg: when the
buckets fill up, neighbours merge and each bucket covers twice the samples, so
a plot of a ten-hour program costs the same as one of a minute.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..checks.limits import Span


class Envelope:
    """Per-bucket min and max of six series against time, merged as the stream grows."""

    def __init__(self, buckets: int = 2000) -> None:
        self.limit = buckets
        self.size = 1  # samples per bucket
        self.t: list[float] = []
        self.lo: list[NDArray] = []
        self.hi: list[NDArray] = []
        self._pend_t: list[NDArray] = []
        self._pend_v: list[NDArray] = []
        self._pend_n = 0

    def add(self, t: NDArray[np.float64], values: NDArray[np.float64]) -> None:
        """Append samples (t (n,), values (n, 6))."""
        self._pend_t.append(t)
        self._pend_v.append(values)
        self._pend_n += len(t)
        if self._pend_n >= self.size:
            self._drain(final=False)

    def _drain(self, final: bool) -> None:
        t = np.concatenate(self._pend_t)
        v = np.concatenate(self._pend_v)
        full = len(t) if final else (len(t) // self.size) * self.size
        if full:
            edges = np.arange(0, full, self.size)
            self.t.extend(t[edges].tolist())
            self.lo.extend(np.minimum.reduceat(v[:full], edges))
            self.hi.extend(np.maximum.reduceat(v[:full], edges))
        self._pend_t, self._pend_v = [t[full:]], [v[full:]]
        self._pend_n = len(t) - full
        while len(self.t) > 2 * self.limit:
            self.t = self.t[::2]
            lo, hi = np.array(self.lo), np.array(self.hi)
            m = len(lo) // 2 * 2
            self.lo = list(np.minimum(lo[0:m:2], lo[1:m:2])) + list(lo[m:])
            self.hi = list(np.maximum(hi[0:m:2], hi[1:m:2])) + list(hi[m:])
            self.size *= 2

    def arrays(self) -> tuple[NDArray, NDArray, NDArray]:
        """(t, lo, hi) with lo/hi of shape (buckets, 6)."""
        if self._pend_n:
            self._drain(final=True)
        return np.array(self.t), np.array(self.lo), np.array(self.hi)


def plot_extensions(
    path: str,
    envelope: Envelope,
    retracted: float,
    stroke: float,
    spans: Sequence[Span],
    title: str,
) -> None:
    """Six leg extensions against time, the stroke band, and the violation spans."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, lo, hi = envelope.arrays()
    fig, ax = plt.subplots(figsize=(11, 5.5), dpi=110)
    ax.axhspan(0.0, stroke, color="0.93", zorder=0, label=f"stroke 0..{stroke:g} mm")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.axhline(stroke, color="0.5", lw=0.8)
    for i in range(6):
        lo_i, hi_i = lo[:, i] - retracted, hi[:, i] - retracted
        (curve,) = ax.plot(t, 0.5 * (lo_i + hi_i), lw=1.1, label=f"leg {i + 1}")
        if not np.allclose(lo_i, hi_i):  # several samples per pixel: show their spread
            ax.fill_between(t, lo_i, hi_i, color=curve.get_color(), alpha=0.35, lw=0)
    for k, s in enumerate(spans):
        ax.axvspan(
            s.t_start,
            max(s.t_end, s.t_start + 1e-3),
            color="tab:red",
            alpha=0.18,
            lw=0,
            label="violation" if k == 0 else None,
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("extension (mm)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8, ncols=4)
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
