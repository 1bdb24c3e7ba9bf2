"""The cycle clock's bounded quantiles against numpy's exact ones."""

import math

import numpy as np
import pytest

from postproc.canbus.cycle_stats import CycleStats, Quantiles


@pytest.mark.parametrize("q", [0.5, 0.9, 0.99, 1.0])
@pytest.mark.parametrize("n", [1, 7, 100, 20_000])
def test_quantile_is_the_higher_sample_within_one_percent(q, n):
    rng = np.random.default_rng(n)
    x = rng.lognormal(mean=math.log(2e-3), sigma=1.5, size=n)  # ~µs to ~100 ms
    h = Quantiles()
    for v in x.tolist():
        h.add(v)
    exact = float(np.percentile(x, 100 * q, method="higher"))
    assert h.n == n
    assert exact <= h.quantile(q) <= 1.01 * exact


def test_quantile_edges():
    h = Quantiles()
    assert h.quantile(0.99) == 0.0  # nothing counted
    for v in (0.0, 1e-9, Quantiles.FLOOR):
        h.add(v)
    assert h.quantile(1.0) == Quantiles.FLOOR  # at or below the floor: the floor
    h.add(math.inf)  # a cycle whose SYNC is no longer known
    assert h.quantile(1.0) >= 100.0 and h.quantile(0.5) == Quantiles.FLOOR


def test_memory_does_not_grow_with_the_stream():
    h = Quantiles()
    size = h.counts.nbytes
    for v in np.random.default_rng(1).exponential(1e-3, 200_000).tolist():
        h.add(v)
    assert h.counts.nbytes == size and h.counts.sum() == 200_000


def test_report_fields_in_milliseconds():
    s = CycleStats(period_s=0.004, cycles=10, late_cycles=1)
    s.jitter.add(0.0005)
    s.response.add(0.002)
    d = s.as_dict()
    assert d["period_ms"] == 4.0 and d["on_time_share"] == 0.9
    assert 0.5 <= d["jitter_p99_ms"] <= 0.505 and 2.0 <= d["response_p99_ms"] <= 2.02
