"""The web page in a real browser (Debian's chromium driven by selenium) against a live
`hexapod serve`, and the viewing endpoints it draws from.

Screenshots of each state go to ``test-artifacts/web/`` (or $HEXAPOD_TEST_ARTIFACTS).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from postproc import machine as machine_mod
from postproc.cli.post import DEMO
from service.routers.views import envelope

from .service_server import Server

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = Path(os.environ.get("HEXAPOD_TEST_ARTIFACTS", ROOT / "test-artifacts")) / "web"
OVER = "G21 G90 G94\nG1 X10 F600\nG1 Z160 F600\nG1 Z50\nM2\n"
"""Line 3 takes the plate 110 mm up: every leg leaves its stroke there."""
LEG_COLOURS = ["#2b6cb0", "#dd6b20", "#38a169", "#805ad5", "#d53f8c", "#319795"]
"""The plot's leg colours (service/web/plot.js)."""
TERMINAL = ("succeeded", "limits_violated", "failed", "cancelled")


def _browser_paths() -> tuple[str, str] | None:
    binary = next(
        (shutil.which(b) for b in ("chromium", "chromium-browser") if shutil.which(b)), None
    )
    driver = shutil.which("chromedriver")
    return (binary, driver) if binary and driver else None


needs_browser = pytest.mark.skipif(
    _browser_paths() is None,
    reason="needs chromium and chromium-driver (apt-get install chromium chromium-driver)",
)


# -- the viewing endpoints, without a browser -------------------------------------


def test_envelope_matches_a_bucket_by_bucket_loop():
    rng = np.random.default_rng(4)
    n = 200_003
    dtype = [("t", "<f8"), ("line", "<i8")] + [(f"l{i}", "<f8") for i in range(1, 7)]
    rows = np.zeros(n, dtype=dtype)
    rows["t"] = np.arange(n) * 0.004
    for i in range(1, 7):
        rows[f"l{i}"] = 400 + np.cumsum(rng.normal(size=n))
    cols = tuple(f"l{i}" for i in range(1, 7))
    for i0, i1, points in (
        (0, n, 997),
        (12_345, 150_000, 1000),
        (5, 25, 100),
        (70_000, 70_001, 10),
    ):
        first, last, lo, hi = envelope(rows, cols, i0, i1, points, 380.0)
        k = min(points, i1 - i0)
        assert len(first) == k and first[0] == i0 and last[-1] == i1 - 1
        assert np.all(first[1:] == last[:-1] + 1)  # buckets tile the range
        vals = np.column_stack([rows[c] for c in cols]) - 380.0
        for b in range(k):
            seg = vals[first[b] : last[b] + 1]
            assert np.array_equal(lo[b], seg.min(axis=0)) and np.array_equal(hi[b], seg.max(axis=0))
        sizes = last - first + 1
        assert sizes.max() - sizes.min() <= 1  # equal counts: equal time on a fixed cycle


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("web"), "--workers", "2").start()
    yield s
    s.stop()


def _submit(server: Server, text: str, name: str = "p.ngc") -> dict:
    r = httpx.post(
        f"{server.url}/api/v1/jobs",
        params={"machine": "paper", "name": name},
        content=text.encode(),
        headers={"Content-Type": "text/plain"},
    )
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        job = httpx.get(f"{server.url}/api/v1/jobs/{job_id}").json()
        if job["status"] in TERMINAL:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


