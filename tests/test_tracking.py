"""Tracking error against a per-sample computation written here."""

import numpy as np

from postproc import machine as machine_mod
from postproc.checks.tracking import Tracker
from postproc.machine import kinematics as kin


def _rot(rpy_deg):
    r, p, y = np.radians(rpy_deg)
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_per_line_and_overall_errors_match_a_sample_by_sample_count():
    m = machine_mod.load("paper")
    rng = np.random.default_rng(7)
    n = 900
    cmd = m.home + np.column_stack([rng.uniform(-5, 5, (n, 3)), rng.uniform(-1, 1, (n, 3))])
    act = cmd + np.column_stack([rng.normal(0, 0.01, (n, 3)), rng.normal(0, 0.002, (n, 3))])
    line = np.repeat(rng.permutation(60) + 1, n // 60)  # lines out of order, like a loop
    t = np.arange(n) * m.cycle_s
    tracker = Tracker(m)
    for lo in range(0, n, 250):  # blocks that cut lines apart
        sl = slice(lo, lo + 250)
        tracker.add(t[sl], line[sl], cmd[sl], kin.inverse(m, act[sl]))
    r = tracker.report()

    pos = np.array([np.linalg.norm(a[:3] - c[:3]) * 1000 for a, c in zip(act, cmd, strict=True)])
    ang = []
    for a, c in zip(act, cmd, strict=True):
        rel = _rot(c[3:]).T @ _rot(a[3:])
        ang.append(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1))))
    ang = np.array(ang)
    assert r["fk_unconverged"] == 0
    np.testing.assert_allclose(r["max_position_error_um"], pos.max(), rtol=1e-6)
    np.testing.assert_allclose(r["rms_position_error_um"], np.sqrt(np.mean(pos**2)), rtol=1e-6)
    np.testing.assert_allclose(r["max_orientation_error_deg"], ang.max(), rtol=1e-4)
    assert len(r["per_line"]) == 60
    for d in r["per_line"]:
        sel = line == d["line"]
        np.testing.assert_allclose(d["max_position_error_um"], pos[sel].max(), rtol=1e-6)
        np.testing.assert_allclose(
            d["rms_position_error_um"], np.sqrt(np.mean(pos[sel] ** 2)), rtol=1e-6
        )
        np.testing.assert_allclose(d["max_orientation_error_deg"], ang[sel].max(), rtol=1e-4)
    worst = [d["max_position_error_um"] for d in r["per_line"]]
    assert worst == sorted(worst, reverse=True)
