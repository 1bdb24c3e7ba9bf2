"""Six simulated drives and the master on the virtual bus, in real time.

Run: python benchmarks/can.py [--seconds 60] [--rates 250,1000] [--loops paper,servo]
For each rate: first the machine's own floor, a bare loop that only waits for each
cycle's time the way the master does (sleep, then spin the last 0.2 ms), with
nothing else in the process; then, for each drive loop, the on-time share of cycles
(SYNC within 20 % of a period of its time), the p99 of the SYNC timing error, the
CPU use of the process (master, drives and the virtual bus share it and its GIL),
and frames per second.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import uuid

# this file is named like python-can's package: keep its own folder off the import path
_here = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or ".") != _here]

import can  # noqa: E402
import numpy as np  # noqa: E402

from hil_sim.actuator import Loop  # noqa: E402
from hil_sim.drive import DriveConfig, start_drives, stop_drives  # noqa: E402
from hil_sim.servo import ServoLoop  # noqa: E402
from postproc import machine as machine_mod  # noqa: E402
from postproc.canbus.master import Master, MasterConfig, StreamError, wait_until  # noqa: E402
from postproc.machine import kinematics as kin  # noqa: E402


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def floor(rate: float, seconds: float) -> None:
    """A bare wait-for-the-cycle loop: what this machine's timers allow a process."""
    period, spin = 1.0 / rate, MasterConfig().spin_s
    n, late, worst = int(rate * seconds), 0, 0.0
    t0 = time.perf_counter()
    for k in range(n):
        due = t0 + k * period
        wait_until(due, spin)
        offset = time.perf_counter() - due
        worst = max(worst, offset)
        late += offset > MasterConfig().late_fraction * period
    print(
        f"{rate:6.0f} Hz, {seconds:g} s, bare timer loop: on time {100 * (1 - late / n):.2f} %, "
        f"worst {1000 * worst:.2f} ms"
    )


def run(rate: float, seconds: float, loop_name: str) -> None:
    m = machine_mod.load("paper")
    home = kin.inverse(m, m.home)[0]
    ch = f"bench-{uuid.uuid4().hex[:6]}"
    sim_bus = can.Bus(interface="virtual", channel=ch)
    loop = ServoLoop() if loop_name == "servo" else Loop()
    bank, net = start_drives(sim_bus, m, DriveConfig(loop=loop), 1.0 / rate)
    bus = can.Bus(interface="virtual", channel=ch)
    n = int(rate * seconds)
    t = np.arange(n) / rate
    targets = home + 2.0 * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.ones(6)
    stopped = ""
    with Master(bus, m, MasterConfig(), cycle_s=1.0 / rate) as master:
        master.bring_up()
        c0, w0 = cpu(), time.perf_counter()
        try:
            stats = master.stream(targets[k : k + 4096] for k in range(0, n, 4096))
        except StreamError as exc:  # a starved process: a figure too
            stats, stopped = None, f"; STOPPED: {exc}"
        wall, used = time.perf_counter() - w0, cpu() - c0
    stop_drives(bank, net)
    sim_bus.shutdown()
    bus.shutdown()
    if stats is None:
        print(f"{rate:6.0f} Hz, {seconds:g} s, {loop_name} drives: after {wall:.1f} s{stopped}")
        return
    frames = stats.cycles * 13 / wall
    print(
        f"{rate:6.0f} Hz, {seconds:g} s, {loop_name} drives: {stats.cycles:,} cycles, on time "
        f"{100 * stats.on_time_share:.2f} %, jitter p99 {stats.jitter_p99_ms:.3f} ms, "
        f"response p99 {stats.response_p99_ms:.3f} ms, "
        f"CPU {100 * used / wall:.0f} % of one core, {frames:,.0f} frames/s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", default="250,1000")
    ap.add_argument("--loops", default="paper,servo")
    args = ap.parse_args()
    print(f"hexapod-post CAN benchmark (virtual bus), python {sys.version.split()[0]}")
    for rate in (float(r) for r in args.rates.split(",")):
        floor(rate, args.seconds)
        for loop in args.loops.split(","):
            run(rate, args.seconds, loop)


if __name__ == "__main__":
    main()