def test_viewing_endpoints_agree_with_the_stored_streams(server):
    job = _submit(server, DEMO.read_text(), "pocket.ngc")
    assert job["status"] == "succeeded"
    base = f"{server.url}/api/v1/jobs/{job['id']}"
    legs = np.load(
        __import__("io").BytesIO(httpx.get(f"{base}/legs", params={"format": "npy"}).content)
    )
    m = machine_mod.load("paper")
    ext = np.column_stack([legs[f"l{i}"] for i in range(1, 7)]) - m.retracted

    env = httpx.get(f"{base}/legs/envelope", params={"points": 300}).json()
    assert env["samples"] == env["total"] == len(legs) and len(env["min"]) == 300
    assert np.allclose(np.min(env["min"], axis=0), ext.min(axis=0), atol=1e-4)
    assert np.allclose(np.max(env["max"], axis=0), ext.max(axis=0), atol=1e-4)
    assert env["stroke_mm"] == m.stroke and env["t_start"][0] == legs["t"][0]

    part = httpx.get(f"{base}/legs/envelope", params={"t0": 10, "t1": 20, "points": 5000}).json()
    inside = (legs["t"] >= 10) & (legs["t"] <= 20)
    assert part["samples"] == inside.sum() == len(part["min"])  # fewer samples than points
    assert np.allclose(part["min"], ext[inside], atol=1e-4)
    bad = httpx.get(f"{base}/legs/envelope", params={"t0": 5, "t1": 1})
    assert bad.status_code == 422 and bad.json()["field"] == "t1"
    assert httpx.get(f"{base}/legs/envelope", params={"points": 10**6}).status_code == 422

    fr = httpx.get(f"{base}/frames", params={"points": 50}).json()
    idx = np.array(fr["index"])
    assert idx[0] == 0 and idx[-1] == len(legs) - 1 and len(idx) == 50
    lengths = np.column_stack([legs[f"l{i}"] for i in range(1, 7)])[idx]
    # the plate joints the page draws are where the legs end: |P_i − B_i| is the leg length
    joints = np.array(fr["plate_joints"])
    assert np.allclose(np.linalg.norm(joints - m.base_joints, axis=-1), lengths, atol=1e-3)
    margin = np.minimum(lengths - m.min_length, m.max_length - lengths)
    assert np.allclose(fr["margin_mm"], margin, atol=1e-4)

    geo = httpx.get(f"{server.url}/api/v1/machines/paper/geometry").json()
    home = np.array(geo["home_plate_joints"])
    assert np.allclose(np.linalg.norm(home - m.base_joints, axis=-1), geo["home_lengths"])
    assert httpx.get(f"{server.url}/api/v1/machines/nope/geometry").status_code == 404

    program = httpx.get(f"{base}/program")
    assert program.text == DEMO.read_text() and program.headers["content-type"].startswith(
        "text/plain"
    )
    page = httpx.get(f"{server.url}/")
    assert (
        page.status_code == 200 and "default-src 'self'" in page.headers["content-security-policy"]
    )


def test_toolpath_is_the_part_point_at_the_tool_and_the_turn_it_needs(server):
    """The part point of each sample from its pose, solved here (p = Rᵀ(tip − T)); the
    largest tilt and turn of a program that tilts by A and turns by C (in exact stop, so
    that no corner blend rounds them off)."""
    from postproc.machine.rotation import matrix_from_rpy

    job = _submit(server, "G21 G90 G61\nG1 X5 Y-3 Z45 F600\nG1 A6 F600\nG1 C-9\nG1 A0 C0\nM2\n")
    base = f"{server.url}/api/v1/jobs/{job['id']}"
    path = httpx.get(f"{base}/toolpath", params={"points": 200}).json()
    poses = np.load(
        __import__("io").BytesIO(httpx.get(f"{base}/poses", params={"format": "npy"}).content)
    )
    m = machine_mod.load("paper")
    idx = np.unique(np.linspace(0, len(poses) - 1, 200).round().astype(int))
    assert path["total"] == len(poses) and np.allclose(path["t"], poses["t"][idx])
    T = np.column_stack([poses[c][idx] for c in ("x", "y", "z")])
    R = matrix_from_rpy(np.column_stack([poses[c][idx] for c in ("roll", "pitch", "yaw")]))
    p = np.einsum("nji,nj->ni", R, m.tool_tip - T)
    assert np.allclose(path["position"], p, atol=1e-3)
    assert np.allclose(path["position"][0], [0, 0, 50]) and np.allclose(
        path["position"][-1], [5, -3, 45], atol=1e-3
    )
    assert abs(path["tilt_deg"] - 6.0) < 1e-3 and abs(path["yaw_deg"] - 9.0) < 1e-3


