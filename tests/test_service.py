"""The job service: a real uvicorn server end to end, crash recovery, and bad input."""

import json
import os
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
from service.app import create_app
from service.commands import openapi_document
from service.settings import Settings

from .service_server import Server

ROOT = Path(__file__).resolve().parents[1]


def wait_done(base: str, job_id: str, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = httpx.get(f"{base}/api/v1/jobs/{job_id}", timeout=10).json()
        if job["status"] in ("succeeded", "limits_violated", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish: {job}")


def post_csv(program: Path, tmp: Path, *args: str) -> np.ndarray:
    out = tmp / f"ref-{program.stem}.csv"
    subprocess.run(
        [sys.executable, "-m", "postproc.cli", "post", str(program), "-o", str(out), *args],
        check=True,
        capture_output=True,
    )
    return np.genfromtxt(out, delimiter=",", names=True)


def csv_rows(text: str) -> np.ndarray:
    from io import StringIO

    return np.genfromtxt(StringIO(text), delimiter=",", names=True)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("srv"), "--workers", "2", "--lease", "5").start()
    yield s
    s.stop()


def test_submit_follow_events_and_fetch_legs_like_hexapod_post(server, tmp_path):
    with DEMO.open("rb") as f:
        r = httpx.post(
            f"{server.url}/api/v1/jobs",
            files={"program": ("pocket.ngc", f)},
            data={"machine": "paper"},
            timeout=30,
        )
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == f"/api/v1/jobs/{job['id']}"
    assert job["status"] in ("queued", "running") and job["program"]["name"] == "pocket.ngc"
    events = []
    with httpx.stream("GET", f"{server.url}{job['links']['events']}", timeout=60) as s:
        assert s.headers["content-type"].startswith("text/event-stream")
        for line in s.iter_lines():
            if line.startswith("event:"):
                events.append(line.split(":", 1)[1].strip())
            if events and events[-1] in ("succeeded", "limits_violated", "failed"):
                break
    assert events[-1] == "succeeded"
    done = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}").json()
    assert done["progress"] == 1.0 and done["report"]["fits"] and done["timings"]["run_s"] > 0
    legs = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/legs", timeout=60)
    assert legs.headers["content-type"].startswith("text/csv")
    mine, ref = csv_rows(legs.text), post_csv(DEMO, tmp_path)
    assert mine.dtype.names == ref.dtype.names == ("t", "line", "l1", "l2", "l3", "l4", "l5", "l6")
    for name in ref.dtype.names:
        np.testing.assert_array_equal(mine[name], ref[name])
    npy = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/legs?format=npy", timeout=60)
    (tmp_path / "l.npy").write_bytes(npy.content)
    np.testing.assert_array_equal(np.load(tmp_path / "l.npy")["l4"], ref["l4"])
    nd = httpx.get(
        f"{server.url}/api/v1/jobs/{job['id']}/poses",
        headers={"Accept": "application/x-ndjson"},
        timeout=60,
    )
    first = json.loads(nd.text.splitlines()[0])
    assert set(first) == {"t", "line", "x", "y", "z", "roll", "pitch", "yaw"}
    assert first["z"] == 430.0
    report = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/report").json()
    assert report == done["report"]


