"""Accepting jobs: rows committed in batches, programs checked in processes that come
back when they die, job processes below the server."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event
from sqlalchemy.exc import IntegrityError

from service.app import create_app
from service.intake import Intake
from service.problems import Problem
from service.settings import Settings
from service.store import Store

GOOD = b"G21 G90 G1 X10 Y5 F600\nM2\n"


def _fields(k: int, job_id: str | None = None) -> dict:
    return {
        "id": job_id or f"{k:032x}",
        "machine": "paper",
        "program_name": f"p{k}.ngc",
        "program_size": 10,
        "program_lines": 2,
        "options": {},
    }


def test_a_burst_of_rows_shares_commits_and_every_row_is_stored(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'jobs.sqlite'}")
    commits = []
    event.listen(store.engine, "commit", lambda conn: commits.append(1))
    woken = []
    intake = Intake(store, lambda: woken.append(1))

    async def burst():
        return await asyncio.gather(*(intake.add(**_fields(k)) for k in range(200)))

    try:
        rows = asyncio.run(burst())
    finally:
        intake.close()
    assert [r.id for r in rows] == [f"{k:032x}" for k in range(200)]
    assert all(r.status == "queued" and r.attempts == 0 for r in rows)
    stored, total = store.list(None, None, None, 500, 0)
    assert total == 200 and {r.id for r in stored} == {r.id for r in rows}
    assert 1 <= len(commits) < 200  # batched: far fewer commits than rows
    assert len(woken) == len(commits)  # the dispatcher is woken once per commit


def test_a_row_the_store_refuses_fails_only_its_own_submission(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'jobs.sqlite'}")
    store.create_job(**_fields(0, "a" * 32))
    intake = Intake(store)

    async def burst():
        calls = [intake.add(**_fields(k)) for k in range(1, 20)]
        calls.insert(7, intake.add(**_fields(99, "a" * 32)))  # the same id again
        return await asyncio.gather(*calls, return_exceptions=True)

    try:
        out = asyncio.run(burst())
    finally:
        intake.close()
    assert isinstance(out[7], IntegrityError)
    assert all(not isinstance(r, Exception) for i, r in enumerate(out) if i != 7)
    assert store.list(None, None, None, 500, 0)[1] == 20


def test_a_problem_crosses_processes_whole():
    import pickle

    p = Problem(400, "Bad number format", "Invalid program", line=3, column=7, file="a.ngc")
    q = pickle.loads(pickle.dumps(p))
    assert (q.status, q.detail, q.title, q.extra) == (p.status, p.detail, p.title, p.extra)


def test_submissions_are_checked_in_processes_that_come_back_when_killed(tmp_path):
    settings = Settings(data_dir=tmp_path, check_workers=2)
    settings.prepare()
    url = "/api/v1/jobs?machine=paper&name={}"
    headers = {"Content-Type": "text/plain"}
    with TestClient(create_app(settings, start_workers=False)) as c:
        checker = c.app.state.checker
        pids = {p.pid for p in checker.pool._processes.values()}
        assert len(pids) == 2 and os.getpid() not in pids  # started before the first request
        bad = c.post(url.format("bad.ngc"), content=b"G1 X1..2 F600\n", headers=headers)
        assert bad.status_code == 400 and bad.json()["line"] == 1, bad.text
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        r = c.post(url.format("good.ngc"), content=GOOD, headers=headers)
        assert r.status_code == 202, r.text
        assert {p.pid for p in checker.pool._processes.values()}.isdisjoint(pids)
        assert (settings.programs / f"{r.json()['id']}.ngc").read_bytes() == GOOD


@pytest.mark.parametrize("nice", [True, False])
def test_job_processes_run_below_the_server_and_checkers_do_not(nice):
    code = (
        "import os; from service.runner import child_init, JOB_NICENESS; "
        f"a = os.nice(0); child_init(nice={nice}); print(os.nice(0) - a, JOB_NICENESS)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    step, niceness = map(int, out.stdout.split())
    assert niceness > 0 and step == (niceness if nice else 0)