def test_workspace_resource_is_computed_once_and_says_when_to_come_back(server):
    url = f"{server.url}/api/v1/machines/paper/workspace"
    params = {"tilt_steps": "1", "tolerance": "0.5", "orientation": "0,-2,0"}
    first = httpx.get(url, params=params)
    assert first.status_code == 202 and int(first.headers["retry-after"]) > 0
    assert first.json()["status"] == "computing"
    deadline = time.monotonic() + 240
    while (r := httpx.get(url, params=params)).status_code == 202:
        assert time.monotonic() < deadline
        time.sleep(0.5)
    assert r.status_code == 200, r.text
    report = r.json()
    assert report["orientation_deg"] == [0.0, -2.0, 0.0] and report["tolerance_mm"] == 0.5
    assert report["volume_mm3"] > 0 and len(report["dexterous"]) == 2
    assert report["sections"] and all(
        len(row["x"]) % 2 == 0 for s in report["sections"] for row in s["rows"]
    )
    again = httpx.get(url, params=params)  # kept: answered at once, not 202 again
    assert again.status_code == 200 and again.json() == report
    bad = httpx.get(url, params={"orientation": "1,2"})
    assert bad.status_code == 422 and bad.json()["field"] == "orientation"
    assert httpx.get(f"{server.url}/api/v1/machines/nope/workspace").status_code == 404


# -- the page in a browser --------------------------------------------------------------


@pytest.fixture(scope="module")
def browser():
    paths = _browser_paths()
    if paths is None:
        pytest.skip("needs chromium and chromium-driver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = paths[0]
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1280,800",
    ):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(paths[1]))
    driver.set_page_load_timeout(30)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    yield driver
    driver.quit()


EXPECTED: set[int] = set()
"""HTTP statuses a test expects the page to receive (the browser logs those as errors)."""


@pytest.fixture
def page(browser, server):
    """The page, fresh; after the test: no console errors and no request off the origin."""
    EXPECTED.clear()
    browser.get("about:blank")  # the last page's requests still running end here, and
    browser.get_log("browser")  # what they logged is not this test's
    _requests(browser)
    REQUESTS.clear()
    browser.set_window_size(1280, 800)
    browser.get(server.url + "/")
    _wait(browser, lambda d: _q(d, "[data-testid=machine-select] option"))
    yield browser
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    errors = [e for e in errors if not _expected(e)]
    assert not errors, errors
    assert _foreign_requests(browser, server.url) == []


def _expected(entry: dict) -> bool:
    """A network entry for a status the test asked for (the page shows those in words)."""
    return entry["source"] == "network" and any(
        f"status of {code}" in entry["message"] for code in EXPECTED
    )


def _q(d, css):
    from selenium.webdriver.common.by import By

    return d.find_elements(By.CSS_SELECTOR, css)


def _one(d, css):
    found = _q(d, css)
    assert found, f"nothing matches {css}"
    return found[0]


def _wait(d, cond, timeout: float = 60.0):
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.support.ui import WebDriverWait

    wait = WebDriverWait(
        d, timeout, poll_frequency=0.1, ignored_exceptions=(StaleElementReferenceException,)
    )
    return wait.until(cond)


REQUESTS: list[str] = []
"""Every URL the browser requested during the current test."""


def _requests(d) -> list[str]:
    """The URLs requested so far in this test (the browser's log is read once)."""
    for entry in d.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            REQUESTS.append(msg["params"]["request"]["url"])
    return REQUESTS


def _foreign_requests(d, origin: str) -> list[str]:
    urls = _requests(d)
    assert urls, "the performance log saw no requests at all"
    # data: and blob: URLs are content the page already holds: nothing leaves the machine
    return [u for u in urls if not u.startswith((origin + "/", "data:", "blob:"))]


def _shot(d, name: str, css: str | None = None) -> None:
    if css:
        d.execute_script("arguments[0].scrollIntoView({block: 'start'})", _one(d, css))
    d.save_screenshot(str(ARTIFACTS / f"{name}.png"))


def _open_job(d, server: Server, text: str, name: str) -> dict:
    """Submit a program over the API, open its job on the page and wait for its view."""
    job = _submit(server, text, name)
    assert job["status"] in ("succeeded", "limits_violated"), job.get("error")
    d.get(f"{server.url}/#job={job['id']}")
    _wait(d, lambda d: _one(d, "#job").get_attribute("data-ready") == "true", 60)
    return job


