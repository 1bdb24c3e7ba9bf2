"""Seconds this Python takes for a fixed piece of pure-Python work (the kind the master
and the simulator do per cycle: small objects, dict lookups, struct packing), best of 5.

The vcan test runs it on the host and in the guest; the ratio is how much slower the
guest runs now (about 12 on an idle machine, more when the host is busy)."""

import struct
import time


def work() -> None:
    d = {}
    for i in range(20_000):
        d[i & 255] = struct.pack("<HI", i & 0xFFFF, i * 7)
        struct.unpack("<HI", d[i & 255])


best = float("inf")
for _ in range(5):
    t = time.perf_counter()
    work()
    best = min(best, time.perf_counter() - t)
print(f"{best:.6f}")
