"""The OpenAPI document is true to the wire: schemathesis, run against live servers
(without and with an API key), finds nothing; the documentation pages load nothing
from elsewhere."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from .service_server import Server

SCHEMATHESIS = Path(sys.executable).with_name("schemathesis")


@pytest.mark.parametrize("key", [None, "k3y"], ids=["keyless", "keyed"])
def test_schemathesis_finds_nothing(tmp_path, key):
    if not SCHEMATHESIS.exists():
        pytest.skip("needs schemathesis (a test dependency: pip install -e '.[test]')")
    extra = ("--api-key", key) if key else ()
    s = Server(tmp_path / "data", "--workers", "2", *extra).start()
    try:
        cmd = [
            str(SCHEMATHESIS), "run", f"{s.url}/openapi.json",
            "--checks", "all",
            # a well-formed upload may hold bad G-code: 400 for it is right, not a mismatch
            "--exclude-checks", "positive_data_acceptance",
            "--max-examples", "20", "--generation-deterministic", "--request-timeout", "60",
        ]  # fmt: skip
        if key:
            cmd += ["-H", f"X-Api-Key: {key}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=tmp_path)
        out = proc.stdout + proc.stderr
        assert proc.returncode == 0, out[-6000:]
        assert "passed" in out and "Stateful" in out
    finally:
        s.stop()


def test_the_documentation_pages_are_served_from_the_package(tmp_path):
    s = Server(tmp_path / "d", "--workers", "1").start()
    try:
        for page, asset in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
            html = httpx.get(s.url + page).text
            assert asset in html and "cdn." not in html and "fonts.googleapis" not in html
            src = next(w for w in html.split('"') if w.endswith(asset))
            r = httpx.get(s.url + src)
            assert r.status_code == 200 and len(r.content) > 100_000
        doc = httpx.get(s.url + "/openapi.json").json()
        assert "securitySchemes" not in doc.get("components", {})  # a keyless server
    finally:
        s.stop()