def _upload(d, program: Path) -> str:
    from selenium.webdriver.support.ui import Select

    Select(_one(d, "[data-testid=machine-select]")).select_by_value("paper")
    _one(d, "[data-testid=program-input]").send_keys(str(program.resolve()))
    _one(d, "[data-testid=submit]").click()
    status = _wait(d, lambda d: _ended(d))
    _wait(d, lambda d: _one(d, "#job").get_attribute("data-ready") == "true", 30)
    if status == "failed":  # no test fails a job on purpose: say why this one did
        job_id = d.execute_script("return location.hash.slice(5)")
        origin = d.execute_script("return location.origin")
        key = d.execute_script("return sessionStorage.getItem('hexapod-api-key')")
        headers = {"X-Api-Key": key} if key else {}
        job = httpx.get(f"{origin}/api/v1/jobs/{job_id}", headers=headers).json()
        raise AssertionError(job.get("error"))
    return status


def _ended(d):
    found = _q(d, "[data-testid=job-status]")
    if not found:
        return False
    words = found[0].text
    return next((s for s in TERMINAL if s in words), False)


def _colours(d, testid: str) -> dict[str, int]:
    """Pixels of each leg colour (within a few levels) on a canvas, and all non-background."""
    return d.execute_script(
        """
        const c = document.querySelector(`[data-testid=${arguments[0]}]`);
        const px = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        const want = arguments[1].map(h => [1, 3, 5].map(i => parseInt(h.slice(i, i + 2), 16)));
        const out = {ink: 0, reddish: 0};
        arguments[1].forEach(h => { out[h] = 0; });
        const bg = [px[0], px[1], px[2]];
        for (let k = 0; k < px.length; k += 4) {
          const r = px[k], g = px[k + 1], b = px[k + 2];
          if (Math.abs(r - bg[0]) + Math.abs(g - bg[1]) + Math.abs(b - bg[2]) > 30) out.ink++;
          if (r > 150 && g < 120 && b < 120) out.reddish++;
          want.forEach((w, i) => {
            const near = Math.abs(r - w[0]) + Math.abs(g - w[1]) + Math.abs(b - w[2]) < 12;
            if (near) out[arguments[1][i]]++;
          });
        }
        out.total = px.length / 4;
        return out;
        """,
        testid,
        LEG_COLOURS,
    )


@needs_browser
def test_demo_through_the_form_succeeds_and_draws(page, server, tmp_path):
    _shot(page, "form")
    assert _upload(page, DEMO) == "succeeded"
    assert "Fits" in _one(page, "#job-verdict").text
    assert _q(page, "[data-testid=violations] tbody tr") == []
    plot = _colours(page, "legs-plot")
    assert all(plot[c] > 50 for c in LEG_COLOURS), plot  # all six legs are drawn
    view = _colours(page, "platform-view")
    assert view["ink"] > 0.02 * view["total"] and view["#38a169"] > 50, view  # green legs
    # a download link gives the same CSV as the API
    href = _one(page, "#downloads a").get_attribute("href")
    csv = page.execute_script("return fetch(arguments[0]).then(r => r.text())", href)
    job_id = page.execute_script("return location.hash.slice(5)")
    api = httpx.get(f"{server.url}/api/v1/jobs/{job_id}/legs", params={"format": "csv"}).text
    assert csv == api and csv.startswith("t,line,l1")
    # the replay moves the platform: another frame draws another picture
    before = page.execute_script(
        "return document.querySelector('[data-testid=platform-view]').toDataURL()"
    )
    page.execute_script(
        "const s = document.getElementById('replay-time'); s.value = s.max;"
        "s.dispatchEvent(new Event('input'));"
    )
    after = page.execute_script(
        "return document.querySelector('[data-testid=platform-view]').toDataURL()"
    )
    assert before != after
    _shot(page, "succeeded", "#job")


