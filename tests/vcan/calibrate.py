"""How fast this Python runs now, and how late its timers fire: the vcan test's margins.

``calibrate.py`` (on the host) prints the best CPU time of 5 runs of a fixed piece
of pure-Python work (the kind the master and the simulator do per cycle: small
objects, dict lookups, struct packing): this machine's speed, however busy it is.

``calibrate.py HOST BASE SLOWDOWN MIN`` (in the guest) measures the guest as it is
being run now: the median of 15 runs of the same work (so a busy host, which gives
the guest less of the CPU, counts) and the latest of 300 one-millisecond sleeps. It
prints ``work latency rate heartbeat_ms``:

- rate: BASE Hz when the guest runs its usual SLOWDOWN times slower than the host,
  proportionally slower when it runs slower, and slow enough that a period is at
  least 2.5 times the worst timer lateness; never below MIN;
- heartbeat_ms: the drives' heartbeat period, 50 ms at BASE Hz and as many cycles
  at a slower rate (a guest that runs slower stalls for longer too), and at least the
  worst lateness, so that three missed periods (the master's loss rule) and its
  missing-answer rule (four periods) mean a dead drive, not a busy guest.
"""

import math
import statistics
import struct
import sys
import time


def work() -> None:
    d = {}
    for i in range(20_000):
        d[i & 255] = struct.pack("<HI", i & 0xFFFF, i * 7)
        struct.unpack("<HI", d[i & 255])


def timed(runs: int, clock=time.perf_counter) -> list[float]:
    out = []
    for _ in range(runs):
        t = clock()
        work()
        out.append(clock() - t)
    return out


if len(sys.argv) == 1:  # CPU time: the machine's speed, whatever else runs beside it
    print(f"{min(timed(5, time.process_time)):.6f}")
else:
    host, base, slowdown, low = float(sys.argv[1]), *map(int, sys.argv[2:5])
    speed = statistics.median(timed(15))
    late = 0.0
    for _ in range(300):
        t = time.perf_counter()
        time.sleep(0.001)
        late = max(late, time.perf_counter() - t - 0.001)
    rate = min(base * slowdown * host / speed, 1.0 / (2.5 * late))
    rate = max(low, min(base, int(rate)))
    heartbeat = max(math.ceil(50 * base / rate), math.ceil(1000 * late))
    print(f"{speed:.6f} {late:.6f} {rate} {heartbeat}")
