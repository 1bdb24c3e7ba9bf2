"""Job service under load: 100 concurrent submissions of a small program to a real server.

Run: python benchmarks/service.py [--jobs 100] [--workers N] [--rounds 5]
Starts `hexapod serve` on 127.0.0.1 (ephemeral port, fresh data folder), fires
the submissions at once, each on its own connection as 100 separate clients would,
and prints the accepted count, the p50/p99 accept latency and the jobs completed per
second, beside the p99 of as many concurrent GET /healthz sent the same way, before
the submissions (idle) and after them (while the jobs run). It does so for several
rounds on the same server, each once the last round's jobs are done, and prints
the median of the rounds' ratios beside the first round's: on this shared two-core
machine one burst's p99 moved by half from one minute to the next. Last, the CPU a
job's claim takes in the server process (its dispatcher claims every job there,
beside the requests), over 500 claims on SQLite.

The load comes from a bare asyncio HTTP/1.1 client, not httpx: on this two-core
machine httpx's own work per request was larger than the server's (100 concurrent
GET /healthz on reused connections took p99 1.6 s through httpx, 40 ms through a
bare socket), so through it the figures measured the client, not the service.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

PROGRAM = b"G21 G90 G0 X0 Y0 Z50\nG1 X10 F1200\nG2 X10 Y0 I-5 J0\nG1 Y10\nG0 X0 Y0\nM2\n"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def request(port: int, head: str, body: bytes = b"") -> tuple[int, bytes, float]:
    """One request on a connection of its own: (status, body, seconds)."""
    t = time.perf_counter()
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(
        f"{head}\r\nHost: 127.0.0.1\r\nContent-Length: {len(body)}\r\n"
        "Connection: close\r\n\r\n".encode()
        + body
    )
    await writer.drain()
    answer = await reader.read()
    writer.close()
    status_line, _, rest = answer.partition(b"\r\n")
    return int(status_line.split()[1]), rest.partition(b"\r\n\r\n")[2], time.perf_counter() - t


async def run(url: str, n: int, rounds: int) -> None:
    port = int(url.rsplit(":", 1)[1])

    async def submit(k: int):
        return await request(
            port,
            f"POST /api/v1/jobs?machine=paper&name=b{k}.ngc HTTP/1.1\r\nContent-Type: text/plain",
            PROGRAM,
        )

    async def health(_: int):
        return await request(port, "GET /healthz HTTP/1.1")

    async def burst(call) -> tuple[list, list[float]]:
        answers = await asyncio.gather(*(call(k) for k in range(n)))
        return answers, sorted(dt for _, _, dt in answers)

    def p(values: list[float], q: float) -> float:
        return values[min(len(values) - 1, int(q * len(values)))] * 1000

    await burst(health)  # connections warmed, as in any later burst
    ratios = []
    for k in range(rounds):
        _, idle = await burst(health)
        t0 = time.perf_counter()
        answers, lat = await burst(submit)
        accepted = [json.loads(body)["id"] for status, body, _ in answers if status == 202]
        _, busy = await burst(health)  # the same concurrency, while the jobs run
        async with httpx.AsyncClient(base_url=url, timeout=120) as c:
            left = 1
            while left:  # queued or running, counted by the store (no job bodies)
                left = 0
                for status in ("queued", "running"):
                    page = await c.get("/api/v1/jobs", params={"status": status, "limit": 1})
                    left += page.json()["total"]
                await asyncio.sleep(0.05)
        elapsed = time.perf_counter() - t0
        ratios.append(p(lat, 0.99) / p(idle, 0.99))
        print(
            f"round {k + 1}: accepted {len(accepted)}/{n}; accept latency p50 "
            f"{p(lat, 0.5):.1f} ms, p99 {p(lat, 0.99):.1f} ms"
        )
        print(
            f"  GET /healthz, {n} at once: p99 {p(idle, 0.99):.1f} ms idle, "
            f"{p(busy, 0.99):.1f} ms while the jobs run; accept p99 / healthz p99 = "
            f"{ratios[-1]:.1f}x idle, {p(lat, 0.99) / p(busy, 0.99):.1f}x busy"
        )
        print(
            f"  all {len(accepted)} jobs done in {elapsed:.2f} s: "
            f"{len(accepted) / elapsed:.1f} jobs/s"
        )
    median = sorted(ratios)[len(ratios) // 2]
    print(
        f"accept p99 / idle healthz p99: first round {ratios[0]:.1f}x, median of "
        f"{len(ratios)} rounds {median:.1f}x (goal: at most 5x)"
    )


CLAIMS = """
import sys, tempfile, time
from service.store import Store
n = int(sys.argv[1])
with tempfile.TemporaryDirectory() as tmp:
    store = Store(f"sqlite:///{tmp}/jobs.sqlite")
    job = dict(machine="paper", program_name="p.ngc", program_size=1, program_lines=1, options={})
    store.create_jobs([job] * n)
    cpu, wall = time.process_time(), time.perf_counter()
    claimed = sum(store.claim("bench") is not None for _ in range(n))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    store.dispose()
print(f"job store (SQLite), {claimed} claims: {1000 * cpu / n:.3f} ms CPU, "
      f"{1000 * wall / n:.3f} ms wall per claim")
"""


def claim_cost(n: int = 500) -> None:
    """Print the CPU and wall time per claim (a fresh process, from the project's root)."""
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-c", CLAIMS, str(n)], cwd=root, capture_output=True, text=True
    )
    print(done.stdout.strip() or done.stderr.strip())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=100)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=5, help="bursts, each after the last's jobs")
    args = ap.parse_args()
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "postproc.cli", "serve", "--port", str(port), "--data", tmp]
        if args.workers:
            cmd += ["--workers", str(args.workers)]
        with Path(tmp, "server.log").open("wb") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            url = f"http://127.0.0.1:{port}"
            try:
                for _ in range(300):
                    try:
                        if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.1)
                print(
                    f"hexapod-post service benchmark: {args.jobs} concurrent submissions, "
                    f"python {sys.version.split()[0]}"
                )
                asyncio.run(run(url, args.jobs, args.rounds))
            finally:
                proc.terminate()
                proc.wait(15)
    claim_cost()


if __name__ == "__main__":
    main()