@needs_browser
def test_a_program_leaving_the_stroke_shows_its_line(page, server, tmp_path):
    from selenium.webdriver.common.keys import Keys

    prog = tmp_path / "over.ngc"
    prog.write_text(OVER)
    assert _upload(page, prog) == "limits_violated"
    job_id = page.execute_script("return location.hash.slice(5)")
    report = httpx.get(f"{server.url}/api/v1/jobs/{job_id}/report").json()
    rows = _q(page, "[data-testid=violations] tbody tr")
    assert len(rows) == len(report["violations"]) > 0
    lines = {int(r.find_element("css selector", "td").text) for r in rows}
    assert lines == {v["line"] for v in report["violations"]} == {3}

    # sorting by the worst value, both ways, as the report's numbers sort
    worst = sorted(v["worst"] for v in report["violations"])
    header = _one(page, "[data-testid=violations] th button[data-key=worst]")
    for expect in (worst, worst[::-1]):
        header.click()
        shown = [
            float(r.find_elements("css selector", "td")[3].text)
            for r in _q(page, "[data-testid=violations] tbody tr")
        ]
        assert np.allclose(shown, expect, atol=5e-4)

    red_before = _colours(page, "legs-plot")["reddish"]
    row = _q(page, "[data-testid=violations] tbody tr")[0]
    row.send_keys(Keys.ENTER)  # keyboard-operable
    _wait(page, lambda d: _q(d, "#listing li.hl"), 10)
    hl = _q(page, "#listing li.hl")
    assert [h.get_attribute("data-line") for h in hl] == ["3"] and "Z160" in hl[0].text
    assert "selected" in row.get_attribute("class")
    time.sleep(0.5)  # the zoomed envelope loads
    assert _colours(page, "legs-plot")["reddish"] > red_before  # the span is highlighted
    assert "line 3" in _one(page, "#replay-readout").text
    _shot(page, "limits_violated", "#job")


@needs_browser
def test_g_code_errors_are_shown_with_line_and_column(page, server, tmp_path):
    EXPECTED.add(400)
    prog = tmp_path / "bad.ngc"
    prog.write_text("G21 G90\nG1 X10 F600\nG1 X1 X2\nM2\n")
    r = httpx.post(
        f"{server.url}/api/v1/jobs",
        params={"machine": "paper", "name": "bad.ngc"},
        content=prog.read_bytes(),
        headers={"Content-Type": "text/plain"},
    )
    problem = r.json()
    assert r.status_code == 400 and problem["line"] == 3
    from selenium.webdriver.support.ui import Select

    Select(_one(page, "[data-testid=machine-select]")).select_by_value("paper")
    _one(page, "[data-testid=program-input]").send_keys(str(prog))
    _one(page, "[data-testid=submit]").click()
    err = _wait(page, lambda d: _one(d, "#submit-error").text, 20)
    assert problem["detail"] in err and "line 3" in err and f"column {problem['column']}" in err


@needs_browser
def test_jobs_list_newest_first_filter_and_delete(page, server):
    a = _submit(server, "G1 X5 F600\nM2\n", "first.ngc")
    b = _submit(server, OVER, "second.ngc")
    page.refresh()
    _wait(page, lambda d: len(_q(d, "[data-testid=job-list] tbody tr")) >= 2)
    listed = [r.get_attribute("data-job") for r in _q(page, "[data-testid=job-list] tbody tr")]
    api = [
        j["id"]
        for j in httpx.get(f"{server.url}/api/v1/jobs", params={"limit": 50}).json()["items"]
    ]
    assert listed == api and listed.index(b["id"]) < listed.index(a["id"])
    from selenium.webdriver.support.ui import Select

    Select(_one(page, "#job-filter")).select_by_value("limits_violated")
    _wait(
        page,
        lambda d: all(
            "limits_violated" in r.text for r in _q(d, "[data-testid=job-list] tbody tr")
        ),
    )
    rows = _q(page, "[data-testid=job-list] tbody tr")
    assert b["id"] in [r.get_attribute("data-job") for r in rows]
    Select(_one(page, "#job-filter")).select_by_value("")
    _wait(page, lambda d: _q(d, f"tr[data-job='{a['id']}']"))
    delete = _one(page, f"tr[data-job='{a['id']}'] button:last-child")
    delete.click()
    assert delete.text == "Confirm delete"  # a second click deletes
    assert httpx.get(f"{server.url}/api/v1/jobs/{a['id']}").status_code == 200
    delete.click()
    _wait(page, lambda d: not _q(d, f"tr[data-job='{a['id']}']"), 10)
    assert httpx.get(f"{server.url}/api/v1/jobs/{a['id']}").status_code == 404
    _shot(page, "jobs", "[data-testid=job-list]")


