"""The actuator model against the paper's figures and closed forms."""

import json
import math
import subprocess

import numpy as np
import pytest

from hil_sim.actuator import Actuator, Loop, Motor, step_response


def test_paper_gain_gives_the_papers_step_response():
    r = step_response(kp=43.0)
    assert r.rise_s == pytest.approx(0.395, abs=0.001)
    assert r.settling_s == pytest.approx(0.676, abs=0.001)
    assert r.overshoot_pct < 0.01


def test_open_loop_step_matches_the_closed_form():
    m = Motor()
    act = Actuator(m, Loop(kp=0.0), step_s=1e-3)
    volts = 2.0
    t = 0.0
    for _ in range(50):
        act.state = act.phi @ act.state + act.gamma * volts  # constant voltage: ZOH is exact
        t += act.h
        K, tau = m.gain, m.tau
        x = K * volts * (t - tau * (1 - math.exp(-t / tau)))  # paper eq 30, step in Ea
        assert act.position == pytest.approx(x, rel=1e-12, abs=1e-12)
        assert act.velocity == pytest.approx(K * volts * (1 - math.exp(-t / tau)), rel=1e-12)


def test_closed_loop_matches_the_continuous_second_order_system():
    m = Motor()
    r = step_response(m, kp=43.0, step_s=1e-5, duration=1.0)
    wn = math.sqrt(m.gain * 43.0 / m.tau)
    zeta = 1 / (2 * math.sqrt(m.tau * m.gain * 43.0))
    wd = wn * math.sqrt(1 - zeta**2)
    t = r.t
    exact = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    np.testing.assert_allclose(r.x, exact, atol=2e-4)  # the loop closes once per 10 µs step


def test_inductance_small_changes_little():
    slow = step_response(Motor(La=1e-5), kp=43.0)
    base = step_response(Motor(), kp=43.0)
    np.testing.assert_allclose(slow.x, base.x, atol=1e-3)


def test_ramp_lag_and_feed_forward():
    m = Motor()
    v = 10.0  # mm/s
    for ff, lag in ((False, v / (m.gain * 43.0)), (True, 0.0)):  # position lag, mm
        act = Actuator(m, Loop(kp=43.0, feed_forward=ff), step_s=1e-4)
        act.run(0.0, 3.0, target_rate=v)  # the target starts at 0 and moves at v
        assert 3.0 * v - act.position == pytest.approx(lag, abs=1e-3)
    assert 1 / (m.gain * 43.0) == pytest.approx(0.2387, abs=0.001)  # lag time: the paper ≈0.24 s


def test_cli_json():
    out = subprocess.run(
        ["hexapod", "sim", "step-response", "--json"], capture_output=True, text=True, check=True
    ).stdout
    figures = json.loads(out)
    assert set(figures) == {"rise_s", "settling_s", "overshoot_pct"}
    assert figures["rise_s"] == pytest.approx(0.395, abs=0.001)
