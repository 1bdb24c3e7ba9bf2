"""The service's process pools: their processes outlive the thread that started them,
end with the server however it ends, and a job pool that broke while idle is replaced
at the next job instead of failing it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

from service.runner import Dispatcher
from service.settings import Settings
from service.store import Store

ALIVE_AFTER_S = 2.0
"""How long a pool process must stay up once the thread that started it has ended (the
old death signal killed it at once)."""

GONE_WITHIN_S = 20.0
"""Bound on a pool process ending after its server was SIGKILLed (the watch wakes at
once; the slack is for a busy machine)."""

SPAWNER = textwrap.dedent(
    """
    import multiprocessing as mp, sys, threading, time
    from service.runner import child_init

    def child(ready):
        child_init(nice=False)
        ready.put(1)
        time.sleep(120)

    if __name__ == "__main__":
        ctx = mp.get_context("spawn")
        ready = ctx.SimpleQueue()
        procs = []
        t = threading.Thread(target=lambda: procs.append(ctx.Process(target=child, args=(ready,))))
        t.start(); t.join()
        t = threading.Thread(target=lambda: (procs[0].start(), ready.get()))
        t.start(); t.join()  # the thread that forked the child has ended
        print(procs[0].pid, flush=True)
        time.sleep(120)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie has ended too
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


def test_a_pool_process_outlives_its_starting_thread_and_ends_with_its_parent(tmp_path):
    script = tmp_path / "spawner.py"
    script.write_text(SPAWNER)
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, cwd=os.getcwd()
    )
    try:
        child = int(parent.stdout.readline())
        time.sleep(ALIVE_AFTER_S)
        assert _alive(child), "the pool process ended with the thread that started it"
        parent.kill()  # SIGKILL: no clean-up of any kind in the parent
        parent.wait(10)
        deadline = time.monotonic() + GONE_WITHIN_S
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child), "the pool process outlived its killed parent"
    finally:
        parent.kill()
        parent.wait(10)


def _job(store: Store, settings: Settings, text: str) -> str:
    row = store.create_job(
        machine="paper", program_name="p.ngc", program_size=len(text),
        program_lines=text.count("\n"), options={},
    )  # fmt: skip
    (settings.programs / f"{row.id}.ngc").write_text(text)
    return row.id


def _ended(store: Store, job_id: str, timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status = store.get(job_id).status
        if status not in ("queued", "running"):
            return status
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} still {status} after {timeout} s")


def test_jobs_run_after_the_warming_thread_ended_and_after_the_pool_broke_idle(tmp_path):
    """What `hexapod serve` does: the pool is warmed from one of the server's worker
    threads, which end when idle; then its processes are killed while no job runs."""
    settings = Settings(data_dir=tmp_path, workers=1, lease_s=120.0)  # no lease rescue
    settings.prepare()
    store = Store(settings.database_url)
    dispatcher = Dispatcher(settings, store)
    warming = threading.Thread(target=dispatcher.warm)
    warming.start()
    warming.join()
    dispatcher.start()
    try:
        time.sleep(ALIVE_AFTER_S)
        first = _job(store, settings, "G21 G90 G1 X5 F600\nM2\n")
        dispatcher.wake.set()
        assert _ended(store, first) == "succeeded", store.get(first).error
        pids = [p.pid for p in dispatcher.pool._processes.values()]
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        while any(_alive(pid) for pid in pids):
            time.sleep(0.05)
        time.sleep(0.5)  # the pool has seen its process die and calls itself broken
        second = _job(store, settings, "G21 G90 G1 Y5 F600\nM2\n")
        dispatcher.wake.set()
        assert _ended(store, second) == "succeeded", store.get(second).error
        assert store.get(second).attempts == 1  # taken by new processes, not by a re-queue
    finally:
        dispatcher.stop()
        store.dispose()


def test_checking_processes_outlive_the_loop_that_started_them(tmp_path):
    """The checker is started from a worker thread of the loop, which ends with it."""
    import asyncio

    from service.checking import Checker
    from service.schemas import JobOptions

    settings = Settings(data_dir=tmp_path, check_workers=1)
    settings.prepare()
    checker = Checker(settings)
    asyncio.run(checker.start())
    try:
        pids = [p.pid for p in checker.pool._processes.values()]
        time.sleep(ALIVE_AFTER_S)
        assert pids and all(_alive(pid) for pid in pids)
        tmp, dest = tmp_path / "p.upload", settings.programs / "p.ngc"
        tmp.write_bytes(b"G21 G90 G1 X5 F600\nM2\n")
        options = JobOptions()
        lines, _ = asyncio.run(checker.accept(tmp, dest, "p.ngc", options, "paper", None))
        assert lines == 2 and [p.pid for p in checker.pool._processes.values()] == pids
    finally:
        checker.close()