def _long_program(path: Path, moves: int) -> Path:
    """Short G1 moves along a slow spiral inside the paper bed's workspace."""
    with path.open("w") as f:
        f.write("G21 G90 G94 G64 P0.01\n")
        for i in range(moves):
            a = i * 0.02
            r = 5 + 15 * (i % 5000) / 5000
            f.write(f"G1 X{r * np.cos(a):.4f} Y{r * np.sin(a):.4f} F1500\n")
        f.write("M2\n")
    return path


@needs_browser
def test_progress_is_live_and_the_list_cancels(page, server, tmp_path):
    prog = _long_program(tmp_path / "long.ngc", 150_000)
    page.execute_script(
        """window.__seen = [];
        window.__poll = setInterval(() => window.__seen.push([
          document.querySelector('[data-testid=job-status]').textContent,
          document.getElementById('job-progress').value,
          document.getElementById('job-times').textContent]), 50);"""
    )
    from selenium.webdriver.support.ui import Select

    Select(_one(page, "[data-testid=machine-select]")).select_by_value("paper")
    _one(page, "[data-testid=program-input]").send_keys(str(prog))
    _one(page, "[data-testid=submit]").click()

    def running(d):
        seen = d.execute_script("return window.__seen")
        return [s for s in seen if "running" in s[0] and 0.02 < s[1] < 1]

    live = _wait(page, running, 120)
    assert "of about" in live[-1][2]  # elapsed and expected time
    job_id = page.execute_script("return location.hash.slice(5)")
    from selenium.common.exceptions import StaleElementReferenceException

    def cancelled(d):  # the list redraws as the job runs: find the button and click at once
        try:
            found = _q(d, f"tr[data-job='{job_id}'] button:last-child")
            if found and found[0].text == "Cancel":
                found[0].click()
                return True
        except StaleElementReferenceException:
            pass
        return False

    _wait(page, cancelled, 10)
    assert _wait(page, lambda d: _ended(d), 60) == "cancelled"
    seen = page.execute_script("clearInterval(window.__poll); return window.__seen")
    progress = [s[1] for s in seen if "running" in s[0]]
    assert progress == sorted(progress)  # it only ever moves forward
    assert httpx.get(f"{server.url}/api/v1/jobs/{job_id}").json()["status"] == "cancelled"


@needs_browser
def test_the_plot_loads_only_envelopes_and_its_cursor_drives_the_replay(page, server):
    job = _open_job(page, server, DEMO.read_text(), "pocket.ngc")
    plot = _one(page, "[data-testid=legs-plot]")
    page.execute_script("arguments[0].scrollIntoView({block: 'center'})", plot)
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    # a click three quarters across the plot sets the replay there (the plot's inner
    # area starts 52 px in and ends 12 px before the right edge: service/web/plot.js)
    width = plot.size["width"]
    x = 52 + 0.75 * (width - 64)
    ActionChains(page).move_to_element_with_offset(plot, x - width / 2, 0).click().perform()
    duration = job["report"]["duration_s"]
    readout = _one(page, "#replay-readout").text
    t = float(readout.split("=")[1].split("s")[0])
    assert abs(t - 0.75 * duration) < 0.02 * duration, readout
    plot.send_keys("+")
    plot.send_keys(Keys.ARROW_RIGHT)
    time.sleep(0.5)  # the zoomed window's envelope loads
    _one(page, "#play").click()
    start = int(_one(page, "#replay-time").get_attribute("value"))
    _wait(page, lambda d: int(_one(d, "#replay-time").get_attribute("value")) > start, 10)
    _one(page, "#play").click()
    urls = _requests(page)
    views = [u for u in urls if "/envelope" in u]
    assert len(views) >= 2 and any("t0=" in u for u in views)  # zoom reloaded its window
    assert not [u for u in urls if u.split("?")[0].endswith(("/legs", "/poses"))]


