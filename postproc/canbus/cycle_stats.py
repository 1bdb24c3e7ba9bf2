"""What the cycle clock did: late cycles, SYNC jitter and the master's response time.

Both durations are kept as log-spaced histograms, not lists: a stream of any length
(an hour at 1 kHz is 3.6 M cycles) holds the same few kilobytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class Quantiles:
    """Bounded-memory quantiles of non-negative durations (s), within 1 % above.

    Bin i holds durations in (FLOOR·STEP^(i-1), FLOOR·STEP^i]; bin 0 everything up to
    FLOOR (1 µs), the last everything beyond FLOOR·STEP^(BINS-2) (about 100 s, an
    infinite duration included). A quantile is the upper edge of the bin that holds its
    sample (numpy's "higher" method), so up to 100 s it is never below the exact value
    and at most 1 % above it.
    """

    FLOOR = 1e-6
    STEP = 1.01
    BINS = 1853

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.n = 0
        self._log_step = math.log(self.STEP)
        self._top = self.FLOOR * self.STEP ** (self.BINS - 2)

    def add(self, seconds: float) -> None:
        """Count one duration."""
        if seconds <= self.FLOOR:
            i = 0
        elif seconds > self._top:
            i = self.BINS - 1
        else:
            i = math.ceil(math.log(seconds / self.FLOOR) / self._log_step)
        self.counts[i] += 1
        self.n += 1

    def quantile(self, q: float) -> float:
        """The q-quantile (0 < q ≤ 1) in seconds, within 1 % above; 0 when empty."""
        if self.n == 0:
            return 0.0
        rank = math.ceil(q * (self.n - 1)) + 1  # the sample numpy's "higher" method picks
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        return self.FLOOR * self.STEP**i


@dataclass
class CycleStats:
    """What the cycle clock did.

    ``jitter``: each SYNC's deviation from its time (own SYNC) or each SYNC interval's
    from the period (periodic SYNC). ``response``: from a SYNC to the last of the next
    setpoints leaving the master, the share of the period the master uses.
    """

    period_s: float
    cycles: int = 0
    late_cycles: int = 0
    jitter: Quantiles = field(default_factory=Quantiles)
    response: Quantiles = field(default_factory=Quantiles)

    @property
    def jitter_p99_ms(self) -> float:
        return self.jitter.quantile(0.99) * 1000.0

    @property
    def response_p99_ms(self) -> float:
        return self.response.quantile(0.99) * 1000.0

    @property
    def on_time_share(self) -> float:
        return 1.0 - self.late_cycles / self.cycles if self.cycles else 1.0

    def as_dict(self) -> dict[str, Any]:
        """The report's clock fields (milliseconds)."""
        return {
            "cycles": self.cycles,
            "late_cycles": self.late_cycles,
            "on_time_share": self.on_time_share,
            "jitter_p99_ms": self.jitter_p99_ms,
            "response_p99_ms": self.response_p99_ms,
            "period_ms": self.period_s * 1000.0,
        }
