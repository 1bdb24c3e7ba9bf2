"""The job service past one machine: PostgreSQL as the shared store, a server and two
workers on one database, a worker killed mid-run.

The database is a throwaway cluster (initdb into a temporary folder, a Unix socket
there, no TCP), or $HEXAPOD_TEST_PG_URL when given. `.ci/run` installs Debian's
`postgresql`; elsewhere these tests skip with the reason.
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from .service_server import Server


def _pg_bin() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(found[-1]).parent if found else None


def _as_postgres(cmd: list[str]) -> list[str]:
    """initdb and the server refuse to run as root: run them as the postgres user."""
    if os.geteuid() == 0 and shutil.which("runuser"):
        return ["runuser", "-u", "postgres", "--", *cmd]
    return cmd


@pytest.fixture(scope="module")
def pg_url():
    given = os.environ.get("HEXAPOD_TEST_PG_URL")
    if given:
        yield given
        return
    pytest.importorskip("psycopg", reason="needs psycopg (pip install -e '.[postgres]')")
    bindir = _pg_bin()
    if bindir is None:
        pytest.skip("needs PostgreSQL's server (apt-get install postgresql) or HEXAPOD_TEST_PG_URL")
    root = Path(tempfile.mkdtemp(prefix="hexapod-pg-"))
    data = root / "data"
    data.mkdir()
    if os.geteuid() == 0:
        shutil.chown(root, "postgres")
        shutil.chown(data, "postgres")
    subprocess.run(
        _as_postgres([str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres"]),
        check=True,
        capture_output=True,
    )
    opts = f"-k {root} -c listen_addresses='' -c fsync=off"
    subprocess.run(
        _as_postgres([str(bindir / "pg_ctl"), "-D", str(data), "-o", opts, "-w", "-l",
                      str(root / "log"), "start"]),
        check=True,
        capture_output=True,
    )  # fmt: skip
    try:
        yield f"postgresql+psycopg://postgres@/postgres?host={root}"
    finally:
        subprocess.run(
            _as_postgres([str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "stop"]),
            capture_output=True,
        )
        shutil.rmtree(root, ignore_errors=True)


def test_postgresql_claims_are_exclusive(pg_url):
    from service.store import Store

    store = Store(pg_url)
    ids = [
        store.create_job(
            machine="paper", program_name="p.ngc", program_size=1, program_lines=1, options={}
        ).id
        for _ in range(40)
    ]
    got: list[str] = []
    lock = threading.Lock()

    def claimer(name):
        while True:
            row = store.claim(name)
            if row is None:
                return
            with lock:
                got.append(row.id)

    threads = [threading.Thread(target=claimer, args=(f"w{k}",)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(got) == sorted(ids)  # every job claimed, none twice
    store.dispose()


def test_only_heartbeats_commit_without_waiting_for_the_disk_on_postgresql(pg_url):
    from service.store import Store

    from .store_probe import commit_levels

    store = Store(pg_url)
    while store.claim("drain") is not None:  # jobs an earlier test left queued
        pass
    job = store.create_job(
        machine="paper", program_name="p.ngc", program_size=1, program_lines=1, options={}
    )
    assert commit_levels(store, job.id, "w") == {"claim": "on", "heartbeat": "off", "finish": "on"}
    store.dispose()


def _worker(pg_url: str, data: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "postproc.cli", "worker", "--db", pg_url, "--data", str(data),
         "--workers", "1", "--lease", "5"],
        stdout=(data / f"worker-{time.monotonic_ns()}.log").open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )  # fmt: skip


def test_a_server_and_two_workers_share_one_database_and_survive_a_kill(pg_url, tmp_path):
    data = tmp_path / "shared"
    data.mkdir()
    progs = []
    for n in range(4):
        k = np.arange(60_000)
        r = 15 + 5 * np.sin(k / 5000 + n)
        p = tmp_path / f"p{n}.ngc"
        p.write_text(
            "G21 G90 G64 P0.01 G1 Z48 F3000\n"
            + "".join(f"G1 X{a:.4f} Y{b:.4f}\n" for a, b in zip(r * np.cos(k * 0.004),
                                                              r * np.sin(k * 0.004), strict=True))
            + "M2\n"
        )  # fmt: skip
        progs.append(p)
    server = Server(data, "--db", pg_url, "--workers", "1", "--lease", "5").start()
    workers = [_worker(pg_url, data), _worker(pg_url, data)]
    try:
        jobs = [server.submit_file(p) for p in progs]
        # kill a worker process (not the server) while it runs a job
        from service.store import Store

        store = Store(pg_url)
        victim = None
        deadline = time.monotonic() + 60
        while victim is None and time.monotonic() < deadline:
            for row in (store.get(j["id"]) for j in jobs):
                pid = int(row.worker.split(":")[1]) if row.status == "running" else None
                hit = [w for w in workers if w.pid == pid]
                if hit:
                    victim = (row.id, hit[0])
                    break
            time.sleep(0.05)
        assert victim is not None, "no worker process took a job"
        os.killpg(victim[1].pid, signal.SIGKILL)
        victim[1].wait(10)
        done = [server.wait_while(j["id"], ("queued", "running"), timeout=300) for j in jobs]
        assert all(d["status"] == "succeeded" for d in done), done
        killed = next(d for d in done if d["id"] == victim[0])
        assert killed["attempts"] >= 2  # it ran again after the kill
        for j, p in zip(jobs, progs, strict=True):
            # ended once: one attempt's folder, and the results equal the CLI's
            attempts = [d.name for d in (data / "results" / j["id"]).iterdir()]
            assert len(attempts) == 1
            served = np.load(data / "results" / j["id"] / attempts[0] / "legs.npy")
            ref = tmp_path / f"{p.stem}.npy"
            subprocess.run(
                [sys.executable, "-m", "postproc.cli", "post", str(p), "-o", str(ref)],
                check=True,
                capture_output=True,
            )
            cli = np.load(ref)
            assert np.array_equal(served["l3"], cli["l3"]) and np.array_equal(served["t"], cli["t"])
        legs = httpx.get(f"{server.url}/api/v1/jobs/{victim[0]}/legs", params={"format": "npy"})
        assert legs.status_code == 200
        store.dispose()
    finally:
        for w in workers:
            if w.poll() is None:
                os.killpg(w.pid, signal.SIGTERM)
                w.wait(30)
        server.stop()