@needs_browser
def test_machines_show_their_limits_and_the_platform_at_home(page, server):
    from selenium.webdriver.support.ui import Select

    m = machine_mod.load("paper")
    # the facts come from the API after the page loads: a busy machine takes a while
    _wait(page, lambda d: "mm stroke" in _one(d, "#machine-facts").text, 30)
    facts = _one(page, "#machine-facts").text
    assert f"{m.stroke:.1f} mm stroke" in facts and f"{m.retracted:.1f} mm retracted" in facts
    toml = m.to_toml().replace('name = "paper"', 'name = "long-legs"')
    toml = toml.replace("stroke_mm = 150.0", "stroke_mm = 222.0")
    r = httpx.post(
        f"{server.url}/api/v1/machines", content=toml, headers={"Content-Type": "application/toml"}
    )
    assert r.status_code == 201, r.text
    page.refresh()
    _wait(page, lambda d: _q(d, "#machine-view option[value='long-legs']"), 10)
    Select(_one(page, "#machine-view")).select_by_value("long-legs")
    _wait(page, lambda d: "222.0 mm stroke" in _one(d, "#machine-facts").text, 10)
    ink = page.execute_script(
        """const c = document.getElementById('machine-canvas');
        const px = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let k = 0; k < px.length; k += 4) if (px[k] < 200) n++; return n;"""
    )
    assert ink > 500
    _shot(page, "machines", "#machines")


def _pixels(d, testid: str, test: str) -> int:
    """Pixels of a canvas whose r, g, b pass a test (a JavaScript expression)."""
    return d.execute_script(
        f"""
        const c = document.querySelector(`[data-testid=${{arguments[0]}}]`);
        const px = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let k = 0; k < px.length; k += 4) {{
          const r = px[k], g = px[k + 1], b = px[k + 2];
          if ({test}) n++;
        }}
        return n;
        """,
        testid,
    )


BLUE = "b > 150 && r < 80 && g < 140"  # the sections (#2b6cb0)
RED = "r > 150 && g < 100 && b < 100"  # a violation (#c53030)
PINK = "r > 170 && g < 110 && b > 110"  # the selected one (#d53f8c)


@needs_browser
def test_the_machine_view_draws_its_workspace(page, server):
    """The sections and the dexterous curve, from the service's workspace map."""
    view = _one(page, "[data-testid=workspace-view]")
    page.execute_script("arguments[0].scrollIntoView({block: 'center'})", view)
    _wait(page, lambda d: view.get_attribute("data-drawn") == "true", 240)
    r = httpx.get(f"{server.url}/api/v1/machines/paper/workspace").json()
    assert f"{r['volume_mm3'] / 1e6:.2f} L" in _one(page, "#workspace-facts").text
    assert _pixels(page, "workspace-view", BLUE) > 2000  # the sections' bars and the curve
    assert "null" in _one(page, "#workspace-facts").text
    _shot(page, "workspace", "#machines")


@needs_browser
def test_the_toolpath_view_lights_the_selected_violation(page, server):
    job = _open_job(page, server, OVER, "over.ngc")
    view = _one(page, "[data-testid=toolpath-view]")
    page.execute_script("arguments[0].scrollIntoView({block: 'center'})", view)
    _wait(page, lambda d: view.get_attribute("data-drawn") == "true", 30)
    _wait(page, lambda d: "Sections" in _one(d, "#toolpath-note").text, 240)
    path = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/toolpath").json()
    assert path["position"][0] == [0.0, 0.0, 50.0]  # home: X0 Y0 Z50 on paper
    assert view.get_attribute("data-lit") == "0" and _pixels(page, "toolpath-view", PINK) == 0
    assert _pixels(page, "toolpath-view", RED) > 15  # the violation in red
    _q(page, "[data-testid=violations] tbody tr")[0].click()
    _wait(page, lambda d: int(view.get_attribute("data-lit")) > 0, 10)
    assert _pixels(page, "toolpath-view", PINK) > 15
    # the replay's point is on the path where the violation starts
    point = [float(v) for v in view.get_attribute("data-point").split(",")]
    span = httpx.get(f"{server.url}/api/v1/jobs/{job['id']}/report").json()["violations"][0]
    k = int(np.argmin([abs(t - span["t_start"]) for t in path["t"]]))
    assert np.linalg.norm(np.array(point) - path["position"][k]) < 5.0
    _shot(page, "toolpath", "[data-testid=toolpath-view]")