def test_text_body_with_query_options(server):
    r = httpx.post(
        f"{server.url}/api/v1/jobs?machine=paper&rate=100&name=line.nc",
        content=b"G1 X5 F600\nM2\n",
        headers={"Content-Type": "text/plain"},
    )
    assert r.status_code == 202, r.text
    job = wait_done(server.url, r.json()["id"])
    assert job["status"] == "succeeded" and job["options"]["rate"] == 100.0
    rows = csv_rows(httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/legs").text)
    np.testing.assert_allclose(np.diff(rows["t"]), 0.01)


def test_limits_violated_status_and_listing_filters(server):
    r = httpx.post(
        f"{server.url}/api/v1/jobs?machine=paper",
        content=b"G1 Z160 F600\nM2\n",
        headers={"Content-Type": "text/plain"},
    )
    job = wait_done(server.url, r.json()["id"])
    assert job["status"] == "limits_violated"
    assert job["report"]["violations"][0]["quantity"] == "length"
    listed = httpx.get(f"{server.url}/api/v1/jobs", params={"status": "limits_violated"}).json()
    assert job["id"] in [j["id"] for j in listed["items"]]
    assert all(j["status"] == "limits_violated" for j in listed["items"])
    later = httpx.get(f"{server.url}/api/v1/jobs", params={"since": "2999-01-01T00:00:00Z"}).json()
    assert later["total"] == 0 and later["items"] == []
    page = httpx.get(f"{server.url}/api/v1/jobs", params={"limit": 1, "offset": 0}).json()
    assert len(page["items"]) == 1 and page["total"] >= 2


def test_concurrent_submissions(server):
    results: list[httpx.Response] = []
    lock = threading.Lock()

    def submit(k):
        r = httpx.post(
            f"{server.url}/api/v1/jobs?machine=paper&name=p{k}.ngc",
            content=f"G1 X{k % 7 + 1} Y{k % 5} F900\nM2\n".encode(),
            headers={"Content-Type": "text/plain"},
            timeout=60,
        )
        with lock:
            results.append(r)

    threads = [threading.Thread(target=submit, args=(k,)) for k in range(24)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert [r.status_code for r in results] == [202] * 24
    ids = {r.json()["id"] for r in results}
    assert len(ids) == 24
    for job_id in ids:
        assert wait_done(server.url, job_id)["status"] == "succeeded"


def test_cancel_and_delete(server, tmp_path):
    big = tmp_path / "long.ngc"
    big.write_text(
        "G21 G90 G1 F3000\n"
        + "".join(f"G1 X{(k % 40) - 20} Y{(k * 7 % 40) - 20}\n" for k in range(40_000))
        + "M2\n"
    )
    with big.open("rb") as f:
        job = httpx.post(
            f"{server.url}/api/v1/jobs",
            files={"program": ("long.ngc", f)},
            data={"machine": "paper"},
        ).json()
    base = f"{server.url}/api/v1/jobs/{job['id']}"
    deadline = time.monotonic() + 60
    while httpx.get(base).json()["status"] == "queued" and time.monotonic() < deadline:
        time.sleep(0.02)
    results = server.data / "results" / job["id"]
    assert httpx.delete(base).status_code == 409  # running: cancel first
    first = httpx.post(f"{base}/cancel")
    assert first.status_code == 202 and first.json()["status"] == "cancelled"
    again = httpx.post(f"{base}/cancel")  # a retried cancel is harmless
    assert again.status_code == 200 and again.json()["status"] == "cancelled"
    # the worker really stops: its files go, and nothing is written after
    deadline = time.monotonic() + 15
    while [p for p in results.rglob("*") if p.is_file()] and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    assert [p for p in results.rglob("*") if p.is_file()] == []
    r = httpx.get(f"{base}/legs")
    assert r.status_code == 409 and r.headers["content-type"] == "application/problem+json"
    ok = httpx.post(
        f"{server.url}/api/v1/jobs?machine=paper",
        content=b"G1 X1 F600\n",
        headers={"Content-Type": "text/plain"},
    ).json()
    wait_done(server.url, ok["id"])
    assert httpx.post(f"{server.url}/api/v1/jobs/{ok['id']}/cancel").status_code == 409
    assert httpx.delete(f"{server.url}/api/v1/jobs/{ok['id']}").status_code == 204
    assert httpx.get(f"{server.url}/api/v1/jobs/{ok['id']}").status_code == 404
    assert not (server.data / "results" / ok["id"]).exists()
    assert not (server.data / "programs" / f"{ok['id']}.ngc").exists()
    assert httpx.delete(base).status_code == 204  # the cancelled one, ended, goes too


def test_an_accepted_job_survives_sigkill(tmp_path):
    # 300,000 short moves on a smooth spiral: parsing and planning take seconds while the
    # output stays small (the feed covers several moves per sample)
    k = np.arange(300_000)
    r = 20 + 5 * np.sin(k / 20_000)
    x, y = r * np.cos(k * 0.0025), r * np.sin(k * 0.0025)
    prog = tmp_path / "big.ngc"
    prog.write_text(
        "G21 G90 G64 P0.01 G1 Z48 F3000\n"
        + "".join(f"G1 X{a:.4f} Y{b:.4f}\n" for a, b in zip(x, y, strict=True))
        + "M2\n"
    )
    # the restarted server re-queues the dead one's job at once, so no lease lapses: the
    # default lease, far above the heartbeat stalls of a busy host, keeps it to 2 attempts
    s = Server(tmp_path / "data", "--workers", "1").start()
    try:
        job = s.submit_file(prog)
        now = s.wait_while(job["id"], ("queued",))
        assert now["status"] == "running", now
        s.kill()
        s.start()
        done = wait_done(s.url, job["id"], timeout=180)
        assert done["status"] == "succeeded" and done["attempts"] == 2, done
        legs = csv_rows(httpx.get(f"{s.url}/api/v1/jobs/{job['id']}/legs", timeout=120).text)
        ref = post_csv(prog, tmp_path)
        np.testing.assert_array_equal(legs["l2"], ref["l2"])
        np.testing.assert_array_equal(legs["t"], ref["t"])
        assert not list((s.data / "results" / job["id"]).glob("*.part"))
    finally:
        s.stop()


# -- in-process app: bad input, machines, security, OpenAPI ---------------------------


@pytest.fixture()
def client(tmp_path):
    app = create_app(Settings(data_dir=tmp_path, max_upload=4096), start_workers=False)
    with TestClient(app) as c:
        yield c


def _text(c, body: bytes, query: str = "machine=paper"):
    return c.post(f"/api/v1/jobs?{query}", content=body, headers={"Content-Type": "text/plain"})


def test_bad_submissions_get_problems_and_harm_nothing(client, tmp_path):
    good = _text(client, b"G1 X1 F600\nM2\n")
    assert good.status_code == 202
    cases = [
        (_text(client, b""), 400, "empty program"),
        (_text(client, b"\n%\n\n"), 400, "empty program"),
        (_text(client, b"G1 X1\x00\x01\x02 garbage"), 400, "binary data"),
        (_text(client, b"G1 X" + b"1" * 300 + b"\n"), 400, "Command too long"),
        (_text(client, b"G1 X1 X2 F1\n"), 400, "Multiple x words on one line"),
        (_text(client, b"G1 X1 F1\n" * 1000), 413, "over the 4096-byte limit"),
        (_text(client, b"G1 X1 F1\n", "machine=nope"), 422, "machine: unknown machine"),
        (_text(client, b"G1 X1 F1\n", ""), 422, "machine: required"),
        (
            _text(client, b"G1 X1 F1\n", "machine=paper&rate=abc"),
            422,
            "rate: 'abc' is not a number",
        ),
        (
            _text(client, b"G1 X1 F1\n", "machine=paper&rate=-5"),
            422,
            "rate: must be 1 to 100000 Hz",
        ),
        (_text(client, b"G1 X1 F1\n", "machine=paper&fit_feed=maybe"), 422, "fit_feed:"),
        (_text(client, b"G1 X1 F1\n", "machine=paper&colour=red"), 422, "colour: unknown option"),
        (_text(client, b"G1 X1 F1\n", "machine=paper&name=part.txt"), 415, "expected one of"),
        (client.post("/api/v1/jobs", json={"program": "G1 X1"}), 415, "multipart/form-data"),
        (
            client.post(
                "/api/v1/jobs", files={"wrong": ("a.nc", b"G1 X1 F1")}, data={"machine": "paper"}
            ),
            422,
            "program: a G-code file is required",
        ),
        (
            client.post(
                "/api/v1/jobs",
                files={"program": ("a.nc", b"M428\n")},
                data={"machine": "paper", "strict": "true"},
            ),
            400,
            "M-code greater than 199",
        ),
        (client.get("/api/v1/jobs/0123"), 404, "no job 0123"),
        (client.get("/api/v1/jobs?status=dancing"), 422, "status:"),
        (client.get("/api/v1/jobs?since=yesterday"), 422, "since:"),
        (client.get(f"/api/v1/jobs/{good.json()['id']}/legs"), 409, "it has no results"),
        (client.get(f"/api/v1/jobs/{good.json()['id']}/legs?format=xml"), 422, "format"),
        (client.get("/no/such/route"), 404, "Not Found"),
    ]
    for r, status, words in cases:
        assert r.status_code == status, (words, r.status_code, r.text)
        assert r.headers["content-type"] == "application/problem+json", words
        body = r.json()
        assert body["status"] == status and words in body["detail"], (words, body)
        assert "Traceback" not in r.text
    line_err = _text(client, b"G0 X1\nG1 X2 X3 F100\n").json()
    assert (line_err["line"], line_err["column"]) == (2, 7)
    jobs = client.get("/api/v1/jobs").json()
    assert jobs["total"] == 1 and jobs["items"][0]["id"] == good.json()["id"]
    # nothing but the good job reached the folders: no program, no half upload, no result
    assert [p.name for p in (tmp_path / "programs").iterdir()] == [f"{good.json()['id']}.ngc"]
    assert list((tmp_path / "results").iterdir()) == []


def test_uploaded_names_never_become_paths(client, tmp_path):
    r = client.post(
        "/api/v1/jobs",
        files={"program": ("../../evil.ngc", b"G1 X1 F600\n")},
        data={"machine": "paper"},
    )
    assert r.status_code == 202
    job = r.json()
    assert job["program"]["name"] == "../../evil.ngc"
    names = sorted(p.name for p in (tmp_path / "programs").iterdir())
    assert names == [f"{job['id']}.ngc"]
    assert not (tmp_path.parent / "evil.ngc").exists()


def test_machines_register_get_and_use(client):
    listed = client.get("/api/v1/machines").json()["machines"]
    assert {"paper", "paper-table2"} <= {m["name"] for m in listed}
    toml = machine_mod.load("paper").to_toml().replace('name = "paper"', 'name = "bench-1"')
    r = client.post("/api/v1/machines", content=toml, headers={"Content-Type": "application/toml"})
    assert r.status_code == 201 and r.headers["location"] == "/api/v1/machines/bench-1"
    again = client.post("/api/v1/machines", content=toml, headers={"Content-Type": "text/plain"})
    assert again.status_code == 409
    bad = client.post(
        "/api/v1/machines",
        content=toml.replace("stroke_mm = 150.0", "stroke_mm = -1"),
        headers={"Content-Type": "application/toml"},
    )
    assert bad.status_code == 422 and bad.json()["field"] == "legs.stroke_mm"
    syntax = client.post(
        "/api/v1/machines", content='name = "x"\n[legs\n', headers={"Content-Type": "text/plain"}
    )
    assert syntax.status_code == 422 and syntax.json()["line"] == 2
    got = client.get("/api/v1/machines/bench-1").json()
    assert got["source"] == "registered" and got["spec"]["legs"]["stroke_mm"] == 150.0
    assert client.get("/api/v1/machines/nope").status_code == 404
    assert _text(client, b"G1 X1 F600\n", "machine=bench-1").status_code == 202


def test_api_key(tmp_path):
    app = create_app(Settings(data_dir=tmp_path, api_key="s3cret"), start_workers=False)
    with TestClient(app) as c:
        assert c.get("/healthz").status_code == 200
        denied = c.get("/api/v1/jobs")
        assert denied.status_code == 401 and denied.headers["www-authenticate"] == "Bearer"
        assert c.get("/api/v1/jobs", headers={"X-Api-Key": "wrong"}).status_code == 401
        assert c.get("/api/v1/jobs", headers={"X-Api-Key": "s3cret"}).status_code == 200
        assert c.get("/api/v1/jobs", headers={"Authorization": "Bearer s3cret"}).status_code == 200


def test_non_local_bind_needs_a_key_or_no_auth():
    env = {k: v for k, v in os.environ.items() if k != "HEXAPOD_API_KEY"}
    proc = subprocess.run(
        [sys.executable, "-m", "postproc.cli", "serve", "--host", "0.0.0.0", "--port", "1"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "needs an API key" in proc.stderr


def test_openapi_document_is_committed_and_current():
    committed = json.loads((ROOT / "openapi" / "openapi.json").read_text())
    assert committed == openapi_document(), "run `hexapod openapi` and commit openapi/openapi.json"
    paths = committed["paths"]
    assert {"/api/v1/jobs", "/api/v1/jobs/{job_id}/events", "/api/v1/machines"} <= set(paths)


def test_only_heartbeats_commit_without_waiting_for_the_disk(tmp_path):
    from service.store import Store

    from .store_probe import commit_levels

    store = Store(f"sqlite:///{tmp_path / 's.sqlite'}")
    job = store.create_job(
        machine="paper", program_name="p.ngc", program_size=1, program_lines=1, options={}
    )
    # SQLite's synchronous: 2 FULL (flushed at each commit), 1 NORMAL (at checkpoints)
    assert commit_levels(store, job.id, "w") == {"claim": "2", "heartbeat": "1", "finish": "2"}
    store.dispose()


@pytest.mark.parametrize("returning", [True, False], ids=["returning", "sqlite-before-3.35"])
def test_store_claims_leases_and_gives_up_after_max_attempts(tmp_path, returning):
    from datetime import timedelta

    from sqlalchemy import event

    from service.store import JobRow, Store

    store = Store(f"sqlite:///{tmp_path / 's.sqlite'}")
    store.engine.dialect.update_returning = returning  # as the SQLite linked in decides
    seen: list[str] = []
    event.listen(store.engine, "before_cursor_execute", lambda *a: seen.append(a[2]))
    job = store.create_job(
        machine="paper", program_name="p.ngc", program_size=1, program_lines=1, options={}
    )
    for attempt in (1, 2, 3):
        row = store.claim(f"w{attempt}")
        assert row.id == job.id and row.status == "running" and row.attempts == attempt
        assert store.claim("other") is None  # nothing else queued: no double claim
        assert store.heartbeat(job.id, f"w{attempt}", attempt, 0.5)
        assert not store.heartbeat(job.id, "intruder", attempt, 0.6)
        assert not store.heartbeat(job.id, f"w{attempt}", attempt - 1, 0.6)  # a stale attempt
        assert store.requeue_stale(60.0, 3) == []  # lease still fresh
        with store.session() as s:  # the worker goes silent
            s.get(JobRow, job.id).heartbeat_at -= timedelta(seconds=120)
        assert store.requeue_stale(60.0, 3) == [job.id]
    final = store.get(job.id)
    assert final.status == "failed" and "stopped answering (3 attempts)" in final.error["detail"]
    claims = [q for q in seen if q.startswith("UPDATE jobs SET status") and "started_at" in q]
    assert len(claims) >= 3 and all(("RETURNING" in q) == returning for q in claims)
    assert not store.finish(job.id, "w3", 3, "succeeded")  # a late worker cannot revive it


# -- the G-code language on the service -----------------------------------------------

TOOLS = "T1 P1 Z10\nT2 P2 Z35\n"
TWO_TOOLS = "G21 G90\nT1 M6\nG43 H1\nG0 X1 Z5\nG1 Z0 F600\nT2 M6\nG43 H2\nG0 Z5\nG1 Z0\nM2\n"


def test_a_job_takes_a_tool_table_and_reports_its_tools(server):
    r = httpx.post(
        f"{server.url}/api/v1/jobs",
        files={"program": ("tools.ngc", TWO_TOOLS.encode())},
        data={"machine": "paper", "tool_table": TOOLS},
        timeout=30,
    )
    assert r.status_code == 202, r.text
    job = wait_done(server.url, r.json()["id"])
    assert job["status"] == "succeeded", job
    tools = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/report").json()["tools"]
    assert [(u["line"], u["tool"], u["offset_mm"][2]) for u in tools["uses"]] == [
        (3, 1, 10.0),
        (7, 2, 35.0),
    ]


def test_gcode_options_and_their_caps_on_the_service(client, tmp_path):
    def form(program: bytes, **fields):
        return client.post(
            "/api/v1/jobs",
            files={"program": ("p.ngc", program)},
            data={"machine": "paper", **fields},
        )

    bad = form(b"G0 X1\nM2\n", tool_table="T1 Zten\n")
    assert bad.status_code == 422 and bad.json()["field"] == "tool_table"
    assert "line 1, column 5" in bad.json()["detail"]
    over = form(b"G0 X1\nM2\n", max_blocks=str(10**9))
    assert over.status_code == 422 and over.json()["field"] == "max_blocks"
    bomb = _text(client, b"o1 while [1]\no1 endwhile\nM2\n", "machine=paper&max_blocks=1000")
    assert bomb.status_code == 400 and bomb.json()["line"] == 1
    assert "work budget used up: 1,000 units" in bomb.json()["detail"]
    missing = form(b"G43 H2\nM2\n", tool_table=TOOLS.splitlines()[0])
    assert missing.status_code == 400 and missing.json()["line"] == 1
    # the folder of uploads is nobody's subroutine library
    (tmp_path / "programs" / "lib1.ngc").write_text("o<lib1> sub\nG0 X1\no<lib1> endsub\n")
    call = _text(client, b"o<lib1> call\nM2\n")
    assert call.status_code == 400 and "o<lib1>" in call.json()["detail"]
    # nor may a registered machine file name files on the server
    toml = machine_mod.load("paper").to_toml().replace('name = "paper"', 'name = "tooled"')
    for key, text in (
        ("tool.table", toml.replace("[tool]\n", '[tool]\ntable = "/etc/passwd"\n')),
        ("gcode.subroutine_path", toml + '\n[gcode]\nsubroutine_path = ["/etc"]\n'),
    ):
        r = client.post("/api/v1/machines", content=text, headers={"Content-Type": "text/plain"})
        assert r.status_code == 422 and r.json()["field"] == key, r.text


def test_the_servers_subroutine_folders_serve_every_job(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "peck.ngc").write_text("o<peck> sub\nG1 Z-#1 F100\nG0 Z1\no<peck> endsub\n")
    settings = Settings(data_dir=tmp_path / "data", subroutine_path=(lib,))
    with TestClient(create_app(settings, start_workers=False)) as c:
        assert _text(c, b"G21\no<peck> call [2]\nM2\n").status_code == 202
        assert _text(c, b"G21\no<nope> call [2]\nM2\n").status_code == 400
