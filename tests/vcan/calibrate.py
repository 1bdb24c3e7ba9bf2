"""How fast the guest's Python runs now, and how late its timers fire: the vcan test's cycle.

``calibrate.py MAX MIN`` (in the guest) measures the guest as it is being run now:
15 runs of a fixed piece of pure-Python work (the kind the master and the simulator
do per cycle: small objects, dict lookups, struct packing) in each of two processes
at once (the simulator and the master both work every cycle, on the guest's two
CPUs), the slower process's median (so a busy host, which gives the guest less of
the CPU, counts), and the latest of 300 one-millisecond sleeps. It prints
``work latency rate heartbeat_ms``:

- rate: a period of at least PERIOD_PER_WORK times the work and 2.5 times the worst
  timer lateness, between MIN and MAX Hz;
- heartbeat_ms: the drives' heartbeat period, 1.25 cycles (a guest that runs slower
  stalls for longer too), and at least the worst lateness, so that three missed
  periods (the master's loss rule) and its missing-answer rule (four periods) mean a
  dead drive, not a busy guest.
"""

import math
import os
import statistics
import struct
import sys
import time

PERIOD_PER_WORK = 0.75
"""The master's response (SYNC to its next six setpoints sent, p99) measured in the
guest: 0.18-0.21 times the work at 5-8 Hz here, 0.30 times it with two CPU-bound
processes beside the guest; in a CI run at 25 Hz at least 0.26 times it (23 % of its
cycles answered later than 80 % of the period). A period of 0.75 times the work keeps
the worst of these at 40 % of it: half the master's lateness threshold."""


def work() -> None:
    d = {}
    for i in range(20_000):
        d[i & 255] = struct.pack("<HI", i & 0xFFFF, i * 7)
        struct.unpack("<HI", d[i & 255])


def timed(runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        work()
        out.append(time.perf_counter() - t)
    return out


high, low = map(int, sys.argv[1:3])
read, write = os.pipe()
child = os.fork()
if child == 0:  # the second process: its median to the parent
    os.write(write, f"{statistics.median(timed(15))}".encode())
    os._exit(0)
mine = statistics.median(timed(15))
os.waitpid(child, 0)
speed = max(mine, float(os.read(read, 64)))
late = 0.0
for _ in range(300):
    t = time.perf_counter()
    time.sleep(0.001)
    late = max(late, time.perf_counter() - t - 0.001)
rate = 1.0 / max(PERIOD_PER_WORK * speed, 2.5 * late)
rate = max(low, min(high, int(rate)))
heartbeat = max(math.ceil(1250 / rate), math.ceil(1000 * late))
print(f"{speed:.6f} {late:.6f} {rate} {heartbeat}")