@needs_browser
def test_labels_keyboard_and_phone_width(page, server):
    _open_job(page, server, OVER, "over.ngc")
    unnamed = page.execute_script(
        """return [...document.querySelectorAll('input, select, button, canvas, textarea')]
          .filter(e => !e.closest('[hidden]'))
          .filter(e => !(e.labels && e.labels.length) && !e.getAttribute('aria-label')
                       && !(e.tagName === 'BUTTON' && e.textContent.trim()))
          .map(e => e.outerHTML.slice(0, 80));"""
    )
    assert unnamed == []
    tabbable = page.execute_script(
        "return ['legs-plot', 'platform-view'].map(t => "
        "document.querySelector(`[data-testid=${t}]`).tabIndex)"
    )
    assert tabbable == [0, 0]
    page.set_window_size(390, 844)
    time.sleep(0.3)
    over = page.execute_script(
        "return document.documentElement.scrollWidth - document.documentElement.clientWidth"
    )
    assert over <= 0, f"{over} px of horizontal scroll at phone width"
    _shot(page, "phone")


@needs_browser
def test_api_key_field_appears_and_the_key_is_sent(browser, tmp_path):
    s = Server(tmp_path / "keyed", "--api-key", "s3cret", "--workers", "1").start()
    try:
        browser.set_window_size(1280, 800)
        browser.get(s.url + "/")
        _wait(browser, lambda d: _one(d, "#key-panel").is_displayed(), 20)
        assert _q(browser, "[data-testid=machine-select] option") == []
        key = _one(browser, "[data-testid=api-key]")
        key.send_keys("wrong\n")
        _wait(browser, lambda d: "refused" in _one(d, "#key-error").text, 10)
        key.clear()
        key.send_keys("s3cret\n")
        _wait(browser, lambda d: _q(d, "[data-testid=machine-select] option"), 10)
        assert not _one(browser, "#key-panel").is_displayed()
        prog = tmp_path / "short.ngc"
        prog.write_text("G1 X5 F600\nM2\n")
        assert _upload(browser, prog) == "succeeded"
        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        # the refused key's 401s are the only console errors the browser itself logs
        assert all("401" in e["message"] for e in errors), errors
        REQUESTS.clear()
        assert _foreign_requests(browser, s.url) == []
    finally:
        browser.execute_script("sessionStorage.clear()")
        s.stop()


@needs_browser
def test_place_from_the_form_shows_the_placement(page, server, tmp_path):
    from .test_place import TILT

    prog = tmp_path / "tilt.ngc"
    prog.write_text(TILT)
    _one(page, "#place").click()
    assert _upload(page, prog) == "succeeded"
    job_id = page.execute_script("return location.hash.slice(5)")
    report = httpx.get(f"{server.url}/api/v1/jobs/{job_id}/report").json()
    shown = _one(page, "[data-testid=placement]").text
    x, y, z, _ = report["placement"]["fixture"]
    assert shown.startswith("Placed") and f"X {x:.3f}, Y {y:.3f}, Z {z:.3f}" in shown
    assert report["placement"]["binding"] in shown


@needs_browser
def test_api_documentation_renders_offline(page, server):
    """Swagger UI and ReDoc come from the package: they render, and ask nothing elsewhere."""
    page.get(server.url + "/docs")
    _wait(page, lambda d: _q(d, ".swagger-ui .info .title"), 30)
    assert "hexapod-post" in _one(page, ".swagger-ui .info .title").text
    page.get(server.url + "/redoc")
    _wait(page, lambda d: _q(d, "h1"), 30)
    assert "hexapod-post" in _one(page, "h1").text
