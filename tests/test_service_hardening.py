"""The job service under abuse and faults: requests from elsewhere, caps, streamed
uploads, cancel/delete semantics, fencing of stale attempts, shutdown."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from postproc import machine as machine_mod
from postproc.cli.post import DEMO
from postproc.gcode import parse_text
from postproc.motion.estimate import duration_bound
from service import runner
from service.app import create_app
from service.settings import Settings
from service.store import Store

from .service_server import Server


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("hard"), "--workers", "1").start()
    yield s
    s.stop()


def _post_text(url: str, body: bytes, headers: dict | None = None, **params) -> httpx.Response:
    return httpx.post(
        f"{url}/api/v1/jobs",
        params={"machine": "paper", **params},
        content=body,
        headers={"Content-Type": "text/plain", **(headers or {})},
    )


# -- requests from elsewhere ----------------------------------------------------------


def test_cross_origin_writes_and_foreign_hosts_are_refused(server):
    url = server.url
    evil = {"Origin": "http://evil.example"}
    r = _post_text(url, b"G1 X1 F600\nM2\n", evil)
    assert r.status_code == 403 and "cross-origin" in r.json()["detail"]
    r = httpx.post(
        f"{url}/api/v1/machines", content="x", headers={**evil, "Content-Type": "application/toml"}
    )
    assert r.status_code == 403
    assert _post_text(url, b"G1 X1 F600\nM2\n", {"Origin": "null"}).status_code == 403
    # the server's own origin (what its web page sends) and no Origin (scripts) pass
    own = _post_text(url, b"G1 X1 F600\nM2\n", {"Origin": url})
    assert own.status_code == 202
    assert _post_text(url, b"G1 X1 F600\nM2\n").status_code == 202
    r = httpx.delete(f"{url}/api/v1/jobs/{own.json()['id']}", headers=evil)
    assert r.status_code == 403
    # DNS rebinding: a keyless loopback server answers only loopback names
    r = httpx.get(f"{url}/api/v1/jobs", headers={"Host": "evil.example"})
    assert r.status_code == 403 and r.headers["content-type"] == "application/problem+json"
    assert (
        httpx.get(f"{url}/api/v1/jobs", headers={"Host": f"localhost:{server.port}"}).status_code
        == 200
    )


def test_a_keyed_server_answers_any_host_but_still_refuses_foreign_writes(tmp_path):
    s = Server(tmp_path / "k", "--api-key", "k3y", "--workers", "1").start()
    try:
        key = {"X-Api-Key": "k3y"}
        assert (
            httpx.get(f"{s.url}/api/v1/jobs", headers={**key, "Host": "hexapod.lan"}).status_code
            == 200
        )
        r = _post_text(s.url, b"G1 X1 F600\nM2\n", {**key, "Origin": "http://evil.example"})
        assert r.status_code == 403
    finally:
        s.stop()


# -- resource limits -------------------------------------------------------------------


def _settings(tmp_path: Path, **kw) -> Settings:
    s = Settings(data_dir=tmp_path, **kw)
    s.prepare()
    return s


def test_the_caps_when_set_refuse_at_submission(tmp_path):
    settings = _settings(tmp_path, max_duration_s=3600.0, max_samples=20_000_000)
    app = create_app(settings, start_workers=False)
    with TestClient(app) as c:
        r = c.post(
            "/api/v1/jobs?machine=paper",
            content=b"G4 P100000\nM2\n",
            headers={"Content-Type": "text/plain"},
        )
        assert r.status_code == 422 and "100000 s" in r.json()["detail"], r.text
        r = c.post(
            "/api/v1/jobs?machine=paper&rate=100000",
            content=b"G4 P300\nM2\n",
            headers={"Content-Type": "text/plain"},
        )
        assert r.status_code == 422 and "samples" in r.json()["detail"]
    assert list((tmp_path / "programs").iterdir()) == []


def _claimed(store: Store, settings: Settings, text: str, **options):
    row = store.create_job(
        machine="paper", program_name="p.ngc", program_size=len(text),
        program_lines=text.count("\n"), options=options,
    )  # fmt: skip
    (settings.programs / f"{row.id}.ngc").write_text(text)
    claimed = store.claim("w")
    assert claimed.id == row.id
    return claimed


def test_caps_and_the_disk_reserve_stop_a_running_job_cleanly(tmp_path, monkeypatch):
    m = machine_mod.load("paper")
    prog = "G21 G90 G94\n" + "".join(f"G1 X{10 * (k % 2)} F3000\n" for k in range(20)) + "M2\n"
    start = (0.0, 0.0, 50.0, 0.0, 0.0, 0.0)
    bound = duration_bound(m, parse_text(prog, position=start), start)
    # a sample cap the bound passes but the planned motion (accelerations) does not
    cap = int(bound.total / m.cycle_s) + 10
    settings = _settings(tmp_path, max_samples=cap)
    store = Store(settings.database_url)
    row = _claimed(store, settings, prog)
    assert runner.run_job(settings, row.id, "w", row.attempts) == "failed"
    err = store.get(row.id).error
    assert err["status"] == 422 and "samples cap at line" in err["detail"]
    assert not (settings.results / row.id / str(row.attempts)).exists()
    # the disk reserve, reached while the job runs (the disk filled from elsewhere)
    free = iter([1 << 40])  # at the start: room; then under the reserve
    monkeypatch.setattr(runner, "disk_free", lambda s: next(free, 1 << 20))
    settings = _settings(tmp_path)
    row = _claimed(store, settings, "G1 X1 F600\nM2\n")
    assert runner.run_job(settings, row.id, "w", row.attempts) == "failed"
    err = store.get(row.id).error
    assert "Disk reserve" in err["title"] and err["status"] == 507
    assert not (settings.results / row.id / str(row.attempts)).exists()
    monkeypatch.undo()
    settings = _settings(tmp_path, min_free_bytes=1 << 62)
    app = create_app(settings, start_workers=False)
    with TestClient(app) as c:
        r = c.post(
            "/api/v1/jobs?machine=paper", content=b"G1 X1\n", headers={"Content-Type": "text/plain"}
        )
        assert r.status_code == 507 and r.headers["content-type"] == "application/problem+json"


TEN_HOURS = (
    "G21 G90 G94\n" + "".join(f"G1 X{10 * (k % 2)} Y{k % 3} F1\n" for k in range(64)) + "M2\n"
)
"""A 3-axis program of over 10 h of motion: 63 moves of 10 mm or more at 1 mm/min."""


def test_default_caps_accept_ten_hours_that_fit_the_disk(tmp_path):
    settings = _settings(tmp_path)
    assert settings.max_duration_s is None and settings.max_samples is None
    store = Store(settings.database_url)
    row = _claimed(store, settings, TEN_HOURS, rate=250.0)
    assert runner.run_job(settings, row.id, "w", row.attempts) == "succeeded"
    legs = np.load(settings.results / row.id / str(row.attempts) / "legs.npy", mmap_mode="r")
    assert legs["t"][-1] > 10 * 3600 and len(legs) == pytest.approx(legs["t"][-1] * 250, abs=2)


def test_results_that_would_not_fit_the_disk_are_refused_with_the_numbers(tmp_path, monkeypatch):
    from service.routers import jobs

    free = 3 << 30  # 3 GiB free, 1 GiB of it the reserve
    for module in (jobs, runner):
        monkeypatch.setattr(module, "disk_free", lambda s: free)
    settings = _settings(tmp_path, check_workers=0)  # checked here, where the patch holds
    m = machine_mod.load("paper")
    home = (0.0, 0.0, 50.0, 0.0, 0.0, 0.0)
    bound = duration_bound(m, parse_text(TEN_HOURS, position=home), home)
    need = bound.total * 250 * runner.SAMPLE_BYTES  # the lower bound's samples, in bytes
    assert need < free - settings.min_free_bytes < 2 * need  # fits at 250 Hz, not at 500
    with TestClient(create_app(settings, start_workers=False)) as c:
        url = "/api/v1/jobs?machine=paper&rate={}"
        headers = {"Content-Type": "text/plain"}
        assert c.post(url.format(250), content=TEN_HOURS, headers=headers).status_code == 202
        r = c.post(url.format(500), content=TEN_HOURS, headers=headers)
        assert r.status_code == 507, r.text
        detail = r.json()["detail"]
        assert f"{2 << 30:,} bytes free beyond the {1 << 30:,}" in detail
        assert f"{runner.SAMPLE_BYTES} bytes a sample" in detail
        shown = int(detail.split(" needs at least ")[1].split(" bytes")[0].replace(",", ""))
        assert shown == pytest.approx(2 * need, rel=1e-6)
        # a dwell longer than the disk holds is still refused, whatever the duration cap
        r = c.post("/api/v1/jobs?machine=paper", content=b"G4 P100000\nM2\n", headers=headers)
        assert r.status_code == 507 and "needs at least" in r.json()["detail"]
    # and a job whose bound fitted stops where planning shows the rest will not
    (tmp_path / "run").mkdir()
    settings = _settings(tmp_path / "run")
    store = Store(settings.database_url)
    row = _claimed(store, settings, TEN_HOURS, rate=500.0)
    space = iter([1 << 40])  # room at the start only
    monkeypatch.setattr(runner, "disk_free", lambda s: next(space, free))
    assert runner.run_job(settings, row.id, "w", row.attempts) == "failed"
    err = store.get(row.id).error
    assert err["status"] == 507 and "the rest of the program after line" in err["detail"]


def test_uploads_without_length_are_cut_at_the_cap(server, tmp_path):
    cap = 64 << 20
    chunk = b"G1 X1 F600\n" * 100_000  # 1.1 MB

    def body():
        for _ in range(cap // len(chunk) + 2):
            yield chunk

    before = set((server.data / "programs").iterdir())
    r = httpx.post(
        f"{server.url}/api/v1/jobs?machine=paper",
        content=body(),
        headers={"Content-Type": "text/plain"},
        timeout=120,
    )
    assert r.status_code == 413, r.text
    boundary = "b0undary"

    def multipart():
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="machine"\r\n\r\npaper\r\n'
            f'--{boundary}\r\nContent-Disposition: form-data; name="program"; filename="p.ngc"'
            "\r\n\r\n"
        ).encode()
        yield from body()
        yield f"\r\n--{boundary}--\r\n".encode()

    r = httpx.post(
        f"{server.url}/api/v1/jobs",
        content=multipart(),
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
        timeout=120,
    )
    assert r.status_code == 413, r.text
    assert set((server.data / "programs").iterdir()) == before  # nothing left behind


def test_leftover_uploads_are_removed_at_start(tmp_path):
    (tmp_path / "programs").mkdir(parents=True)
    left = tmp_path / "programs" / ".0123.upload"
    left.write_bytes(b"half")
    hour_ago = time.time() - 3700
    os.utime(left, (hour_ago, hour_ago))
    live = tmp_path / "programs" / ".4567.upload"  # another server is receiving it now
    live.write_bytes(b"coming")
    create_app(Settings(data_dir=tmp_path), start_workers=False)
    assert not left.exists() and live.exists()


# -- semantics that bite clients ------------------------------------------------------


def test_events_of_an_unknown_job_are_404_and_a_deleted_job_gets_a_last_event(tmp_path):
    settings = _settings(tmp_path)
    app = create_app(settings, start_workers=False)
    with TestClient(app) as c:
        r = c.get(f"/api/v1/jobs/{'0' * 32}/events")
        assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"
        job = c.post(
            "/api/v1/jobs?machine=paper",
            content=b"G1 X1 F600\n",
            headers={"Content-Type": "text/plain"},
        ).json()
        store = Store(settings.database_url)
        # another server on the same store deletes it while this one is watched
        threading.Timer(0.6, store.delete, args=(job["id"],)).start()
        with c.stream("GET", f"/api/v1/jobs/{job['id']}/events") as s:
            text = "".join(s.iter_text())
        events = [
            ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("event:")
        ]
        assert events[0] == "status" and events[-1] == "deleted"


def test_offsets_accept_q_values_bom_and_duplicate_fields(tmp_path):
    settings = _settings(tmp_path)
    app = create_app(settings, start_workers=False)
    with TestClient(app) as c:
        for off in (str(2**63), "1e30", "-1"):
            assert c.get(f"/api/v1/jobs?offset={off}").status_code == 422
        bom = c.post(
            "/api/v1/jobs?machine=paper",
            content=b"\xef\xbb\xbfG1 X1 F600\nM2\n",
            headers={"Content-Type": "text/plain"},
        )
        assert bom.status_code == 202, bom.text
        r = c.post(
            "/api/v1/jobs?machine=paper&machine=paper-table2",
            content=b"G1 X1 F600\n",
            headers={"Content-Type": "text/plain"},
        )
        assert r.status_code == 422 and r.json()["field"] == "machine"
        r = c.post(
            "/api/v1/jobs",
            files={"program": ("a.nc", b"G1 X1 F600\n")},
            data={"machine": ["paper", "paper"]},
        )
        assert r.status_code == 422 and "more than once" in r.json()["detail"]
    from service.formats import negotiate as _negotiate

    assert _negotiate(None, "text/csv;q=0.5, application/x-ndjson") == "ndjson"
    assert _negotiate(None, "application/x-npy;q=0.9, text/csv;q=0.2") == "npy"
    assert _negotiate(None, "text/csv;q=0, */*;q=0.1") == "ndjson"
    with pytest.raises(Exception) as e:
        _negotiate(None, "text/csv;q=0")
    assert getattr(e.value, "status", None) == 406


def test_the_cli_reads_a_program_with_a_bom(tmp_path):
    prog = tmp_path / "bom.ngc"
    prog.write_bytes(b"\xef\xbb\xbfG1 X1 F600\nM2\n")
    proc = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "post", str(prog)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr


def test_a_g_code_error_found_while_running_names_the_file(tmp_path):
    settings = _settings(tmp_path, sync_validate_bytes=0)
    store = Store(settings.database_url)
    row = _claimed(store, settings, "G1 X1 F600\nG1 X1 X2\nM2\n")
    assert runner.run_job(settings, row.id, "w", row.attempts) == "failed"
    err = store.get(row.id).error
    assert (err["file"], err["line"], err["column"]) == ("p.ngc", 2, 7)


def test_progress_follows_planned_time_through_a_long_dwell(tmp_path, monkeypatch):
    settings = _settings(tmp_path)
    store = Store(settings.database_url)
    row = _claimed(store, settings, "G1 X5 F600\nG4 P400\nG1 X0\nM2\n")
    seen: list[float] = []
    real = Store.heartbeat

    def record(self, job_id, worker, attempt, progress):
        seen.append(progress)
        return real(self, job_id, worker, attempt, progress)

    monkeypatch.setattr(runner, "HEARTBEAT_S", 0.002)
    monkeypatch.setattr(Store, "heartbeat", record)
    assert runner.run_job(settings, row.id, "w", row.attempts) == "succeeded"
    during = sorted(set(p for p in seen if 0.05 < p < 0.95))
    assert len(during) >= 3, seen  # it moves while the line stands still (the dwell)
    assert seen == sorted(seen)


# -- faults -----------------------------------------------------------------------------


def test_a_stale_attempt_neither_writes_nor_ends_the_job(tmp_path):
    settings = _settings(tmp_path)
    store = Store(settings.database_url)
    row = _claimed(store, settings, DEMO.read_text())
    store.requeue_held("w")  # its lease is gone: another attempt takes it
    second = store.claim("w")
    assert second.attempts == row.attempts + 1
    assert runner.run_job(settings, row.id, "w", row.attempts) == "cancelled"
    assert not (settings.results / row.id / str(row.attempts)).exists()
    assert store.get(row.id).status == "running"  # the stale attempt did not end it
    assert runner.run_job(settings, row.id, "w", second.attempts) == "succeeded"
    done = store.get(row.id)
    assert done.status == "succeeded" and done.attempts == second.attempts
    assert [p.name for p in (settings.results / row.id).iterdir()] == [str(second.attempts)]


def test_a_lease_under_ten_heartbeats_is_refused():
    proc = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "serve", "--lease", "4.9"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "--lease must be at least 5 s" in proc.stderr


def test_sigterm_requeues_running_jobs_at_once(tmp_path):
    k = np.arange(150_000)
    prog = tmp_path / "big.ngc"
    prog.write_text(
        "G21 G90 G64 P0.01 G1 Z48 F3000\n"
        + "".join(f"G1 X{20 * np.cos(a):.4f} Y{20 * np.sin(a):.4f}\n" for a in k * 0.0025)
        + "M2\n"
    )
    s = Server(tmp_path / "data", "--workers", "1").start()
    job = s.submit_file(prog)
    s.wait_while(job["id"], ("queued",))
    os.kill(s.proc.pid, signal.SIGTERM)  # the server alone, as a service manager does
    s.proc.wait(30)
    row = Store(f"sqlite:///{(s.data / 'jobs.sqlite').resolve()}").get(job["id"])
    assert row.status == "queued" and row.worker is None  # at once, not at the next start
    s.start()
    try:
        now = s.wait_while(job["id"], ("queued", "running"), timeout=180)
        assert now["status"] == "succeeded" and now["attempts"] == 2, now
        assert json.loads(json.dumps(now["report"]))["fits"]
    finally:
        s.stop()


def test_the_heartbeat_beats_while_the_pipeline_is_busy(tmp_path, monkeypatch):
    """A job stuck in one long step (no progress callback for a while) stays alive."""
    from postproc.pipeline import Job

    settings = _settings(tmp_path)
    store = Store(settings.database_url)
    row = _claimed(store, settings, "G1 X1 F600\nM2\n")
    beats: list[float] = []
    real_beat, real_frames = Store.heartbeat, Job.frames

    def beat(self, *args):
        beats.append(time.monotonic())
        return real_beat(self, *args)

    def slow_frames(self):
        time.sleep(1.0)  # a long step: parsing or planning a huge block
        yield from real_frames(self)

    monkeypatch.setattr(runner, "HEARTBEAT_S", 0.05)
    monkeypatch.setattr(Store, "heartbeat", beat)
    monkeypatch.setattr(Job, "frames", slow_frames)
    t0 = time.monotonic()
    assert runner.run_job(settings, row.id, "w", row.attempts) == "succeeded"
    assert sum(1 for b in beats if b - t0 < 1.0) >= 10  # beating all through the sleep


BOMB = "G17 G91 G0 Z10\no1 while [1]\nG81 X1 Y0 Z-1 R1 L10000 F100\no1 endwhile\nM2\n"
"""A program the budget would end only after many seconds of work."""


def test_a_cancelled_bomb_stops_within_two_seconds(tmp_path):
    """Before, a cancelled job's process went on reading its program (forever, for this
    one); now the reading checks the job as it goes and stops at the cancel."""
    settings = _settings(tmp_path)
    store = Store(settings.database_url)
    row = _claimed(store, settings, BOMB)
    result: dict[str, str] = {}
    work = threading.Thread(
        target=lambda: result.update(state=runner.run_job(settings, row.id, "w", row.attempts))
    )
    work.start()
    time.sleep(2.0)  # well into the reading
    assert work.is_alive()
    store.cancel(row.id)
    t0 = time.monotonic()
    work.join(timeout=30)
    stopped = time.monotonic() - t0
    assert not work.is_alive() and result["state"] == "cancelled"
    assert stopped < 2.0, stopped
    assert store.get(row.id).status == "cancelled"


def test_the_job_list_carries_summaries_and_never_reports(tmp_path):
    """A report of a thousand warnings and more stays at its own route; a list of jobs
    (what the page polls) gives each job's summary."""
    settings = _settings(tmp_path)
    store = Store(settings.database_url)
    text = "o1 repeat [3000]\n(PRINT,hello)\no1 endrepeat\nG1 X1 F600\nM2\n"
    row = _claimed(store, settings, text)
    assert runner.run_job(settings, row.id, "w", row.attempts) == "succeeded"
    app = create_app(settings, start_workers=False)
    with TestClient(app) as c:
        listed = c.get("/api/v1/jobs").json()["items"]
        one = c.get(f"/api/v1/jobs/{row.id}").json()
        report = c.get(f"/api/v1/jobs/{row.id}/report").json()
    assert [j["id"] for j in listed] == [row.id]
    assert listed[0]["report"] is None
    assert listed[0]["summary"] == {
        "fits": True,
        "violations": 0,
        "warnings": len(report["warnings"]),
        "duration_s": report["duration_s"],
        "samples": report["samples"],
    }
    assert one["report"] == report and one["summary"] == listed[0]["summary"]
    assert len(report["warnings"]) == 1001 and "2,000 more warnings" in report["warnings"][-1]


