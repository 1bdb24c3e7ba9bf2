"""A real `hexapod serve` on 127.0.0.1 with an ephemeral port, for end-to-end tests."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """Starts, kills and restarts one server process on one data folder."""

    def __init__(self, data: Path, *extra: str) -> None:
        self.data = data
        self.extra = list(extra)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log = data / "server.log"

    def start(self, timeout: float = 30.0) -> Server:
        self.data.mkdir(parents=True, exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "postproc.cli",
            "serve",
            "--port",
            str(self.port),
            "--data",
            str(self.data),
            *self.extra,
        ]
        self.proc = subprocess.Popen(
            cmd, stdout=self.log.open("ab"), stderr=subprocess.STDOUT, start_new_session=True
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()[-2000:]}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("server did not become ready")

    def kill(self) -> None:
        """SIGKILL the server and its whole process group (as a crash would)."""
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()

    def submit_file(self, program: Path, machine: str = "paper") -> dict:
        """Upload a program file as multipart; the job JSON."""
        with program.open("rb") as f:
            r = httpx.post(
                f"{self.url}/api/v1/jobs",
                files={"program": (program.name, f)},
                data={"machine": machine},
                timeout=60,
            )
        r.raise_for_status()
        return r.json()

    def wait_while(self, job_id: str, statuses: tuple[str, ...], timeout: float = 60.0) -> dict:
        """Poll the job until its status is none of ``statuses``; the job JSON."""
        deadline = time.monotonic() + timeout
        while True:
            job = httpx.get(f"{self.url}/api/v1/jobs/{job_id}", timeout=10).json()
            if job["status"] not in statuses:
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")
            time.sleep(0.02)