def test_a_store_made_before_the_summary_gains_its_column(tmp_path):
    """A jobs table without ``summary`` (as every store before it) gets the column when
    a server opens it, its rows kept."""
    import sqlalchemy as sa

    url = f"sqlite:///{tmp_path / 'old.sqlite'}"
    engine = sa.create_engine(url)
    with engine.begin() as c:
        c.execute(sa.text(
            "CREATE TABLE jobs (id VARCHAR(32) PRIMARY KEY, status VARCHAR(20), "
            "machine VARCHAR(200), program_name VARCHAR(255), program_size INTEGER, "
            "program_lines INTEGER, options JSON, created_at DATETIME, started_at DATETIME, "
            "finished_at DATETIME, heartbeat_at DATETIME, worker VARCHAR(64), attempts "
            "INTEGER, progress FLOAT, cancel INTEGER, error JSON, report JSON)"
        ))  # fmt: skip
        c.execute(sa.text(
            "INSERT INTO jobs VALUES ('a', 'succeeded', 'paper', 'p.ngc', 1, 1, '{}', "
            "'2026-01-01 00:00:00', NULL, NULL, NULL, NULL, 1, 1.0, 0, NULL, '{\"fits\": true}')"
        ))  # fmt: skip
    engine.dispose()
    store = Store(url)
    rows, total = store.list(None, None, None, 10, 0)
    assert total == 1 and rows[0].id == "a" and rows[0].summary is None
    assert store.get("a").report == {"fits": True}


def test_sigterm_ends_the_server_within_seconds_while_a_check_is_busy(tmp_path):
    """A submission still being checked (a bomb keeps its checking process busy for
    seconds) does not hold the server up: it ends its checking processes and exits."""
    s = Server(tmp_path / "data", "--workers", "1").start()
    answer: dict[str, object] = {}

    def submit() -> None:
        try:
            answer["r"] = _post_text(s.url, BOMB.encode())
        except httpx.HTTPError as exc:
            answer["r"] = exc

    sender = threading.Thread(target=submit)
    sender.start()
    time.sleep(1.5)  # the check is under way
    assert "r" not in answer
    t0 = time.monotonic()
    os.kill(s.proc.pid, signal.SIGTERM)
    try:
        s.proc.wait(20)
    finally:
        s.kill()
    took = time.monotonic() - t0
    assert took < 10, took
    sender.join(timeout=30)


def test_a_check_whose_client_hung_up_stops_and_frees_its_process(tmp_path):
    """One checking process, busy with a bomb whose client gives up after a second: the
    check stops, and the next submission is answered at once (it waited for the
    bomb's whole budget before)."""
    s = Server(tmp_path / "data", "--workers", "1", "--check-workers", "1").start()
    try:
        with pytest.raises(httpx.TimeoutException):
            httpx.post(
                f"{s.url}/api/v1/jobs",
                params={"machine": "paper"},
                content=BOMB.encode(),
                headers={"Content-Type": "text/plain"},
                timeout=1.0,
            )
        t0 = time.monotonic()
        r = _post_text(s.url, b"G21 G1 X1 F600\nM2\n")
        took = time.monotonic() - t0
        assert r.status_code == 202, r.text
        assert took < 3.0, took
        assert list((s.data / "programs").glob(".*.upload")) == []
    finally:
        s.stop()
